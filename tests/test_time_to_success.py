"""bench/time_to_success.py: its budgets are read or refused in one line, and the offset between
the launch and train.py's own clock is the launch's elapsed time less the first row's wall_s."""

import math
import os
import subprocess
import sys
import tempfile
import time

import pytest

from bench import time_to_success as tts

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_budgets_in_order_and_refused_in_one_line():
  assert tts.parse_budgets(["cold:120", "warm:60", "off:30.5"]) == [("cold", 120.0), ("warm", 60.0), ("off", 30.5)]
  for bad, says in ((["hot:60"], "cache:seconds"), (["cold:soon"], "cache:seconds"), (["cold:0"], "cache:seconds"),
                    (["cold:nan"], "cache:seconds"), (["warm:60", "cold:120"], "needs a cold one before it"),
                    (["cold:120", "warm:8"], "leaves nothing after --allowance_s=8")):
    with pytest.raises(SystemExit) as e:
      tts.parse_budgets(bad, allowance_s=8.0)
    assert says in str(e.value) and "\n" not in str(e.value)


def test_a_failing_train_run_is_one_line_naming_it(tmp_path):
  """train.py refusing its flags (here a preset that does not exist) comes back as this script's
  one line with the child's last line, not a traceback, and the temporary folders are gone."""
  before = set(os.listdir(tempfile.gettempdir()))
  done = subprocess.run([sys.executable, os.path.join(ROOT, "bench", "time_to_success.py"), "--preset=nosuch",
                         "--budgets=cold:30", f"--keep={tmp_path}"], capture_output=True, text=True, timeout=300)
  err = [ln for ln in done.stderr.splitlines() if ln.strip() and "warp" not in ln]
  assert done.returncode != 0 and "Traceback" not in done.stderr, done.stderr
  assert err[-1].startswith("time_to_success.py: train.py ended with rc") and "nosuch" in err[-1], err
  assert not [d for d in set(os.listdir(tempfile.gettempdir())) - before if d.startswith("time_to_success_")]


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
