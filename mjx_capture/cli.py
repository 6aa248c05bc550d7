"""The command line: flags generated from the config dataclasses, one-line errors, quiet imports.

`define_config_flags()` gives every field of EnvConfig (with its randomization and reward
sections), every registered agent's config (agents/__init__.py) and TrainConfig a flag of its own
name, typed by the field and documented by the field's docstring, so a new field is a flag
without a second edit; `config_overrides()` reads back the ones the user set, as preset()
overrides; `--agent` picks the agent. Nothing here imports JAX.
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import inspect
import io
import os
import select
import sys
import typing
from typing import Any, Callable

from absl import flags

from mjx_capture import agents
from mjx_capture import config as config_lib
from mjx_capture.agents.config import AgentConfig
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


def _stdout_reader_gone() -> bool:
  """Whether stdout is a pipe whose reader has closed it (poll reports an error on it), so that a
  BrokenPipeError from another pipe or socket stays the error it is."""
  try:
    fd = sys.stdout.fileno()
    poller = select.poll()
  except (AttributeError, ValueError, OSError):  # no stdout (`>&-`), a closed or a fake one
    return False
  poller.register(fd, select.POLLOUT)
  return any(ev & select.POLLERR for _, ev in poller.poll(0))


def _silence_stdout() -> None:
  """Points stdout's descriptor at /dev/null: later writes and the shutdown's flush succeed."""
  devnull = os.open(os.devnull, os.O_WRONLY)
  os.dup2(devnull, sys.stdout.fileno())
  os.close(devnull)


def _flush_stdout() -> None:
  if sys.stdout is None:  # started with stdout closed: print() writes nowhere, nothing to flush
    return
  try:
    sys.stdout.flush()
  except BrokenPipeError:
    _silence_stdout()
  except ValueError:  # already closed
    pass


def fail(msg: str, prog: str, end_at_once: bool = False) -> None:
  """The one-line error and exit 2; `end_at_once` skips the interpreter's shutdown (guarded)."""
  print(f"{prog}: error: {msg}", file=sys.stderr)
  _flush_stdout()  # now: a closed pipe at the shutdown's flush would turn exit 2 into 120
  if end_at_once:
    sys.stderr.flush()
    os._exit(EXIT_USAGE)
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


def parse(argv: list[str], prog: str, doc: str = "") -> list[str]:
  """Parses absl flags; a bad or unknown flag exits with one line naming it. --help prints `doc`
  and every flag this program defined and exits 0 (absl defines --help only in app.run, which
  we do not use, so that a bad flag stays a one-line message)."""
  if any(a in HELP_FLAGS for a in argv[1:]):
    ours = [m for m in flags.FLAGS.flags_by_module_dict() if "mjx_capture" in m or m in ("__main__", prog)]
    text = "\n".join(flags.FLAGS.module_help(m) for m in ours)
    with reader_may_stop_early():
      print(f"{doc.strip()}\n\nflags:\n{text}".lstrip())
      sys.exit(0)
  try:
    rest = flags.FLAGS(argv)
  except flags.Error as e:
    fail(f"{e} (see --help)", prog)
  if len(rest) > 1:
    fail(f"unexpected argument(s): {' '.join(rest[1:])} (flags are written --name=value)", prog)
  return rest


@contextlib.contextmanager
def reader_may_stop_early(end_at_once: bool = False):
  """A reader that closes our stdout early (`... | head`) is not an error: no traceback, and
  exit 0 if a write to it failed in the body (`end_at_once`: without the interpreter's
  shutdown, as in guarded). Whatever ends the body, what is still buffered is flushed here, not
  in the shutdown, where a closed pipe prints "Exception ignored" and exits 120. Every entry
  point runs inside this. A training run's progress lines are written inside its loop, which
  reports the closed pipe as an unfinished run (exit 2, with its checkpoint to resume from)."""
  try:
    yield
  except BrokenPipeError:
    if not _stdout_reader_gone():
      raise
    _silence_stdout()
    if end_at_once:
      sys.stderr.flush()
      os._exit(0)
    sys.exit(0)
  except BaseException:
    try:
      _flush_stdout()
    except OSError:  # e.g. a full disk behind `> file`: the original error is the one to show
      pass
    raise
  else:
    _flush_stdout()


