"""The Python side of a training run: chunks, progress, logs, evaluation, checkpoints, export.

Everything numerical happens inside `Trainer.train_chunk` (one jit); this loop only decides when
to log, evaluate, checkpoint and export. One loop serves one seed and several (a leading seed
axis, `TrainConfig.seeds`). A run folder holds:
  config.json        the resolved RunConfig
  train.csv          one row per chunk (per seed: a `seed` column when there are several)
  eval.csv           one row per evaluation (success rate with 95% CI, terms, contact rate)
  events.*           TensorBoard events of the same scalars (when tensorboard is installed)
  checkpoints/       orbax checkpoints of the full TrainerState (last N), best.json beside them
  policy_best/, policy_final/        exported policies for eval.py (seed<i>/... for several seeds)
  final.json         held-out scores of every seed's best and last policy (heldout_episodes > 0)
"""

from __future__ import annotations

import json
import os
import time
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from mjx_capture import policy
from mjx_capture.config import SCHEDULING_FIELDS, SELECTION_METRICS, RunConfig
from mjx_capture.program_store import ProgramStore
from mjx_capture.task.env import CaptureEnv
from mjx_capture.training import checkpoint
from mjx_capture.training.evaluation import ci_text, heldout_seed, selection_seed, summarize
from mjx_capture.training.logging import CsvLog, Progress, TensorBoard, fmt_time
from mjx_capture.training.run_lock import FolderInUse, RunLock
from mjx_capture.training.selection import Selection
from mjx_capture.training.trainer import Trainer

# Train fields that may change between a run and its resumption: the budget, the evaluations,
# what only schedules the run (a checkpoint restores on any number of devices) and what its
# checkpoints hold (a run keeps full checkpoints where it trains, and a stripped copy of one moves
# to another machine: training/portable.py; each checkpoint says what it left out).
RESUMABLE_CHANGES = SCHEDULING_FIELDS | {"total_steps", "eval_every", "eval_episodes", "heldout_episodes",
                                         "checkpoint_buffer"}


# What a checkpoint leaves out with TrainConfig.checkpoint_buffer=False. Without its replay a resume
# refills it, stepping the envs for as many transitions first, so their saved state (most of what
# is left: 5.5 of 8.8 MiB per seed for the paper preset at 512 envs) would only set where that
# refill starts: it stays out too, and the envs restart with new episodes (Trainer.restart_envs).
PORTABLE_EXCLUDE = ("buffer", "env_state")


class RunError(RuntimeError):
  """A run cannot start or continue (reported as one line by train.py)."""


# What train() refuses with, each a one-line message for its commands (train.py, train_seeds.py).
REFUSALS = (RunError, policy.CheckpointError, MemoryError, FolderInUse)


def config_differences(saved: dict, current: RunConfig) -> list[str]:
  """Config differences that forbid resuming. The saved config is read through RunConfig, so a
  field added since it was written counts as its default."""
  try:
    saved = RunConfig.from_dict(saved).to_dict()
  except Exception as e:  # a config.json of an unknown shape: compare as written
    return [f"config.json cannot be read as a run config ({e})"]
  now = current.to_dict()
  diffs = []
  for section in now:
    a, b = saved.get(section, {}), now[section]
    for k in sorted(set(a) | set(b)):
      if section == "train" and k in RESUMABLE_CHANGES:
        continue
      if json.dumps(a.get(k), sort_keys=True) != json.dumps(b.get(k), sort_keys=True):
        diffs.append(f"{section}.{k}: checkpoint {a.get(k)!r} vs now {b.get(k)!r}")
  return diffs


def seed_dir(logdir: str, seeds: int, i: int) -> str:
  """Where seed i's policies go: the run folder itself for one seed, seed<i>/ for several."""
  return logdir if seeds == 1 else os.path.join(logdir, f"seed{i}")


def _per_seed(tree, seeds: int) -> list:
  """Host copies of a (seed-batched when seeds > 1) pytree, one per seed."""
  host = jax.device_get(tree)
  if seeds == 1:
    return [host]
  return [jax.tree.map(lambda x: x[i], host) for i in range(seeds)]


def _rows(metrics: dict, seeds: int) -> list[dict]:
  host = jax.device_get(metrics)
  if seeds == 1:
    return [{k: float(np.asarray(v)) for k, v in host.items()}]
  return [{k: float(np.asarray(v)[i]) for k, v in host.items()} for i in range(seeds)]


