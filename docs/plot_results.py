"""Plots the committed CPU ablation runs: docs/cpu_ablation.png (success vs env steps and vs
wall-clock, every seed, both agents).

  python docs/plot_results.py
"""

import glob
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
RUNS = os.path.join(os.path.dirname(HERE), "results", "cpu_ablation")


def load(path):
  with open(path) as f:
    header = f.readline().strip().split(",")
    rows = [dict(zip(header, line.strip().split(","))) for line in f if line.strip()]
  return rows


def main():
  fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
  for d in sorted(glob.glob(os.path.join(RUNS, "*"))):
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
  for a, xl in zip(ax, ("env steps", "wall-clock on 2 CPU cores (min)")):
    a.set_xlabel(xl)
    a.set_ylabel("success rate (256 episodes)")
    a.set_ylim(0, 1)
    a.axhline(0.91, ls=":", c="k")
  ax[0].legend(fontsize=8)
  ax[0].set_title("CPU ablation, cpu preset (dotted: paper's 0.91 after 20M steps)")
  fig.tight_layout()
  out = os.path.join(HERE, "cpu_ablation.png")
  fig.savefig(out, dpi=110)
  print(f"wrote {out}")


if __name__ == "__main__":
  main()
