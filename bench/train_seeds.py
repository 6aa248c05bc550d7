"""Train several seeds of one agent in a single jitted program (vmapped over seeds), for
ablations on one GPU within a wall-clock budget.

  python bench/train_seeds.py --tactile=true --seeds=3 --preset=fast --time_limit_s=240 --out=runs/abl_tactile

Writes <out>/curves.csv (per seed and chunk: env steps, wall-clock, training success and reward
terms; evaluation success when one ran), <out>/final.json (final deterministic evaluation of
every seed on --final_episodes episodes with 95% CIs) and <out>/seed<i>/ (exported policies, the
same format as train.py's); with --results, also the final figures as rows of a results.csv
(`bench/gpu_call.sh`'s seeds stage passes its own). No checkpoints: a run is meant to fit one
device command.

Per seed, the policy with the best periodic evaluation is kept (the last chunk is evaluated too)
and exported as seed<i>/ ; the last policy goes to seed<i>_final/. Both are then evaluated on
--final_episodes episodes drawn with a different key than the periodic (selecting) ones, so the
reported rate is not biased by the selection.
"""

from __future__ import annotations

import csv
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from absl import app, flags  # noqa: E402

from bench import common  # noqa: E402
from mjx_capture import checkpoint, evaluate  # noqa: E402
from mjx_capture.config import preset  # noqa: E402
from mjx_capture.env import CaptureEnv  # noqa: E402
from mjx_capture.runner import EVAL_SEED_OFFSET  # noqa: E402
from mjx_capture.trainer import Trainer  # noqa: E402

FLAGS = flags.FLAGS


def _define_flags():
  """Only when run as a script: tests import result_rows, and absl's flags are global (these
  names, e.g. --tactile, would collide with train.py's in an in-process parse)."""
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
  flags.DEFINE_float("threshold", 0.91, "Success rate whose first crossing (periodic eval) is reported.")
  flags.DEFINE_integer("batch_size", None, "SAC minibatch (default: the preset's).")
  flags.DEFINE_float("utd", None, "Updates per env transition (default: the preset's).")
  flags.DEFINE_integer("learning_starts", None, "Random-action transitions before learning.")
  flags.DEFINE_integer("buffer_size", None, "Replay capacity per seed.")
  flags.DEFINE_list("sac", [], "Other SAC overrides as name=value, e.g. tau=0.01,gamma=0.98.")
  flags.DEFINE_string("out", "runs/seeds", "Output folder.")
  flags.DEFINE_string("results", "", "Also append the final figures as rows to this results.csv "
                      "('' = none).")


def result_rows(out: str, name: str, num_envs: int) -> list:
  """(benchmark, num_envs, metric, value) rows of bench/results.csv from a run folder's
  final.json and curves.csv (throughput: the median chunk, all seeds together)."""
  with open(os.path.join(out, "final.json")) as f:
    final = json.load(f)
  with open(os.path.join(out, "curves.csv"), newline="") as f:
    chunks = [r for r in csv.DictReader(f) if r["seed"] == "0"]
  n_seeds, ep = len(final["seeds"]), final["final_episodes"]
  steps = [int(r["env_steps"]) for r in chunks]
  sps = [n_seeds * (b - a) / float(r["chunk_s"]) for a, b, r in zip([0] + steps, steps, chunks)]
  rows = []
  for i, s in enumerate(final["seeds"]):
    b = f"{name}_seed{i}"
    rows += [(b, num_envs, f"best_success_rate_{ep}ep_heldout", s["success_rate"]),
             (b, num_envs, f"last_success_rate_{ep}ep_heldout", s["last"]["success_rate"]),
             (b, num_envs, "best_selected_at_wall_s", round(s["selected_at_wall_s"], 1)),
             (b, num_envs, "best_selected_at_env_steps", s["selected_at_env_steps"])]
    if s["threshold_wall_s"] is not None:
      t = f"{final['threshold']:g}"
      rows += [(b, num_envs, f"first_eval_ge_{t}_wall_s", round(s["threshold_wall_s"], 1)),
               (b, num_envs, f"first_eval_ge_{t}_env_steps", s["threshold_env_steps"])]
  n = f"{name}_{n_seeds}seeds"
  return rows + [(n, num_envs, "train_wall_s_incl_compile", round(final["train_wall_s"], 1)),
                 (n, num_envs, "env_steps_per_seed", final["env_steps_per_seed"]),
                 (n, num_envs, "env_steps_per_s_all_seeds_median_chunk", float(np.median(sps)))]


def _parse_overrides(items):
  out = {}
  for item in items:
    k, _, v = item.partition("=")
    out[k] = json.loads(v) if v not in ("true", "false") else v == "true"
  return out