def train(cfg: RunConfig, logdir: str, resume: bool = False, progress: bool = True,
          max_chunks: Optional[int] = None, provenance: Optional[dict] = None,
          compile_ahead: bool = True, programs: Optional[str] = None) -> list[dict]:
  """Runs (or resumes) training into `logdir`; returns the final evaluation summary of each
  seed. `max_chunks` stops early after that many chunks in this call (used to test resumption);
  `provenance` is added to every exported policy's policy.json (e.g. command, device).
  The run's programs are traced first, from empty trace caches (Trainer.prepare), so that they
  are the ones the persistent cache holds for this config. `compile_ahead` compiles the
  evaluation programs in the background while training starts (the same programs, ready sooner);
  a run that `max_chunks` will stop early skips it, as it may never evaluate. `programs` is a
  folder of traced programs (program_store.py): a warm start then does not trace them; None
  keeps to JAX's own cache."""
  try:
    os.makedirs(logdir, exist_ok=True)
    with RunLock(logdir, jax.process_index()):
      return _train(cfg, logdir, resume, progress, max_chunks, provenance, compile_ahead, programs)
  except OSError as e:  # a log or sidecar on a full or read-only disk, a missing file, a bad path
    steps = checkpoint.complete_steps(os.path.join(logdir, "checkpoints"))
    kept = f"; the last complete checkpoint ({steps[-1]}) is intact: continue with --resume" if steps else ""
    raise RunError(f"{type(e).__name__}: {e}{kept}") from None


