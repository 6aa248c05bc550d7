"""Checkpoints of the full train state (orbax). Exported policies live in mjx_capture/policy.py.

A checkpoint stores the flattened leaves of the TrainerState with orbax's atomic CheckpointManager
(written to a temporary folder and renamed, the last N kept) plus a JSON manifest of every leaf's
shape and dtype and the run config. Restoring checks the manifest against the state the current
config builds, so a checkpoint of another run, a truncated write or a corrupt file is refused
with a message instead of a traceback from deep inside JAX.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import re
import shutil
from typing import Any, Optional

import jax
import jax.numpy as jnp
import numpy as np


class CheckpointError(RuntimeError):
  """A checkpoint or exported policy is missing, corrupt or belongs to another setup."""


def _manager(directory: str, keep: int):
  import orbax.checkpoint as ocp  # imported lazily: heavy, and only needed to save/restore

  # Synchronous: a failed write (disk full, permission denied) raises here, in the caller, instead
  # of printing an asynchronous traceback from orbax's writer thread. Orbax writes each
  # checkpoint into a temporary folder and renames it when complete, and removes leftovers of an
  # interrupted write when a manager opens the folder again: the previous checkpoint stays whole.
  opts = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True, enable_async_checkpointing=False,
                                      cleanup_tmp_directories=True)
  return ocp.CheckpointManager(os.path.abspath(directory), options=opts)


def _manifest(leaves) -> list:
  return [[list(np.shape(x)), str(np.asarray(x).dtype) if not hasattr(x, "dtype") else str(x.dtype)]
          for x in leaves]


# The layout of the trainer state a checkpoint holds. Raised when its arrays change for every
# config (2: twin critics stacked as one ensemble, gentleness metrics, sensing memory; session 7),
# so that an older checkpoint is refused as such rather than as another config's.
STATE_FORMAT = 2


def save(directory: str, step: int, state: Any, config: dict, keep: int = 3,
         exclude: tuple[str, ...] = ()) -> None:
  """Saves `state` (a pytree) as checkpoint `step`. `exclude`: top-level fields to leave out
  (e.g. 'buffer'); they are restored from the freshly built state instead."""

  parts = _split(state, exclude)
  leaves = jax.tree.leaves(parts)
  # Zero-size arrays (e.g. MJX's empty actuator fields) carry no data: rebuilt from the template.
  items = {f"l{i:05d}": x for i, x in enumerate(leaves) if np.size(x) > 0}
  meta = {"manifest": _manifest(leaves), "config": config, "exclude": list(exclude), "step": step,
          "state_format": STATE_FORMAT}
  try:
    with _orbax_errors_held_back():
      _save(directory, step, keep, items, meta)
  except Exception as e:  # orbax and tensorstore raise many types (OSError, ValueError, XlaRuntimeError)
    previous = [s for s in complete_steps(directory) if s != step]
    kept = f"the last complete checkpoint ({max(previous)}) is intact" if previous else "no earlier checkpoint exists"
    reason = _short_reason(e)
    raise CheckpointError(f"writing checkpoint {step} to {directory} failed ({type(e).__name__}: {reason}); "
                          f"{kept}: fix the cause (e.g. free disk space) and continue with --resume") from None


def rewrite(directory: str, step: int, state: Any, config: dict, exclude: tuple[str, ...]) -> None:
  """Writes checkpoint `step`, which exists, again from `state` with `exclude` left out (e.g. a
  full checkpoint made portable, training/portable.py). Orbax refuses a step that exists, so the
  old one is set aside under a name that is no step (complete_steps counts digits only) until the
  new one is whole, and put back if the write fails; no other checkpoint is deleted."""
  old, aside = os.path.join(directory, str(step)), os.path.join(directory, f"{step}.rewrite-aside")
  os.rename(old, aside)
  try:
    save(directory, step, state, config, keep=len(complete_steps(directory)) + 1, exclude=exclude)
  except BaseException:
    shutil.rmtree(old, ignore_errors=True)
    os.rename(aside, old)
    raise
  shutil.rmtree(aside)


# The operating system's causes a user can act on; tensorstore buries them mid-message behind
# whole paths and specs, so they are looked for in the full text and named first.
_OS_CAUSES = tuple(os.strerror(c) for c in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES,
                                            errno.EIO))


def _short_reason(e: Exception) -> str:
  reason = " ".join(str(e).split())
  cause = next((c for c in _OS_CAUSES if c.lower() in reason.lower()), None)
  code = re.search(r"os_error_code='?(\d+)", reason)  # tensorstore's errno, where it names one
  if cause is None and code:
    cause = os.strerror(int(code.group(1)))
  if len(reason) > 300:  # whole paths and specs: keep the head, and the tail where causes often are
    reason = f"{reason[:120]} ... {reason[-170:]}"
  if cause and cause.lower() not in reason.lower():
    reason = f"{cause}: {reason}"
  return reason


def _save(directory, step, keep, items, meta):
  import orbax.checkpoint as ocp

  mngr = _manager(directory, keep)
  try:
    mngr.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(items),
                                            meta=ocp.args.JsonSave(meta)))
    mngr.wait_until_finished()
  finally:
    mngr.close()


class _FromOrbax(logging.Filter):
  def filter(self, record):
    return not (record.levelno >= logging.ERROR and "orbax" in record.pathname)


@contextlib.contextmanager
def _orbax_errors_held_back():
  """Orbax's worker threads log each failed write with its traceback (ERROR:absl:...) before the
  failure reaches us; save() reports it once, in one line, so those records are dropped."""
  flt, logger = _FromOrbax(), logging.getLogger("absl")
  logger.addFilter(flt)
  try:
    yield
  finally:
    logger.removeFilter(flt)


def complete_steps(directory: str) -> list[int]:
  """The complete checkpoints in a folder (orbax names each by its step; temporary folders of an
  unfinished write carry a suffix and are not counted)."""
  if not os.path.isdir(directory):
    return []
  return sorted(int(n) for n in os.listdir(directory) if n.isdigit())


def _split(state, exclude):
  if not exclude:
    return state
  return state.replace(**{k: None for k in exclude})


def _sharding(x):
  return x.sharding if isinstance(x, jax.Array) else None


def _as_array(x):
  return x if isinstance(x, jax.Array) else jnp.asarray(x)


def latest_step(directory: str) -> Optional[int]:
  """The newest complete checkpoint, read from the folder's names: opening an orbax manager here
  would remove the temporary folder of a write that the run's owner has in progress."""
  steps = complete_steps(directory)
  return steps[-1] if steps else None


