"""docs/contact_kicks.py: the per-episode contact table of docs/science.md, on episodes whose
answer is known, and a folder that is not a finished cell refused in one line."""

import os

import pytest

from docs import contact_kicks


def test_only_touching_episodes_enter_the_quantiles_and_kicks_are_counted():
  success = [1, 1, 0, 0, 1, 1]
  peak = [0, 0, 50.0, 4.0e6, 20.0, 900.0]  # episodes 2-5 touch
  dv = [0, 0, 0.5, 754.0, 0.1, 12.0]
  s = contact_kicks.contact_summary(success, peak, dv)
  assert s["episodes"] == 6 and s["success"] == pytest.approx(4 / 6) and s["touched"] == 4
  assert s["success_among_touched"] == pytest.approx(0.5)  # episodes 4 and 5
  assert s["target_dv_quantiles"][0] == pytest.approx((0.5 + 12.0) / 2)  # median of 0.1, 0.5, 12, 754
  assert s["target_dv_quantiles"][-1] == 754.0 and s["peak_touch_quantiles"][-1] == 4.0e6
  assert s["kicks_over_m_s"] == {"1": 2, "10": 2, "100": 1}
  assert s["kicks_over_m_s_that_succeeded"] == {"1": 1, "10": 1, "100": 0}  # episode 5's 12 m/s
  assert s["target_dv_mean"] == pytest.approx((0.5 + 754.0 + 0.1 + 12.0) / 6)


def test_no_contact_at_all_has_no_quantiles():
  s = contact_kicks.contact_summary([1, 0], [0, 0], [0, 0])
  assert s["touched"] == 0 and s["success_among_touched"] is None and s["target_dv_quantiles"] == []


def test_a_folder_that_is_not_a_finished_cell_is_refused(tmp_path):
  with pytest.raises(SystemExit, match="no config.json"):
    contact_kicks.main([str(tmp_path), "--seeds", "0"])
  from test_science_table import _cell
  _cell(tmp_path / "c", 4, 2, [0.9, 0.9, 0.8, 0.8])
  (tmp_path / "c" / "final.json").write_text("[1, 2]")
  with pytest.raises(SystemExit, match="final.json is not bench/train_seeds.py's summary"):
    contact_kicks.main([str(tmp_path / "c"), "--seeds", "0"])


def test_a_seed_the_run_lacks_is_refused_before_any_replay(tmp_path):
  from test_science_table import _cell
  _cell(tmp_path / "c", 4, 2, [0.9, 0.9, 0.8, 0.8])
  with pytest.raises(SystemExit, match="--seeds 4: the run has seeds 0-3"):
    contact_kicks.main([str(tmp_path / "c"), "--seeds", "4"])
  with pytest.raises(SystemExit, match="seed 1 has no policy_final") as e:
    contact_kicks.main([str(tmp_path / "c"), "--seeds", "1"])
  assert str(e.value).startswith("contact_kicks.py: ")


def test_a_missing_out_folder_and_a_tampered_policy_are_refused_in_one_line(tmp_path):
  from test_science_table import _cell

  from mjx_capture.training.loop import seed_dir
  cell = tmp_path / "c"
  _cell(cell, 4, 2, [0.9, 0.9, 0.8, 0.8])
  pol = os.path.join(seed_dir(str(cell), 4, 1), "policy_final")
  os.makedirs(pol)
  with open(os.path.join(pol, "policy.json"), "w") as f:
    f.write("{not json")
  with open(os.path.join(pol, "actor.msgpack"), "wb") as f:
    f.write(b"\x00")
  with pytest.raises(SystemExit, match="--out=.*: its folder does not exist"):
    contact_kicks.main([str(cell), "--seeds", "1", "--out", str(tmp_path / "nowhere" / "k.jsonl")])
  with pytest.raises(SystemExit, match=r"^contact_kicks.py: .*seed 1: .*policy.json is not valid JSON"):
    contact_kicks.main([str(cell), "--seeds", "1"])
