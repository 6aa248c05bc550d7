"""bench/time_to_success.py: its budgets are read or refused in one line, and the offset between
the launch and train.py's own clock is the launch's elapsed time less the first row's wall_s."""

import math
import subprocess
import sys
import time

import pytest

from bench import time_to_success as tts


def test_budgets_in_order_and_refused_in_one_line():
  assert tts.parse_budgets(["cold:120", "warm:60", "off:30.5"]) == [("cold", 120.0), ("warm", 60.0), ("off", 30.5)]
  for bad, says in ((["hot:60"], "cache:seconds"), (["cold:soon"], "cache:seconds"), (["cold:0"], "cache:seconds"),
                    (["warm:60", "cold:120"], "needs a cold one before it")):
    with pytest.raises(SystemExit) as e:
      tts.parse_budgets(bad)
    assert says in str(e.value) and "\n" not in str(e.value)


def test_offset_is_launch_elapsed_less_the_rows_own_clock(tmp_path):
  csv_path = tmp_path / "train.csv"
  csv_path.write_text("seed,env_steps,wall_s,chunk_s\n0,12800,1.25,0.5\n")
  proc = subprocess.Popen([sys.executable, "-c", "pass"])
  t0 = time.perf_counter() - 4.0  # as if launched 4 s ago
  offset = tts.first_row_offset(str(csv_path), proc, t0, timeout_s=60)
  proc.wait()
  assert 4.0 - 1.25 <= offset < 4.0 - 1.25 + 0.5


def test_no_row_before_the_child_ends_is_nan(tmp_path):
  proc = subprocess.Popen([sys.executable, "-c", "pass"])
  proc.wait()
  assert math.isnan(tts.first_row_offset(str(tmp_path / "train.csv"), proc, time.perf_counter(), timeout_s=60))
