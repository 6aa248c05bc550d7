"""The contacts of a science cell's last policies, episode by episode: how hard each touching
episode hit the target, and how often it still succeeded. final.json keeps only means, which one
violent episode can carry (docs/science.md, "The episodes behind those means").

  python docs/contact_kicks.py results/science_cpu/latency100ms --seeds 0 5 [--out kicks.jsonl]

Replays each named seed's `policy_final` on the cell's held-out key (evaluation.heldout_seed of
the base seed, `final_episodes` episodes, as training/loop.py's held-out evaluation) and prints a
JSON line per seed: its success (to check against final.json), the episodes that touch (a touch
reading above 0 at some step: `peak_touch > 0`; summaries' `episodes_with_contact`, the share of
episodes with a geom contact, times the episode count can differ from it by a few episodes), the
success among them, quantiles of the target's change of velocity and of the peak touch force over
those episodes, the mean change of velocity over all episodes, and how many episodes changed the
target's velocity by more than 1, 10 and 100 m/s (untouched targets keep their drift, so those
are touching episodes) and how many of those still succeeded. A replay is compiled differently
from the trainer's batched evaluation, so its contact episodes can end differently (docs/science.md).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

QUANTILES = (0.5, 0.9, 0.99, 1.0)
KICKS_M_S = (1.0, 10.0, 100.0)


def contact_summary(success, peak_touch, target_dv) -> dict:
  """The per-episode arrays of one policy as the table of docs/science.md reads them."""
  success, peak, dv = (np.asarray(x, float) for x in (success, peak_touch, target_dv))
  touched = peak > 0
  q = lambda x: [float(v) for v in np.quantile(x[touched], QUANTILES)] if touched.any() else []
  return {"episodes": int(len(success)), "success": float(success.mean()), "touched": int(touched.sum()),
          "success_among_touched": float(success[touched].mean()) if touched.any() else None,
          "target_dv_mean": float(dv.mean()), "target_dv_quantiles": q(dv), "peak_touch_quantiles": q(peak),
          "kicks_over_m_s": {f"{t:g}": int((dv > t).sum()) for t in KICKS_M_S},
          "kicks_over_m_s_that_succeeded": {f"{t:g}": int(((dv > t) & (success > 0)).sum()) for t in KICKS_M_S}}


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  p.add_argument("cell", help="a bench/train_seeds.py run folder (final.json, seed<i>/policy_final)")
  p.add_argument("--seeds", type=int, nargs="+", required=True, help="seed indices to replay")
  p.add_argument("--out", default="", help="also append the JSON lines to this file")
  args = p.parse_args(argv)
  sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
  from docs import science_table
  from mjx_capture.config import ConfigError
  from mjx_capture.training.checkpoint import CheckpointError
  from mjx_capture.training.loop import seed_dir

  def refuse(e):
    raise SystemExit(f"contact_kicks.py: {e}") from None

  try:
    train = science_table.read_config(args.cell).train
    final = science_table.read_final(args.cell, train)
    for i in args.seeds:
      if not 0 <= i < train.seeds:
        raise ValueError(f"{args.cell}: --seeds {i}: the run has seeds 0-{train.seeds - 1}")
      if not os.path.exists(os.path.join(seed_dir(args.cell, train.seeds, i), "policy_final")):
        raise ValueError(f"{args.cell}: seed {i} has no policy_final")
    if args.out and not os.path.isdir(os.path.dirname(os.path.abspath(args.out))):
      raise ValueError(f"--out={args.out}: its folder does not exist")
  except (ValueError, ConfigError, OSError) as e:  # ScienceError and JSONDecodeError are ValueErrors
    refuse(e)
  from mjx_capture import policy as policy_lib
  from mjx_capture.training import evaluation

  for i in args.seeds:
    try:  # a tampered or mismatched policy is refused in one line, like eval.py's
      pol = policy_lib.load_policy(os.path.join(seed_dir(args.cell, train.seeds, i), "policy_final"))
      ep, _ = evaluation.evaluate_policy(pol, pol.env_cfg, int(final["final_episodes"]),
                                         seed=evaluation.heldout_seed(train.seed))
    except (CheckpointError, ValueError, ConfigError, OSError) as e:
      refuse(f"{args.cell}: seed {i}: {e}")
    row = {"cell": args.cell, "seed": i, "touch_input_gain": pol.touch_input_gain,
           "final_json_success": final["seeds"][i]["last"]["success_rate"],
           **contact_summary(ep["success"], ep["peak_touch"], ep["target_dv"])}
    print(json.dumps(row), flush=True)
    if args.out:
      with open(args.out, "a") as f:
        f.write(json.dumps(row) + "\n")
  return 0


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    raise SystemExit(main())
