"""Out-of-distribution evaluation of exported policies, through eval.py's own flags.

  python bench/ood_eval.py --policies policies/tactile,policies/no_tactile --episodes 1000 \
      --out results/ood/ood.csv

Each (policy, condition) is one `eval.py --json` run on the same episode seed; the table goes to
--out (CSV) and is printed as Markdown. Conditions: the training distribution, then one change at
a time: target twice as fast, spinning up to 5 deg/s, 10x lighter (1-10 kg), 10x heavier
(100-1000 kg), and 3x the observation noise.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

from absl import app, flags

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONDITIONS = {
    "training distribution": [],
    "target speed x2": ["--target_speed_scale=2"],
    "target spin <= 5 deg/s": ["--target_spin_deg=5"],
    "lighter target (1-10 kg)": ["--target_mass_range=1,10"],
    "heavier target (100-1000 kg)": ["--target_mass_range=100,1000"],
    "observation noise x3": ["--obs_noise_scale=3"],
}

FLAGS = flags.FLAGS
flags.DEFINE_list("policies", ["policies/tactile", "policies/no_tactile"], "Exported policy folders.")
flags.DEFINE_integer("episodes", 1000, "Episodes per (policy, condition).")
flags.DEFINE_integer("seed", 0, "Episode seed (the same for every row).")
flags.DEFINE_list("conditions", list(CONDITIONS), "Subset of the conditions to run.")
flags.DEFINE_string("out", "results/ood/ood.csv", "CSV written with one row per (policy, condition).")

FIELDS = ("policy", "tactile", "condition", "episodes", "success_rate", "ci_low", "ci_high",
          "contact_rate", "episodes_with_contact", "touch", "first_success_step")


def run_one(policy: str, extra: list[str]) -> dict:
  cmd = [sys.executable, os.path.join(ROOT, "eval.py"), f"--policy={policy}", f"--episodes={FLAGS.episodes}",
         f"--seed={FLAGS.seed}", "--json", *extra]
  p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
  if p.returncode != 0:
    raise RuntimeError(f"{' '.join(cmd)} failed:\n{p.stderr[-2000:]}")
  return json.loads(p.stdout.strip().splitlines()[-1])


def main(_):
  unknown = set(FLAGS.conditions) - set(CONDITIONS)
  if unknown:
    raise app.UsageError(f"unknown condition(s): {', '.join(sorted(unknown))}")
  rows = []
  for policy in FLAGS.policies:
    for name in FLAGS.conditions:
      s = run_one(policy, CONDITIONS[name])
      rows.append({"policy": policy, "tactile": s["tactile"], "condition": name,
                   "episodes": s["episodes"], "success_rate": s["success_rate"],
                   "ci_low": s["success_ci95"][0], "ci_high": s["success_ci95"][1],
                   "contact_rate": s["contact_rate"], "episodes_with_contact": s["episodes_with_contact"],
                   "touch": s["touch"], "first_success_step": s["first_success_step"]})
      print(f"{policy:<24} {name:<30} success {s['success_rate']:.3f}", flush=True)
  os.makedirs(os.path.dirname(os.path.abspath(FLAGS.out)), exist_ok=True)
  with open(FLAGS.out, "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=FIELDS)
    w.writeheader()
    w.writerows(rows)
  print("\n| condition | " + " | ".join(FLAGS.policies) + " |")
  print("|---|" + "---|" * len(FLAGS.policies))
  for name in FLAGS.conditions:
    cells = []
    for policy in FLAGS.policies:
      r = next(r for r in rows if r["policy"] == policy and r["condition"] == name)
      cells.append(f"{r['success_rate']:.3f} ({r['ci_low']:.3f}-{r['ci_high']:.3f})")
    print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
