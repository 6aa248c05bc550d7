"""A run's newest checkpoint made portable: written again without what
TrainConfig.checkpoint_buffer=False leaves out (loop.PORTABLE_EXCLUDE: the replay and the envs'
state; 3.3 MiB per seed for the paper preset at 512 envs, where the replay alone is 360 MB).

A run kept with full checkpoints where it trains resumes exactly there, call after call on one
machine; a stripped copy of its newest checkpoint is what travels to the next machine, whose
resume refills the replay once (Trainer.refill) and then writes full checkpoints again. A bufferless
resume costs learning (bench/refill_cost.py), so it is paid once per move, not once per resume.
Run by bench/strip_run.py, the command that bench/pack_run.sh's STRIP=1 and bench/refill_cost.py
call.
"""

from __future__ import annotations

import json
import os

from mjx_capture.training import checkpoint


def strip_newest(logdir: str) -> tuple[int, bool]:
  """Rewrites `logdir`'s newest complete checkpoint without loop.PORTABLE_EXCLUDE. Returns (its
  step, whether it was rewritten: False for a checkpoint that already leaves the replay out, as
  a resume then refills it either way; an older one that kept the envs' state keeps it).
  config.json is kept: what a checkpoint holds may change on a resume (loop.RESUMABLE_CHANGES), so
  the next resume runs with the run's own flags. Meant for a copy of a run folder (bench/pack_run.sh
  STRIP=1 stages one), but safe in place (checkpoint.rewrite keeps the full checkpoint until the
  stripped one is complete)."""
  from mjx_capture.config import RunConfig
  from mjx_capture.task.env import CaptureEnv
  from mjx_capture.training.loop import PORTABLE_EXCLUDE, RunError
  from mjx_capture.training.trainer import Trainer

  ckpt = os.path.join(logdir, "checkpoints")
  step = checkpoint.latest_step(ckpt)
  if step is None:
    raise RunError(f"{logdir} holds no complete checkpoint")
  try:
    with open(os.path.join(logdir, "config.json")) as f:
      cfg = RunConfig.from_dict(json.load(f))
  except (OSError, ValueError, TypeError) as e:
    raise RunError(f"{logdir}/config.json cannot be read as a run config ({e})") from None
  # The template only gives restore its structure: its replay is zeros, never read.
  ts, meta = checkpoint.restore(ckpt, Trainer(cfg, CaptureEnv(cfg.env)).init(), step)
  if "buffer" in meta.get("exclude", ()):
    return step, False
  checkpoint.rewrite(ckpt, step, ts, meta["config"], PORTABLE_EXCLUDE)
  return step, True
