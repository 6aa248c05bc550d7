"""Nothing lost, whatever happens to a run: one owner per run folder, runs that cannot fit are
refused before allocating, failed checkpoint and export writes leave the last good state
loadable, and logs cut by a kill are repaired on resume."""

import csv
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from test_training import TINY_FLAGS, tiny_config

from mjx_capture import policy as policy_lib
from mjx_capture.training import checkpoint, loop
from mjx_capture.training.logging import CsvLog

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# test_training's tiny run, its length chosen per test.
TINY = [f for f in TINY_FLAGS if not f.startswith("--total_steps=")]
tiny = tiny_config


def train_cli(*args, **kw):
  return subprocess.run([sys.executable, os.path.join(ROOT, "train.py"), *args], capture_output=True, text=True,
                        timeout=600, cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT), **kw)


def test_a_run_that_cannot_fit_is_refused_with_the_numbers(tmp_path):
  t0 = time.time()
  # n_step 1: the preset's 3-step returns would first refuse learning_starts < 3 x num_envs.
  r = train_cli("--preset=cpu", "--num_envs=40000000", "--buffer_size=40000000", "--n_step=1",
                f"--logdir={tmp_path / 'huge'}", "--progress=false")
  assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
  assert "needs about" in r.stderr and "GiB" in r.stderr and "lower --num_envs" in r.stderr
  assert not os.path.exists(tmp_path / "huge" / "checkpoints")
  assert time.time() - t0 < 120  # refused from shapes alone: nothing was allocated or compiled


@pytest.mark.slow
def test_second_process_is_refused_and_a_killed_owner_frees_the_folder(tmp_path):
  d = str(tmp_path / "run")
  first = subprocess.Popen([sys.executable, os.path.join(ROOT, "train.py"), *TINY, "--total_steps=1000000",
                            f"--logdir={d}"], cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT),
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
  try:
    deadline = time.time() + 300
    while time.time() < deadline and checkpoint.latest_step(os.path.join(d, "checkpoints")) is None:
      time.sleep(0.5)
    assert checkpoint.latest_step(os.path.join(d, "checkpoints")) is not None, "no checkpoint in time"
    for extra in ((), ("--resume",)):
      r = train_cli(*TINY, "--total_steps=1000000", f"--logdir={d}", *extra)
      assert r.returncode == 2 and f"in use by another run (process {first.pid})" in r.stderr, r.stderr
      assert len(r.stderr.strip().splitlines()) == 1
    # Evaluating the run's exported policy while it trains only reads: allowed.
    deadline = time.time() + 300
    while time.time() < deadline and not os.path.exists(os.path.join(d, "policy_best", "policy.json")):
      time.sleep(0.5)
    policy_lib.load_policy(os.path.join(d, "policy_best"))
  finally:
    first.send_signal(signal.SIGKILL)
    first.wait()
  step = checkpoint.latest_step(os.path.join(d, "checkpoints"))
  r = train_cli(*TINY, f"--total_steps={step + 100}", f"--logdir={d}", "--resume")
  assert r.returncode == 0, r.stderr
  with open(os.path.join(d, "train.csv")) as f:
    steps = [int(row["env_steps"]) for row in csv.DictReader(f)]
  assert steps == sorted(set(steps)) and steps[-1] == step + 100


def test_a_failed_checkpoint_write_keeps_the_last_one(tmp_path, monkeypatch):
  d = str(tmp_path / "run")
  loop.train(tiny(), d, progress=False, max_chunks=1)
  assert checkpoint.latest_step(os.path.join(d, "checkpoints")) == 100

  # The disk fills up when the written checkpoint is being moved into place: its temporary
  # folder exists with the arrays in it.
  rename = os.rename

  def full_disk(src, dst, *a, **k):
    if "checkpoints" in str(src) and "tmp" in str(src):
      raise OSError(28, "No space left on device")
    return rename(src, dst, *a, **k)
  monkeypatch.setattr(os, "rename", full_disk)
  with pytest.raises(checkpoint.CheckpointError) as e:
    loop.train(tiny(), d, resume=True, progress=False)
  msg = str(e.value)
  assert "\n" not in msg and "No space left on device" in msg and "checkpoint (100) is intact" in msg
  monkeypatch.undo()
  assert checkpoint.latest_step(os.path.join(d, "checkpoints")) == 100
  [summary] = loop.train(tiny(), d, resume=True, progress=False)
  assert summary["episodes"] == 4 and checkpoint.latest_step(os.path.join(d, "checkpoints")) == 300
  with open(os.path.join(d, "train.csv")) as f:
    assert [int(r["env_steps"]) for r in csv.DictReader(f)] == [100, 200, 300]


