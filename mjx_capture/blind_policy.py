"""A blind-arm policy written as the non-tactile policy it is.

A seed of TrainConfig.blind_touch_seeds trains a tactile network whose touch input is held at 0
in training, in every evaluation and in its export (`touch_input_gain: 0` in policy.json). Its
first layer then receives one constant from the touch entries: the normalised value of a zero
reading. Folding that constant into the layer's bias and dropping the touch rows of its kernel
gives a network of the non-tactile observation (39-D for `paper`) that computes the same
function, since the non-tactile observation is the tactile one without its trailing touch part
(task/observation.py). So the blind arm of a study can ship as `policies/no_tactile` and be
loaded by any tool that expects a 39-D policy.

The command is `python -m mjx_capture.commands.blind_policy --policy=SRC --out=DST
[--episodes=2000 --seed=0]` (mjx_capture/commands/blind_policy.py).
"""

from __future__ import annotations

import dataclasses
import os
import tempfile

import jax
import numpy as np

from mjx_capture import policy as policy_lib
from mjx_capture.agents import normalization
from mjx_capture.task import observation
from mjx_capture.training.checkpoint import CheckpointError

# policy.json keys that export_policy writes from the new env, or that the conversion drops.
_DERIVED = frozenset({"format", "obs_size", "tactile", "obs_mode", "obs_layout", "obs_norm", "env",
                      "touch_input_gain", "eval"})


def _first_layer(params, obs_size: int) -> tuple:
  """The path (keys) of the one dense layer that reads the observation: the dict whose
  `kernel` has `obs_size` rows."""
  found = []

  def walk(node, path):
    if isinstance(node, dict):
      k = node.get("kernel")
      if k is not None and np.ndim(k) == 2 and np.shape(k)[0] == obs_size and "bias" in node:
        found.append(path)
      for name, child in node.items():
        walk(child, path + (name,))

  walk(params, ())
  if len(found) != 1:
    raise CheckpointError(f"the actor has {len(found)} layers reading the {obs_size}-D observation, "
                          "not one: cannot drop its touch input")
  return found[0]


def strip_touch(src: policy_lib.LoadedPolicy) -> tuple:
  """(params, obs_stats, env_cfg, meta) of the non-tactile policy `src` (a blind-arm policy)
  equals. Refuses a policy that reads touch."""
  meta = src.meta
  if not meta.get("tactile"):
    raise CheckpointError("the policy is already non-tactile (no touch input to drop)")
  if src.touch_input_gain != 0.0:
    raise CheckpointError(f"the policy reads its touch input (touch_input_gain {src.touch_input_gain:g}); "
                          "only a blind-arm policy (touch_input_gain 0) can drop it")
  env_cfg = src.env_cfg
  n_tactile = observation.size(env_cfg.obs_mode, True, env_cfg.touch_per_link)
  n_blind = observation.size(env_cfg.obs_mode, False)
  params = jax.device_get(src.params)
  path = _first_layer(params, n_tactile)
  # What the touch entries feed the first layer: a zero reading, normalised as the policy does.
  zero = np.zeros(n_tactile, np.float32)
  seen = np.asarray(normalization.normalize(src.obs_stats, zero) if src.obs_norm else zero, np.float32)
  touch_in = seen[n_blind:]

  def rebuilt(node, at):
    if not isinstance(node, dict):
      return node
    if at == path:
      kernel = np.asarray(node["kernel"], np.float32)
      bias = np.asarray(node["bias"], np.float32) + touch_in @ kernel[n_blind:]
      return {**node, "kernel": kernel[:n_blind], "bias": bias.astype(np.asarray(node["bias"]).dtype)}
    return {k: rebuilt(v, at + (k,)) for k, v in node.items()}

  stats = normalization.RunningStats(np.asarray(src.obs_stats.mean)[:n_blind],
                                     np.asarray(src.obs_stats.var)[:n_blind], src.obs_stats.count)
  # A touch trace and per-link touch only shape the touch entries, which are gone.
  blind_env = dataclasses.replace(env_cfg, tactile=False, touch_per_link=False, touch_trace_decay=0.0)
  extra = {k: v for k, v in meta.items() if k not in _DERIVED}
  return rebuilt(params, ()), stats, blind_env, extra


def _check_destination(src_dir: str, dst_dir: str) -> None:
  """An export replaces its folder whole: refuse a destination that is the source, or a folder
  that is not a policy (a run folder, results/, the working directory)."""
  if os.path.realpath(src_dir) == os.path.realpath(dst_dir):
    raise CheckpointError(f"the destination {dst_dir} is the source policy: write the 39-D policy elsewhere")
  if os.path.exists(dst_dir) and not (os.path.isdir(dst_dir) and all(
      os.path.isfile(os.path.join(dst_dir, f)) for f in policy_lib.POLICY_FILES)):
    raise CheckpointError(f"{dst_dir} exists and is not a policy folder (policy.json + actor.msgpack); "
                          "it would be replaced whole: give a new folder or a policy to overwrite")


def convert(src_dir: str, dst_dir: str, episodes: int = 0, seed: int = 0, command: str = "") -> dict:
  """Writes the non-tactile policy of the blind-arm policy in `src_dir` to `dst_dir` (a new
  folder, or a policy folder it replaces); with `episodes`, scores it on that many episodes of
  eval.py's (`seed`) and keeps the summary as its policy.json's `eval`. Returns its metadata."""
  if episodes < 0:
    raise ValueError(f"episodes must be >= 0, got {episodes}")
  _check_destination(src_dir, dst_dir)
  src = policy_lib.load_policy(src_dir)
  params, stats, env_cfg, extra = strip_touch(src)
  extra.update({"source_eval": src.meta.get("eval"),
                "converted_from": {"policy": src_dir, "command": command,
                                   "how": "the blind-arm policy's touch input dropped: the same function "
                                          "of the non-tactile observation; the fields around this one are "
                                          "the source's training provenance"}})
  if episodes:  # scored as loaded from disk, from a scratch copy, so DST is written once, complete
    from mjx_capture.training import evaluation

    with tempfile.TemporaryDirectory(prefix=".blind_policy.") as scratch:
      policy_lib.export_policy(os.path.join(scratch, "policy"), params, stats, env_cfg, {}, src.obs_norm, extra)
      scored = policy_lib.load_policy(os.path.join(scratch, "policy"))
      per_ep, _ = evaluation.evaluate_policy(scored, scored.env_cfg, episodes, seed)
    extra["eval"] = {**evaluation.summarize(per_ep), "seed": seed}
  policy_lib.export_policy(dst_dir, params, stats, env_cfg, {}, src.obs_norm, extra)
  return policy_lib.load_policy(dst_dir).meta