def guarded(main: Callable[[], int], prog: str, expected: tuple[type, ...], end_at_once: bool = False) -> None:
  """Runs main; known error types become one-line messages (exit 2) instead of tracebacks.

  `end_at_once`: after the line the process ends without the interpreter's shutdown. A command
  whose failure can leave background threads (orbax's checkpoint writers after a failed save)
  needs it: such a thread that starts another thread during shutdown raises and prints a second
  stderr block under the one line. The kernel still releases the run folder's lock.
  """
  try:
    with reader_may_stop_early(end_at_once):  # before `expected`: BrokenPipeError is an OSError
      sys.exit(main())
  except (ConfigError,) + expected as e:
    fail(str(e), prog, end_at_once)
  except KeyboardInterrupt:
    print(f"{prog}: interrupted", file=sys.stderr)
    _flush_stdout()
    sys.exit(130)


def run_command(argv: list[str] | None, prog: str, doc: str, define_flags: Callable[[], None],
                main: Callable[[], int], expected: tuple[type, ...], end_at_once: bool = False) -> None:
  """Every command's shape: XLA's environment first (read when JAX's backend starts), then the
  flags defined and parsed (a bad one is a line, --help prints `doc`), then `main` guarded, so
  `expected` errors are one line too (see guarded for `end_at_once`). `argv` None: sys.argv."""
  argv = list(sys.argv if argv is None else argv)
  xla_workarounds()
  define_flags()
  parse(argv, prog, doc)
  guarded(main, prog, expected, end_at_once)


# (section path in preset() overrides, dataclass). Nested sections of EnvConfig get no flag of
# their own; their fields do. Every registered agent's fields are flags of the agent section.
CONFIG_SECTIONS = (
    (("env",), config_lib.EnvConfig),
    (("env", "randomization"), config_lib.RandomizationConfig),
    (("env", "reward"), config_lib.RewardConfig),
    *((("agent",), agents.config_class(name)) for name in agents.REGISTRY),
    (("train",), config_lib.TrainConfig),
)
_SHARED_AGENT_FIELDS = {f.name for f in dataclasses.fields(AgentConfig)}


def field_docs(cls) -> dict[str, str]:
  """The attribute docstrings of a dataclass and its dataclass bases (the string literal under
  each field; a subclass's own wins)."""
  docs = {}
  for klass in reversed([k for k in cls.__mro__ if dataclasses.is_dataclass(k)]):
    tree = ast.parse(inspect.getsource(klass))
    body = next(n for n in tree.body if isinstance(n, ast.ClassDef)).body
    for node, nxt in zip(body, body[1:] + [None]):
      if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr) \
          and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
        docs[node.target.id] = " ".join(nxt.value.value.split())
  return docs


def _preset_values(path: tuple[str, ...], name: str) -> str:
  """', '.join of 'preset: value' for the presets that set this field."""
  out = []
  for preset_name, sections in config_lib.PRESETS.items():
    node: Any = sections
    for p in path:
      node = node.get(p, {}) if isinstance(node, dict) else {}
    if isinstance(node, dict) and name in node:
      out.append(f"{preset_name}: {node[name]!r}")
  return ", ".join(out)


