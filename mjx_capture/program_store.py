"""Traced programs kept on disk and found without tracing them: the rest of a warm start.

JAX's persistent cache (compile_cache.py) finds a compiled program by its lowered text, so every
start traces and lowers the training chunk and the evaluations before it can look them up: 6 s
for the chunk and 4 s per evaluation program on the 2-core CPU, more than the cache then saves
(bench/RESULTS.md, "Start-up"). This store keeps each program as JAX exports it (`jax.export`:
StableHLO, the supported serialization) and finds it by what it is built from, so a warm start
deserializes it, wraps it in a one-call jit, which lowers at once, and gets the executable from
JAX's cache: no Python trace of the env or the learner at all. The numbers are those of the
plain jit (tests/test_program_store.py compares every output bitwise).

What a key covers (`ProgramKey`): the program's name and its static arguments; the run's
configuration (less the fields no program reads, config.UNTRACED_TRAIN_FIELDS) and the env's
own; the compiled MuJoCo model (its MJB bytes, so scene file, includes and patches); the source
of the mjx_capture package, of every loaded module outside the installed Python and its
site-packages (a learner, env or helper from the user's own code) and of the classes the
program is made from (one without a source file, as `python -c` or a notebook defines, is not
stored); the arguments' tree, shapes, dtypes, weak types and shardings; JAX's settings but those
that only place caches, logs and dumps; $XLA_FLAGS; the versions of jax, jaxlib and its plugins,
mujoco, mujoco-mjx, brax, flax, optax, numpy, scipy and ml-dtypes, and Python's; and the
devices. What it cannot see is an edit of an installed package that keeps its version:
`--store_programs=false` (or `--compile_cache=`, which turns JAX's cache off too) bypasses the
store, and deleting its folder (`programs/` inside the cache folder) empties it. A program that
jax.export refuses (host callbacks) is traced on every start, as without a store; the store
serves runs on one device.

A file is checked against the SHA-256 it carries before it is read; a corrupt, truncated or
unloadable entry is deleted with a one-line warning and traced again. The output tree travels
pickled beside the StableHLO: entries are trusted as JAX's own cache is, written by this
user's earlier runs.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import json
import os
import pickle
import platform
import re
import site
import sys
import sysconfig
import tempfile
from dataclasses import dataclass
from importlib import metadata
from typing import Any, Callable, Iterable, Optional, Sequence

FORMAT = 1
MAGIC = b"mjx-capture program %d\n" % FORMAT
SUFFIX = ".jaxexport"
MAX_ENTRIES = 32  # the least recently used beyond this are deleted (a chunk is about 0.5-2 MB)
FOLDER = "programs"  # inside the compilation cache's folder

_DISTRIBUTIONS = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "brax", "flax", "optax", "numpy", "ml-dtypes", "scipy")
_PLUGIN_PREFIXES = ("jax-cuda", "jax-rocm", "nvidia-")
# JAX settings that only say where caches, logs and dumps go: everything else may change a
# program and is in the key.
_SETTINGS_IGNORED = frozenset({
    "jax_compilation_cache_dir", "jax_enable_compilation_cache", "jax_compilation_cache_max_size",
    "jax_compilation_cache_check_contents", "jax_compilation_cache_include_metadata_in_key",
    "jax_compilation_cache_expect_pgle", "jax_persistent_cache_min_compile_time_secs",
    "jax_persistent_cache_min_entry_size_bytes", "jax_persistent_cache_enable_xla_caches",
    "jax_raise_persistent_cache_errors", "jax_explain_cache_misses", "jax_log_compiles", "jax_logging_level",
    "jax_debug_log_modules", "jax_log_checkpoint_residuals", "jax_traceback_filtering", "jax_pprint_use_color",
    "jax_dump_ir_to", "jax_dump_ir_modes", "jax_include_debug_info_in_dumps"})
_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))


def folder_for(cache_dir: Optional[str]) -> Optional[str]:
  """The store's folder inside JAX's cache folder `cache_dir`, or None where that cache is off."""
  return os.path.join(cache_dir, FOLDER) if cache_dir else None


def _digest(data: bytes) -> str:
  return hashlib.sha256(data).hexdigest()


class Unkeyable(ValueError):
  """A program made from code whose source cannot be read, so that no key can cover it."""


def _installed_roots() -> tuple[str, ...]:
  paths = sysconfig.get_paths()
  roots = {paths[k] for k in ("stdlib", "platstdlib", "purelib", "platlib") if k in paths}
  roots.update(site.getsitepackages() + [site.getusersitepackages()])
  return tuple(os.path.abspath(r) + os.sep for r in roots if r)


def _source_files(objects: Iterable[Any]) -> list[str]:
  """The package's .py files; every loaded module that is not part of the installed Python or
  its site-packages (a learner, an env or their helpers from the user's own code); and the file
  of each class in the MRO of `objects`. A class of `objects` defined where there is no source
  file (`python -c`, a notebook cell) raises Unkeyable."""
  files = set()
  for root, _, names in os.walk(_PACKAGE_DIR):
    files.update(os.path.join(root, n) for n in names if n.endswith(".py"))
  installed = _installed_roots()
  for module in list(sys.modules.values()):
    path = getattr(module, "__file__", None)
    if path and path.endswith(".py") and os.path.exists(path) and not os.path.abspath(path).startswith(installed):
      files.add(os.path.abspath(path))
  for obj in objects:
    for cls in type(obj).__mro__:
      if cls.__module__ == "builtins":
        continue
      try:
        path = inspect.getsourcefile(cls)
      except TypeError:
        path = None
      if not path or not os.path.exists(path):
        raise Unkeyable(f"{cls.__module__}.{cls.__qualname__} has no source file to key its programs on")
      files.add(os.path.abspath(path))
  return sorted(files)


def source_digest(objects: Iterable[Any] = ()) -> str:
  h = hashlib.sha256()
  for path in _source_files(objects):
    rel = os.path.relpath(path, _PACKAGE_DIR) if path.startswith(_PACKAGE_DIR) else path
    with open(path, "rb") as f:
      h.update(rel.encode() + b"\0" + f.read() + b"\0")
  return h.hexdigest()


@functools.lru_cache(maxsize=None)  # a scan of every installed distribution; they do not change in a process
def _versions() -> tuple:
  found = {}
  for dist in metadata.distributions():
    name = re.sub(r"[-_.]+", "-", (dist.metadata["Name"] or "").lower())  # PEP 503: ml_dtypes is ml-dtypes
    if name in _DISTRIBUTIONS or name.startswith(_PLUGIN_PREFIXES):
      found[name] = dist.version
  found["python"] = platform.python_version()
  return tuple(sorted(found.items()))


def versions() -> dict[str, str]:
  return dict(_versions())


def jax_settings() -> dict[str, str]:
  import jax

  values = {k: repr(v) for k, v in jax.config.values.items() if k not in _SETTINGS_IGNORED}
  return {**dict(sorted(values.items())), "XLA_FLAGS": os.environ.get("XLA_FLAGS", "")}


def devices() -> list[str]:
  import jax

  backend = jax.devices()[0].client
  return [backend.platform, backend.platform_version] + [f"{d.id}:{d.device_kind}" for d in jax.devices()]


def signature(args: Sequence[Any]) -> dict:
  """The arguments as a compiled program sees them: tree, and each leaf's shape, dtype, weak
  type and sharding."""
  import jax

  leaves, tree = jax.tree.flatten(args)
  # MJX's static fields print as wrapper objects with their address; what they hold is the
  # model's, which the key has whole.
  tree_text = re.sub(r" at 0x[0-9a-fA-F]+", "", str(tree))

  def leaf(x):
    aval = jax.typeof(x)
    return [list(aval.shape), str(aval.dtype), bool(aval.weak_type), repr(getattr(x, "sharding", None))]
  return {"tree": tree_text, "leaves": [leaf(x) for x in leaves]}


@dataclass(frozen=True)
class ProgramKey:
  """What one program is built from (the module docstring); `digest` names its file."""

  name: str
  parts: str  # canonical JSON of everything else

  @classmethod
  def of(cls, name: str, args: Sequence[Any], *, config: dict, model_bytes: bytes,
         code_objects: Iterable[Any] = (), static: Any = None) -> "ProgramKey":
    parts = {"format": FORMAT, "static": repr(static), "config": config, "model": _digest(model_bytes),
             "source": source_digest(code_objects), "args": signature(args), "versions": versions(),
             "jax": jax_settings(), "devices": devices()}
    return cls(name, json.dumps(parts, sort_keys=True, default=repr))

  @property
  def digest(self) -> str:
    return _digest(self.name.encode() + b"\0" + self.parts.encode())[:40]


@dataclass(frozen=True)
class StoredProgram:
  """One exported program over flat arguments, and the trees around it."""

  exported: Any  # jax.export.Exported of the flattened function
  out_tree: Any  # jax.tree_util.PyTreeDef of its outputs

  def lower(self, args: Sequence[Any], donate: bool = False) -> "LoweredProgram":
    """The program wrapped in a one-call jit and lowered for `args` (no trace of its body:
    this is quick, and in the caller's thread); `.compile()` may run in another."""
    import jax

    leaves, in_tree = jax.tree.flatten(args)
    call = jax.jit(self.exported.call, donate_argnums=tuple(range(len(leaves))) if donate else ())
    return LoweredProgram(call.lower(*leaves), in_tree, self.out_tree)


@dataclass(frozen=True)
class LoweredProgram:
  lowered: Any  # jax.stages.Lowered
  in_tree: Any
  out_tree: Any

  def compile(self) -> Callable:
    """Compiled (through JAX's cache) as a function of the original arguments that returns the
    outputs' tree. A call with another argument tree raises TypeError, as one with other shapes
    does (jax.stages.Compiled)."""
    import jax

    compiled, in_tree, out_tree = self.lowered.compile(), self.in_tree, self.out_tree

    def run(*call_args):
      call_leaves, tree = jax.tree.flatten(call_args)
      if tree != in_tree:
        raise TypeError("the arguments' tree is not the one the stored program was exported for")
      return jax.tree.unflatten(out_tree, compiled(*call_leaves))
    return run


def export(fn: Callable, args: Sequence[Any]) -> StoredProgram:
  """`fn(*args)` traced and exported over its flattened arguments (custom pytree nodes need no
  serialization rules then), serialized and read back: exactly what a later start loads."""
  import jax
  from jax import export as jax_export

  leaves, in_tree = jax.tree.flatten(args)
  out_trees = []

  def flat(*flat_args):
    out_leaves, out_tree = jax.tree.flatten(fn(*jax.tree.unflatten(in_tree, flat_args)))
    out_trees.append(out_tree)
    return out_leaves
  exported = jax_export.export(jax.jit(flat))(*leaves)
  try:  # what a later start compiles, so that both find the same entry in JAX's cache
    exported = jax_export.deserialize(exported.serialize())
  except ImportError:  # no flatbuffers: the program runs, and `save` says it cannot be stored
    pass
  return StoredProgram(exported, out_trees[-1])


def find_or_export(store: "ProgramStore", key: Callable[[], ProgramKey], fn: Callable,
                   args: Sequence[Any]) -> Optional[StoredProgram]:
  """The program `fn(*args)` from `store` under `key()`, or traced, exported and stored there;
  None (with a warning) where it cannot be keyed or exported (a host callback, say): the caller
  then traces it with plain jit, as without a store."""
  try:
    k = key()
  except Unkeyable as e:
    warn(f"{e}; traced on every start")
    return None
  program = store.load(k)
  if program is None:
    try:
      program = export(fn, args)
    except Exception as e:  # noqa: BLE001 - what jit runs, jax.export may refuse
      warn(f"{k.name} cannot be exported ({type(e).__name__}: {str(e).splitlines()[0][:200] if str(e) else ''}); "
           "traced on every start")
      return None
    store.save(k, program)
  return program


def warn(message: str) -> None:
  print(f"warning: program store: {message}", file=sys.stderr)


class ProgramStore:
  """Exported programs in `directory`, one file per ProgramKey. Every failure to read or write is
  a one-line warning and a trace, never a failed run."""

  def __init__(self, directory: str, max_entries: int = MAX_ENTRIES):
    self.directory = os.path.abspath(os.path.expanduser(directory))
    self.max_entries = max_entries
    self.loaded: list[str] = []  # program names this process found / stored (start-up reports)
    self.saved: list[str] = []
    self._write_failed = False

  def path(self, key: ProgramKey) -> str:
    return os.path.join(self.directory, f"{key.name}-{key.digest}{SUFFIX}")

  def has(self, key: ProgramKey) -> bool:
    return os.path.exists(self.path(key))

  def load(self, key: ProgramKey) -> Optional[StoredProgram]:
    """The stored program for `key`, or None (absent, or unusable: then deleted)."""
    from jax import export as jax_export

    path = self.path(key)
    try:
      with open(path, "rb") as f:
        blob = f.read()
    except FileNotFoundError:
      return None
    except OSError as e:
      self._warn(f"cannot read {path} ({e.strerror}); tracing it again")
      return None
    head, sep, rest = blob.partition(b"\n")
    digest, sep2, payload = rest.partition(b"\n")
    problem = program = None
    if head + sep != MAGIC or not sep2:
      problem = "not a stored program of this format"
    elif _digest(payload) != digest.decode("ascii", "replace"):
      problem = "its checksum does not match (truncated or altered)"
    else:
      try:
        serialized, out_tree = pickle.loads(payload)
        program = StoredProgram(jax_export.deserialize(bytearray(serialized)), out_tree)
      except Exception as e:  # noqa: BLE001 - any failure to read it means: trace it again
        problem = f"it does not load ({type(e).__name__}: {str(e).splitlines()[0][:200] if str(e) else ''})"
    if problem:
      self._warn(f"{path}: {problem}; deleted, tracing it again")
      self._remove(path)
      return None
    try:
      os.utime(path)  # recently used: kept by prune
    except OSError:
      pass
    self.loaded.append(key.name)
    return program

  def save(self, key: ProgramKey, program: StoredProgram) -> bool:
    """Writes `program` for `key` (atomically); False (with one warning) where it cannot be
    serialized or the folder written."""
    try:
      payload = pickle.dumps((bytes(program.exported.serialize()), program.out_tree),
                             protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as e:  # noqa: BLE001 - a program that cannot be serialized is only not stored
      self._warn(f"{key.name} cannot be stored ({type(e).__name__}: {e}); it is traced on every start")
      return False
    tmp = None
    try:
      os.makedirs(self.directory, exist_ok=True)
      fd, tmp = tempfile.mkstemp(dir=self.directory, prefix=".tmp-", suffix=SUFFIX)
      with os.fdopen(fd, "wb") as f:
        f.write(MAGIC + _digest(payload).encode() + b"\n")
        f.write(payload)
      os.replace(tmp, self.path(key))
    except OSError as e:
      if tmp:
        self._remove(tmp)
      if not self._write_failed:
        self._warn(f"cannot write to {self.directory} ({e.strerror}); programs are traced on every start")
        self._write_failed = True
      return False
    self.saved.append(key.name)
    self.prune()
    return True

  def prune(self) -> None:
    """Deletes the least recently used entries beyond `max_entries`."""
    try:
      entries = [e for e in os.scandir(self.directory) if e.name.endswith(SUFFIX) and not e.name.startswith(".")]
      entries.sort(key=lambda e: e.stat().st_mtime, reverse=True)
    except OSError:
      return
    for e in entries[self.max_entries:]:
      self._remove(e.path)

  @staticmethod
  def _remove(path: str) -> None:
    try:
      os.remove(path)
    except OSError:
      pass

  @staticmethod
  def _warn(message: str) -> None:
    warn(message)
