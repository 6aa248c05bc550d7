"""Scaling over devices: env steps/s of the sharded env and of sharded training, 1..N devices.

  python bench/scaling.py --devices 1,2,4,8 --envs_per_device 4096 [--preset gpu] [--out bench/results.csv]

Weak scaling: each device holds --envs_per_device envs, so a run over D devices steps D times as
many. For every D: the bare env (random actions, auto-reset, one jitted lax.scan of --steps steps
over the device mesh of mjx_capture/training/mesh.py) and the full trainer of the preset (envs and replay
sharded, gradients all-reduced), compile apart, median of --repeats timed calls. The speed-up is
relative to the one-device row of the same call. On a CPU, XLA_FLAGS=--xla_force_host_platform_device_count=N
fakes N devices (the script then runs, but its figures say nothing about GPUs).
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
from mjx_capture.training import mesh as mesh_lib  # noqa: E402
from mjx_capture.training.trainer import Trainer  # noqa: E402

FLAGS = flags.FLAGS
flags.DEFINE_list("devices", ["1", "2", "4", "8"], "Device counts (those above the visible count are skipped).")
flags.DEFINE_integer("envs_per_device", 4096, "Envs per device (weak scaling).")
flags.DEFINE_integer("steps", 100, "Env steps per timed call of the bare env.")
flags.DEFINE_integer("repeats", 3, "Timed calls; the median is reported.")
flags.DEFINE_string("preset", "gpu", "Trainer preset of the training rows.")
flags.DEFINE_integer("iters", 20, "Trainer iterations per timed chunk.")
flags.DEFINE_bool("train", True, "Also time the sharded trainer.")
flags.DEFINE_string("out", common.RESULTS, "CSV to append rows to ('' = do not write).")


def env_rate(env, mesh, n):
  run, s0 = common.env_rollout(env, n, FLAGS.steps, mesh)
  compile_s, t = common.time_fn(run, s0, jax.random.PRNGKey(1), repeats=FLAGS.repeats)
  return n * FLAGS.steps / t, compile_s


def train_rate(n, d):
  cfg = preset(FLAGS.preset, agent={"learning_starts": 0, "replay_groups": d},
               train={"num_envs": n, "iters_per_chunk": FLAGS.iters, "devices": d})
  tr = Trainer(cfg, CaptureEnv(cfg.env))
  compile_s, t, _ = common.time_chunks(tr, tr.init(jax.random.PRNGKey(0)), FLAGS.repeats)
  return n * FLAGS.iters / t, compile_s


def main(_):
  visible = jax.device_count()
  counts = [d for d in map(int, FLAGS.devices) if d <= visible]
  print(f"device: {common.device_name()} x{visible} visible  jax {jax.__version__}  "
        f"{FLAGS.envs_per_device} envs per device")
  print(f"{'devices':>7} {'num_envs':>9} {'env steps/s':>12} {'speed-up':>8} {'train steps/s':>14} {'speed-up':>8}")
  env = CaptureEnv(preset(FLAGS.preset).env)
  rows, base_env, base_train = [], None, None
  for d in counts:
    n = FLAGS.envs_per_device * d
    mesh = mesh_lib.make_mesh(d) if d > 1 else None
    e_sps, e_c = env_rate(env, mesh, n)
    base_env = base_env or e_sps
    t_sps, t_c = train_rate(n, d) if FLAGS.train else (float("nan"), float("nan"))
    base_train = base_train or t_sps
    print(f"{d:>7} {n:>9} {e_sps:>12,.0f} {e_sps / base_env:>8.2f} {t_sps:>14,.0f} {t_sps / base_train:>8.2f}",
          flush=True)
    rows += [(f"scaling/env/{d}dev", n, "steps_per_s", e_sps), (f"scaling/env/{d}dev", n, "speedup", e_sps / base_env),
             (f"scaling/env/{d}dev", n, "compile_s", e_c)]
    if FLAGS.train:
      rows += [(f"scaling/train_{FLAGS.preset}/{d}dev", n, "env_steps_per_s", t_sps),
               (f"scaling/train_{FLAGS.preset}/{d}dev", n, "speedup", t_sps / base_train),
               (f"scaling/train_{FLAGS.preset}/{d}dev", n, "compile_s", t_c)]
  if FLAGS.out:
    common.append_rows(rows, FLAGS.out)
    print(f"appended {len(rows)} rows to {FLAGS.out}")


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