def test_a_cause_buried_in_a_long_tensorstore_message_is_named():
  """CI's full disk came as a zarr open error: the OS cause mid-message, a long JSON spec after it."""
  spec = '{"driver":"zarr","metadata":{"compressor":{"id":"zstd","level":1},"shape":[32,32]}}' * 8
  long_path = "/tmp/pytest-of-root/pytest-7/popen-gw1/" + "d/" * 60
  buried = ValueError(f'RESOURCE_EXHAUSTED: Error opening "zarr" driver: Error writing "l00068/.zarray" in '
                      f'OCDBT database at local file "{long_path}": No space left on device [{spec}]')
  short = checkpoint._short_reason(buried)
  assert short.startswith("No space left on device: RESOURCE_EXHAUSTED") and len(short) < 350
  coded = ValueError(f'RESOURCE_EXHAUSTED: Error writing "{long_path}" [os_error_code=\'28\'] [{spec}]')
  assert checkpoint._short_reason(coded).startswith(os.strerror(28) + ": ")
  plain = ValueError("RESOURCE_EXHAUSTED: write failed: No space left on device")
  assert checkpoint._short_reason(plain) == str(plain)  # short and already named: unchanged
  unknown = ValueError("x" * 400)
  assert checkpoint._short_reason(unknown) == "x" * 120 + " ... " + "x" * 170


def test_a_failed_export_keeps_the_previous_policy(tmp_path, monkeypatch):
  d = str(tmp_path / "run")
  loop.train(tiny(), d, progress=False)
  before = policy_lib.load_policy(os.path.join(d, "policy_final"))

  target = os.path.join(d, "policy_final")
  replace = os.replace

  def fails_moving_in(src, dst):  # the new folder cannot be renamed into place
    if os.path.basename(src).startswith(".policy_final.new."):
      raise PermissionError(13, "Permission denied")
    return replace(src, dst)
  monkeypatch.setattr(os, "replace", fails_moving_in)
  with pytest.raises(policy_lib.CheckpointError, match="the policy there before .* is unchanged"):
    policy_lib.export_policy(target, before.params, before.obs_stats, before.env_cfg,
                             {"agent": "sac", "action_size": 6, "actor_hidden": [32, 32]}, True)
  monkeypatch.undo()
  after = policy_lib.load_policy(target)
  np.testing.assert_array_equal(np.asarray(before.obs_stats.mean), np.asarray(after.obs_stats.mean))
  assert not [n for n in os.listdir(d) if n.startswith(".policy_final.")]  # nothing half-written left
  assert oct(os.stat(target).st_mode & 0o777) == oct(0o777 & ~_umask())  # readable like any folder
  # A kill between the two renames leaves the previous policy aside: it still loads, and the
  # next export puts things right.
  os.replace(target, os.path.join(d, ".policy_final.old.killed"))
  assert policy_lib.load_policy(target).meta == before.meta
  policy_lib.export_policy(target, before.params, before.obs_stats, before.env_cfg,
                           {"agent": "sac", "action_size": 6, "actor_hidden": [32, 32]}, True)
  assert os.path.isdir(target) and not [n for n in os.listdir(d) if n.startswith(".policy_final.")]


def _umask():
  mask = os.umask(0)
  os.umask(mask)
  return mask


def test_a_row_cut_by_a_kill_is_dropped_on_resume(tmp_path):
  path = str(tmp_path / "train.csv")
  log = CsvLog(path)
  for s in (100, 200, 300):
    log.write({"env_steps": s, "loss": 0.5})
  with open(path, "a") as f:
    f.write("400,0.")  # the process died mid-row
  again = CsvLog(path)
  again.truncate_after(300)
  again.write({"env_steps": 400, "loss": 0.25})
  with open(path) as f:
    text = f.read()
  assert text.count("env_steps") == 1
  assert [int(r["env_steps"]) for r in csv.DictReader(text.splitlines())] == [100, 200, 300, 400]
  # A header cut short is no header: the log starts anew.
  with open(path, "w") as f:
    f.write("env_st")
  cut = CsvLog(path)
  cut.truncate_after(0)
  cut.write({"env_steps": 100, "loss": 1.0})
  with open(path) as f:
    assert f.read().splitlines() == ["env_steps,loss", "100,1.0"]


