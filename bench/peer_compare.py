"""Ours vs brax's SAC from one device call: wall-clock to a success rate, steps/s, final success.

  python bench/peer_compare.py --brax=runs/brax_gpu --ours=runs/ours_peer [--out=bench/results.csv]

Reads `result.json` of `bench/brax_peer.py` and the run folder of `train.py` (eval.csv,
train.csv, policy_final/policy.json). Both sides are scored by our evaluator on the same number of
randomised episodes; wall-clock counts from each trainer's start, compile included (brax: from
its `train()` call; ours: from the first chunk, whose call compiles). Each trainer's clock also
holds its own periodic evaluations (brax: 128 envs; ours: --eval_episodes), small on a GPU.
"""

from __future__ import annotations

import csv
import json
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from absl import app, flags  # noqa: E402

FLAGS = flags.FLAGS


def _define_flags():
  """Only when run as a script: tests import this module's functions, and absl's flags are global
  (a required flag defined at import would break every later in-process flag parse)."""
  flags.DEFINE_string("brax", None, "Folder with brax_peer.py's result.json.", required=True)
  flags.DEFINE_string("ours", None, "train.py run folder at the same settings.", required=True)
  flags.DEFINE_list("thresholds", ["0.5", "0.8", "0.9"], "Success rates to time.")
  flags.DEFINE_string("out", "", "Append rows to this results.csv ('' = print only).")
  flags.DEFINE_string("name", "peer_gpu", "Benchmark name prefix of the rows.")


def _rows(path):
  with open(path) as f:
    return list(csv.DictReader(f))


def first_reach(curve, threshold):
  """(wall_s, env_steps) of the first evaluation at or above threshold, or None."""
  for point in curve:
    if point["success_rate"] >= threshold:
      return point["wall_s"], point["env_steps"]
  return None


def load_ours(folder):
  evals = [{"env_steps": int(r["env_steps"]), "wall_s": float(r["wall_s"]),
            "success_rate": float(r["success_rate"])} for r in _rows(os.path.join(folder, "eval.csv"))]
  train = _rows(os.path.join(folder, "train.csv"))
  sps = sorted(float(r["steps_per_s"]) for r in train[1:])  # the first chunk holds the compile
  with open(os.path.join(folder, "policy_final", "policy.json")) as f:
    final = json.load(f)["eval"]
  with open(os.path.join(folder, "config.json")) as f:
    num_envs = json.load(f)["train"]["num_envs"]
  return {"num_envs": num_envs, "curve": evals, "wall_s": float(train[-1]["wall_s"]),
          "env_steps": int(train[-1]["env_steps"]), "final": final,
          "train_sps": sps[len(sps) // 2] if sps else float("nan")}


def _brax_num_envs(r: dict) -> int | None:
  """Brax's env count: result.json's own field (brax_peer.py since session 34), else the one its
  command line names (older files); None where neither does."""
  n = r.get("num_envs")
  if n is None:
    found = re.search(r"--num_envs[= ](\d+)", str(r.get("command") or ""))
    return int(found.group(1)) if found else None
  if not isinstance(n, int) or isinstance(n, bool) or n < 1:
    raise ValueError(f"result.json's num_envs is {n!r}, not a positive integer")
  return n


def load_brax(folder):
  with open(os.path.join(folder, "result.json")) as f:
    r = json.load(f)
  # Ours leaves its first chunk (the compile) out of the median; brax's steady rate does the same
  # with its first epoch (older files have only the median of all epochs).
  sps = r.get("train_steps_per_s_steady") or r.get("train_steps_per_s_median") or float("nan")
  return {"num_envs": _brax_num_envs(r), "curve": r["curve"], "wall_s": r["wall_s"], "env_steps": r["env_steps"],
          "train_sps": sps, "final": r["eval"], "device": r.get("device", "")}


def compare(ours, brax, thresholds):
  """Rows (metric, ours, brax, brax/ours or ours/brax as a speed-up of ours).

  Where only one trainer reaches a success rate, the other's whole run bounds the speed-up: a
  `min_speedup_to_success_T` row (brax never got there within its wall_s) or a
  `max_speedup_to_success_T` row (ours never did).
  """
  rows = []
  for t in thresholds:
    a, b = first_reach(ours["curve"], t), first_reach(brax["curve"], t)
    rows.append((f"wall_s_to_success_{t:g}", a[0] if a else None, b[0] if b else None,
                 b[0] / a[0] if a and b else None))
    if a and not b:
      rows.append((f"min_speedup_to_success_{t:g}", a[0], brax["wall_s"], brax["wall_s"] / a[0]))
    elif b and not a:
      rows.append((f"max_speedup_to_success_{t:g}", ours["wall_s"], b[0], b[0] / ours["wall_s"]))
  # Rates at different env counts are not one workload: no speed-up of them.
  same = ours.get("num_envs") == brax.get("num_envs")
  rows.append(("train_steps_per_s", ours["train_sps"], brax["train_sps"],
               ours["train_sps"] / brax["train_sps"] if same else None))
  e2e_a, e2e_b = ours["env_steps"] / ours["wall_s"], brax["env_steps"] / brax["wall_s"]
  rows.append(("end_to_end_steps_per_s", e2e_a, e2e_b, e2e_a / e2e_b if same else None))
  rows.append(("final_success", ours["final"]["success_rate"], brax["final"]["success_rate"], None))
  rows.append(("best_success", max(p["success_rate"] for p in ours["curve"]),
               max(p["success_rate"] for p in brax["curve"]), None))
  return rows


def main(_):
  from bench import common

  try:
    ours, brax = load_ours(FLAGS.ours), load_brax(FLAGS.brax)
  except (OSError, KeyError, ValueError, TypeError) as e:  # a missing, unfinished or damaged run folder: one line
    sys.exit(f"peer_compare.py: cannot read the runs ({type(e).__name__}: {e})")
  rows = compare(ours, brax, [float(t) for t in FLAGS.thresholds])
  fmt = lambda v: "-" if v is None else f"{v:,.3f}" if abs(v) < 10 else f"{v:,.0f}"  # noqa: E731
  print(f"{'metric':30s} {'ours':>12s} {'brax':>12s} {'speed-up of ours':>17s}")
  for m, a, b, ratio in rows:
    print(f"{m:30s} {fmt(a):>12s} {fmt(b):>12s} {fmt(ratio):>17s}")
  print(f"final success on {ours['final']['episodes']} / {brax['final']['episodes']} episodes "
        f"(ours / brax); brax's device: {brax.get('device', '?')}")
  if FLAGS.out:
    # Each trainer's rows carry its own env count (brax at Playground's settings runs 128 envs
    # against our 256); the speed-up rows carry ours.
    out, n = [], ours["num_envs"]
    for m, a, b, ratio in rows:
      out += [(f"{FLAGS.name}/ours", n, m, a), (f"{FLAGS.name}/brax", brax["num_envs"], m, b),
              (f"{FLAGS.name}/speedup", n, m, ratio)]
    # The card named in brax's result.json made both runs (same device call), wherever this runs.
    common.append_rows([r for r in out if r[3] is not None], FLAGS.out, device=brax.get("device", ""))


if __name__ == "__main__":
  _define_flags()
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
