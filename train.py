"""Train a soft-capture SAC agent.

  python train.py --tactile=true --num_envs=512
  python train.py --preset=cpu --logdir=runs/cpu          # ~10 min on a 2-core CPU
  python train.py --resume --logdir=runs/cpu              # continue a stopped run
  python train.py --preset=gpu --tactile=true             # one GPU, minutes (bench/RESULTS.md)
  python train.py --devices=4                             # data-parallel over 4 of the visible devices

Unset flags take the preset's value (see mjx_capture/config.py: PRESETS, SACConfig, TrainConfig).
"""

from __future__ import annotations

import os
import sys

from absl import flags

FLAGS = flags.FLAGS
flags.DEFINE_bool("tactile", False, "Observe the summed normal contact force (40-D state instead of 39-D).")
flags.DEFINE_enum("obs_mode", "paper", ["paper", "rot6d"],
                  "Observation layout: the paper's Euler angles, or rotation-matrix columns.")
flags.DEFINE_string("preset", "paper", "Hyperparameter preset: paper, fast, gpu or cpu.")
flags.DEFINE_integer("num_envs", None, "Parallel environments (preset: paper 512, fast 2048, cpu 32).")
flags.DEFINE_integer("seed", 0, "Random seed (training; evaluation uses a disjoint stream).")
flags.DEFINE_integer("total_steps", None, "Environment transitions to train for (paper: 20M).")
flags.DEFINE_string("logdir", None, "Run folder (default runs/<preset>_<tactile|no_tactile>_s<seed>).")
flags.DEFINE_bool("resume", False, "Continue the run in --logdir from its latest checkpoint.")
flags.DEFINE_integer("eval_every", None, "Env steps between deterministic evaluations (0: only at the end).")
flags.DEFINE_integer("eval_episodes", None, "Randomised episodes per evaluation (preset: 256).")
flags.DEFINE_integer("checkpoint_every", None, "Env steps between checkpoints.")
flags.DEFINE_integer("keep_checkpoints", None, "Checkpoints kept (oldest deleted).")
flags.DEFINE_bool("checkpoint_buffer", None, "Store the replay buffer in checkpoints (exact resume).")
flags.DEFINE_float("time_limit_s", None, "Wall-clock budget in seconds, compile included (0: none).")
flags.DEFINE_integer("iters_per_chunk", None, "Iterations fused into one jitted chunk between logs.")
flags.DEFINE_integer("batch_size", None, "SAC minibatch size (paper: 1024).")
flags.DEFINE_integer("buffer_size", None, "Replay capacity in transitions (paper: 1,000,000).")
flags.DEFINE_float("utd", None, "Gradient updates per env transition (paper 'train freq 4': 0.25).")
flags.DEFINE_integer("learning_starts", None, "Random-action transitions before learning.")
flags.DEFINE_float("actor_lr", None, "Actor Adam learning rate (paper: 3e-4).")
flags.DEFINE_float("critic_lr", None, "Critic Adam learning rate (paper: 3e-4).")
flags.DEFINE_float("alpha_lr", None, "Temperature Adam learning rate.")
flags.DEFINE_float("init_alpha", None, "Initial entropy temperature.")
flags.DEFINE_float("target_entropy", None, "Target entropy of automatic tuning (default -6).")
flags.DEFINE_float("gamma", None, "Discount factor (paper: 0.99).")
flags.DEFINE_float("tau", None, "Target network soft-update rate (paper: 0.005).")
flags.DEFINE_list("hidden", None, "Hidden sizes of actor and critics, e.g. 256,256.")
flags.DEFINE_bool("critic_layer_norm", None, "LayerNorm in the critics.")
flags.DEFINE_bool("obs_norm", None, "Normalise observations with running statistics.")
flags.DEFINE_float("max_grad_norm", None, "Gradient clipping norm (0: off).")
flags.DEFINE_bool("progress", True, "Show the progress line.")
flags.DEFINE_integer("devices", None, "Devices to train over, data-parallel (default: every visible device).")
flags.DEFINE_integer("replay_groups", None, "Replay groups (stratified replay; default: --devices, or the "
                     "resumed run's value).")
flags.DEFINE_bool("distributed", False, "Call jax.distributed.initialize() first: one process per host of a "
                  "multi-host run (coordinator from the cluster's environment, e.g. SLURM).")

_SAC = ("batch_size", "buffer_size", "utd", "learning_starts", "actor_lr", "critic_lr", "alpha_lr",
        "init_alpha", "target_entropy", "gamma", "tau", "critic_layer_norm", "obs_norm", "max_grad_norm")
_TRAIN = ("num_envs", "total_steps", "eval_every", "eval_episodes", "checkpoint_every",
          "keep_checkpoints", "checkpoint_buffer", "iters_per_chunk", "time_limit_s")


def _saved_config(logdir: str) -> dict:
  path = os.path.join(logdir, "config.json")
  if not (FLAGS.resume and os.path.exists(path)):
    return {}
  import json

  with open(path) as f:
    return json.load(f)


def build_config(logdir: str):
  import jax

  from mjx_capture.config import PRESETS, EnvConfig, preset

  sac = {k: getattr(FLAGS, k) for k in _SAC if getattr(FLAGS, k) is not None}
  visible = jax.device_count()
  devices = FLAGS.devices or visible
  if not 1 <= devices <= visible:
    raise ValueError(f"--devices={devices}: {visible} device(s) visible ({jax.devices()[0].platform})")
  groups = FLAGS.replay_groups or _saved_config(logdir).get("sac", {}).get("replay_groups") or devices
  sac["replay_groups"] = groups
  if FLAGS.hidden is not None:
    try:
      hidden = tuple(int(h) for h in FLAGS.hidden)
    except ValueError:
      raise ValueError(f"--hidden must be integers, got {','.join(FLAGS.hidden)}") from None
    sac.update(actor_hidden=hidden, critic_hidden=hidden)
  train = {k: getattr(FLAGS, k) for k in _TRAIN if getattr(FLAGS, k) is not None}
  train["seed"] = FLAGS.seed
  train["devices"] = devices
  env = dict(PRESETS.get(FLAGS.preset, {}).get("env", {}), tactile=FLAGS.tactile, obs_mode=FLAGS.obs_mode)
  EnvConfig(**env)  # validate early
  return preset(FLAGS.preset, env=env, sac=sac, train=train)


def main() -> int:
  from mjx_capture import runner
  from mjx_capture.checkpoint import CheckpointError

  if FLAGS.distributed:
    import jax

    jax.distributed.initialize()
  logdir = FLAGS.logdir or os.path.join(
      "runs", f"{FLAGS.preset}_{'tactile' if FLAGS.tactile else 'no_tactile'}_s{FLAGS.seed}")
  cfg = build_config(logdir)
  try:
    runner.train(cfg, logdir, resume=FLAGS.resume, progress=FLAGS.progress)
  except (runner.RunError, CheckpointError, MemoryError) as e:
    raise _Refused(str(e)) from None
  return 0


class _Refused(RuntimeError):
  pass


if __name__ == "__main__":
  from mjx_capture import cli

  cli.xla_workarounds()
  cli.parse(sys.argv, "train.py")
  cli.guarded(main, "train.py", (_Refused, ValueError))
