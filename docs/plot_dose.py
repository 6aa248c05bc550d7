"""Issue 16's dose-response: one regime's axis at several levels, both arms per level, as a plot
and as the rule reads it (docs/science.md, "Design").

  python docs/plot_dose.py --field=randomization.obs_target_delay_steps \
      results/science_cpu/default results/science_cpu/latency100ms ... --out docs/science_dose_latency.png

Each argument is a cell (a `bench/train_seeds.py --blind_touch_seeds=N` run folder; folders
joined with `+` are one cell trained as several programs, as `science_table.py --pool` reads
them). `--field` names the EnvConfig field that sets the level (dotted below `env`, as
`--env_set` spells it); the cells must agree on everything else: the rest of the environment,
the learner, the budget and the held-out episode count. A field counted in control steps
(`*_steps`) is drawn in milliseconds of control time. Left: each seed's last policy on the
held-out episodes (dots) and each arm's mean with its 95% t interval over seeds. Right: the
difference of the means with its 95% Welch interval, the rule's margin and the verdict. Prints
the table of levels.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

from docs import science_table  # noqa: E402
from mjx_capture.config import ConfigError  # noqa: E402


def _get(env_dict: dict, field: str):
  node = env_dict
  for part in field.split("."):
    if not isinstance(node, dict) or part not in node:
      raise science_table.ScienceError(f"--field={field}: the environment has no such field")
    node = node[part]
  return node


def _without(d: dict, field: str) -> dict:
  """The run config as a dict with the level's field and what pooled programs may differ in removed."""
  d = science_table.identity(d)[0]
  node, parts = d["env"], field.split(".")
  for part in parts[:-1]:
    node = node[part]
  node.pop(parts[-1])
  return d


def read_levels(specs: list[str], field: str) -> list[tuple[float, float, science_table.Cell]]:
  """(level in the field's units, level on the axis, cell) per spec, sorted by level."""
  out, ref = [], None
  for spec in specs:
    folders = spec.split("+")
    cell = science_table.pool(folders) if len(folders) > 1 else science_table.read_cell(folders[0])
    cfg = science_table.read_config(folders[0])
    value = _get(cfg.env.to_dict(), field)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
      raise science_table.ScienceError(f"--field={field} is {value!r} in {folders[0]}: not a number")
    ident = (_without(cfg.to_dict(), field), cell.steps, cell.episodes)
    if ref is None:
      ref = (spec, ident)
    elif ident != ref[1]:
      raise science_table.ScienceError(f"{spec}: differs from {ref[0]} in more than {field} "
                                       "(environment, learner, budget or held-out episodes)")
    x = value * cfg.env.control_dt * 1e3 if field.endswith("_steps") else float(value)
    out.append((float(value), x, cell))
  values = [v for v, _, _ in out]
  if len(set(values)) != len(values):
    raise science_table.ScienceError(f"two cells share the level {field}={values}: pool them with '+'")
  return sorted(out, key=lambda t: t[0])


def t_interval(xs) -> tuple[float, float]:
  xs = np.asarray(xs, float)
  half = stats.t.ppf(0.975, len(xs) - 1) * xs.std(ddof=1) / np.sqrt(len(xs)) if len(xs) > 1 else np.nan
  return float(xs.mean() - half), float(xs.mean() + half)


def table(levels, field: str) -> list[str]:
  unit = " (ms)" if field.endswith("_steps") else ""
  lines = [f"| {field} | axis{unit} | tactile (mean) | blind (mean) | d (95% Welch CI) | verdict |",
           "|---|---|---|---|---|---|"]
  for value, x, c in levels:
    d, lo, hi = science_table.welch(c.tactile, c.blind)
    lines.append(f"| {value:g} | {x:g} | {np.mean(c.tactile):.3f} | {np.mean(c.blind):.3f} | "
                 f"{d:+.3f} ({lo:+.3f}, {hi:+.3f}) | {science_table.verdict(d, lo, hi)} |")
  return lines


def plot(levels, field: str, out: str) -> None:
  fig, (ax, axd) = plt.subplots(1, 2, figsize=(11, 4.2))
  xs = np.array([x for _, x, _ in levels])
  span = float(np.ptp(xs)) or 1.0
  for arm, color, shift in (("tactile", "tab:blue", -0.012), ("blind", "tab:orange", 0.012)):
    means, los, his = [], [], []
    for _, x, c in levels:
      seeds = getattr(c, arm)
      ax.scatter(np.full(len(seeds), x + shift * span), seeds, s=14, color=color, alpha=0.5, lw=0)
      lo, hi = t_interval(seeds)
      means.append(np.mean(seeds)), los.append(lo), his.append(hi)
    means = np.array(means)
    ax.errorbar(xs + shift * span, means, yerr=[means - np.array(los), np.array(his) - means], color=color,
                marker="o", capsize=3, label=f"{arm} ({'touch observed' if arm == 'tactile' else 'touch held at 0'})")
  xlabel = f"{field} (ms of control time)" if field.endswith("_steps") else field
  ax.set(xlabel=xlabel, ylabel="held-out success, last policy", title="each arm: seeds and mean (95% t interval)")
  ax.legend(loc="lower left", fontsize=8)
  ds = [science_table.welch(c.tactile, c.blind) for _, _, c in levels]
  d = np.array([t[0] for t in ds])
  axd.errorbar(xs, d, yerr=[d - np.array([t[1] for t in ds]), np.array([t[2] for t in ds]) - d], marker="o",
               capsize=3, color="tab:green", label="tactile - blind (95% Welch interval)")
  axd.axhline(0, color="k", lw=0.8)
  axd.axhline(science_table.MARGIN, color="gray", ls="--", lw=0.8,
              label=f"the rule's margin ({science_table.MARGIN:g})")
  for x, di, t in zip(xs, d, ds):
    axd.annotate(science_table.verdict(*t), (x, di), textcoords="offset points", xytext=(6, 6), fontsize=7)
  axd.set(xlabel=xlabel, ylabel="difference in mean success", title="what touch adds")
  axd.legend(loc="upper left", fontsize=8)
  seeds = ", ".join(sorted({f"{len(c.tactile)} + {len(c.blind)}" for _, _, c in levels}))
  fig.suptitle(f"Dose-response of {field}: {levels[0][2].steps / 1e6:.2f}M steps per seed, "
               f"{levels[0][2].episodes} held-out episodes, tactile + blind seeds {seeds}", fontsize=10)
  fig.tight_layout()
  fig.savefig(out, dpi=120)
  plt.close(fig)


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  p.add_argument("cells", nargs="+", help="cells (run folders; A+B pools programs of one cell)")
  p.add_argument("--field", required=True, help="the EnvConfig field that sets the level, e.g. "
                 "randomization.obs_target_delay_steps")
  p.add_argument("--out", default="", help="where to write the plot ('' = the table only)")
  args = p.parse_args(argv)
  try:
    if len(args.cells) < 2:
      raise science_table.ScienceError("a dose-response needs at least two levels")
    levels = read_levels(args.cells, args.field)
    lines = table(levels, args.field)
    if args.out and not os.path.isdir(os.path.dirname(os.path.abspath(args.out))):
      raise science_table.ScienceError(f"--out={args.out}: its folder does not exist")
  except (science_table.ScienceError, ConfigError, OSError, json.JSONDecodeError, KeyError) as e:
    raise SystemExit(f"plot_dose.py: {e}") from None
  print("\n".join(lines))
  if args.out:
    plot(levels, args.field, args.out)
    print(f"wrote {args.out}")
  return 0


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    raise SystemExit(main())
