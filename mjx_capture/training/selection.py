"""Which periodic evaluation's policy a run exports as policy_best/, for each seed.

The rule is TrainConfig.select_on: the evaluation with the highest score on that summary key
wins; between equal scores the higher success rate, and a full tie goes to the later
evaluation (the policy that trained longer). The record travels over resumes in
checkpoints/best.json, beside the orbax items, which stay pure state; it also carries the run's
wall-clock at its last checkpoint, so a resumed run's clock goes on.
"""

from __future__ import annotations

import json
import os

from mjx_capture.config import SELECTION_METRICS
from mjx_capture.training.checkpoint import CheckpointError

# Per-seed lists of the sidecar: the winning score, that evaluation's success rate, and where it was.
PER_SEED = ("best_score", "best_success", "at_env_steps", "at_wall_s")
# The metric of sidecars written before TrainConfig.select_on existed.
LEGACY_METRIC = SELECTION_METRICS[0]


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
    score, success = float(summary[self.metric]), float(summary["success_rate"])
    if (score, success) < (self.best_score[seed], self.best_success[seed]):
      return False
    self.best_score[seed], self.best_success[seed] = score, success
    self.at_env_steps[seed], self.at_wall_s[seed] = int(env_steps), float(wall_s)
    return True

  def to_json(self) -> dict:
    """The sidecar: lists for several seeds, scalars for one (as written before select_on)."""
    pick = (lambda v: v) if self.seeds > 1 else (lambda v: v[0])
    return {**{k: pick(getattr(self, k)) for k in PER_SEED}, "metric": self.metric, "wall_s": self.wall_s}

  def save(self, path: str) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
      json.dump(self.to_json(), f)
    os.replace(tmp, path)

  def restore(self, saved: dict, where: str = "the selection sidecar") -> None:
    """Takes a sidecar's values, refusing one of another metric or seed count. One written
    before select_on existed has neither metric nor best_score: its run selected on success, so
    its best_success is the score."""
    if not isinstance(saved, dict):
      raise CheckpointError(f"{where} is not a JSON object")
    metric = saved.get("metric", LEGACY_METRIC)
    if metric != self.metric:
      raise CheckpointError(f"{where} selected on {metric}, this run on {self.metric} (select_on)")
    saved = {**saved, "best_score": saved.get("best_score", saved.get("best_success", -1.0))}
    values = {}
    for k in PER_SEED:
      v = saved[k] if k in saved else getattr(self, k)
      v = list(v) if isinstance(v, list) else [v]
      if len(v) != self.seeds or not all(isinstance(x, (int, float)) for x in v):
        raise CheckpointError(f"{where}: {k} is not {self.seeds} number(s) ({v!r:.80})")
      values[k] = [int(x) for x in v] if k == "at_env_steps" else [float(x) for x in v]
    for k, v in values.items():
      setattr(self, k, v)
    self.wall_s = float(saved.get("wall_s", 0.0))

  def load(self, path: str) -> None:
    """restore() from `path` where it exists (a run that never checkpointed has none)."""
    if not os.path.exists(path):
      return
    try:
      with open(path) as f:
        saved = json.load(f)
    except (OSError, ValueError) as e:
      raise CheckpointError(f"{path} is unreadable ({type(e).__name__}: {e}); "
                            "delete it to resume without the best policies' scores") from None
    self.restore(saved, path)