def _train(cfg, logdir, resume, progress, max_chunks, provenance, compile_ahead, programs):
  tc, seeds = cfg.train, cfg.train.seeds
  ckpt_dir = os.path.join(logdir, "checkpoints")
  config_path = os.path.join(logdir, "config.json")
  has_ckpt = checkpoint.latest_step(ckpt_dir) is not None
  if has_ckpt and not resume:
    raise RunError(f"{logdir} already holds a run's checkpoints: pass --resume to continue it, "
                   "or choose another --logdir")
  if resume and not has_ckpt:
    raise RunError(f"--resume: no checkpoint in {ckpt_dir}")
  os.makedirs(logdir, exist_ok=True)
  if resume and os.path.exists(config_path):
    with open(config_path) as f:
      diffs = config_differences(json.load(f), cfg)
    if diffs:
      raise RunError("--resume with a different configuration: " + "; ".join(diffs))
  with open(config_path, "w") as f:
    json.dump(cfg.to_dict(), f, indent=2, sort_keys=True)

  t_start = time.perf_counter()  # compile included, as a user waits for it
  env = CaptureEnv(cfg.env)
  trainer = Trainer(cfg, env)
  startup = Startup(t_start)
  prog = Progress(tc.total_steps, progress)
  prog.note(f"mjx-capture: tactile={cfg.env.tactile} obs={env.observation_size}-D  "
            f"num_envs={tc.num_envs}{f' x {seeds} seeds' if seeds > 1 else ''}  "
            f"device={jax.devices()[0].device_kind}{f' x{tc.devices}' if tc.devices > 1 else ''}  "
            f"utd={trainer.effective_utd:.4g} ({trainer.updates_per_iter} update(s) every "
            f"{trainer.update_every} iteration(s))  logdir={logdir}")
  ts, ts_ready = trainer.init_ahead()  # the shapes now; the state once its compile, overlapping the tracing, ends
  startup.mark("init")
  if trainer.memory_warning:
    prog.note(trainer.memory_warning)
  for note in (*cfg.notes(), *trainer.agent.notes):
    prog.note(note)
  exclude = () if tc.checkpoint_buffer else PORTABLE_EXCLUDE
  best = Selection(tc.select_on, seeds)
  best_path = os.path.join(ckpt_dir, "best.json")
  if resume:  # the fresh state is only restore's template: dropped with the future, not kept beside
    ts, meta = checkpoint.restore(ckpt_dir, ts_ready.result())
    saved_without = meta.get("exclude", ())  # the checkpoint's own choice, whatever this run's flag
    bufferless = "buffer" in saved_without
    ts_ready = None
    best.load(best_path)
    t_start -= best.wall_s
    prog.note(f"resumed from checkpoint at {int(np.max(ts.env_steps)):,} env steps")
  steps_of = lambda ts: int(np.max(jax.device_get(ts.env_steps)))  # every seed steps in lockstep
  start_steps = steps_of(ts) if resume else 0
  if resume and start_steps >= tc.total_steps:
    raise RunError(f"{logdir} finished at {start_steps:,} env steps: raise --total_steps to train it further")
  store = ProgramStore(programs) if programs and tc.devices == 1 else None  # one device (program_store.py)
  trainer.prepare(ts, [tc.eval_episodes, tc.heldout_episodes] if compile_ahead and max_chunks is None else [],
                  store=store)
  if not resume:  # a failed compile or run of the start state surfaces here, after the traces
    ts, ts_ready = ts_ready.result(), None
  startup.mark("programs")
  if resume and bufferless:  # after prepare, which traces the chunk first (from empty trace caches)
    refill = trainer.refill_chunks(start_steps) * tc.steps_per_chunk
    restart = "env_state" in saved_without  # older bufferless checkpoints hold the envs' state
    prog.note(f"resumed without its replay{' and env state' if restart else ''} (a checkpoint written "
              f"without them: --checkpoint_buffer=false or bench/strip_run.py): "
              f"{'the envs restart with new episodes; ' if restart else ''}"
              f"refilling the replay with {refill:,} transitions of the restored policy, no updates, "
              "not counted in env steps; not an exact resume")
    if restart:
      ts = trainer.restart_envs(ts, start_steps)
    ts, _ = trainer.refill(ts)
  if not resume:  # a folder whose earlier run never reached a checkpoint: its logs start anew
    for name in ("train.csv", "eval.csv", "final.json"):
      if os.path.exists(os.path.join(logdir, name)):
        os.remove(os.path.join(logdir, name))
  train_log = CsvLog(os.path.join(logdir, "train.csv"))
  eval_log = CsvLog(os.path.join(logdir, "eval.csv"))
  # Rows logged after the checkpoint are produced again.
  train_log.truncate_after(start_steps)
  eval_log.truncate_after(start_steps)
  tb = TensorBoard(logdir)
  eval_key = jax.random.PRNGKey(selection_seed(tc.seed))
  seed_col = (lambda i: {"seed": i}) if seeds > 1 else (lambda i: {})
  tag = (lambda i, name: f"seed{i}/{name}") if seeds > 1 else (lambda i, name: name)

  def export(name, i, params, stats, steps, summary):
    policy.export_policy(
        os.path.join(seed_dir(logdir, seeds, i), name), params, stats, cfg.env,
        trainer.agent.policy_meta, cfg.agent.obs_norm,
        extra={"trained_env_steps": steps, "eval": summary, "train_config": cfg.to_dict()["train"],
               **({"seed_index": i} if seeds > 1 else {}), **(provenance or {}),
               **({"touch_input_gain": trainer.touch_gain(i)} if tc.blind_touch_seeds else {})})

  def evaluate(ts, steps):
    t0 = time.perf_counter()
    per_ep = trainer.evaluate(trainer.policy_params(ts), ts.obs_stats, eval_key, tc.eval_episodes)
    summaries = [summarize(ep) for ep in _per_seed(per_ep, seeds)]
    now = time.perf_counter()
    params, stats = _per_seed(trainer.policy_params(ts), seeds), _per_seed(ts.obs_stats, seeds)
    for i, summary in enumerate(summaries):
      row = {**seed_col(i), "env_steps": steps, "wall_s": now - t_start, "eval_s": now - t0,
             **{k: v for k, v in summary.items() if not isinstance(v, list)},
             "success_ci_low": summary["success_ci95"][0], "success_ci_high": summary["success_ci95"][1]}
      eval_log.write(row)
      tb.write(tag(i, "eval"), steps, row)
      if best.offer(i, summary, steps, now - t_start):
        export("policy_best", i, params[i], stats[i], steps, summary)
    return summaries

  def save(ts):
    best.wall_s = time.perf_counter() - t_start
    checkpoint.save(ckpt_dir, steps_of(ts), ts, cfg.to_dict(), keep=tc.keep_checkpoints, exclude=exclude)
    best.save(best_path)

  last_eval_at = start_steps if resume else -1
  last_ckpt_at = start_steps
  last_eval = None
  chunks = 0
  try:
    while steps_of(ts) < tc.total_steps:
      t0 = time.perf_counter()
      ts, m = trainer.run_chunk(ts)
      rows = _rows(m, seeds)  # blocks until the chunk is done
      dt = time.perf_counter() - t0
      steps = steps_of(ts)
      sps = seeds * tc.steps_per_chunk / dt
      for i, r in enumerate(rows):
        row = {**seed_col(i), "env_steps": steps, "wall_s": time.perf_counter() - t_start,
               "chunk_s": dt, "steps_per_s": sps, **r}
        train_log.write(row)
        tb.write(tag(i, "train"), steps, row)
      prog.show(steps, sps, rows, last_eval)
      chunks += 1
      if chunks == 1:
        startup.mark("first_chunk")
        prog.note(startup.summary(store))
      out_of_time = tc.time_limit_s > 0 and time.perf_counter() - t_start >= tc.time_limit_s
      done = steps >= tc.total_steps or out_of_time
      if tc.eval_every and (steps - max(last_eval_at, 0) >= tc.eval_every) and not done:
        last_eval = [s["success_rate"] for s in evaluate(ts, steps)]
        last_eval_at = steps
      if tc.checkpoint_every and steps - last_ckpt_at >= tc.checkpoint_every and not done:
        save(ts)
        last_ckpt_at = steps
      if max_chunks is not None and chunks >= max_chunks and not done:
        save(ts)
        prog.note(f"stopped after {chunks} chunk(s) at {steps:,} steps (checkpoint saved)")
        return []
      if out_of_time:
        prog.note(f"time limit of {tc.time_limit_s:.0f} s reached at {steps:,} env steps")
        break
  except KeyboardInterrupt:
    save(ts)
    prog.note(f"interrupted: checkpoint saved at {steps_of(ts):,} env steps; "
              f"continue with --resume --logdir={logdir}")
    raise
  steps = steps_of(ts)
  train_wall = time.perf_counter() - t_start  # training, compile included; not the final scoring
  summaries = evaluate(ts, steps)
  params, stats = _per_seed(trainer.policy_params(ts), seeds), _per_seed(ts.obs_stats, seeds)
  for i, summary in enumerate(summaries):
    export("policy_final", i, params[i], stats[i], steps, summary)
  save(ts)
  if tc.heldout_episodes:
    prog.note(f"held-out evaluation: {tc.heldout_episodes} episodes per seed, best and last policy")
    heldout(trainer, cfg, logdir, ts, best, steps, train_wall, startup.seconds)
  for i, s in enumerate(summaries):
    prog.note(f"done{f' (seed {i})' if seeds > 1 else ''}: {steps:,} env steps in {fmt_time(train_wall)}; "
              f"final eval success {s['success_rate']:.3f} "
              f"({ci_text(s)}, "
              f"{s['episodes']} episodes); best {best.best_success[i]:.3f}"
              + (f" (selected on {tc.select_on}: {best.best_score[i]:.3f})"
                 if tc.select_on != SELECTION_METRICS[0] else ""))
  return summaries


