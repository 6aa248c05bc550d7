"""What a bufferless resume costs in learning (TrainConfig.checkpoint_buffer=False: the checkpoint
that can move between machines and sessions, whose resume refills the replay with the restored
policy and restarts the envs, Trainer.refill): the same run resumed exactly and resumed so,
side by side, held-out success at the end, paired seed by seed.

  python bench/refill_cost.py --preset cpu --seeds 3 --split_steps 250000 --total_steps 500000 \\
      [--extra=--num_envs=64 ...] [--keep DIR] [--out bench/results.csv]

Each step is its own train.py process, one after another: (1) the run to --split_steps with its
replay in the checkpoint; (2) a copy of that folder whose checkpoint is written again without the
replay and the envs' state, as --checkpoint_buffer=false writes it (bench/strip_run.py, its own
process too: JAX must not hold the device while the runs do); (3) the original resumed exactly and
(4) the copy resumed with its refill, both to --total_steps, both with the run's own flags (so both
write full checkpoints after the split, as a portable run does once it has refilled). Both continue
from the same agent, key, observation statistics and schedule, and train.py's held-out episodes are
drawn from the run's seed alone (the same episodes for both). What differs is what a bufferless
resume does: the replay holds the restored policy's transitions, not the history; the envs restart;
and the refill's steps draw from the key and, with obs_norm, move the observation statistics. The
paired difference (refilled - exact) of each seed's held-out success, with a t-interval over seeds,
is its cost in learning; the last policy's is the measure, as a best-selected policy selected
before the split is the same policy in both (how many seeds were selected after the split is
reported). The difference in training wall-clock is the cost in time (the refill, and the compile
of its collect program).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from absl import app, flags  # noqa: E402

FLAGS = flags.FLAGS
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _define_flags():
  """Only when run as a script: absl's flags are global (tests import this module)."""
  flags.DEFINE_string("preset", "cpu", "train.py preset.")
  flags.DEFINE_bool("tactile", True, "Tactile observation.")
  flags.DEFINE_integer("seeds", 3, "Seeds in the one program (train.py --seeds), the pairs compared.", lower_bound=2)
  flags.DEFINE_integer("split_steps", 250_000, "Env steps of the first part, where the resume happens.", lower_bound=1)
  flags.DEFINE_integer("total_steps", 500_000, "Env steps at the end of both resumed runs.", lower_bound=2)
  flags.DEFINE_integer("heldout_episodes", 1000, "Held-out episodes per seed and policy.", lower_bound=1)
  flags.DEFINE_multi_string("extra", [], "More train.py flags for all three runs, one per --extra (values may "
                            "hold commas), e.g. --extra=--num_envs=64 --extra=--hidden=64,64.")
  flags.DEFINE_string("keep", "", "Copy each part's final.json, eval.csv and train.csv into "
                      "KEEP/{split,exact,refilled}/, and the runs' output into KEEP/children.log ('' = keep "
                      "nothing: the run folders are temporary).")
  flags.DEFINE_string("out", "", "Also append rows to this results.csv ('' = print only).")


def child(args: list[str], log_path: str) -> None:
  """One process (this script or train.py) to its end, its output into `log_path`; a failure is
  one line naming it and the child's last line."""
  with open(log_path, "a") as log:  # a file, not a pipe: a chatty child never blocks on a full pipe
    rc = subprocess.run([sys.executable, *args], stdout=log, stderr=log, cwd=ROOT).returncode
  if rc != 0:
    lines = [ln for ln in open(log_path).read().splitlines() if ln.strip()]
    raise SystemExit(f"refill_cost.py: {os.path.basename(args[0])} ended with rc {rc}: "
                     f"{lines[-1] if lines else '(no output)'}")


def final(logdir: str) -> dict:
  with open(os.path.join(logdir, "final.json")) as f:
    return json.load(f)


def paired(refilled: list[float], exact: list[float]) -> tuple[float, float, float]:
  """Mean of the seeds' differences (refilled - exact) and its 95% t-interval."""
  import numpy as np
  from scipy import stats

  d = np.asarray(refilled, float) - np.asarray(exact, float)
  half = stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / np.sqrt(len(d))
  return float(d.mean()), float(d.mean() - half), float(d.mean() + half)


