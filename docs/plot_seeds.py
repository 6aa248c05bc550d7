"""Learning curves of `bench/train_seeds.py` runs: success rate vs env steps and vs wall-clock,
one colour per run (agent), the mean over seeds as a line and the band from the worst to the best
seed; the periodic deterministic evaluations (dots) and training success (thin line).

  python docs/plot_seeds.py results/gpu/tactile results/gpu/no_tactile --out docs/gpu_curves.png

A run with a blind arm (TrainConfig.blind_touch_seeds) is drawn as two runs, its tactile seeds
and its blind ones; `--labels` names each folder's runs in the legend. Single-seed `train.py` runs
of one setting are pooled into one band by joining their folders with commas (their k-th
evaluations are drawn together, at the seeds' mean step and wall-clock):

  python docs/plot_seeds.py results/a_seed0,results/a_seed1 results/b_seed0,results/b_seed1 \
    --labels old new --out docs/cpu_presets.png

`--train_metric NAME` adds a row below: that column of train.csv (a loss, alpha, Q) per chunk, the
mean over seeds, on a log axis with `--log`; e.g. where a critic's loss explodes as success falls:

  python docs/plot_seeds.py results/gpu_session45/tactile results/gpu_session45/no_tactile \
    --train_metric critic_loss --log --out results/gpu_session45/curves.png
"""

from __future__ import annotations

import argparse
import csv
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mjx_capture.config import RunConfig  # noqa: E402

DOTS_BELOW = 50
"""A --train_metric series of fewer chunks than this is drawn with dots: its points lie far apart."""


def _rows(folder: str) -> list[dict]:
  """Per seed and chunk: env steps, wall-clock, training success and the evaluation's success
  ('' where none ran). Early runs wrote curves.csv; a multi-seed run of the training loop writes
  train.csv and eval.csv with a `seed` column."""
  old = os.path.join(folder, "curves.csv")
  if os.path.exists(old):
    with open(old) as f:
      return list(csv.DictReader(f))
  with open(os.path.join(folder, "eval.csv")) as f:
    eval_rows = list(csv.DictReader(f))
  evals = {(r.get("seed", "0"), r["env_steps"]): r["success_rate"] for r in eval_rows}
  train = os.path.join(folder, "train.csv")
  if not os.path.exists(train):  # a device call that kept only eval.csv: no training success
    return [{"seed": r.get("seed", "0"), "env_steps": r["env_steps"], "wall_s": r["wall_s"],
             "success": "", "eval_success": r["success_rate"]} for r in eval_rows]
  with open(train) as f:
    rows = list(csv.DictReader(f))
  for r in rows:
    r.setdefault("seed", "0")
    r["eval_success"] = evals.get((r["seed"], r["env_steps"]), "")
  return rows


def load_runs(folder: str, metric: str | None = None) -> list[dict]:
  """Per-chunk arrays of shape (seeds, chunks) of a seeds run, plus its config: one run, or two
  (tactile seeds, then blind ones) where the run has a blind arm. `metric` (a train.csv column)
  comes as run["metric"], of the same shape."""
  if not os.path.isfile(os.path.join(folder, "config.json")):
    raise SystemExit(f"{folder} is not a run folder (no config.json)")
  with open(os.path.join(folder, "config.json")) as f:
    cfg = json.load(f)
  if "run" not in cfg:  # a run folder's config.json is the RunConfig itself
    cfg = {"run": cfg, "seeds": cfg["train"].get("seeds", 1)}
  rows = _rows(folder)
  if not rows:
    raise SystemExit(f"{folder} has no training rows")
  if metric is not None and metric not in rows[0]:
    raise SystemExit(f"{folder}'s train.csv has no column {metric!r}")
  seeds = sorted({int(r["seed"]) for r in rows})
  train_cfg = RunConfig.from_saved(cfg).train
  arms = [([s for s in seeds if not train_cfg.is_blind(s)], False), ([s for s in seeds if train_cfg.is_blind(s)], True)]
  runs = []
  for arm, is_blind in arms:
    if not arm:
      continue
    by_seed = [[r for r in rows if int(r["seed"]) == s] for s in arm]
    n = min(len(b) for b in by_seed)

    def col(name, by_seed=by_seed, n=n):  # '' (no evaluation in that chunk) -> NaN
      return np.array([[float(r[name] or "nan") for r in b[:n]] for b in by_seed])

    steps, wall, ev = col("env_steps")[0], col("wall_s")[0], col("eval_success")
    at = ~np.isnan(ev[0])  # a seeds run evaluates every seed in the same chunks
    runs.append({"cfg": cfg, "train_cfg": train_cfg, "seeds": len(arm), "blind": is_blind,
                 "steps": steps, "wall": wall, "train": col("success"), "eval": ev[:, at],
                 "eval_steps": steps[at], "eval_wall": wall[at]})
    if metric is not None:
      runs[-1]["metric"] = col(metric)
  return runs


