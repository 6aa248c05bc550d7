"""The Python side of a training run: chunks, progress, logs, evaluation, checkpoints, export.

Everything numerical happens inside `Trainer.train_chunk` (one jit); this loop only decides when
to log, evaluate, checkpoint and export. A run folder holds:
  config.json        the resolved RunConfig
  train.csv          one row per chunk (env steps, steps/s, episode success, reward terms, losses)
  eval.csv           one row per evaluation (success rate with 95% CI, terms, contact rate)
  events.*           TensorBoard events of the same scalars (when tensorboard is installed)
  checkpoints/       orbax checkpoints of the full TrainerState (last N)
  policy_best/, policy_final/   exported policies for eval.py
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from typing import Optional

import jax
import numpy as np

from mjx_capture import checkpoint
from mjx_capture.config import RunConfig
from mjx_capture.env import CaptureEnv
from mjx_capture.evaluate import summarize
from mjx_capture.trainer import Trainer

EVAL_SEED_OFFSET = 1_000_003  # evaluation keys never overlap the training key stream


class RunError(RuntimeError):
  """A run cannot start or continue (reported as one line by train.py)."""


class CsvLog:
  def __init__(self, path: str):
    self.path = path
    self.fields: Optional[list] = None
    if os.path.exists(path):
      with open(path) as f:
        header = f.readline().strip()
      self.fields = header.split(",") if header else None

  def write(self, row: dict):
    new = self.fields is None
    if new:
      self.fields = list(row)
    with open(self.path, "a", newline="") as f:
      w = csv.DictWriter(f, fieldnames=self.fields, extrasaction="ignore")
      if new:
        w.writeheader()
      w.writerow(row)

  def truncate_after(self, env_steps: int):
    """On resume: drop rows logged after the checkpoint (they will be produced again)."""
    if not os.path.exists(self.path):
      return
    with open(self.path) as f:
      rows = list(csv.DictReader(f))
    keep = [r for r in rows if float(r["env_steps"]) <= env_steps]
    if len(keep) != len(rows) and self.fields:
      with open(self.path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=self.fields)
        w.writeheader()
        w.writerows(keep)


class TensorBoard:
  """Scalars to TensorBoard event files, through the tensorboard package alone (no TF)."""

  def __init__(self, logdir: str):
    try:
      from tensorboard.compat.proto import event_pb2, summary_pb2
      from tensorboard.summary.writer.event_file_writer import EventFileWriter
    except ImportError:
      self.writer = None
      return
    self._event, self._summary = event_pb2, summary_pb2
    self.writer = EventFileWriter(logdir)

  def write(self, prefix: str, step: int, row: dict):
    if self.writer is None:
      return
    values = [self._summary.Summary.Value(tag=f"{prefix}/{k}", simple_value=float(v))
              for k, v in row.items() if isinstance(v, (int, float)) and math.isfinite(v)]
    self.writer.add_event(self._event.Event(wall_time=time.time(), step=step,
                                            summary=self._summary.Summary(value=values)))
    self.writer.flush()


def _fmt_time(s: float) -> str:
  if not math.isfinite(s):
    return "?"
  s = int(s)
  return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class Progress:
  """One status line per chunk (rewritten in place on a terminal)."""

  def __init__(self, total: int, enabled: bool = True):
    self.total, self.enabled = total, enabled
    self.tty = sys.stdout.isatty()

  def show(self, steps: int, sps: float, row: dict, last_eval: Optional[float]):
    if not self.enabled:
      return
    frac = min(1.0, steps / self.total)
    bar = "#" * int(24 * frac) + "-" * (24 - int(24 * frac))
    eta = (self.total - steps) / sps if sps > 0 else math.inf
    succ = row.get("success", math.nan)
    succ = "-" if not math.isfinite(succ) else f"{succ:.2f}"
    ev = "" if last_eval is None else f" eval {last_eval:.2f}"
    terms = " ".join(f"{k[5:8]} {row[k]:+.2f}" for k in ("mean_distance", "mean_alignment",
                                                           "mean_surrounding", "mean_contact")
                     if k in row and math.isfinite(row[k]))
    line = (f"[{bar}] {steps:,}/{self.total:,} steps  {sps:,.0f} steps/s  "
            f"train success {succ}{ev}  {terms}  ETA {_fmt_time(eta)}")
    print(("\r" + line + "\033[K") if self.tty else line, end="" if self.tty else "\n", flush=True)

  def note(self, msg: str):
    if self.enabled:
      print(("\n" if self.tty else "") + msg, flush=True)


def _host(metrics: dict) -> dict:
  return {k: float(np.asarray(v)) for k, v in metrics.items()}


def _same_run(saved: dict, current: dict) -> list[str]:
  """Config differences that forbid resuming (the step budget and schedule may change)."""
  allowed = {"total_steps", "eval_every", "eval_episodes", "checkpoint_every", "keep_checkpoints",
             "time_limit_s", "devices"}  # a checkpoint restores on any device count
  diffs = []
  for section in ("env", "sac", "train"):
    a, b = saved.get(section, {}), current.get(section, {})
    for k in sorted(set(a) | set(b)):
      if section == "train" and k in allowed:
        continue
      if json.dumps(a.get(k), sort_keys=True) != json.dumps(b.get(k), sort_keys=True):
        diffs.append(f"{section}.{k}: checkpoint {a.get(k)!r} vs now {b.get(k)!r}")
  return diffs


def train(cfg: RunConfig, logdir: str, resume: bool = False, progress: bool = True,
          max_chunks: Optional[int] = None) -> dict:
  """Runs (or resumes) training into `logdir`; returns the final evaluation summary.
  `max_chunks` stops early after that many chunks in this call (used to test resumption)."""
  tc = cfg.train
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
      diffs = _same_run(json.load(f), cfg.to_dict())
    if diffs:
      raise RunError("--resume with a different configuration: " + "; ".join(diffs))
  with open(config_path, "w") as f:
    json.dump(cfg.to_dict(), f, indent=2, sort_keys=True)

  env = CaptureEnv(cfg.env)
  trainer = Trainer(cfg, env)
  prog = Progress(tc.total_steps, progress)
  prog.note(f"mjx-capture: tactile={cfg.env.tactile} obs={env.observation_size}-D  "
            f"num_envs={tc.num_envs}  device={jax.devices()[0].device_kind}"
            f"{f' x{tc.devices}' if tc.devices > 1 else ''}  "
            f"utd={trainer.effective_utd:.4g} ({trainer.updates_per_iter} update(s) every "
            f"{trainer.update_every} iteration(s))  logdir={logdir}")
  ts = trainer.init(jax.random.PRNGKey(tc.seed))
  exclude = () if tc.checkpoint_buffer else ("buffer",)
  best = -1.0
  if resume:
    ts, _ = checkpoint.restore(ckpt_dir, ts)
    best_path = os.path.join(ckpt_dir, "best.json")
    if os.path.exists(best_path):
      with open(best_path) as f:
        best = float(json.load(f).get("best_success", -1.0))
    prog.note(f"resumed from checkpoint at {int(ts.env_steps):,} env steps")
  start_steps = int(ts.env_steps)
  train_log = CsvLog(os.path.join(logdir, "train.csv"))
  eval_log = CsvLog(os.path.join(logdir, "eval.csv"))
  if resume:
    train_log.truncate_after(start_steps)
    eval_log.truncate_after(start_steps)
  tb = TensorBoard(logdir)
  eval_key = jax.random.PRNGKey(tc.seed + EVAL_SEED_OFFSET)

  def evaluate(ts, steps):
    nonlocal best
    t0 = time.perf_counter()
    per_ep = trainer.evaluate(ts.sac.actor_params, ts.obs_stats, eval_key, tc.eval_episodes)
    summary = summarize(jax.device_get(per_ep))
    now = time.perf_counter()
    row = {"env_steps": steps, "wall_s": now - t_start, "eval_s": now - t0,
           **{k: v for k, v in summary.items() if not isinstance(v, list)},
           "success_ci_low": summary["success_ci95"][0], "success_ci_high": summary["success_ci95"][1]}
    eval_log.write(row)
    tb.write("eval", steps, row)
    if summary["success_rate"] >= best:
      best = summary["success_rate"]
      _export(os.path.join(logdir, "policy_best"), ts, cfg, steps, summary)
    return summary

  def save(ts):
    checkpoint.save(ckpt_dir, int(ts.env_steps), ts, cfg.to_dict(), keep=tc.keep_checkpoints,
                    exclude=exclude)
    # best_success travels in a sidecar so the orbax items stay pure state.
    with open(os.path.join(ckpt_dir, "best.json"), "w") as f:
      json.dump({"best_success": best}, f)

  t_start = time.perf_counter()
  last_eval_at = start_steps if resume else -1
  last_ckpt_at = start_steps
  last_eval = None
  chunks = 0
  try:
    while int(ts.env_steps) < tc.total_steps:
      t0 = time.perf_counter()
      ts, m = trainer.train_chunk(ts)
      m = _host(m)  # blocks until the chunk is done
      dt = time.perf_counter() - t0
      steps = int(ts.env_steps)
      sps = tc.steps_per_chunk / dt
      row = {"env_steps": steps, "wall_s": time.perf_counter() - t_start, "chunk_s": dt,
             "steps_per_s": sps, **m}
      train_log.write(row)
      tb.write("train", steps, row)
      prog.show(steps, sps, m, last_eval)
      chunks += 1
      out_of_time = tc.time_limit_s > 0 and time.perf_counter() - t_start >= tc.time_limit_s
      done = steps >= tc.total_steps or out_of_time
      if tc.eval_every and (steps - max(last_eval_at, 0) >= tc.eval_every) and not done:
        last_eval = evaluate(ts, steps)["success_rate"]
        last_eval_at = steps
      if tc.checkpoint_every and steps - last_ckpt_at >= tc.checkpoint_every and not done:
        save(ts)
        last_ckpt_at = steps
      if max_chunks is not None and chunks >= max_chunks and not done:
        save(ts)
        prog.note(f"stopped after {chunks} chunk(s) at {steps:,} steps (checkpoint saved)")
        return {}
      if out_of_time:
        prog.note(f"time limit of {tc.time_limit_s:.0f} s reached at {steps:,} env steps")
        break
  except KeyboardInterrupt:
    save(ts)
    prog.note(f"interrupted: checkpoint saved at {int(ts.env_steps):,} env steps; "
              f"continue with --resume --logdir={logdir}")
    raise
  summary = evaluate(ts, int(ts.env_steps))
  _export(os.path.join(logdir, "policy_final"), ts, cfg, int(ts.env_steps), summary)
  save(ts)
  prog.note(f"done: {int(ts.env_steps):,} env steps in {_fmt_time(time.perf_counter() - t_start)}; "
            f"final eval success {summary['success_rate']:.3f} "
            f"(95% CI {summary['success_ci95'][0]:.3f}-{summary['success_ci95'][1]:.3f}, "
            f"{summary['episodes']} episodes); best {best:.3f}")
  return summary


def _export(directory, ts, cfg: RunConfig, steps: int, summary: dict):
  checkpoint.export_policy(
      directory, ts.sac.actor_params, ts.obs_stats, cfg.env, tuple(cfg.sac.actor_hidden),
      cfg.sac.obs_norm, extra={"trained_env_steps": steps, "eval": summary,
                               "train_config": cfg.to_dict()["train"]})
