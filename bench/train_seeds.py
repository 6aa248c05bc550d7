"""Train several seeds of one agent in a single jitted program (vmapped over seeds), for
ablations on one GPU within a wall-clock budget, and report them as rows of results.csv.

  python bench/train_seeds.py --tactile=true --seeds=3 --preset=gpu --time_limit_s=240 --out=runs/abl_tactile

The run is an ordinary multi-seed training run (`train.py --seeds=N`, the same trainer and run
loop, with checkpoints; --resume continues it): <out>/train.csv and eval.csv (a `seed` column),
<out>/seed<i>/policy_best and policy_final, and <out>/final.json, the held-out evaluation of every
seed's best and last policy on --final_episodes episodes drawn with a key that neither training
nor the periodic (selecting) evaluations use, so the reported rate is not biased by the selection.
This script adds to final.json the first periodic evaluation at or above --threshold, and with
--results writes the figures as rows of a results.csv (`bench/gpu_call.sh`'s seeds stage passes
its own).

Runs written before the one training loop (results/gpu/*) hold curves.csv instead of train.csv;
`result_rows` reads both.
"""

from __future__ import annotations

import csv
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402
from absl import app, flags  # noqa: E402

from bench import common  # noqa: E402

FLAGS = flags.FLAGS


def _define_flags():
  """Only when run as a script: tests import result_rows, and absl's flags are global (these
  names, e.g. --tactile, would collide with train.py's in an in-process parse)."""
  flags.DEFINE_bool("tactile", True, "Tactile agent (40-D) or not (39-D).")
  flags.DEFINE_integer("seeds", 3, "Seeds trained side by side (vmapped).")
  flags.DEFINE_integer("seed", 0, "Base seed; seed i uses fold_in(base, i).")
  flags.DEFINE_integer("blind_touch_seeds", 0, "The last this-many seeds see their touch input as 0 "
                       "(issue 16's blind arm, in the same program; needs --tactile=true).")
  flags.DEFINE_string("preset", "fast", "Trainer preset.")
  flags.DEFINE_integer("num_envs", None, "Envs per seed (default: the preset's).")
  flags.DEFINE_integer("total_steps", None, "Env steps per seed (default: the preset's).")
  flags.DEFINE_float("time_limit_s", 240, "Wall-clock budget, compile included.")
  flags.DEFINE_integer("eval_every", 2_000_000, "Env steps (per seed) between evaluations.")
  flags.DEFINE_integer("eval_episodes", 256, "Episodes per seed in periodic evaluations.")
  flags.DEFINE_integer("final_episodes", 1000, "Episodes per seed in the final evaluation.")
  from mjx_capture.config import SELECTION_METRICS
  flags.DEFINE_enum("select_on", SELECTION_METRICS[0], list(SELECTION_METRICS),
                    "The periodic evaluations' score that picks each seed's policy_best (TrainConfig.select_on).")
  flags.DEFINE_float("threshold", 0.91, "Success rate whose first crossing (periodic eval) is reported.")
  flags.DEFINE_integer("batch_size", None, "SAC minibatch (default: the preset's).")
  flags.DEFINE_float("utd", None, "Updates per env transition (default: the preset's).")
  flags.DEFINE_integer("learning_starts", None, "Random-action transitions before learning.")
  flags.DEFINE_integer("buffer_size", None, "Replay capacity per seed.")
  flags.DEFINE_multi_string("agent_set", [], "Another agent config field as name=JSON value, "
                            "repeatable: --agent_set=gamma=0.995 --agent_set=critic_hidden=[512,512].")
  flags.DEFINE_multi_string("env_set", [], "An env config field as name=JSON value, repeatable; a "
                            "nested section by dots: --env_set=randomization.obs_target_pos_bias=0.02 "
                            "(issue 16's regimes).")
  flags.DEFINE_string("tag", "", "Suffix of the results rows' benchmark name (the variant's name).")
  flags.DEFINE_string("out", "runs/seeds", "Output folder (a run folder of train.py's format).")
  flags.DEFINE_bool("resume", False, "Continue the run in --out from its latest checkpoint.")
  flags.DEFINE_integer("checkpoint_every", None, "Env steps per seed between checkpoints (default: the preset's).")
  flags.DEFINE_string("results", "", "Also append the final figures as rows to this results.csv "
                      "('' = none).")


def result_rows(out: str, name: str, num_envs: int) -> list:
  """(benchmark, num_envs, metric, value) rows of bench/results.csv from a run folder's
  final.json and curves.csv (throughput: the median chunk, all seeds together)."""
  with open(os.path.join(out, "final.json")) as f:
    final = json.load(f)
  curves = os.path.join(out, "curves.csv")
  with open(curves if os.path.exists(curves) else os.path.join(out, "train.csv"), newline="") as f:
    chunks = [r for r in csv.DictReader(f) if r.get("seed", "0") == "0"]  # one seed: no column
  n_seeds, ep = len(final["seeds"]), final["final_episodes"]
  steps = [int(r["env_steps"]) for r in chunks]
  sps = [n_seeds * (b - a) / float(r["chunk_s"]) for a, b, r in zip([0] + steps, steps, chunks)]
  train_cfg = _train_config(out)
  rows = []
  for i, s in enumerate(final["seeds"]):
    b = f"{name}_{'blind_' if train_cfg.is_blind(i) else ''}seed{i}"
    rows += [(b, num_envs, f"best_success_rate_{ep}ep_heldout", s["success_rate"]),
             (b, num_envs, f"last_success_rate_{ep}ep_heldout", s["last"]["success_rate"]),
             (b, num_envs, "best_selected_at_wall_s", round(s["selected_at_wall_s"], 1)),
             (b, num_envs, "best_selected_at_env_steps", s["selected_at_env_steps"])]
    if "clean_success_rate" in s:  # issue 15's clean captures (peak touch < 10 N)
      rows += [(b, num_envs, f"best_clean_success_rate_{ep}ep_heldout", s["clean_success_rate"]),
               (b, num_envs, f"last_clean_success_rate_{ep}ep_heldout", s["last"]["clean_success_rate"])]
    if s["threshold_wall_s"] is not None:
      t = f"{final['threshold']:g}"
      rows += [(b, num_envs, f"first_eval_ge_{t}_wall_s", round(s["threshold_wall_s"], 1)),
               (b, num_envs, f"first_eval_ge_{t}_env_steps", s["threshold_env_steps"])]
  n = f"{name}_{n_seeds}seeds"
  return rows + [(n, num_envs, "train_wall_s_incl_compile", round(final["train_wall_s"], 1)),
                 (n, num_envs, "env_steps_per_seed", final["env_steps_per_seed"]),
                 (n, num_envs, "env_steps_per_s_all_seeds_median_chunk", float(np.median(sps)))]


