"""bench/train_seeds.py's results.csv rows: computed from a run's final.json, they match the rows
committed for the GPU runs (written by hand before the script wrote them itself); its errors
are one line."""

import csv
import os
import subprocess
import sys

import pytest

from bench import train_seeds

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.parametrize("agent", ["tactile", "no_tactile"])
def test_result_rows_reproduce_the_committed_rows(agent):
  name = f"learning/gpu_preset/{agent}"
  rows = train_seeds.result_rows(os.path.join(ROOT, "results", "gpu", agent), name, 256)
  with open(os.path.join(ROOT, "bench", "results.csv"), newline="") as f:
    committed = {(r["benchmark"], r["metric"]): r["value"] for r in csv.DictReader(f)
                 if r["benchmark"].startswith(name + "_")}
  assert len(rows) == len(committed) == 3 * 6 + 3
  for bench, n, metric, value in rows:
    # append_rows keeps 6 significant digits; the first GPU study's rows were written out in full.
    assert n == 256 and float(committed[(bench, metric)]) == pytest.approx(value, rel=1e-5), (bench, metric)



def test_blind_arm_seeds_are_named_in_the_rows(tmp_path):
  """A run with TrainConfig.blind_touch_seeds (issue 16's blind arm in the tactile program): its
  last seeds' rows say `blind_`, and the per-seed rows are the ones the device call committed.
  (The device call kept no train.csv; a two-chunk one stands in for the throughput row.)"""
  import shutil
  name = "learning/gpu_preset/tactile/tf32_horizon_both"
  src = os.path.join(ROOT, "results", "gpu_session8", "horizon_both", "tf32_horizon_both")
  for f in ("final.json", "config.json", "eval.csv"):
    shutil.copy(os.path.join(src, f), tmp_path / f)
  (tmp_path / "train.csv").write_text("env_steps,chunk_s\n1000,2.0\n3000,1.0\n")
  rows = train_seeds.result_rows(str(tmp_path), name, 256)
  benches = sorted({b for b, *_ in rows})
  assert benches == sorted([f"{name}_seed{i}" for i in range(3)] + [f"{name}_blind_seed{i}" for i in range(3, 6)]
                           + [f"{name}_6seeds"])
  with open(os.path.join(ROOT, "bench", "results.csv"), newline="") as f:
    committed = {(r["benchmark"], r["metric"]): r["value"] for r in csv.DictReader(f)
                 if r["benchmark"].startswith(name + "_")}
  per_seed = [r for r in rows if not r[0].endswith("_6seeds") and "clean" not in r[2]]
  assert len(per_seed) == len([k for k in committed if not k[0].endswith("_6seeds")]) == 6 * 6
  # Clean-capture rows came later than this run's committed rows: they are final.json's values.
  import json
  with open(tmp_path / "final.json") as f:
    seeds = json.load(f)["seeds"]
  clean = {(b, m): v for b, _, m, v in rows if "clean" in m}
  assert len(clean) == 2 * 6
  for i, s in enumerate(seeds):
    bench = f"{name}_{'blind_' if i >= 3 else ''}seed{i}"
    assert clean[(bench, "best_clean_success_rate_2000ep_heldout")] == s["clean_success_rate"]
    assert clean[(bench, "last_clean_success_rate_2000ep_heldout")] == s["last"]["clean_success_rate"]
  for bench, n, metric, value in per_seed:
    assert n == 256 and float(committed[(bench, metric)]) == pytest.approx(value, rel=1e-5), (bench, metric)
  throughput = {m: v for b, _, m, v in rows if b.endswith("_6seeds")}
  # chunks of 6 x 1000 steps in 2 s and 6 x 2000 in 1 s: the median of 3000 and 12000 steps/s
  assert throughput["env_steps_per_s_all_seeds_median_chunk"] == pytest.approx(7500.0)


def test_env_set_builds_nested_env_overrides_that_the_preset_takes():
  from mjx_capture.config import preset

  env = train_seeds.nested_overrides(["randomization.obs_target_pos_bias=0.02", "episode_length=400",
                                      "randomization.observe_target_velocity=false"])
  assert env == {"randomization": {"obs_target_pos_bias": 0.02, "observe_target_velocity": False},
                 "episode_length": 400}
  cfg = preset("gpu_horizon", env={**env, "tactile": True})
  assert cfg.env.randomization.obs_target_pos_bias == 0.02 and not cfg.env.randomization.observe_target_velocity
  untouched = preset("gpu").env.randomization.obs_target_pos_noise
  assert cfg.env.episode_length == 400 and cfg.env.randomization.obs_target_pos_noise == untouched


def test_a_run_error_is_one_line_not_a_traceback(tmp_path):
  # loop.train's RunError (here --resume of a folder with no checkpoint) ends train_seeds.py as
  # it ends train.py: one line naming the problem, before any training.
  r = subprocess.run([sys.executable, os.path.join(ROOT, "bench", "train_seeds.py"), "--preset=cpu",
                      "--tactile=true", "--seeds=1", "--resume", f"--out={tmp_path / 'run'}"],
                     capture_output=True, text=True, timeout=300, cwd=ROOT, env={**os.environ, "PYTHONPATH": ROOT})
  assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
  last = r.stderr.strip().splitlines()[-1]
  assert last == f"train_seeds.py: --resume: no checkpoint in {tmp_path / 'run' / 'checkpoints'}", last


@pytest.mark.parametrize("tool", ["train_seeds.py", "update_rate.py", "train_throughput.py"])
@pytest.mark.parametrize("flag, message", [
    ('--agent_set=update_order="x"', "update_order must be one of sb3, brax, got 'x'"),
    ("--agent_set=batch_size=notjson",
     "'batch_size=notjson': the value after = must be JSON (a number, true/false, \"text\", [a, b])")])
def test_a_learner_option_the_config_refuses_is_one_line(tool, flag, message, tmp_path):
  # The bench tools' --agent_set reaches the config's own checks (validation.check_choices); a
  # refusal there, or a value that is not JSON, ends the tool in one line naming it.
  extra = ["--batch_sizes=16"] if tool == "update_rate.py" else []
  r = subprocess.run([sys.executable, os.path.join(ROOT, "bench", tool), flag, *extra, f"--out={tmp_path / 'x'}"],
                     capture_output=True, text=True, timeout=300, cwd=ROOT, env={**os.environ, "PYTHONPATH": ROOT})
  assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
  assert r.stderr.strip().splitlines()[-1] == f"{tool}: {message}"
  assert not (tmp_path / "x").exists()  # refused before any work
