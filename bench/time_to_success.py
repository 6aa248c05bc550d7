"""End to end: held-out success of what train.py has learned a fixed wall-clock after its launch,
with a cold and then a warm compilation cache (issue 18's "0.95 within 60 s warm, 120 s cold").

  python bench/time_to_success.py --preset gpu_demo --seeds 3 --budgets cold:120,warm:60 \
      [--out bench/results.csv]

Each start is its own `train.py --seeds=N` process, one after another: `cold` with an empty
cache folder, `warm` through the folder the cold start filled. train.py's own clock
(--time_limit_s) starts after its imports, so this script measures that offset (launch to the
first train.csv row, less the row's own wall_s) and reports the end of training as seen from the
launch: offset + the run's training wall-clock (final.json), compile and periodic evaluations
included. The child's time limit is the budget less --allowance_s for the imports; whether the
budget held is reported, not assumed. Then train.py's held-out evaluation scores every seed's
best and last policy on --heldout_episodes episodes that neither training nor the selecting
evaluations saw; that scoring is not part of the budget (it measures, it does not train).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from absl import app, flags  # noqa: E402

FLAGS = flags.FLAGS


def _define_flags():
  """Only when run as a script: tests import this module, and absl's flags are global (these
  names, e.g. --preset, would collide with train.py's in an in-process parse)."""
  flags.DEFINE_string("preset", "gpu_demo", "train.py preset.")
  flags.DEFINE_bool("tactile", True, "Tactile observation.")
  flags.DEFINE_integer("seeds", 3, "Seeds in the one program (train.py --seeds).")
  flags.DEFINE_list("budgets", ["cold:120", "warm:60"], "cache:seconds from launch to the end of training, "
                    "in order; cache is cold (an empty folder), warm (the folder a cold start before "
                    "filled) or off.")
  flags.DEFINE_float("allowance_s", 8.0, "Seconds of the budget left to train.py's imports "
                     "(its clock starts after them).")
  flags.DEFINE_integer("heldout_episodes", 1000, "Held-out episodes per seed and policy (> 0).", lower_bound=1)
  flags.DEFINE_integer("eval_every", 256_000, "Env steps between the periodic (selecting) evaluations.")
  flags.DEFINE_list("extra", [], "More train.py flags, e.g. --extra=--num_envs=512.")
  flags.DEFINE_string("out", "", "Also append rows to this results.csv ('' = print only).")
  flags.DEFINE_string("tag", "", "Appended to the benchmark's name (time_to_success/PRESET/ARM/TAG), e.g. "
                      "seed10 for a second set of seeds (--extra=--seed=10).")
  flags.DEFINE_string("keep", "", "Also copy each start's final.json, eval.csv and train.csv (and a start.json: "
                      "cache, budget, seconds from launch to the loop's clock) into "
                      "KEEP/run<i>_<cache>/ ('' = keep nothing: the run folders are temporary).")


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def parse_budgets(items: list[str], allowance_s: float = 0.0) -> list[tuple[str, float]]:
  """[("cold", 120.0), ...] from ["cold:120", ...], each budget longer than `allowance_s`; one
  line naming the problem otherwise."""
  out = []
  for item in items:
    cache, _, secs = item.partition(":")
    try:
      budget = float(secs)
    except ValueError:
      budget = float("nan")
    if cache not in ("cold", "warm", "off") or not math.isfinite(budget) or budget <= 0:
      raise SystemExit(f"time_to_success.py: --budgets takes cache:seconds with cache cold, warm or off; got {item!r}")
    if budget <= allowance_s:
      raise SystemExit(f"time_to_success.py: a budget of {budget:g} s leaves nothing after "
                       f"--allowance_s={allowance_s:g}")
    if cache == "warm" and "cold" not in [c for c, _ in out]:
      raise SystemExit("time_to_success.py: a warm start needs a cold one before it (the cold start fills the cache)")
    out.append((cache, budget))
  return out


def first_row_offset(csv_path: str, proc: subprocess.Popen, t0: float, timeout_s: float) -> float:
  """Seconds between the launch and train.py's own clock start: when the first train.csv row
  appears, the launch's elapsed time less the row's wall_s."""
  while True:
    if os.path.exists(csv_path):
      with open(csv_path) as f:
        lines = f.read().splitlines()
      if len(lines) >= 2:
        seen = time.perf_counter() - t0
        header, row = lines[0].split(","), lines[1].split(",")
        return seen - float(row[header.index("wall_s")])
    if proc.poll() is not None or time.perf_counter() - t0 > timeout_s:
      return float("nan")
    time.sleep(0.02)


