"""Peak host memory of a CPU training chunk against training/memory.py's estimate, per num_envs.

  python bench/memory_probe.py --num_envs 512   (one process per size: peak RSS is per process)

Builds the `cpu` preset's trainer (a 10,000-transition buffer, learning from the first
iteration), runs one chunk of 2 iterations and reports the process's peak RSS next to the
estimate's parts; the slope of peak RSS over num_envs between two sizes is what
`memory.ENV_STEP_COPIES` stands for.
"""

from __future__ import annotations

import os
import resource
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
from absl import app, flags  # noqa: E402

from bench import common  # noqa: E402
from mjx_capture.config import preset  # noqa: E402
from mjx_capture.task.env import CaptureEnv  # noqa: E402
from mjx_capture.training import memory  # noqa: E402
from mjx_capture.training.trainer import Trainer  # noqa: E402

FLAGS = flags.FLAGS


def main(_):
  n = FLAGS.num_envs
  cfg = preset("cpu", agent={"buffer_size": 10_000, "learning_starts": 0},
               train={"num_envs": n, "iters_per_chunk": 2, "eval_episodes": 4})
  tr = Trainer(cfg, CaptureEnv(cfg.env))
  est = memory.estimate(tr)
  ts = tr.init()
  ts, m = tr.train_chunk(ts)
  jax.block_until_ready(m)
  peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
  mib = lambda b: b / 2**20  # noqa: E731
  print(f"num_envs {n}: peak RSS {mib(peak):.1f} MiB; estimate {mib(est['need']):.1f} MiB "
        f"(env batch {mib(est['env_batch']):.2f} MiB = {est['env_batch'] / n / 1024:.1f} KiB per env)")
  if FLAGS.out:
    common.append_rows([("memory/cpu_train_chunk", n, "peak_rss_mib", mib(peak)),
                        ("memory/cpu_train_chunk", n, "estimate_mib", mib(est["need"])),
                        ("memory/cpu_train_chunk", n, "env_state_kib_per_env", est["env_batch"] / n / 1024)],
                       FLAGS.out)


if __name__ == "__main__":
  flags.DEFINE_integer("num_envs", 512, "Envs of the probed trainer.")
  flags.DEFINE_string("out", common.RESULTS, "CSV to append rows to ('' = none).")
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
