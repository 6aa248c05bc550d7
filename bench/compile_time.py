"""Start-up time of train.py: process start to its first training chunk, cold and warm cache.

  python bench/compile_time.py --preset gpu [--out bench/results.csv]
  python bench/compile_time.py --preset cpu --until eval --caches off --extra=--eval_every=3200 \
      [--extra=...,--compile_ahead=false --tag ahead_off]   # time to the first evaluation
  python bench/compile_time.py --preset cpu --caches cold,resume   # a resumed run's start

Runs `train.py --preset=P` three times, one after another, each as its own process: with the
persistent compilation cache off, then cold (an empty cache folder), then warm (the folder the
cold run filled). Each is timed from the moment the process is launched until its first row of
train.csv is written (the first chunk of `iters_per_chunk` iterations has run, compile included:
what a user waits for before the first progress update), then stopped. With `--until eval` the
clock runs to the first row of eval.csv instead (the first evaluation's compile included, unless
train.py compiled it ahead, meanwhile: --compile_ahead). `resume` times a `--resume` of a run
that first trained one chunk to its end (checkpoint and export included) through the same cache
folder: launch to the resumed run's first new chunk, with every program the run needs already
compiled once. Each start also prints train.py's own split of it (its `start-up:` line:
init, programs, first chunk; training/loop.py's Startup). The run folders and the cache folder
are temporary.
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
flags.DEFINE_enum("until", "chunk", ["chunk", "eval"], "Stop the clock at the first train.csv row (chunk) or "
                  "the first eval.csv row (eval).")
flags.DEFINE_list("caches", ["off", "cold", "warm"], "Which starts to time, in this order (warm needs cold "
                  "before it); `resume`: a --resume through the cache folder (after its own one-chunk run).")
flags.DEFINE_string("tag", "", "Appended to the benchmark's name (compile_PRESET/TAG), e.g. ahead_off.")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def train_cmd(cache: str, logdir: str, *more: str) -> list[str]:
  return [sys.executable, os.path.join(ROOT, "train.py"), f"--preset={FLAGS.preset}",
          f"--tactile={str(FLAGS.tactile).lower()}", f"--logdir={logdir}", f"--compile_cache={cache}",
          "--progress=true", *FLAGS.extra, *more]  # to a file (not a tty): its notes, one line a chunk


def startup_line(out_path: str, wait_s: float = 3.0) -> str:
  """train.py's own account of its start (loop.Startup: init, programs, first chunk), which it
  prints just after the first train.csv row; '' if it has not come within `wait_s`."""
  end = time.perf_counter() + wait_s
  while True:
    with open(out_path, errors="replace") as f:
      found = [line.strip() for line in f if line.startswith("start-up:")]
    if found or time.perf_counter() > end:
      return found[0] if found else ""
    time.sleep(0.05)


def first_row_s(cache: str, logdir: str, resume: bool = False) -> float:
  """Seconds from launch to the first row of train.csv (or eval.csv: --until) of a train.py
  process (stopped after); with `resume`, to the first row a `--resume` of a finished one-chunk
  run adds."""
  csv_path = os.path.join(logdir, "train.csv" if FLAGS.until == "chunk" else "eval.csv")
  rows_before = 0
  if resume:  # one chunk trained to the run's end (a checkpoint), then resumed for more
    done = subprocess.run(train_cmd(cache, logdir, "--total_steps=1"), capture_output=True, text=True)
    if done.returncode != 0:
      raise SystemExit(f"train.py (the run to resume) ended with rc {done.returncode}: {done.stderr.strip()[-500:]}")
    with open(csv_path) as f:
      rows_before = len(f.read().splitlines()) - 1
  cmd = train_cmd(cache, logdir, *(("--resume", "--total_steps=1000000000") if resume else ()))
  t0 = time.perf_counter()
  err_path, out_path = logdir + ".stderr", logdir + ".stdout"  # beside the run folder
  err = open(err_path, "w")  # files, not pipes: a chatty child never blocks on a full pipe
  out = open(out_path, "w")
  proc = subprocess.Popen(cmd, stdout=out, stderr=err, text=True)
  try:
    while True:
      if os.path.exists(csv_path):
        with open(csv_path) as f:
          if len(f.read().splitlines()) >= 2 + rows_before:
            seconds = time.perf_counter() - t0
            print(f"  train.py's {startup_line(out_path) or 'start-up: (not reported)'}", flush=True)
            return seconds
      if proc.poll() is not None:
        err.close()
        raise SystemExit(f"train.py ended (rc {proc.returncode}) before its first {FLAGS.until}: "
                         f"{open(err_path).read().strip()[-500:]}")
      if time.perf_counter() - t0 > FLAGS.timeout_s:
        raise SystemExit(f"no first {FLAGS.until} within {FLAGS.timeout_s:.0f} s")
      time.sleep(0.05)
  finally:
    if proc.poll() is None:
      proc.send_signal(signal.SIGKILL)
      proc.wait()
    err.close()
    out.close()


def main(_):
  work = tempfile.mkdtemp(prefix="compile_time_")
  cache = os.path.join(work, "cache")
  rows = []
  try:
    folders = {"off": "", "cold": cache, "warm": cache, "resume": cache}
    bad = [c for c in FLAGS.caches if c not in folders]
    if bad:
      raise SystemExit(f"compile_time.py: --caches takes off, cold, warm, resume; got {', '.join(bad)}")
    if "warm" in FLAGS.caches and "cold" not in FLAGS.caches[:FLAGS.caches.index("warm")]:
      raise SystemExit("compile_time.py: --caches warm needs cold before it (the cold start fills the cache)")
    bench = f"compile_{FLAGS.preset}" + (f"/{FLAGS.tag}" if FLAGS.tag else "")
    for i, name in enumerate(FLAGS.caches):  # a folder each: `warm,warm` times two warm starts
      s = first_row_s(folders[name], os.path.join(work, f"run{i}_{name}"), resume=name == "resume")
      print(f"preset {FLAGS.preset}  cache {name:>4}: first {FLAGS.until} {s:6.1f} s after launch", flush=True)
      rows.append((bench, "", f"first_{FLAGS.until}_s_{name}", s))
  finally:
    shutil.rmtree(work, ignore_errors=True)
  # JAX starts in this process only now: it must not hold the device while the children run.
  import jax

  from bench import common

  common.report(rows, FLAGS.out, f"  jax {jax.__version__}")


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
