"""Ours vs brax's SAC from one device call: success rate (our evaluator) vs env steps and vs
wall-clock, compile included.

  python docs/plot_peer.py --brax results/gpu/peer/brax_gpu --ours results/gpu/peer/ours_peer \
      --out docs/gpu_peer.png

Several seeds: comma-separated folders, paired in order (one line style per pair).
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
  p.add_argument("--brax", required=True, help="bench/brax_peer.py output folder(s), comma-separated")
  p.add_argument("--ours", required=True, help="train.py run folder(s) at the same settings, same order")
  p.add_argument("--out", required=True, help="PNG to write")
  p.add_argument("--title", default="")
  a = p.parse_args()
  brax, ours = a.brax.split(","), a.ours.split(",")
  if len(brax) != len(ours):
    p.error(f"--brax has {len(brax)} folders and --ours {len(ours)}: they are paired in order")
  fig, axes = plt.subplots(1, 2, figsize=(11, 3.9), sharey=True)
  styles = ("-", "--", ":", "-.")
  for i, (b, o) in enumerate(zip(brax, ours)):
    pair = f" (pair {i + 1})" if len(brax) > 1 else ""
    for run, name, c in ((load_ours(o), "ours (mjx_capture)", "C0"),
                         (load_brax(b), "brax.training.agents.sac", "C3")):
      steps = [q["env_steps"] / 1e6 for q in run["curve"]]
      wall = [q["wall_s"] / 60 for q in run["curve"]]
      succ = [q["success_rate"] for q in run["curve"]]
      label = f"{name}{pair}: {run['env_steps'] / run['wall_s']:,.0f} steps/s end to end"
      ls = styles[i % len(styles)]
      axes[0].plot(steps, succ, color=c, ls=ls, marker="o", ms=3, label=label)
      axes[1].plot(wall, succ, color=c, ls=ls, marker="o", ms=3)
  for ax, xl in ((axes[0], "env steps (millions)"), (axes[1], "wall-clock (minutes, compile included)")):
    ax.set_xlabel(xl)
    ax.grid(alpha=0.3)
  finish(fig, axes, "success rate (our evaluator)", a.out, a.title)


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    main()
