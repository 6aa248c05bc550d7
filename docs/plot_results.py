"""Plots committed train.py runs: success vs env steps and vs wall-clock, every seed, both agents.

  python docs/plot_results.py                                   # results/cpu_ablation -> docs/cpu_ablation.png
  python docs/plot_results.py --runs results/cpu_long --out docs/cpu_long.png --title "..."
"""

import argparse
import csv
import glob
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def load(path):
  with open(path, newline="") as f:
    return list(csv.DictReader(f))


def main():
  p = argparse.ArgumentParser(description="success vs env steps and wall-clock of train.py runs")
  p.add_argument("--runs", default=os.path.join(ROOT, "results", "cpu_ablation"),
                 help="folder of run folders (each with config.json, eval.csv, train.csv)")
  p.add_argument("--out", default=os.path.join(HERE, "cpu_ablation.png"))
  p.add_argument("--title", default="CPU ablation, cpu preset (dotted: paper's 0.91 after 20M steps)")
  a = p.parse_args()
  runs = sorted(d for d in glob.glob(os.path.join(a.runs, "*")) if os.path.isfile(os.path.join(d, "eval.csv")))
  if not runs:
    raise SystemExit(f"no runs with eval.csv under {a.runs}")
  fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
  for d in runs:
    with open(os.path.join(d, "config.json")) as f:
      cfg = json.load(f)
    ev, tr = load(os.path.join(d, "eval.csv")), load(os.path.join(d, "train.csv"))
    steps = np.array([float(r["env_steps"]) for r in ev])
    succ = np.array([float(r["success_rate"]) for r in ev])
    t_steps = np.array([float(r["env_steps"]) for r in tr])
    t_wall = np.array([float(r["wall_s"]) for r in tr])
    wall = np.interp(steps, t_steps, t_wall) / 60
    tact = cfg["env"]["tactile"]
    style = dict(color="C0" if tact else "C1", ls="-" if cfg["train"]["seed"] == 0 else "--", marker="o",
                 label=f"{'tactile' if tact else 'no tactile'}, seed {cfg['train']['seed']}")
    ax[0].plot(np.r_[0, steps], np.r_[0, succ], **style)
    ax[1].plot(np.r_[0, wall], np.r_[0, succ], **style)
  for axis, xl in zip(ax, ("env steps", "wall-clock on 2 CPU cores (min)")):
    axis.set_xlabel(xl)
    axis.set_ylabel("success rate (256 episodes)")
    axis.set_ylim(0, 1)
    axis.axhline(0.91, ls=":", c="k")
  ax[0].legend(fontsize=8)
  ax[0].set_title(a.title, fontsize=9)
  fig.tight_layout()
  fig.savefig(a.out, dpi=110)
  print(f"wrote {a.out}")


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    main()