def main(_):
  train = {k: getattr(FLAGS, k) for k in ("num_envs", "total_steps") if getattr(FLAGS, k)}
  sac = _parse_overrides(FLAGS.sac)
  sac.update({k: getattr(FLAGS, k) for k in ("batch_size", "utd", "learning_starts", "buffer_size")
              if getattr(FLAGS, k) is not None})
  cfg = preset(FLAGS.preset, env={"tactile": FLAGS.tactile}, sac=sac, train=train)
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
  final_key = jax.random.PRNGKey(FLAGS.seed + 2 * EVAL_SEED_OFFSET)  # held out from selection
  curves = open(os.path.join(FLAGS.out, "curves.csv"), "w", newline="")
  writer = None
  next_eval = FLAGS.eval_every
  # Copies: the chunk donates (and so deletes) the arrays of the state it is given.
  best = {"score": np.full(n_seeds, -1.0), "params": jax.tree.map(jnp.copy, ts.sac.actor_params),
          "stats": jax.tree.map(jnp.copy, ts.obs_stats),
          "steps": np.zeros(n_seeds, int), "wall": np.zeros(n_seeds)}
  first_cross = [None] * n_seeds  # (env steps, wall s) of the first periodic eval >= threshold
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
    if steps >= next_eval or out_of_time:
      ev = jax.device_get(evaluate_seeds(ts.sac.actor_params, ts.obs_stats, eval_key, FLAGS.eval_episodes))
      next_eval = steps + FLAGS.eval_every
      score = np.mean(ev["success"], axis=1)
      better = score > best["score"]
      pick = lambda new, old: jnp.where(better.reshape((-1,) + (1,) * (new.ndim - 1)), new, old)  # noqa: E731
      best["params"] = jax.tree.map(pick, ts.sac.actor_params, best["params"])
      best["stats"] = jax.tree.map(pick, ts.obs_stats, best["stats"])
      for i in np.flatnonzero(better):
        best["score"][i], best["steps"][i], best["wall"][i] = score[i], steps, wall
      for i in range(n_seeds):
        if first_cross[i] is None and score[i] >= FLAGS.threshold:
          first_cross[i] = (steps, wall)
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
  curves.close()
  ev_best = jax.device_get(evaluate_seeds(best["params"], best["stats"], final_key, FLAGS.final_episodes))
  ev_last = jax.device_get(evaluate_seeds(ts.sac.actor_params, ts.obs_stats, final_key, FLAGS.final_episodes))
  final = {"train_wall_s": train_wall, "env_steps_per_seed": steps, "threshold": FLAGS.threshold,
           "final_episodes": FLAGS.final_episodes, "seeds": []}
  for i in range(n_seeds):
    s_best = evaluate.summarize({k: v[i] for k, v in ev_best.items()})
    s_last = evaluate.summarize({k: v[i] for k, v in ev_last.items()})
    cross = first_cross[i]
    final["seeds"].append({
        **s_best, "selected_at_env_steps": int(best["steps"][i]), "selected_at_wall_s": float(best["wall"][i]),
        "selection_eval_success": float(best["score"][i]), "last": s_last,
        "threshold_env_steps": None if cross is None else cross[0],
        "threshold_wall_s": None if cross is None else cross[1]})
    for name, params, stats, summ, at in (
        (f"seed{i}", best["params"], best["stats"], s_best, int(best["steps"][i])),
        (f"seed{i}_final", ts.sac.actor_params, ts.obs_stats, s_last, steps)):
      checkpoint.export_policy(os.path.join(FLAGS.out, name), jax.tree.map(lambda x: x[i], params),
                               jax.tree.map(lambda x: x[i], stats), cfg.env,
                               tuple(cfg.sac.actor_hidden), cfg.sac.obs_norm,
                               extra={"trained_env_steps": at, "eval": summ, "train_wall_s": train_wall,
                                      "command": common.command_line(), "device": common.device_name(),
                                      "seed_index": i})
  with open(os.path.join(FLAGS.out, "final.json"), "w") as f:
    json.dump(final, f, indent=2)
  print(f"held-out {FLAGS.final_episodes}-episode success per seed, best (last): " + " ".join(
      f"{s['success_rate']:.3f} [{s['success_ci95'][0]:.3f}, {s['success_ci95'][1]:.3f}] "
      f"({s['last']['success_rate']:.3f})" for s in final["seeds"])
      + f"  ({train_wall:.0f} s of training incl. compile)", flush=True)
  print(f"first periodic eval >= {FLAGS.threshold}: " + ", ".join(
      "never" if s["threshold_wall_s"] is None
      else f"{s['threshold_wall_s']:.0f} s / {s['threshold_env_steps']:,} steps" for s in final["seeds"]), flush=True)
  if FLAGS.results:
    agent = "tactile" if FLAGS.tactile else "no_tactile"
    common.append_rows(result_rows(FLAGS.out, f"learning/{FLAGS.preset}_preset/{agent}",
                                   cfg.train.num_envs), FLAGS.results)


if __name__ == "__main__":
  _define_flags()
  app.run(main)
