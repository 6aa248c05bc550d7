"""Success against seconds from launch, one panel per start of bench/time_to_success.py.

  python docs/plot_time_to_success.py results/gpu_session30/call1/tts/run0_cold \
      results/gpu_session30/call1/tts/run1_warm --out docs/time_to_success.png

Each folder is one start as `--keep` writes it: eval.csv (the periodic, selecting evaluations
on the loop's clock), final.json (the held-out score of each seed's selected and last policy)
and start.json (the cache, the budget and the seconds from launch to the loop's clock). Lines:
each seed's periodic success; markers at the end of training: its held-out best-selected
(filled) and last (open) policy; the budget and the 0.95 target are drawn.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

TARGET = 0.95  # issue 18's end-to-end target


def load_start(folder: str) -> dict:
  """One kept start: its periodic curve per seed (seconds from launch, success), the held-out
  scores and the budget. A folder without the three files is refused in one line."""
  files = {n: os.path.join(folder, n) for n in ("eval.csv", "final.json", "start.json")}
  missing = [n for n, p in files.items() if not os.path.exists(p)]
  if missing:
    raise SystemExit(f"plot_time_to_success.py: {folder}: no {', '.join(missing)} "
                     "(a folder that bench/time_to_success.py --keep wrote)")
  with open(files["start.json"]) as f:
    start = json.load(f)
  with open(files["final.json"]) as f:
    final = json.load(f)
  curves: dict[int, list[tuple[float, float]]] = {}
  with open(files["eval.csv"]) as f:
    for row in csv.DictReader(f):
      seed = int(row.get("seed") or 0)
      curves.setdefault(seed, []).append((start["offset_s"] + float(row["wall_s"]), float(row["success_rate"])))
  end = start["offset_s"] + final["train_wall_s"]
  return {"cache": start["cache"], "budget_s": start["budget_s"], "end_s": end, "curves": curves,
          "steps": final["env_steps_per_seed"], "episodes": final["final_episodes"],
          "best": [s["success_rate"] for s in final["seeds"]],
          "last": [s["last"]["success_rate"] for s in final["seeds"]]}


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("folders", nargs="+", help="kept starts (bench/time_to_success.py --keep DIR: DIR/run<i>_<cache>)")
  p.add_argument("--out", required=True, help="PNG to write")
  p.add_argument("--title", default="")
  a = p.parse_args(argv)
  starts = [load_start(d) for d in a.folders]
  fig, axes = plt.subplots(1, len(starts), figsize=(5.2 * len(starts), 3.9), sharey=True, squeeze=False)
  for ax, s in zip(axes[0], starts):
    for seed, pts in sorted(s["curves"].items()):
      c = f"C{seed}"
      ax.plot(*zip(*pts), "-o", ms=3, color=c, label=f"seed {seed} (periodic, 256 ep.)")
      ax.plot([s["end_s"]], [s["best"][seed]], "s", color=c, ms=7)
      ax.plot([s["end_s"]], [s["last"][seed]], "s", color=c, ms=7, mfc="none")
    ax.axvline(s["budget_s"], color="k", lw=0.8, ls="--")
    ax.axhline(TARGET, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("seconds from launch")
    ax.set_title(f"{s['cache']} cache, {s['budget_s']:.0f} s budget: {s['steps'] / 1e6:.2f}M steps/seed",
                 fontsize=9)
    ax.set_xlim(0, max(s["budget_s"], s["end_s"]) * 1.05)
  axes[0][0].set_ylabel(f"success (squares: held-out {starts[0]['episodes']} ep., filled best-selected, open last)",
                        fontsize=8)
  axes[0][0].set_ylim(0, 1.02)
  axes[0][0].legend(loc="lower right", fontsize=7)
  if a.title:
    fig.suptitle(a.title, fontsize=10)
  fig.tight_layout()
  fig.savefig(a.out, dpi=120)
  print(f"wrote {a.out}")


if __name__ == "__main__":
  sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    main()
