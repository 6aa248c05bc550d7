"""Control steps/s of the batched soft-capture env under random actions, compile time apart.

  python bench/env_throughput.py --num_envs 16,64,256 [--steps 200] [--variants] [--out bench/results.csv]

For each num_envs: one jitted lax.scan of `--steps` auto-resetting env steps; compile measured on
the first call, throughput as the median of `--repeats` timed calls. `--variants` also times
(a) bare mjx.step (physics alone), (b) the env step without reward/observation work (physics +
action + sensors), and (c) the full env with frictionless contacts (condim 1), to say where the
time goes.
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
from absl import app, flags  # noqa: E402
from mujoco import mjx  # noqa: E402

from bench import common  # noqa: E402
from mjx_capture.config import EnvConfig  # noqa: E402
from mjx_capture.task.env import CaptureEnv  # noqa: E402

FLAGS = flags.FLAGS
flags.DEFINE_list("num_envs", ["16", "64", "256"], "Batch sizes to sweep.")
flags.DEFINE_integer("steps", 200, "Control steps per timed call (one lax.scan).")
flags.DEFINE_integer("repeats", 3, "Timed calls per setting; the median is reported.")
flags.DEFINE_bool("variants", False, "Also time physics-only and condim-1 variants.")
flags.DEFINE_list("only", [], "Time only these settings (env_step, physics_only, env_step_condim1).")
flags.DEFINE_bool("tactile", True, "Tactile observation (40-D).")
flags.DEFINE_string("out", common.RESULTS, "CSV to append rows to ('' = do not write).")


def physics_rollout(env, n, steps):
  """mjx.step alone on the same states, with the gripper mocap moved at random."""
  s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), n))
  model = env.scene.mjx_model

  @jax.jit
  def run(d, key):
    def f(d, k):
      dp = jax.random.uniform(k, (n, 1, 3), minval=-1.0) * env.cfg.max_translation
      d = d.replace(mocap_pos=d.mocap_pos + dp)
      d = jax.vmap(lambda x: mjx.step(model, x))(d)
      return d, d.qpos[:, 0].mean()
    return jax.lax.scan(f, d, jax.random.split(key, steps))

  return run, s.pipeline_state


def main(_):
  rows = []
  cfg = EnvConfig(tactile=FLAGS.tactile)
  env = CaptureEnv(cfg)
  settings = [("env_step", env, common.env_rollout), ("physics_only", env, physics_rollout),
              ("env_step_condim1", CaptureEnv(cfg.replace(condim=1)), common.env_rollout)]
  names = FLAGS.only or ([name for name, _, _ in settings] if FLAGS.variants else ["env_step"])
  unknown = set(names) - {name for name, _, _ in settings}
  if unknown:
    raise app.UsageError(f"--only: unknown setting(s) {', '.join(sorted(unknown))}")
  settings = [x for x in settings if x[0] in names]
  print(f"device: {common.device_name()}  jax {jax.__version__}")
  print(f"{'benchmark':<18} {'num_envs':>8} {'compile_s':>9} {'steps/s':>12}")
  for n in map(int, FLAGS.num_envs):
    for name, e, make in settings:
      run, s0 = make(e, n, FLAGS.steps)
      compile_s, t = common.time_fn(run, s0, jax.random.PRNGKey(1), repeats=FLAGS.repeats)
      sps = n * FLAGS.steps / t
      print(f"{name:<18} {n:>8} {compile_s:>9.1f} {sps:>12,.0f}", flush=True)
      rows += [(f"env_throughput/{name}", n, "steps_per_s", sps),
               (f"env_throughput/{name}", n, "compile_s", compile_s)]
  if FLAGS.out:
    common.append_rows(rows, FLAGS.out)
    print(f"appended {len(rows)} rows to {FLAGS.out}")


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
