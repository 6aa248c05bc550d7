"""bench/peer_compare.py reads both trainers' files and times them to the same success rate."""

import csv
import json

import pytest

from bench import peer_compare


def _write_csv(path, rows):
  with open(path, "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)


@pytest.fixture()
def runs(tmp_path):
  ours, brax = tmp_path / "ours", tmp_path / "brax"
  (ours / "policy_final").mkdir(parents=True)
  brax.mkdir()
  _write_csv(ours / "eval.csv", [{"env_steps": 100, "wall_s": 10.0, "success_rate": 0.2},
                                 {"env_steps": 200, "wall_s": 20.0, "success_rate": 0.85},
                                 {"env_steps": 300, "wall_s": 30.0, "success_rate": 0.95}])
  # The first chunk (compile) is left out of the steady-state median.
  _write_csv(ours / "train.csv", [{"env_steps": s, "wall_s": w, "steps_per_s": v}
                                  for s, w, v in ((100, 9.0, 1.0), (200, 19.0, 400.0),
                                                  (300, 29.0, 600.0), (300, 30.0, 500.0))])
  (ours / "config.json").write_text(json.dumps({"train": {"num_envs": 8}}))
  (ours / "policy_final" / "policy.json").write_text(json.dumps({"eval": {"success_rate": 0.95,
                                                                          "episodes": 64}}))
  curve = [{"env_steps": 150, "wall_s": 40.0, "success_rate": 0.5},
           {"env_steps": 300, "wall_s": 80.0, "success_rate": 0.82}]
  (brax / "result.json").write_text(json.dumps({
      "curve": curve, "wall_s": 90.0, "env_steps": 300, "train_steps_per_s_median": 250.0, "num_envs": 8,
      "eval": {"success_rate": 0.82, "episodes": 64}, "device": "cpu"}))
  return str(ours), str(brax)


def test_compare_times_both_to_the_same_success(runs):
  ours, brax = peer_compare.load_ours(runs[0]), peer_compare.load_brax(runs[1])
  assert ours["num_envs"] == 8 and ours["train_sps"] == 500.0
  rows = {m: (a, b, r) for m, a, b, r in peer_compare.compare(ours, brax, [0.5, 0.8, 0.9])}
  assert rows["wall_s_to_success_0.5"] == (20.0, 40.0, 2.0)
  assert rows["wall_s_to_success_0.8"] == (20.0, 80.0, 4.0)
  assert rows["wall_s_to_success_0.9"] == (30.0, None, None)  # brax never gets there,
  assert rows["min_speedup_to_success_0.9"] == (30.0, 90.0, 3.0)  # so its whole run bounds it
  assert "max_speedup_to_success_0.9" not in rows and "min_speedup_to_success_0.5" not in rows
  assert rows["train_steps_per_s"] == (500.0, 250.0, 2.0)
  a, b, r = rows["end_to_end_steps_per_s"]
  assert (a, b) == (10.0, 300 / 90.0) and r == pytest.approx(3.0)
  assert rows["final_success"][:2] == (0.95, 0.82) and rows["best_success"][:2] == (0.95, 0.82)
  assert peer_compare.first_reach(brax["curve"], 0.99) is None


def test_a_rate_only_brax_reaches_bounds_the_speed_up_from_above(runs):
  ours, brax = peer_compare.load_ours(runs[0]), peer_compare.load_brax(runs[1])
  ours["curve"] = [p for p in ours["curve"] if p["success_rate"] < 0.5]  # ours never gets to 0.5
  rows = {m: (a, b, r) for m, a, b, r in peer_compare.compare(ours, brax, [0.5])}
  assert rows["wall_s_to_success_0.5"] == (None, 40.0, None)
  assert rows["max_speedup_to_success_0.5"] == (30.0, 40.0, pytest.approx(4 / 3))


def test_rows_name_the_card_that_made_them(tmp_path):
  from bench import common

  path = str(tmp_path / "results.csv")
  common.append_rows([("peer_gpu/ours", 256, "train_steps_per_s", 30318.8)], path,
                     device="NVIDIA H100 80GB HBM3")
  with open(path, newline="") as f:
    (row,) = list(csv.DictReader(f))
  assert row["device"] == "NVIDIA H100 80GB HBM3" and row["value"] == "30318.8"


def test_a_missing_run_folder_is_refused_in_one_line(tmp_path):
  """A folder without the files (a run that never started, a typo) is a one-line refusal."""
  r = _peer_compare(f"--brax={tmp_path / 'no_brax'}", f"--ours={tmp_path / 'no_ours'}")
  err = [ln for ln in r.stderr.splitlines() if ln.strip() and "warp" not in ln]
  assert r.returncode == 1 and len(err) == 1 and "Traceback" not in r.stderr, r.stderr
  assert err[0].startswith("peer_compare.py: cannot read the runs") and "no_ours" in err[0]


def _peer_compare(*args):
  import os
  import subprocess
  import sys
  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  return subprocess.run([sys.executable, os.path.join(root, "bench", "peer_compare.py"), *args],
                        capture_output=True, text=True, timeout=300, cwd=root)


def _edit_result(brax, **changes):
  path = f"{brax}/result.json"
  with open(path) as f:
    r = json.load(f)
  r.update(changes)
  for k in [k for k, v in changes.items() if v is None]:
    del r[k]
  with open(path, "w") as f:
    json.dump(r, f)


@pytest.mark.parametrize("recorded", ["num_envs", "command", "neither"])
def test_each_trainers_rows_carry_its_own_env_count(runs, tmp_path, recorded):
  """Brax at Playground's settings ran 128 envs against our 256: its rows say 128, whether its
  result.json records the count (brax_peer.py since session 34) or only its command line, and
  stay blank where neither says; rates at other env counts get no speed-up row."""
  ours, brax = runs
  command = "python bench/brax_peer.py --total_steps=300 --num_envs=128 --batch_size=512"
  _edit_result(brax, **{"num_envs": {"num_envs": 128, "command": None, "neither": None}[recorded],
                        "command": {"num_envs": None, "command": command, "neither": None}[recorded]})
  out = str(tmp_path / "rows.csv")
  p = _peer_compare(f"--brax={brax}", f"--ours={ours}", f"--out={out}")
  assert p.returncode == 0, p.stderr
  with open(out, newline="") as f:
    rows = list(csv.DictReader(f))
  envs = {(row["benchmark"].split("/")[-1], row["num_envs"]) for row in rows}
  brax_envs = "" if recorded == "neither" else "128"
  assert envs == {("ours", "8"), ("brax", brax_envs), ("speedup", "8")}
  assert {row["device"] for row in rows} == {"cpu"}
  speedups = {row["metric"] for row in rows if row["benchmark"].endswith("/speedup")}
  assert "wall_s_to_success_0.5" in speedups and not speedups & {"train_steps_per_s", "end_to_end_steps_per_s"}


def test_brax_steady_rate_leaves_its_compile_epoch_out_as_ours_does(runs):
  _edit_result(runs[1], train_steps_per_s_steady=300.0)
  assert peer_compare.load_brax(runs[1])["train_sps"] == 300.0  # not the median of all epochs (250)


@pytest.mark.parametrize("bad", ["128", -4, True])
def test_a_damaged_env_count_is_refused_in_one_line(runs, bad):
  _edit_result(runs[1], num_envs=bad)
  p = _peer_compare(f"--brax={runs[1]}", f"--ours={runs[0]}")
  err = [ln for ln in p.stderr.splitlines() if ln.strip() and "warp" not in ln]
  assert p.returncode == 1 and len(err) == 1 and "Traceback" not in p.stderr, p.stderr
  assert "num_envs is" in err[0] and "not a positive integer" in err[0]