def main(_):
  if FLAGS.split_steps >= FLAGS.total_steps:
    raise SystemExit(f"refill_cost.py: --split_steps={FLAGS.split_steps} must be below "
                     f"--total_steps={FLAGS.total_steps}")
  work = tempfile.mkdtemp(prefix="refill_cost_")
  log = os.path.join(work, "children.log")
  dirs = {k: os.path.join(work, k) for k in ("exact", "refilled")}
  train = lambda logdir, *more: [
      os.path.join(ROOT, "train.py"), f"--preset={FLAGS.preset}", f"--tactile={str(FLAGS.tactile).lower()}",
      f"--seeds={FLAGS.seeds}", f"--heldout_episodes={FLAGS.heldout_episodes}", f"--logdir={logdir}",
      "--progress=true", *FLAGS.extra, *more]  # into the log: its notes say what each resume did
  steps = [("split", lambda: child(train(dirs["exact"], f"--total_steps={FLAGS.split_steps}"), log)),
           ("copy", lambda: shutil.copytree(dirs["exact"], dirs["refilled"])),
           ("strip", lambda: child([os.path.join(ROOT, "bench", "strip_run.py"), f"--run={dirs['refilled']}"], log)),
           ("exact", lambda: child(train(dirs["exact"], f"--total_steps={FLAGS.total_steps}", "--resume"), log)),
           ("refilled", lambda: child(train(dirs["refilled"], f"--total_steps={FLAGS.total_steps}", "--resume"), log))]
  results, t0 = {}, time.perf_counter()
  try:
    for i, (name, run) in enumerate(steps):
      print(f"[{time.perf_counter() - t0:7.1f} s] {i + 1}/{len(steps)} {name}", flush=True)
      run()
      if name in ("split", "exact", "refilled"):
        folder = dirs["refilled" if name == "refilled" else "exact"]  # the split run is the exact one's start
        results[name] = final(folder)
        if FLAGS.keep:
          kept = os.path.join(FLAGS.keep, name)
          os.makedirs(kept, exist_ok=True)
          for f in ("final.json", "eval.csv", "train.csv"):
            shutil.copy(os.path.join(folder, f), kept)
    refill_note = [ln for ln in open(log).read().splitlines() if "refilling the replay" in ln]
  finally:
    if FLAGS.keep and os.path.exists(log):  # also when a step failed: its reason is in there
      os.makedirs(FLAGS.keep, exist_ok=True)
      shutil.copy(log, FLAGS.keep)
    shutil.rmtree(work, ignore_errors=True)
  if not refill_note:
    raise SystemExit("refill_cost.py: the bufferless resume did not refill its replay (see train.py's output)")
  print(f"[{time.perf_counter() - t0:7.1f} s] done; {refill_note[-1].strip()}")

  per = {k: (r["seeds"], r["train_wall_s"]) for k, r in results.items()}
  bench = f"refill_cost/{FLAGS.preset}/{'tactile' if FLAGS.tactile else 'no_tactile'}"
  h = FLAGS.heldout_episodes
  rows = [(bench, "", "split_steps", FLAGS.split_steps), (bench, "", "total_steps", FLAGS.total_steps),
          (bench, "", "refilled_minus_exact_train_wall_s", round(per["refilled"][1] - per["exact"][1], 1))]
  print(f"held-out success on {h} episodes per seed (best-selected / last policy):")
  for name, (seeds, _) in per.items():
    at = results[name]["env_steps_per_seed"]  # where it ended: whole chunks, at or past the steps asked for
    print(f"  {name:>8} at {at:,} steps: " + "  ".join(
        f"{s['success_rate']:.3f} / {s['last']['success_rate']:.3f}" for s in seeds))
    for i, s in enumerate(seeds):
      rows += [(bench, "", f"best_success_{h}ep_heldout_seed{i}_{name}", s["success_rate"]),
               (bench, "", f"last_success_{h}ep_heldout_seed{i}_{name}", s["last"]["success_rate"])]
  for name in ("exact", "refilled"):
    split_end = results["split"]["env_steps_per_seed"]  # whole chunks: at or past --split_steps
    after = sum(s["selected_at_env_steps"] > split_end for s in per[name][0])
    print(f"  {name}: {after} of {FLAGS.seeds} seeds' best policies selected after the split")
    rows.append((bench, "", f"seeds_selected_after_split_{name}", after))
  for policy, get in (("last", lambda s: s["last"]["success_rate"]), ("best", lambda s: s["success_rate"])):
    mean, lo, hi = paired([get(s) for s in per["refilled"][0]], [get(s) for s in per["exact"][0]])
    print(f"  {policy} policy, refilled - exact: {mean:+.3f} (95% t-interval over {FLAGS.seeds} seeds "
          f"{lo:+.3f} to {hi:+.3f})")
    rows += [(bench, "", f"{policy}_success_refilled_minus_exact_mean", mean),
             (bench, "", f"{policy}_success_refilled_minus_exact_ci95_low", lo),
             (bench, "", f"{policy}_success_refilled_minus_exact_ci95_high", hi)]
  # JAX starts in this process only now: it must not hold the device while the children run.
  from bench import common

  common.report(rows, FLAGS.out)


if __name__ == "__main__":
  _define_flags()
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