class Startup:
  """Where a run's start-up goes, from the loop's clock: each mark is the seconds since the
  previous one (`init`: env and trainer built, the start state's program traced and lowered;
  `programs`: the chunk traced or taken from the store, and with a store compiled or loaded from
  JAX's cache too, while the start state compiles and runs in the background, waited for here;
  `first_chunk`: the first chunk's run, and without a store its compile as well, which jit does
  at the first call)."""

  def __init__(self, t0: float):
    self.last, self.seconds = t0, {}

  def mark(self, name: str) -> None:
    now = time.perf_counter()
    self.seconds[name] = round(now - self.last, 3)
    self.last = now

  def summary(self, store: Optional[ProgramStore]) -> str:
    found = f" ({len(store.loaded)} from the store, {len(store.saved)} stored)" if store else ""
    return ("start-up: " + ", ".join(f"{k.replace('_', ' ')} {v:.1f} s" for k, v in self.seconds.items())
            + found + f"; {sum(self.seconds.values()):.1f} s in all")


def heldout(trainer: Trainer, cfg: RunConfig, logdir: str, ts, best: Selection, steps: int,
            train_wall: float, startup: Optional[dict] = None) -> dict:
  """Scores every seed's best (as exported) and last policy on `heldout_episodes` episodes of a
  key that neither training nor the selecting evaluations use; writes final.json."""
  seeds, n = cfg.train.seeds, cfg.train.heldout_episodes
  key = jax.random.PRNGKey(heldout_seed(cfg.train.seed))
  loaded = [policy.load_policy(os.path.join(seed_dir(logdir, seeds, i), "policy_best")) for i in range(seeds)]
  stack = (lambda xs: xs[0]) if seeds == 1 else (lambda xs: jnp.stack(xs))
  best_params = jax.tree.map(lambda *xs: stack(list(xs)), *[p.params for p in loaded])
  best_stats = jax.tree.map(lambda *xs: stack(list(xs)), *[p.obs_stats for p in loaded])
  ev_best = _per_seed(trainer.evaluate(best_params, best_stats, key, n), seeds)
  ev_last = _per_seed(trainer.evaluate(trainer.policy_params(ts), ts.obs_stats, key, n), seeds)
  final = {"train_wall_s": train_wall, "env_steps_per_seed": steps, "final_episodes": n,
           **({"startup_s": startup} if startup else {}), "seeds": []}
  for i in range(seeds):
    final["seeds"].append({**summarize(ev_best[i]), "selected_at_env_steps": int(best.at_env_steps[i]),
                           "selected_at_wall_s": float(best.at_wall_s[i]),
                           "selection_eval_success": float(best.best_success[i]),
                           "selected_on": best.metric,
                           "selection_eval_score": float(best.best_score[i]),
                           "last": summarize(ev_last[i])})
  with open(os.path.join(logdir, "final.json"), "w") as f:
    json.dump(final, f, indent=2)
  return final