def _flag_fields():
  """(section path, field, type, element type of a tuple, docstring) of every config flag."""
  seen = {}
  for path, cls in CONFIG_SECTIONS:
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
      if dataclasses.is_dataclass(f.default):
        continue
      if f.name in seen and path == ("agent",) and f.name in _SHARED_AGENT_FIELDS:
        continue  # a field every agent shares is one flag
      if f.name in seen:
        raise ValueError(f"config field {f.name!r} of {cls.__name__} and {seen[f.name]} would share a flag")
      seen[f.name] = cls.__name__
      typ = hints[f.name]
      elem = None
      if typing.get_origin(typ) is tuple:
        elem = next(a for a in typing.get_args(typ) if a is not Ellipsis)
        typ = tuple
      yield path, f, typ, elem, docs.get(f.name, "")


def define_config_flags(flag_values=flags.FLAGS) -> None:
  """One flag per config field, default None (= the preset's value), and --agent. Idempotent."""
  if "agent" not in flag_values:
    flags.DEFINE_enum("agent", None, list(agents.REGISTRY),
                      f"The learner (agents/__init__.py) [default {agents.DEFAULT}; the preset's]",
                      flag_values=flag_values)
  for path, f, typ, elem, doc in _flag_fields():
    if f.name in flag_values:
      continue
    set_by = _preset_values(path, f.name)
    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    shown = ",".join(map(str, default)) if typ is tuple else default
    help_text = f"{doc} [{'.'.join(path)}; default {shown}{'; ' + set_by if set_by else ''}]"
    choices = f.metadata.get("choices")
    if choices:
      flags.DEFINE_enum(f.name, None, list(choices), help_text, flag_values=flag_values)
    elif typ is bool:
      flags.DEFINE_bool(f.name, None, help_text, flag_values=flag_values)
    elif typ is int:
      flags.DEFINE_integer(f.name, None, help_text, flag_values=flag_values)
    elif typ is float:
      flags.DEFINE_float(f.name, None, help_text, flag_values=flag_values)
    elif typ is tuple:
      flags.DEFINE_list(f.name, None, help_text + f" (comma-separated {elem.__name__}s)",
                        flag_values=flag_values)
    else:
      flags.DEFINE_string(f.name, None, help_text, flag_values=flag_values)


def config_overrides(flag_values=flags.FLAGS) -> dict:
  """The config fields the user set on the command line, nested as preset() takes them."""
  out: dict = {}
  if flag_values["agent"].value is not None:
    out["agent"] = {"name": flag_values["agent"].value}
  for path, f, typ, elem, _ in _flag_fields():
    value = getattr(flag_values, f.name)
    if value is None:
      continue
    if typ is tuple:
      try:
        value = tuple(elem(v) for v in value)
      except ValueError:
        raise ConfigError(f"--{f.name} must be comma-separated {elem.__name__}s, got {','.join(value)}") from None
    node = out
    for p in path:
      node = node.setdefault(p, {})
    node[f.name] = value
  return out


def define_compile_cache_flag(flag_values=flags.FLAGS) -> None:
  """--compile_cache, shared by train.py and eval.py (idempotent)."""
  if "compile_cache" in flag_values:
    return
  from mjx_capture import compile_cache

  flags.DEFINE_string("compile_cache", None, "Folder of JAX's persistent compilation cache: a second start on "
                      f"this machine loads its compiled programs instead of recompiling; train.py also keeps its "
                      "whole training and evaluation programs in its programs/ folder, found without "
                      f"tracing them [default {compile_cache.default_dir()}; --compile_cache= turns both off].",
                      flag_values=flag_values)


def quiet_mjx_import() -> None:
  """Imports mujoco.mjx with its "Failed to import warp" lines held back: MJX prints them on
  stdout whenever the optional Warp backend is absent, and our users read them as errors. Any
  other output of the import still shows."""
  buf = io.StringIO()
  with contextlib.redirect_stdout(buf):
    try:
      import mujoco.mjx  # noqa: F401
    except ImportError:
      pass
  for line in buf.getvalue().splitlines():
    if not (line.startswith("Failed to import warp") or line.startswith("Failed to import mujoco_warp")):
      print(line)
