"""Start-up time of train.py: process start to its first training chunk, cold and warm cache.

  python bench/compile_time.py --preset gpu [--out bench/results.csv]

Runs `train.py --preset=P` three times, one after another, each as its own process: with the
persistent compilation cache off, then cold (an empty cache folder), then warm (the folder the
cold run filled). Each is timed from the moment the process is launched until its first row of
train.csv is written (the first chunk of `iters_per_chunk` iterations has run, compile included:
what a user waits for before the first progress update), then stopped. The run folders and the
cache folder are temporary.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from absl import app, flags  # noqa: E402

FLAGS = flags.FLAGS
flags.DEFINE_string("preset", "gpu", "train.py preset.")
flags.DEFINE_bool("tactile", True, "Tactile observation.")
flags.DEFINE_list("extra", [], "More train.py flags, e.g. --extra=--num_envs=64,--batch_size=256.")
flags.DEFINE_float("timeout_s", 400, "Give up on a start after this long.")
flags.DEFINE_string("out", "", "Also append rows to this results.csv ('' = print only).")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def first_chunk_s(cache: str, logdir: str) -> float:
  """Seconds from launch to the first train.csv row of a train.py process (stopped after)."""
  cmd = [sys.executable, os.path.join(ROOT, "train.py"), f"--preset={FLAGS.preset}",
         f"--tactile={str(FLAGS.tactile).lower()}", f"--logdir={logdir}", f"--compile_cache={cache}",
         "--progress=false", *FLAGS.extra]
  csv_path = os.path.join(logdir, "train.csv")
  t0 = time.perf_counter()
  err_path = os.path.join(os.path.dirname(logdir), os.path.basename(logdir) + ".stderr")
  err = open(err_path, "w")  # a file, not a pipe: a chatty child never blocks on a full pipe
  proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, text=True)
  try:
    while True:
      if os.path.exists(csv_path):
        with open(csv_path) as f:
          if len(f.read().splitlines()) >= 2:
            return time.perf_counter() - t0
      if proc.poll() is not None:
        err.close()
        raise SystemExit(f"train.py ended (rc {proc.returncode}) before its first chunk: "
                         f"{open(err_path).read().strip()[-500:]}")
      if time.perf_counter() - t0 > FLAGS.timeout_s:
        raise SystemExit(f"no first chunk within {FLAGS.timeout_s:.0f} s")
      time.sleep(0.05)
  finally:
    if proc.poll() is None:
      proc.send_signal(signal.SIGKILL)
      proc.wait()
    err.close()


def main(_):
  work = tempfile.mkdtemp(prefix="compile_time_")
  cache = os.path.join(work, "cache")
  rows = []
  try:
    for name, folder in (("off", ""), ("cold", cache), ("warm", cache)):
      s = first_chunk_s(folder, os.path.join(work, f"run_{name}"))
      print(f"preset {FLAGS.preset}  cache {name:>4}: first chunk {s:6.1f} s after launch", flush=True)
      rows.append((f"compile_{FLAGS.preset}", "", f"first_chunk_s_{name}", s))
  finally:
    shutil.rmtree(work, ignore_errors=True)
  # JAX starts in this process only now: it must not hold the device while the children run.
  import jax

  from bench import common

  device = common.device_name()
  print(f"{device}  jax {jax.__version__}")
  if FLAGS.out:
    common.append_rows(rows, FLAGS.out, device=device)


if __name__ == "__main__":
  app.run(main)
