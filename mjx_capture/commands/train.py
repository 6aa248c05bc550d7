"""Train a soft-capture agent.

  python train.py --tactile=true --num_envs=512
  python train.py --preset=cpu --logdir=runs/cpu          # ~7 min on a 2-core CPU
  python train.py --resume --logdir=runs/cpu              # continue a stopped run
  python train.py --preset=gpu --tactile=true --seeds=3   # one GPU, 3 seeds in one program
  python train.py --devices=4                             # data-parallel over 4 of the visible devices

Every field of the run's config is a flag of its own name (mjx_capture/config.py,
agents/config.py and each agent's config document them; --agent picks the learner); unset
flags take the preset's value. Also installed as `mjx-capture-train`.
"""

from __future__ import annotations

import os

from absl import flags

from mjx_capture import cli

FLAGS = flags.FLAGS
PROG = "train.py"


def define_flags() -> None:
  """The config fields' flags and the run's own (idempotent: tests import this module)."""
  cli.define_config_flags()
  cli.define_compile_cache_flag()
  if "preset" in FLAGS:
    return
  from mjx_capture.config import PRESETS

  flags.DEFINE_enum("preset", "paper", list(PRESETS), "Hyperparameter preset (mjx_capture/config.py: PRESETS).")
  flags.DEFINE_string("logdir", None, "Run folder (default runs/<preset>_<tactile|no_tactile>_s<seed>).")
  flags.DEFINE_bool("resume", False, "Continue the run in --logdir from its latest checkpoint.")
  flags.DEFINE_list("hidden", None, "Hidden sizes of actor and critics together, e.g. 256,256 "
                    "(--actor_hidden / --critic_hidden set one).")
  flags.DEFINE_bool("progress", True, "Show the progress line.")
  flags.DEFINE_bool("compile_ahead", True, "Compile the evaluation programs in a background thread while training "
                    "starts, so the first evaluation does not wait for its compile (the same programs and "
                    "numbers); --compile_ahead=false compiles each when it is first called.")
  flags.DEFINE_bool("store_programs", True, "Keep the traced training and evaluation programs in the "
                    "compilation cache's programs/ folder, so that a later start finds them without tracing "
                    "(mjx_capture/program_store.py; runs on one device); off with --compile_cache= or "
                    "--store_programs=false.")
  flags.DEFINE_bool("distributed", False, "Call jax.distributed.initialize() first: one process per host of a "
                    "multi-host run (coordinator from the cluster's environment, e.g. SLURM).")


def _saved_config(logdir: str) -> dict:
  path = os.path.join(logdir, "config.json")
  if not (FLAGS.resume and os.path.exists(path)):
    return {}
  import json

  with open(path) as f:
    return json.load(f)


def default_logdir() -> str:
  tactile = bool(FLAGS.tactile)
  return os.path.join("runs", f"{FLAGS.preset}_{'tactile' if tactile else 'no_tactile'}_s{FLAGS.seed or 0}")


def build_config(logdir: str):
  import jax

  from mjx_capture.config import preset

  over = cli.config_overrides()
  agent, train = over.setdefault("agent", {}), over.setdefault("train", {})
  visible = jax.device_count()
  devices = FLAGS.devices or visible
  if (FLAGS.seeds or 1) > 1 and FLAGS.devices is None:
    devices = 1  # several seeds run as one program on one device
  if not 1 <= devices <= visible:
    raise ValueError(f"--devices={devices}: {visible} device(s) visible ({jax.devices()[0].platform})")
  train["devices"] = devices
  saved = _saved_config(logdir)
  saved_agent = saved.get("agent", saved.get("sac", {}))  # `sac`: config.json before agents were named
  agent["replay_groups"] = FLAGS.replay_groups or saved_agent.get("replay_groups") or devices
  if FLAGS.hidden is not None:
    try:
      hidden = tuple(int(h) for h in FLAGS.hidden)
    except ValueError:
      raise ValueError(f"--hidden must be integers, got {','.join(FLAGS.hidden)}") from None
    agent.setdefault("actor_hidden", hidden)
    agent.setdefault("critic_hidden", hidden)
  return preset(FLAGS.preset, **over)


def main() -> int:
  cli.quiet_mjx_import()
  from mjx_capture import compile_cache, program_store
  from mjx_capture.training import loop

  cache_dir = compile_cache.enable(FLAGS.compile_cache)
  if FLAGS.distributed:
    import jax

    jax.distributed.initialize()
  logdir = FLAGS.logdir or default_logdir()
  cfg = build_config(logdir)
  try:
    loop.train(cfg, logdir, resume=FLAGS.resume, progress=FLAGS.progress, compile_ahead=FLAGS.compile_ahead,
               programs=program_store.folder_for(cache_dir) if FLAGS.store_programs else None)
  except loop.REFUSALS as e:
    raise Refused(str(e)) from None
  return 0


class Refused(RuntimeError):
  pass


def run(argv=None) -> None:
  """The command: `python train.py ...` and the `mjx-capture-train` console script."""
  cli.run_command(argv, PROG, __doc__, define_flags, main, (Refused, ValueError, OSError), end_at_once=True)
