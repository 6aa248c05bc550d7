"""Data-parallel training (mjx_capture/parallel.py) on 4 CPU devices, checked against the
one-device path: same seed and global batch -> same parameters; a 4-device checkpoint restores on
1 device. The work runs in a fresh process (tests/sharded_worker.py) because the device count is
fixed when JAX starts."""

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def result():
  env = dict(os.environ, PYTHONPATH=ROOT,
             XLA_FLAGS=(os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip())
  p = subprocess.run([sys.executable, os.path.join(ROOT, "tests", "sharded_worker.py")], env=env,
                     capture_output=True, text=True, timeout=1500, cwd=ROOT)
  lines = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
  assert p.returncode == 0 and lines, p.stdout[-3000:] + p.stderr[-3000:]
  return json.loads(lines[-1][len("RESULT "):])


def test_state_is_split_over_the_devices(result):
  assert result["env_shards"] == 4 and result["buffer_shards"] == 4
  assert result["buffer_local_rows"] == [256] * 4  # 1024 transitions, one replay group per device
  assert result["params_replicated"]


def test_four_devices_train_like_one(result):
  assert result["updates"] > 0
  assert result["init_diff"] == 0.0
  tol = 1e-4 * max(1.0, result["param_scale"])
  assert result["param_diff"] < tol, result
  assert result["obs_diff"] < 1e-4 and result["buffer_diff"] < 1e-4, result
  assert result["loss_diff"] < 1e-3, result
  # The comparison can fail: plain (1-group) replay from the same seed ends far apart.
  assert result["plain_vs_groups_diff"] > 100 * max(result["param_diff"], 1e-7), result
  assert result["trace_counts"] == [1, 1]


def test_four_device_checkpoint_restores_on_one(result):
  assert result["restore_diff"] == 0.0 and result["restored_shards"] == 1
  assert result["after_restore_diff"] < 1e-4 * max(1.0, result["param_scale"]), result
