"""Train several seeds of one agent in a single jitted program (vmapped over seeds), for
ablations on one GPU within a wall-clock budget.

  python bench/train_seeds.py --tactile=true --seeds=3 --preset=fast --time_limit_s=240 --out=runs/abl_tactile

Writes <out>/curves.csv (per seed and chunk: env steps, wall-clock, training success and reward
terms; evaluation success when one ran), <out>/final.json (final deterministic evaluation of
every seed on --final_episodes episodes with 95% CIs) and <out>/seed<i>/ (exported policies, the
same format as train.py's). No checkpoints: a run is meant to fit one device command.
"""

from __future__ import annotations

import csv
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import numpy as np  # noqa: E402
from absl import app, flags  # noqa: E402

from bench import common  # noqa: E402
from mjx_capture import checkpoint, evaluate  # noqa: E402
from mjx_capture.config import preset  # noqa: E402
from mjx_capture.env import CaptureEnv  # noqa: E402
from mjx_capture.runner import EVAL_SEED_OFFSET  # noqa: E402
from mjx_capture.trainer import Trainer  # noqa: E402

FLAGS = flags.FLAGS
flags.DEFINE_bool("tactile", True, "Tactile agent (40-D) or not (39-D).")
flags.DEFINE_integer("seeds", 3, "Seeds trained side by side (vmapped).")
flags.DEFINE_integer("seed", 0, "Base seed; seed i uses fold_in(base, i).")
flags.DEFINE_string("preset", "fast", "Trainer preset.")
flags.DEFINE_integer("num_envs", None, "Envs per seed (default: the preset's).")
flags.DEFINE_integer("total_steps", None, "Env steps per seed (default: the preset's).")
flags.DEFINE_float("time_limit_s", 240, "Wall-clock budget, compile included.")
flags.DEFINE_integer("eval_every", 2_000_000, "Env steps (per seed) between evaluations.")
flags.DEFINE_integer("eval_episodes", 256, "Episodes per seed in periodic evaluations.")
flags.DEFINE_integer("final_episodes", 1000, "Episodes per seed in the final evaluation.")
flags.DEFINE_list("sac", [], "SAC overrides as name=value, e.g. batch_size=4096,utd=0.01.")
flags.DEFINE_string("out", "runs/seeds", "Output folder.")


def _parse_overrides(items):
  out = {}
  for item in items:
    k, _, v = item.partition("=")
    out[k] = json.loads(v) if v not in ("true", "false") else v == "true"
  return out


def main(_):
  train = {k: getattr(FLAGS, k) for k in ("num_envs", "total_steps") if getattr(FLAGS, k)}
  cfg = preset(FLAGS.preset, env={"tactile": FLAGS.tactile}, sac=_parse_overrides(FLAGS.sac), train=train)
  env = CaptureEnv(cfg.env)
  tr = Trainer(cfg, env)
  n_seeds = FLAGS.seeds
  os.makedirs(FLAGS.out, exist_ok=True)
  with open(os.path.join(FLAGS.out, "config.json"), "w") as f:
    json.dump({"run": cfg.to_dict(), "seeds": n_seeds, "command": common.command_line(),
               "device": common.device_name()}, f, indent=2)
  t_start = time.perf_counter()
  keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(FLAGS.seed), i))(np.arange(n_seeds))
  ts = jax.vmap(tr.init)(keys)
  chunk = jax.jit(jax.vmap(tr._train_chunk), donate_argnums=0)
  evaluate_seeds = jax.jit(jax.vmap(tr._evaluate, in_axes=(0, 0, None, None)), static_argnums=3)
  eval_key = jax.random.PRNGKey(FLAGS.seed + EVAL_SEED_OFFSET)
  curves = open(os.path.join(FLAGS.out, "curves.csv"), "w", newline="")
  writer = None
  next_eval = FLAGS.eval_every
  print(f"{n_seeds} seeds x {cfg.train.num_envs} envs, tactile={FLAGS.tactile}, utd={tr.effective_utd:.4g}, "
        f"batch {cfg.sac.batch_size}, device {common.device_name()}", flush=True)
  while True:
    t0 = time.perf_counter()
    ts, m = chunk(ts)
    m = jax.device_get(m)
    steps = int(ts.env_steps[0])
    wall = time.perf_counter() - t_start
    ev = None
    out_of_time = wall >= FLAGS.time_limit_s or steps >= cfg.train.total_steps
    if steps >= next_eval and not out_of_time:
      ev = jax.device_get(evaluate_seeds(ts.sac.actor_params, ts.obs_stats, eval_key, FLAGS.eval_episodes))
      next_eval += FLAGS.eval_every
    for i in range(n_seeds):
      row = {"seed": i, "env_steps": steps, "wall_s": round(wall, 2),
             "chunk_s": round(time.perf_counter() - t0, 3),
             **{k: float(v[i]) for k, v in m.items()},
             "eval_success": float(np.mean(ev["success"][i])) if ev is not None else ""}
      if writer is None:
        writer = csv.DictWriter(curves, fieldnames=list(row))
        writer.writeheader()
      writer.writerow(row)
    curves.flush()
    sps = n_seeds * cfg.train.steps_per_chunk / (time.perf_counter() - t0)
    evs = "" if ev is None else " eval " + " ".join(f"{np.mean(ev['success'][i]):.2f}" for i in range(n_seeds))
    print(f"{steps:>11,} steps/seed  {wall:6.0f} s  {sps:>9,.0f} steps/s (all seeds)  train success "
          + " ".join(f"{m['success'][i]:.2f}" for i in range(n_seeds)) + evs, flush=True)
    if out_of_time:
      break
  train_wall = time.perf_counter() - t_start
  ev = jax.device_get(evaluate_seeds(ts.sac.actor_params, ts.obs_stats, eval_key, FLAGS.final_episodes))
  final = {"train_wall_s": train_wall, "env_steps_per_seed": steps, "seeds": []}
  for i in range(n_seeds):
    s = evaluate.summarize({k: v[i] for k, v in ev.items()})
    final["seeds"].append(s)
    params = jax.tree.map(lambda x: x[i], ts.sac.actor_params)
    stats = jax.tree.map(lambda x: x[i], ts.obs_stats)
    checkpoint.export_policy(os.path.join(FLAGS.out, f"seed{i}"), params, stats, cfg.env,
                             tuple(cfg.sac.actor_hidden), cfg.sac.obs_norm,
                             extra={"trained_env_steps": steps, "eval": s, "train_wall_s": train_wall,
                                    "command": common.command_line(), "device": common.device_name(),
                                    "seed_index": i})
  with open(os.path.join(FLAGS.out, "final.json"), "w") as f:
    json.dump(final, f, indent=2)
  print("final success per seed: " + " ".join(
      f"{s['success_rate']:.3f} [{s['success_ci95'][0]:.3f}, {s['success_ci95'][1]:.3f}]" for s in final["seeds"])
      + f"  ({train_wall:.0f} s of training incl. compile)", flush=True)


if __name__ == "__main__":
  app.run(main)