@pytest.mark.slow
def test_a_full_disk_ends_the_run_in_one_line_and_resume_continues(tmp_path):
  """A real filesystem too small for the run's checkpoints (tmpfs; needs root, skipped without).
  The tiny run's own programs (its length is not in them): a checkpoint of its 1000-transition
  replay is 0.3-0.5 MB, so 900 kB holds the first two (session 36: 100 and 200) and not a third."""
  mnt = tmp_path / "small"
  mnt.mkdir()
  if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=900k", "tmpfs", str(mnt)], capture_output=True).returncode:
    pytest.skip("cannot mount a small tmpfs here (needs root)")
  try:
    d = str(mnt / "run")
    flags = [*TINY, "--total_steps=600", f"--logdir={d}"]
    r = train_cli(*flags)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "No space left on device" in r.stderr, r.stderr
    kept = checkpoint.latest_step(os.path.join(d, "checkpoints"))
    assert kept is not None and f"checkpoint ({kept}) is intact" in r.stderr
    subprocess.run(["mount", "-o", "remount,size=16m", str(mnt)], check=True)
    r = train_cli(*flags, "--resume")
    assert r.returncode == 0, r.stderr
    assert checkpoint.latest_step(os.path.join(d, "checkpoints")) == 600
  finally:
    subprocess.run(["umount", str(mnt)], capture_output=True)


def test_a_checkpoint_of_an_earlier_state_format_is_refused_as_such(tmp_path, monkeypatch):
  """A checkpoint whose arrays no longer fit because the trainer state's layout changed (not the
  config) says so, instead of blaming the config."""
  import jax.numpy as jnp

  from mjx_capture.training import checkpoint

  d = str(tmp_path / "ckpt")
  old_state = {"q0": jnp.ones(3), "q1": jnp.ones(3)}  # two critics, as before the ensemble
  monkeypatch.setattr(checkpoint, "STATE_FORMAT", 1)
  checkpoint.save(d, 10, old_state, {})
  monkeypatch.undo()
  with pytest.raises(checkpoint.CheckpointError, match="earlier version of mjx-capture .*state format 1"):
    checkpoint.restore(d, {"q": jnp.ones((2, 3))})
  checkpoint.save(d, 20, {"q": jnp.zeros((2, 3))}, {})  # this version's format, another config
  with pytest.raises(checkpoint.CheckpointError, match="another config"):
    checkpoint.restore(d, {"q": jnp.ones((4, 3))}, step=20)


def test_a_checkpoint_rewritten_without_a_field_keeps_the_others_and_survives_a_failed_write(tmp_path, monkeypatch):
  """checkpoint.rewrite (training/portable.py's strip): the step is written again without the
  excluded field, the older checkpoints stay, nothing is left set aside; a write that fails puts
  the old checkpoint back as it was."""
  import flax.struct
  import jax.numpy as jnp

  from mjx_capture.training import checkpoint

  @flax.struct.dataclass
  class State:
    agent: jnp.ndarray
    buffer: jnp.ndarray

  d = str(tmp_path / "ckpt")
  for step in (10, 20, 30, 40):  # more than save's default of 3 kept
    checkpoint.save(d, step, State(jnp.full(3, float(step)), jnp.ones(1000)), {"run": 1}, keep=10)
  template = State(jnp.zeros(3), jnp.zeros(1000))
  checkpoint.rewrite(d, 40, State(jnp.full(3, 40.0), jnp.ones(1000)), {"run": 1}, ("buffer",))
  assert sorted(os.listdir(d)) == ["10", "20", "30", "40"]
  state, meta = checkpoint.restore(d, template)
  assert meta["exclude"] == ["buffer"] and meta["config"] == {"run": 1}
  assert float(state.agent[0]) == 40.0 and float(state.buffer.sum()) == 0.0  # the template's
  assert checkpoint.restore(d, template, step=30)[1]["exclude"] == []

  def disk_full(*args, **kw):
    raise OSError("No space left on device")
  monkeypatch.setattr(checkpoint, "save", disk_full)
  with pytest.raises(OSError, match="No space left"):
    checkpoint.rewrite(d, 30, State(jnp.full(3, 30.0), jnp.ones(1000)), {"run": 1}, ("buffer",))
  monkeypatch.undo()
  assert sorted(os.listdir(d)) == ["10", "20", "30", "40"]
  state, meta = checkpoint.restore(d, template, step=30)
  assert meta["exclude"] == [] and float(state.buffer.sum()) == 1000.0  # the full one, put back
