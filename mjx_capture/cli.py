"""Flag parsing shared by train.py and eval.py: absl flags, one-line errors, non-zero exit."""

from __future__ import annotations

import sys
from typing import Callable

from absl import flags

from mjx_capture.config import ConfigError

EXIT_USAGE = 2
_JAX010_CPU_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler=false"


def xla_workarounds() -> None:
  """Call before jax is imported. jax 0.10.x (the newest on Python 3.11) can deadlock a vmapped
  MJX loop on the CPU at >= 128 envs unless this scheduler is off (shared/cpu-notes.md); later
  XLA releases do not need it, and an unknown flag would abort them, so it is version-gated."""
  import os
  from importlib import metadata

  try:
    version = metadata.version("jax")
  except metadata.PackageNotFoundError:
    return
  flags_now = os.environ.get("XLA_FLAGS", "")
  if version.startswith("0.10.") and _JAX010_CPU_FLAG not in flags_now:
    os.environ["XLA_FLAGS"] = (flags_now + " " + _JAX010_CPU_FLAG).strip()


def fail(msg: str, prog: str) -> None:
  print(f"{prog}: error: {msg}", file=sys.stderr)
  sys.exit(EXIT_USAGE)


def gl_defaults() -> None:
  """Call before mujoco is imported, only when rendering: MuJoCo picks its GL backend at import.
  Without a display, off-screen OSMesa (CPU) unless the user chose a backend (e.g. egl)."""
  import os

  if "MUJOCO_GL" not in os.environ and "DISPLAY" not in os.environ:
    os.environ["MUJOCO_GL"] = "osmesa"
  if os.environ.get("MUJOCO_GL") == "osmesa":
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")


HELP_FLAGS = ("--help", "-h", "-?", "--helpshort", "--helpfull")


def parse(argv: list[str], prog: str) -> list[str]:
  """Parses absl flags; a bad or unknown flag exits with one line naming it. --help prints the
  script's docstring and its own flags and exits 0 (absl defines --help only in app.run, which
  we do not use, so that a bad flag stays a one-line message)."""
  if any(a in HELP_FLAGS for a in argv[1:]):
    doc = (sys.modules["__main__"].__doc__ or "").strip()
    print(f"{doc}\n\nflags:\n{flags.FLAGS.main_module_help()}".lstrip())
    sys.exit(0)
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