def restore(directory: str, template: Any, step: Optional[int] = None) -> tuple[Any, dict]:
  """Restores into the structure of `template` (a freshly initialised state of the same config).
  Returns (state, meta)."""
  import orbax.checkpoint as ocp

  if not os.path.isdir(directory):
    raise CheckpointError(f"no checkpoint folder at {directory}")
  mngr = _manager(directory, 1000)
  try:
    step = mngr.latest_step() if step is None else step
    if step is None:
      raise CheckpointError(f"{directory} holds no checkpoint")
    try:
      meta = mngr.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
    except Exception as e:  # orbax raises many types for unreadable files
      raise CheckpointError(f"checkpoint {step} in {directory} is unreadable ({type(e).__name__}: {e})") from None
    exclude = tuple(meta.get("exclude", ()))
    parts = _split(template, exclude)
    leaves, treedef = jax.tree.flatten(parts)
    want = _manifest(leaves)
    if meta.get("manifest") != want and meta.get("state_format", 1) != STATE_FORMAT:
      raise CheckpointError(
          f"checkpoint {step} in {directory} was written by an earlier version of mjx-capture "
          f"(state format {meta.get('state_format', 1)}; this version reads {STATE_FORMAT}): resume it "
          "with the version that wrote it, or start a new run in another --logdir")
    if meta.get("manifest") != want:
      raise CheckpointError(
          f"checkpoint {step} in {directory} does not match this run's state "
          f"({len(meta.get('manifest', []))} arrays saved, {len(want)} expected, or their shapes "
          "differ): it was written with another config (e.g. --tactile, --num_envs, network sizes)")
    # Restored straight into the template's shardings: a checkpoint written by a run over D
    # devices comes back split over however many devices this run uses (orbax reshards).
    abstract = {f"l{i:05d}": jax.ShapeDtypeStruct(np.shape(x), x.dtype, sharding=_sharding(x))
                for i, x in enumerate(leaves) if np.size(x) > 0}
    try:
      items = mngr.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract)))["state"]
    except Exception as e:
      raise CheckpointError(f"checkpoint {step} in {directory} is corrupt ({type(e).__name__}: {e})") from None
  finally:
    mngr.close()
  restored = jax.tree.unflatten(treedef, [_as_array(items[f"l{i:05d}"]) if np.size(x) > 0 else x
                                          for i, x in enumerate(leaves)])
  for i, (a, b) in enumerate(zip(jax.tree.leaves(restored), leaves)):
    if a.shape != b.shape or a.dtype != b.dtype:
      raise CheckpointError(f"checkpoint {step}: array {i} restored as {a.shape} {a.dtype}, "
                            f"expected {b.shape} {b.dtype}")
  if exclude:
    restored = restored.replace(**{k: getattr(template, k) for k in exclude})
  return restored, meta