def pool_runs(folders: list[str], metric: str | None = None) -> dict:
  """One run from single-seed runs of one setting: training curves cut to the shortest run, the
  k-th evaluation of every seed pooled (at their mean step and wall-clock), evaluations past the
  shortest run's last dropped."""
  parts = [r for f in folders if f for r in load_runs(f, metric)]
  if any(r["seeds"] != 1 or r["blind"] for r in parts):
    raise SystemExit("comma-joined folders must be single-seed runs without a blind arm")
  tactile = {r["cfg"]["run"]["env"]["tactile"] for r in parts}
  if len(tactile) != 1:
    raise SystemExit("comma-joined folders mix tactile and non-tactile runs")
  n = min(r["train"].shape[1] for r in parts)
  k = min(r["eval"].shape[1] for r in parts)
  stack = lambda key, m: np.stack([r[key][..., :m] for r in parts])  # noqa: E731
  steps, eval_steps = stack("steps", n), stack("eval_steps", k)
  # Pairing by index is only right where the runs step alike: the same chunk of env steps, and
  # evaluations at most a chunk apart (a last evaluation may close a shorter run mid-interval).
  chunk = max(r["train_cfg"].num_envs * r["train_cfg"].iters_per_chunk for r in parts)
  for key, x in (("steps", steps), ("eval_steps", eval_steps)):
    if x.size and np.ptp(x, axis=0).max() > chunk:
      raise SystemExit(f"comma-joined folders do not step alike ({key} differ by more than a chunk of "
                       f"{chunk} env steps): pool only runs of one setting")
  pooled = {"cfg": parts[0]["cfg"], "train_cfg": parts[0]["train_cfg"], "seeds": len(parts), "blind": False,
            "steps": steps.mean(0), "wall": stack("wall", n).mean(0),
            "train": stack("train", n)[:, 0], "eval": stack("eval", k)[:, 0],
            "eval_steps": eval_steps.mean(0), "eval_wall": stack("eval_wall", k).mean(0)}
  if metric is not None:
    pooled["metric"] = stack("metric", n)[:, 0]
  return pooled


def label(run: dict) -> str:
  tactile = run["cfg"]["run"]["env"]["tactile"]
  agent = ("blind (40-D, touch held at 0)" if run["blind"] else "tactile (40-D)") if tactile else "no tactile (39-D)"
  n = run["seeds"]
  return f"{agent}, {n} seed{'s' if n != 1 else ''}"


def main(argv: list[str] | None = None):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("runs", nargs="+", help="train_seeds.py output folders")
  p.add_argument("--out", required=True, help="PNG to write")
  p.add_argument("--threshold", type=float, default=0.91)
  p.add_argument("--title", default="")
  p.add_argument("--labels", nargs="*", default=[], help="a legend prefix per folder (e.g. the preset)")
  p.add_argument("--train_metric", default=None,
                  help="a train.csv column (e.g. critic_loss, alpha, q_mean) drawn in a row below")
  p.add_argument("--log", action="store_true", help="--train_metric on a log axis")
  a = p.parse_args(argv)
  if a.labels and len(a.labels) != len(a.runs):
    p.error(f"--labels needs one label per folder ({len(a.runs)}), got {len(a.labels)}")
  if a.log and a.train_metric is None:
    p.error("--log needs --train_metric")
  metric_row = a.train_metric is not None
  runs = [(run, a.labels[i] if a.labels else "") for i, folder in enumerate(a.runs)
          for run in ([pool_runs(folder.split(","), a.train_metric)] if "," in folder
                      else load_runs(folder, a.train_metric))]
  if a.log and any(np.any(run["metric"] <= 0) for run, _ in runs):
    raise SystemExit(f"--log: {a.train_metric} has values <= 0, which a log axis cannot show")
  rows = 1 + metric_row
  fig, grid = plt.subplots(rows, 2, figsize=(11, 3.9 * rows), sharex="col", sharey="row", squeeze=False)
  axes = grid[0]
  for i, (run, prefix) in enumerate(runs):
    c = f"C{i}"
    # x of each column's panels: env steps (millions), wall-clock (minutes)
    xs = (run["steps"] / 1e6, run["wall"] / 60)
    for ax, x, xe in zip(axes, xs, (run["eval_steps"] / 1e6, run["eval_wall"] / 60)):
      tr = ~np.isnan(run["train"]).any(0)  # chunks in which every seed finished episodes
      if tr.any():
        ax.plot(x[tr], run["train"][:, tr].mean(0), color=c, lw=0.8, alpha=0.5)
      e = run["eval"]
      ax.fill_between(xe, e.min(0), e.max(0), color=c, alpha=0.2)
      ax.plot(xe, e.mean(0), color=c, marker="o", ms=3, label=(f"{prefix}: " if prefix else "") + label(run))
    if metric_row:
      m = ~np.isnan(run["metric"]).all(0)  # a column such as mean_touch is blank in chunks without episodes
      mean = np.nanmean(run["metric"][:, m], axis=0)
      for ax, x in zip(grid[1], xs):
        ax.plot(x[m], mean, color=c, lw=0.9, marker="." if m.sum() < DOTS_BELOW else None, ms=3)
  for col_axes, xl in ((grid[:, 0], "env steps per seed (millions)"),
                       (grid[:, 1], "wall-clock (minutes, compile included)")):
    col_axes[0].axhline(a.threshold, color="k", ls=":", lw=0.8)
    col_axes[-1].set_xlabel(xl)
    for ax in col_axes:
      ax.grid(alpha=0.3)
      if ax is not col_axes[0] and a.log:
        ax.set_yscale("log")
  if metric_row:
    grid[1, 0].set_ylabel(f"{a.train_metric} (mean over seeds, per chunk)")
  finish(fig, axes, "success rate", a.out, a.title,
         title="eval: mean (dots), worst-best seed (band); thin: training", title_fontsize=7)


def finish(fig, axes, ylabel: str, out: str, suptitle: str = "", **legend):
  """The success axis, legend and title of a two-panel (steps, wall-clock) figure; writes it."""
  axes[0].set_ylabel(ylabel)
  axes[0].set_ylim(0, 1.02)
  axes[0].legend(loc="lower right", fontsize=8, **legend)
  if suptitle:
    fig.suptitle(suptitle, fontsize=10)
  fig.tight_layout()
  fig.savefig(out, dpi=120)
  print(f"wrote {out}")


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    main()
