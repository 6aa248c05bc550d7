"""Ours vs brax's SAC from one device call: success rate (our evaluator) vs env steps and vs
wall-clock, compile included.

  python docs/plot_peer.py --brax results/gpu/peer/brax_gpu --ours results/gpu/peer/ours_peer \
      --out docs/gpu_peer.png
"""

from __future__ import annotations

import argparse
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from bench.peer_compare import load_brax, load_ours  # noqa: E402
from docs.plot_seeds import finish  # noqa: E402


def main():
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--brax", required=True, help="bench/brax_peer.py output folder")
  p.add_argument("--ours", required=True, help="train.py run folder at the same settings")
  p.add_argument("--out", required=True, help="PNG to write")
  p.add_argument("--title", default="")
  a = p.parse_args()
  fig, axes = plt.subplots(1, 2, figsize=(11, 3.9), sharey=True)
  for run, name, c in ((load_ours(a.ours), "ours (mjx_capture)", "C0"),
                       (load_brax(a.brax), "brax.training.agents.sac", "C3")):
    steps = [q["env_steps"] / 1e6 for q in run["curve"]]
    wall = [q["wall_s"] / 60 for q in run["curve"]]
    succ = [q["success_rate"] for q in run["curve"]]
    label = f"{name}: {run['env_steps'] / run['wall_s']:,.0f} steps/s end to end"
    axes[0].plot(steps, succ, color=c, marker="o", ms=3, label=label)
    axes[1].plot(wall, succ, color=c, marker="o", ms=3)
  for ax, xl in ((axes[0], "env steps (millions)"), (axes[1], "wall-clock (minutes, compile included)")):
    ax.set_xlabel(xl)
    ax.grid(alpha=0.3)
  finish(fig, axes, "success rate (our evaluator)", a.out, a.title)


if __name__ == "__main__":
  main()
