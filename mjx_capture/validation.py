"""Checks shared by the config dataclasses: a bad value fails at once, naming its field."""

from __future__ import annotations

import dataclasses
import math
from typing import Any


class ConfigError(ValueError):
  """A configuration value is out of its valid range."""


def check(cond: bool, msg: str) -> None:
  if not cond:
    raise ConfigError(msg)


def check_range(name: str, lo_hi: tuple[float, float], lo_min: float | None = None) -> None:
  check(len(lo_hi) == 2, f"{name} must be a (low, high) pair, got {lo_hi!r}")
  lo, hi = lo_hi
  check(math.isfinite(lo) and math.isfinite(hi), f"{name} must be finite, got {lo_hi!r}")
  check(lo <= hi, f"{name} must have low <= high, got {lo_hi!r}")
  if lo_min is not None:
    check(lo >= lo_min, f"{name} must be >= {lo_min}, got {lo_hi!r}")


def check_nonneg(name: str, value: Any) -> None:
  values = value if isinstance(value, tuple) else (value,)
  for v in values:
    check(math.isfinite(v) and v >= 0, f"{name} must be finite and >= 0, got {value!r}")


def check_choices(config: Any) -> None:
  """Every field of a config dataclass whose metadata lists "choices" holds one of them.

  The metadata is the one list of a field's values: cli.py makes its flag an enum from it, and
  this check reads it for a config built in code. It covers a subclass's fields too, so a base
  class's __post_init__ that calls it checks its subclasses' choice fields as well.
  """
  for f in dataclasses.fields(config):
    choices = f.metadata.get("choices")
    if not choices:  # as cli.py reads it: no list, no enum
      continue
    value = getattr(config, f.name)
    shown = ", ".join("''" if c == "" else str(c) for c in choices)
    check(value in choices, f"{f.name} must be one of {shown}, got {value!r}")
