"""The registry of reward terms (paper Sec. III-C): names, ranges and meaning, no JAX.

One table, from which everything that lists the terms is derived: the per-step total
(`rewards.total`), the logged keys and episode means (env.py), the progress line, eval.py's table
and the bounds the success threshold is checked against (config.py). Each term is scaled by its
entry of `RewardConfig.term_scales` (1.0 each: the paper's plain sum in [-1, 3]).
"""

from __future__ import annotations

from typing import NamedTuple


class Term(NamedTuple):
  name: str
  low: float  # smallest value the unscaled term takes
  high: float  # largest value the unscaled term takes
  short: str  # three letters for the progress line
  meaning: str


TERMS: tuple[Term, ...] = (
    Term("distance", 0.0, 1.0, "dis", "1 - tanh(|target centre - capture point|), m"),
    Term("alignment", 0.0, 1.0, "ali", "1 - tanh(geodesic angle to the capture orientation), rad"),
    Term("surrounding", 0.0, 1.0, "sur", "1 if a key point of the target is inside the fingers' hull"),
    Term("contact", -1.0, 0.0, "con", "-1 on any gripper-target contact"),
)
NAMES: tuple[str, ...] = tuple(t.name for t in TERMS)


def bounds(scales: tuple[float, ...]) -> tuple[float, float]:
  """(lowest, highest) total reward with these per-term scales."""
  lo = sum(min(s * t.low, s * t.high) for s, t in zip(scales, TERMS))
  hi = sum(max(s * t.low, s * t.high) for s, t in zip(scales, TERMS))
  return lo, hi
