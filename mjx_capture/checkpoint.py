"""Checkpoints (orbax, full train state) and exported policies (msgpack + JSON, never pickle).

A checkpoint stores the flattened leaves of the TrainerState with orbax's atomic CheckpointManager
(written to a temporary folder and renamed, the last N kept) plus a JSON manifest of every leaf's
shape and dtype and the run config. Restoring checks the manifest against the state the current
config builds, so a checkpoint of another run, a truncated write or a corrupt file is refused
with a message instead of a traceback from deep inside JAX.

An exported policy is a folder with `policy.json` (network sizes, observation layout, env config,
provenance) and `actor.msgpack` (flax-serialised actor parameters and observation statistics).
"""

from __future__ import annotations

import json
import os
from typing import Any, Optional

import flax.serialization
import jax
import jax.numpy as jnp
import numpy as np

from mjx_capture import networks, observation
from mjx_capture.config import EnvConfig

POLICY_FORMAT = "mjx-capture-policy/1"


class CheckpointError(RuntimeError):
  """A checkpoint or exported policy is missing, corrupt or belongs to another setup."""


def _manager(directory: str, keep: int):
  import orbax.checkpoint as ocp  # imported lazily: heavy, and only needed to save/restore

  opts = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True)
  return ocp.CheckpointManager(os.path.abspath(directory), options=opts)


def _manifest(leaves) -> list:
  return [[list(np.shape(x)), str(np.asarray(x).dtype) if not hasattr(x, "dtype") else str(x.dtype)]
          for x in leaves]


def save(directory: str, step: int, state: Any, config: dict, keep: int = 3,
         exclude: tuple[str, ...] = ()) -> None:
  """Saves `state` (a pytree) as checkpoint `step`. `exclude`: top-level fields to leave out
  (e.g. 'buffer'); they are restored from the freshly built state instead."""
  import orbax.checkpoint as ocp

  parts = _split(state, exclude)
  leaves = jax.tree.leaves(parts)
  # Zero-size arrays (e.g. MJX's empty actuator fields) carry no data: rebuilt from the template.
  items = {f"l{i:05d}": x for i, x in enumerate(leaves) if np.size(x) > 0}
  meta = {"manifest": _manifest(leaves), "config": config, "exclude": list(exclude), "step": step}
  mngr = _manager(directory, keep)
  mngr.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(items),
                                          meta=ocp.args.JsonSave(meta)))
  mngr.wait_until_finished()
  mngr.close()


def _split(state, exclude):
  if not exclude:
    return state
  return state.replace(**{k: None for k in exclude})


def _sharding(x):
  return x.sharding if isinstance(x, jax.Array) else None


def _as_array(x):
  return x if isinstance(x, jax.Array) else jnp.asarray(x)


def latest_step(directory: str) -> Optional[int]:
  if not os.path.isdir(directory):
    return None
  mngr = _manager(directory, 1000)
  step = mngr.latest_step()
  mngr.close()
  return step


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


# ---------------------------------------------------------------------------- exported policies


def export_policy(directory: str, actor_params: Any, obs_stats: Any, env_cfg: EnvConfig,
                  actor_hidden: tuple[int, ...], obs_norm: bool, extra: Optional[dict] = None) -> None:
  os.makedirs(directory, exist_ok=True)
  payload = {"params": actor_params,
             "obs_mean": obs_stats.mean, "obs_var": obs_stats.var, "obs_count": obs_stats.count}
  blob = flax.serialization.to_bytes(jax.device_get(payload))
  meta = {
      "format": POLICY_FORMAT,
      "obs_size": observation.size(env_cfg.obs_mode, env_cfg.tactile),
      "action_size": 6,
      "tactile": env_cfg.tactile,
      "obs_mode": env_cfg.obs_mode,
      "obs_layout": [[e.name, e.start, e.stop] for e in observation.layout(env_cfg.obs_mode, env_cfg.tactile)],
      "actor_hidden": list(actor_hidden),
      "obs_norm": obs_norm,
      "env": env_cfg.to_dict(),
      **(extra or {}),
  }
  tmp = os.path.join(directory, ".actor.msgpack.tmp")
  with open(tmp, "wb") as f:
    f.write(blob)
  os.replace(tmp, os.path.join(directory, "actor.msgpack"))
  with open(os.path.join(directory, "policy.json.tmp"), "w") as f:
    json.dump(meta, f, indent=2, sort_keys=True)
  os.replace(os.path.join(directory, "policy.json.tmp"), os.path.join(directory, "policy.json"))


class LoadedPolicy:
  """An exported policy: `act(obs) -> action` (deterministic), plus its metadata."""

  def __init__(self, meta: dict, params: Any, obs_mean, obs_var):
    self.meta = meta
    self.env_cfg = EnvConfig.from_dict(meta["env"])
    self.actor = networks.Actor(meta["action_size"], tuple(meta["actor_hidden"]))
    self.params = params
    self.obs_mean, self.obs_var = jnp.asarray(obs_mean), jnp.asarray(obs_var)
    self.obs_norm = bool(meta["obs_norm"])

  def act(self, obs: jax.Array) -> jax.Array:
    if self.obs_norm:
      from mjx_capture import normalization
      obs = normalization.normalize(normalization.RunningStats(self.obs_mean, self.obs_var, 0.0), obs)
    mean, _ = self.actor.apply(self.params, obs)
    return networks.deterministic_action(mean)


def load_policy(directory: str) -> LoadedPolicy:
  meta_path = os.path.join(directory, "policy.json")
  blob_path = os.path.join(directory, "actor.msgpack")
  for p in (meta_path, blob_path):
    if not os.path.isfile(p):
      raise CheckpointError(f"not an exported policy: {p} is missing")
  try:
    with open(meta_path) as f:
      meta = json.load(f)
  except (OSError, json.JSONDecodeError) as e:
    raise CheckpointError(f"{meta_path} is not valid JSON ({e})") from None
  if meta.get("format") != POLICY_FORMAT:
    raise CheckpointError(f"{meta_path}: unknown policy format {meta.get('format')!r}")
  actor = networks.Actor(meta["action_size"], tuple(meta["actor_hidden"]))
  n = meta["obs_size"]
  template = {"params": actor.init(jax.random.PRNGKey(0), jnp.zeros((1, n))),
              "obs_mean": np.zeros(n, np.float32), "obs_var": np.zeros(n, np.float32),
              "obs_count": np.zeros((), np.float32)}
  try:
    with open(blob_path, "rb") as f:
      payload = flax.serialization.from_bytes(template, f.read())
  except Exception as e:  # msgpack raises various errors on truncated/garbage input
    raise CheckpointError(f"{blob_path} is corrupt or does not match policy.json ({type(e).__name__}: {e})") from None
  for a, b in zip(jax.tree.leaves(payload["params"]), jax.tree.leaves(template["params"])):
    if np.shape(a) != np.shape(b):
      raise CheckpointError(f"{blob_path}: parameter shapes do not match policy.json's network sizes")
  return LoadedPolicy(meta, payload["params"], payload["obs_mean"], payload["obs_var"])