def _train_config(out: str):
  """The TrainConfig of the run in `out` (through RunConfig, so older runs get the defaults)."""
  from mjx_capture.config import RunConfig

  with open(os.path.join(out, "config.json")) as f:
    return RunConfig.from_saved(json.load(f)).train


def nested_overrides(items) -> dict:
  """--env_set's name=JSON items as a nested mapping: a.b=1 -> {"a": {"b": 1}}."""
  out = {}
  for k, v in common.parse_overrides(items).items():
    *path, leaf = k.split(".")
    node = out
    for part in path:
      node = node.setdefault(part, {})
    node[leaf] = v
  return out


def first_crossings(out: str, threshold: float) -> list:
  """Per seed, (env steps, wall s) of the first periodic evaluation with success >= threshold."""
  with open(os.path.join(out, "eval.csv"), newline="") as f:
    rows = list(csv.DictReader(f))
  seeds = sorted({int(r.get("seed", 0)) for r in rows})
  found = {}
  for r in rows:
    s = int(r.get("seed", 0))
    if s not in found and float(r["success_rate"]) >= threshold:
      found[s] = (int(float(r["env_steps"])), float(r["wall_s"]))
  return [found.get(s) for s in seeds]


def add_crossings(out: str, threshold: float) -> dict:
  """Adds the threshold and each seed's first periodic evaluation at or above it to final.json."""
  final_path = os.path.join(out, "final.json")
  with open(final_path) as f:
    final = json.load(f)
  final["threshold"] = threshold
  for s, cross in zip(final["seeds"], first_crossings(out, threshold)):
    s["threshold_env_steps"] = None if cross is None else cross[0]
    s["threshold_wall_s"] = None if cross is None else cross[1]
  with open(final_path, "w") as f:
    json.dump(final, f, indent=2)
  return final


def main(_):
  from mjx_capture.config import preset
  from mjx_capture.training import loop

  train = {k: getattr(FLAGS, k) for k in ("num_envs", "total_steps") if getattr(FLAGS, k)}
  train.update(seeds=FLAGS.seeds, seed=FLAGS.seed, time_limit_s=FLAGS.time_limit_s,
               blind_touch_seeds=FLAGS.blind_touch_seeds,
               eval_every=FLAGS.eval_every, eval_episodes=FLAGS.eval_episodes, select_on=FLAGS.select_on,
               heldout_episodes=FLAGS.final_episodes)
  if FLAGS.checkpoint_every is not None:
    train["checkpoint_every"] = FLAGS.checkpoint_every
  with common.config_errors_in_one_line("train_seeds.py"):  # a wrong --env_set/--agent_set name or value
    agent = common.parse_overrides(FLAGS.agent_set)
    agent.update({k: getattr(FLAGS, k) for k in ("batch_size", "utd", "learning_starts", "buffer_size")
                  if getattr(FLAGS, k) is not None})
    cfg = preset(FLAGS.preset, env={**nested_overrides(FLAGS.env_set), "tactile": FLAGS.tactile}, agent=agent,
                 train=train)
  print(f"{FLAGS.seeds} seeds x {cfg.train.num_envs} envs, tactile={FLAGS.tactile}, "
        f"batch {cfg.agent.batch_size}, device {common.device_name()}", flush=True)
  try:
    loop.train(cfg, FLAGS.out, resume=FLAGS.resume,
               provenance={"command": common.command_line(), "device": common.device_name()})
  except loop.REFUSALS as e:  # train.py's refusals: one line
    raise SystemExit(f"train_seeds.py: {e}") from None
  final = add_crossings(FLAGS.out, FLAGS.threshold)
  print(f"held-out {FLAGS.final_episodes}-episode success per seed, best (last): " + " ".join(
      f"{s['success_rate']:.3f} [{s['success_ci95'][0]:.3f}, {s['success_ci95'][1]:.3f}] "
      f"({s['last']['success_rate']:.3f})" for s in final["seeds"])
      + f"  ({final['train_wall_s']:.0f} s of training incl. compile)", flush=True)
  print(f"first periodic eval >= {FLAGS.threshold}: " + ", ".join(
      "never" if s["threshold_wall_s"] is None
      else f"{s['threshold_wall_s']:.0f} s / {s['threshold_env_steps']:,} steps" for s in final["seeds"]), flush=True)
  if FLAGS.results:
    agent = "tactile" if FLAGS.tactile else "no_tactile"
    name = f"learning/{FLAGS.preset}_preset/{agent}" + (f"/{FLAGS.tag}" if FLAGS.tag else "")
    common.append_rows(result_rows(FLAGS.out, name,
                                   cfg.train.num_envs), FLAGS.results)


if __name__ == "__main__":
  _define_flags()
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
