"""Training throughput: env steps/s and gradient updates/s of the full SAC loop, per num_envs.

  python bench/train_throughput.py --num_envs 512,2048 --preset paper [--chunks 3] [--iters 50]
  python bench/train_throughput.py --num_envs 512 --preset paper --seeds 3   # 3 seeds vmapped in one program

Each setting builds the trainer of the preset (learning from the first iteration, or with n-step
returns the first whose window is full, so every timed chunk includes its updates), compiles one
chunk (reported apart), then times `--chunks` chunks of `--iters` iterations and reports the
median. With --seeds N the trainer is train.py's several-seed one (TrainConfig.seeds): steps/s and
updates/s are per seed, and the all-seeds rate is reported beside them. The bare environment's
steps/s at the same
num_envs (bench/env_throughput.py) is the reference: the issue's target is training >= 50% of it.
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
from absl import app, flags  # noqa: E402

from bench import common  # noqa: E402
from mjx_capture.config import preset  # noqa: E402
from mjx_capture.task.env import CaptureEnv  # noqa: E402
from mjx_capture.training.trainer import Trainer  # noqa: E402

FLAGS = flags.FLAGS
flags.DEFINE_list("num_envs", ["32"], "Batch sizes to sweep.")
flags.DEFINE_string("preset", "paper", "Trainer preset.")
flags.DEFINE_integer("iters", 50, "Iterations per timed chunk.")
flags.DEFINE_integer("chunks", 3, "Timed chunks; the median is reported.")
flags.DEFINE_integer("batch_size", None, "Override the preset's batch size.")
flags.DEFINE_float("utd", None, "Override the preset's update-to-data ratio.")
flags.DEFINE_integer("buffer_size", None, "Override the preset's replay capacity.")
flags.DEFINE_bool("tactile", True, "Tactile observation.")
flags.DEFINE_integer("seeds", 1, "Seeds in one program (TrainConfig.seeds), as train.py --seeds.", lower_bound=1)
flags.DEFINE_multi_string("agent_set", [], "Another learner config field as name=JSON value, repeatable: "
                          "--agent_set=update_order='\"brax\"' (bench/common.py parse_overrides).")
flags.DEFINE_bool("bare_env", True, "Also time the bare env at the same num_envs, same call.")
flags.DEFINE_string("tag", "", "Suffix of the benchmark name (e.g. the XLA flags of a variant run).")
flags.DEFINE_string("out", common.RESULTS, "CSV to append rows to ('' = do not write).")


def main(_):
  rows = []
  print(f"device: {common.device_name()}  jax {jax.__version__}  preset {FLAGS.preset}  "
        f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
  print(f"{'num_envs':>8} {'compile_s':>9} {'train steps/s':>14} {'updates/s':>10} "
        f"{'bare env steps/s':>17} {'ratio':>6}")
  for n in map(int, FLAGS.num_envs):
    with common.config_errors_in_one_line("train_throughput.py"):  # a flag the config refuses
      agent = common.parse_overrides(FLAGS.agent_set)
      # Learning from the first iteration whose n-step window is full (RunConfig checks it),
      # unless --agent_set says otherwise; the preset as given tells n_step.
      n_step = preset(FLAGS.preset, agent=agent).agent.n_step
      agent.setdefault("learning_starts", 0 if n_step == 1 else n_step * n)
      for k in ("batch_size", "utd", "buffer_size"):
        if getattr(FLAGS, k) is not None:
          agent[k] = getattr(FLAGS, k)
      cfg = preset(FLAGS.preset, env={"tactile": FLAGS.tactile}, agent=agent,
                   train={"num_envs": n, "iters_per_chunk": FLAGS.iters, "seeds": FLAGS.seeds})
    env = CaptureEnv(cfg.env)
    tr = Trainer(cfg, env)
    compile_s, t, upd = common.time_chunks(tr, tr.init(), FLAGS.chunks)
    sps = n * FLAGS.iters / t
    ups = upd / t
    bare = float("nan")
    if FLAGS.bare_env:
      run, s0 = common.env_rollout(env, n, FLAGS.iters)
      _, tb = common.time_fn(run, s0, jax.random.PRNGKey(1), repeats=FLAGS.chunks)
      bare = n * FLAGS.iters / tb
    print(f"{n:>8} {compile_s:>9.1f} {sps:>14,.0f} {ups:>10,.0f} {bare:>17,.0f} {sps / bare:>6.2f}", flush=True)
    seeds = FLAGS.seeds
    name = (f"train_throughput/{FLAGS.preset}" + (f"/seeds{seeds}" if seeds > 1 else "")
            + (f"/{FLAGS.tag}" if FLAGS.tag else ""))
    if seeds > 1:
      print(f"{'':>8} {seeds} seeds: {seeds * sps:,.0f} env steps/s and {seeds * ups:,.0f} updates/s in all",
            flush=True)
      rows += [(name, n, "env_steps_per_s_all_seeds", seeds * sps), (name, n, "seeds", seeds)]
    rows += [(name, n, "env_steps_per_s", sps), (name, n, "updates_per_s", ups),
             (name, n, "compile_s", compile_s), (name, n, "utd", tr.effective_utd),
             (name, n, "batch_size", cfg.agent.batch_size)]
    if FLAGS.bare_env:
      rows += [(name, n, "bare_env_steps_per_s", bare), (name, n, "train_over_bare", sps / bare)]
  if FLAGS.out:
    common.append_rows(rows, FLAGS.out)
    print(f"appended {len(rows)} rows to {FLAGS.out}")


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