def one_start(cache: str, budget: float, logdir: str) -> dict:
  """One train.py process under `budget`: its offset, training end from launch and final.json.
  A child that fails is reported by the last line of its output; one that outlives the budget by
  10 minutes is stopped."""
  cmd = [sys.executable, os.path.join(ROOT, "train.py"), f"--preset={FLAGS.preset}",
         f"--tactile={str(FLAGS.tactile).lower()}", f"--seeds={FLAGS.seeds}", f"--logdir={logdir}",
         f"--compile_cache={cache}", f"--time_limit_s={budget - FLAGS.allowance_s}",
         f"--eval_every={FLAGS.eval_every}", f"--heldout_episodes={FLAGS.heldout_episodes}",
         "--checkpoint_every=1000000000", "--progress=false", *FLAGS.extra]
  err_path = logdir + ".stderr"
  with open(err_path, "w") as err:  # a file, not a pipe: a chatty child never blocks on a full pipe
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=err, stderr=err, text=True)
    try:
      offset = first_row_offset(os.path.join(logdir, "train.csv"), proc, t0, budget + 600)
      rc = proc.wait(timeout=max(1.0, budget + 600 - (time.perf_counter() - t0)))
    except subprocess.TimeoutExpired:
      rc = None
    finally:
      if proc.poll() is None:  # timed out, or this script was interrupted: the child goes too
        proc.kill()
        proc.wait()
  if rc != 0:
    lines = [ln for ln in open(err_path).read().splitlines() if ln.strip()]
    why = "still running 10 minutes past its budget" if rc is None else f"ended with rc {rc}"
    raise SystemExit(f"time_to_success.py: train.py {why}: {lines[-1] if lines else '(no output)'}")
  with open(os.path.join(logdir, "final.json")) as f:
    final = json.load(f)
  seeds = final["seeds"]
  return {"offset_s": offset, "train_end_s": offset + final["train_wall_s"], "env_steps": final["env_steps_per_seed"],
          "best": [s["success_rate"] for s in seeds], "best_low": [s["success_ci95"][0] for s in seeds],
          "last": [s["last"]["success_rate"] for s in seeds]}


def main(_):
  budgets = parse_budgets(FLAGS.budgets, FLAGS.allowance_s)
  work = tempfile.mkdtemp(prefix="time_to_success_")
  cache_dir = os.path.join(work, "cache")
  rows, bench = [], f"time_to_success/{FLAGS.preset}/{'tactile' if FLAGS.tactile else 'no_tactile'}" + (
      f"/{FLAGS.tag}" if FLAGS.tag else "")
  try:
    for i, (cache, budget) in enumerate(budgets):
      logdir = os.path.join(work, f"run{i}_{cache}")
      r = one_start("" if cache == "off" else cache_dir, budget, logdir)
      if FLAGS.keep:
        kept = os.path.join(FLAGS.keep, os.path.basename(logdir))
        os.makedirs(kept, exist_ok=True)
        for name in ("final.json", "eval.csv", "train.csv"):
          shutil.copy(os.path.join(logdir, name), kept)
        with open(os.path.join(kept, "start.json"), "w") as f:  # what turns the loop's clock into launch time
          json.dump({"cache": cache, "budget_s": budget, "offset_s": r["offset_s"]}, f)
      held = "held" if r["train_end_s"] <= budget else "EXCEEDED"
      print(f"{cache:>4} cache, budget {budget:.0f} s: training ended {r['train_end_s']:.1f} s after launch "
            f"({held}; imports {r['offset_s']:.1f} s), {r['env_steps']:,} env steps per seed; held-out "
            f"{FLAGS.heldout_episodes}-episode success, best (last): " + " ".join(
                f"{b:.3f} [{lo:.3f}] ({la:.3f})" for b, lo, la in zip(r["best"], r["best_low"], r["last"])),
            flush=True)
      tag = f"{cache}_{budget:.0f}s"
      rows += [(bench, "", f"train_end_from_launch_s_{tag}", round(r["train_end_s"], 1)),
               (bench, "", f"env_steps_per_seed_{tag}", r["env_steps"])]
      rows += [(bench, "", f"best_success_{FLAGS.heldout_episodes}ep_heldout_seed{s}_{tag}", v)
               for s, v in enumerate(r["best"])]
      rows += [(bench, "", f"last_success_{FLAGS.heldout_episodes}ep_heldout_seed{s}_{tag}", v)
               for s, v in enumerate(r["last"])]
  finally:
    shutil.rmtree(work, ignore_errors=True)
  # JAX starts in this process only now: it must not hold the device while the children run.
  from bench import common

  common.report(rows, FLAGS.out)


if __name__ == "__main__":
  _define_flags()
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
