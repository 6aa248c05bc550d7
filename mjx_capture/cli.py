"""Flag parsing shared by train.py and eval.py: absl flags, one-line errors, non-zero exit."""

from __future__ import annotations

import sys
from typing import Callable

from absl import flags

from mjx_capture.config import ConfigError

EXIT_USAGE = 2


def fail(msg: str, prog: str) -> None:
  print(f"{prog}: error: {msg}", file=sys.stderr)
  sys.exit(EXIT_USAGE)


def parse(argv: list[str], prog: str) -> list[str]:
  """Parses absl flags; a bad or unknown flag exits with one line naming it."""
  try:
    rest = flags.FLAGS(argv)
  except flags.Error as e:
    fail(f"{e} (see --help)", prog)
  if len(rest) > 1:
    fail(f"unexpected argument(s): {' '.join(rest[1:])} (flags are written --name=value)", prog)
  return rest


def guarded(main: Callable[[], int], prog: str, expected: tuple[type, ...]) -> None:
  """Runs main; known error types become one-line messages (exit 2) instead of tracebacks."""
  try:
    sys.exit(main())
  except (ConfigError,) + expected as e:
    fail(str(e), prog)
  except KeyboardInterrupt:
    print(f"{prog}: interrupted", file=sys.stderr)
    sys.exit(130)
