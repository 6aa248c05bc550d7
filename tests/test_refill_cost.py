"""bench/refill_cost.py's arithmetic and refusals (the strip it runs, bench/strip_run.py: tests/test_training.py)."""

import math
import os
import subprocess
import sys

from bench import refill_cost

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_paired_interval_is_students_over_the_seeds_differences():
  """Differences +0.1, 0, -0.1: mean 0, sd 0.1, and t(0.975, 2 dof) = 4.302653 (tables)."""
  mean, lo, hi = refill_cost.paired([0.9, 0.8, 0.7], [0.8, 0.8, 0.8])
  half = 4.302653 * 0.1 / math.sqrt(3)
  assert abs(mean) < 1e-12 and math.isclose(lo, -half, rel_tol=1e-6) and math.isclose(hi, half, rel_tol=1e-6)
  mean, lo, hi = refill_cost.paired([0.5, 0.6], [0.6, 0.7])  # the same cost on every seed: no spread
  assert math.isclose(mean, -0.1) and math.isclose(lo, -0.1) and math.isclose(hi, -0.1)


def test_a_split_at_or_past_the_end_is_refused_in_one_line():
  r = subprocess.run([sys.executable, os.path.join(ROOT, "bench", "refill_cost.py"), "--split_steps=500",
                      "--total_steps=500"], capture_output=True, text=True, cwd=ROOT)
  assert r.returncode == 1 and r.stderr.strip().splitlines() == [
      "refill_cost.py: --split_steps=500 must be below --total_steps=500"]
