"""JAX's persistent compilation cache, on by default for our commands.

A run compiles a few large programs (the training chunk, the evaluation), 20-60 s each on a cold
start; with the cache a second start on the same machine loads them from disk. The cache is keyed
by JAX on the program, the JAX/XLA version, the backend and its flags, so one folder serves every
preset and version; entries are written only for programs that took at least
`MIN_COMPILE_TIME_S` to compile (smaller ones are cheaper to rebuild than to read).
"""

from __future__ import annotations

import os
import sys
from typing import Optional

MIN_COMPILE_TIME_S = 1.0  # JAX's own default; the programs worth keeping take 10 s and more


def default_dir() -> str:
  """JAX's own $JAX_COMPILATION_CACHE_DIR where set, else $XDG_CACHE_HOME/mjx-capture/xla or
  ~/.cache/mjx-capture/xla."""
  if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
    return os.environ["JAX_COMPILATION_CACHE_DIR"]
  base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
  return os.path.join(base, "mjx-capture", "xla")


def enable(directory: Optional[str]) -> Optional[str]:
  """Turns the cache on in `directory` (None: the default folder; "": off, even where
  $JAX_COMPILATION_CACHE_DIR is set) and returns the folder used, or None when off. A folder the
  user named that cannot be created or written raises OSError (one line); the default folder in
  that state only warns, and the run goes on uncached."""
  import jax

  if directory == "":
    jax.config.update("jax_enable_compilation_cache", False)
    return None
  named = directory is not None
  directory = os.path.abspath(os.path.expanduser(directory or default_dir()))
  problem = None
  try:
    os.makedirs(directory, exist_ok=True)
  except OSError as e:
    problem = f"cannot create the folder ({e.strerror})"
  if problem is None and not os.access(directory, os.W_OK | os.X_OK):
    problem = "the folder is not writable"
  if problem:
    if named:
      raise OSError(f"--compile_cache={directory}: {problem}")
    print(f"warning: compilation cache off: {directory}: {problem} (--compile_cache=DIR picks another)",
          file=sys.stderr)
    jax.config.update("jax_enable_compilation_cache", False)
    return None
  from mjx_capture import autotune

  autotune.enable()  # the shipped XLA autotuning results: a cold cache's start skips the timing too
  jax.config.update("jax_enable_compilation_cache", True)
  jax.config.update("jax_compilation_cache_dir", directory)
  jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
  jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
  return directory
