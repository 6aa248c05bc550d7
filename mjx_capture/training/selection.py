"""Which periodic evaluation's policy a run exports as policy_best/, for each seed.

The rule is TrainConfig.select_on: the evaluation with the highest score on that summary key
wins, a tie going to the later evaluation (the policy that trained longer). The record travels
over resumes in checkpoints/best.json, beside the orbax items, which stay pure state; it also
carries the run's wall-clock at its last checkpoint, so a resumed run's clock goes on.
"""

from __future__ import annotations

import json
import os

from mjx_capture.config import SELECTION_METRICS

# Per-seed lists of the sidecar: the winning score, that evaluation's success rate, and where it was.
PER_SEED = ("best_score", "best_success", "at_env_steps", "at_wall_s")


class Selection:
  """The best evaluation so far of each of `seeds` seeds under `metric` (host-side bookkeeping
  of the Python loop; nothing traced reads it)."""

  def __init__(self, metric: str, seeds: int):
    if metric not in SELECTION_METRICS:
      raise ValueError(f"select_on must be one of {', '.join(SELECTION_METRICS)}, got {metric!r}")
    self.metric, self.seeds = metric, seeds
    self.best_score, self.best_success = [-1.0] * seeds, [-1.0] * seeds
    self.at_env_steps, self.at_wall_s = [0] * seeds, [0.0] * seeds
    self.wall_s = 0.0

  def offer(self, seed: int, summary: dict, env_steps: int, wall_s: float) -> bool:
    """Records `summary` (training/evaluation.py's) for `seed` if it is the best so far; True
    if so (then its policy is the one to export)."""
    score = float(summary[self.metric])
    if score < self.best_score[seed]:
      return False
    self.best_score[seed], self.best_success[seed] = score, float(summary["success_rate"])
    self.at_env_steps[seed], self.at_wall_s[seed] = int(env_steps), float(wall_s)
    return True

  def to_json(self) -> dict:
    """The sidecar: lists for several seeds, scalars for one (as written before select_on)."""
    pick = (lambda v: v) if self.seeds > 1 else (lambda v: v[0])
    return {**{k: pick(getattr(self, k)) for k in PER_SEED}, "wall_s": self.wall_s}

  def save(self, path: str) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
      json.dump(self.to_json(), f)
    os.replace(tmp, path)

  def restore(self, saved: dict) -> None:
    """Takes a sidecar's values. One written before select_on existed has no best_score: its
    run selected on success, so its best_success is the score (only right if this run selects
    on success too, which a resume's config check ensures)."""
    saved = dict(saved)
    saved.setdefault("best_score", saved.get("best_success", -1.0))
    for k in PER_SEED:
      if k in saved:
        v = saved[k]
        setattr(self, k, list(v) if isinstance(v, list) else [v])
    self.wall_s = float(saved.get("wall_s", 0.0))

  def load(self, path: str) -> None:
    if os.path.exists(path):
      with open(path) as f:
        self.restore(json.load(f))
