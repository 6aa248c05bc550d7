"""TrainConfig.select_on: which periodic evaluation's policy becomes policy_best/, the sidecar
that carries the choice over a resume, and the run folder's best seed under that rule."""

import json
import os

import pytest

from mjx_capture import policy as policy_lib
from mjx_capture.config import SELECTION_METRICS, ConfigError, TrainConfig
from mjx_capture.training.selection import Selection

# A run's periodic evaluations: the second captures most often but pushes the target hard in
# many of its captures; the third captures a little less often, nearly always cleanly.
EVALS = [
    (100, {"success_rate": 0.50, "clean_success_rate": 0.40}),
    (200, {"success_rate": 0.95, "clean_success_rate": 0.70}),
    (300, {"success_rate": 0.90, "clean_success_rate": 0.88}),
    (400, {"success_rate": 0.95, "clean_success_rate": 0.60}),
]


def _run(metric):
  sel = Selection(metric, seeds=1)
  exported = [steps for steps, s in EVALS if sel.offer(0, s, steps, wall_s=steps / 10)]
  return sel, exported


def test_success_picks_the_last_of_the_highest_success():
  sel, exported = _run("success_rate")
  assert exported == [100, 200, 400]  # a tie goes to the later evaluation
  assert (sel.at_env_steps, sel.best_score, sel.best_success, sel.at_wall_s) == ([400], [0.95], [0.95], [40.0])


def test_clean_success_picks_the_cleanest_capturer():
  sel, exported = _run("clean_success_rate")
  assert exported == [100, 200, 300]
  assert (sel.at_env_steps, sel.best_score, sel.best_success) == ([300], [0.88], [0.90])


def test_seeds_are_selected_apart():
  sel = Selection("success_rate", seeds=2)
  assert sel.offer(0, {"success_rate": 0.5}, 100, 1.0) and sel.offer(1, {"success_rate": 0.2}, 100, 1.0)
  assert not sel.offer(0, {"success_rate": 0.4}, 200, 2.0) and sel.offer(1, {"success_rate": 0.3}, 200, 2.0)
  assert sel.at_env_steps == [100, 200] and sel.best_score == [0.5, 0.3]


@pytest.mark.parametrize("seeds", [1, 3])
def test_the_sidecar_round_trips(tmp_path, seeds):
  sel = Selection("clean_success_rate", seeds)
  for i in range(seeds):
    sel.offer(i, {"success_rate": 0.9 - i / 10, "clean_success_rate": 0.8 - i / 10}, 1000 * (i + 1), 5.0 + i)
  sel.wall_s = 123.5
  path = str(tmp_path / "best.json")
  sel.save(path)
  with open(path) as f:
    raw = json.load(f)
  assert isinstance(raw["best_score"], list) == (seeds > 1)  # one seed's sidecar holds scalars
  back = Selection("clean_success_rate", seeds)
  back.load(path)
  assert back.to_json() == sel.to_json() and not os.path.exists(path + ".tmp")
  # After the restore, a later evaluation must beat the restored score, not -1.
  assert not back.offer(0, {"success_rate": 1.0, "clean_success_rate": 0.1}, 9999, 9.0)


def test_a_sidecar_from_before_select_on_restores_its_success_as_the_score():
  sel = Selection("success_rate", 1)
  sel.restore({"best_success": 0.75, "at_env_steps": 500, "at_wall_s": 12.0, "wall_s": 30.0})
  assert (sel.best_score, sel.best_success, sel.at_env_steps, sel.wall_s) == ([0.75], [0.75], [500], 30.0)
  assert not sel.offer(0, {"success_rate": 0.7}, 600, 13.0) and sel.offer(0, {"success_rate": 0.75}, 700, 14.0)


def test_an_unknown_metric_is_refused_in_one_line():
  with pytest.raises(ConfigError, match="select_on must be one of success_rate, clean_success_rate"):
    TrainConfig(select_on="reward")
  with pytest.raises(ValueError, match="select_on"):
    Selection("reward", 1)
  assert TrainConfig().select_on == SELECTION_METRICS[0] == "success_rate"  # the paper's rule by default


def _fake_seed(root, i, select_on, success, clean):
  d = os.path.join(root, f"seed{i}", "policy_best")
  os.makedirs(d)
  meta = {"eval": {"success_rate": success, "clean_success_rate": clean}, "train_config": {"select_on": select_on}}
  with open(os.path.join(d, "policy.json"), "w") as f:
    json.dump(meta, f)
  return d


@pytest.mark.parametrize("metric, winner", [("success_rate", 0), ("clean_success_rate", 1)])
def test_a_run_folder_stands_for_its_best_seed_under_its_own_rule(tmp_path, metric, winner):
  dirs = [_fake_seed(str(tmp_path), 0, metric, 0.97, 0.90), _fake_seed(str(tmp_path), 1, metric, 0.96, 0.95)]
  assert policy_lib.best_policy_dir(str(tmp_path)) == dirs[winner]


def test_the_flag_offers_the_metrics():
  from absl import flags

  from mjx_capture import cli

  fv = flags.FlagValues()
  cli.define_config_flags(fv)
  fv(["prog", "--select_on=clean_success_rate"])
  assert cli.config_overrides(fv)["train"]["select_on"] == "clean_success_rate"
  with pytest.raises(flags.IllegalFlagValueError):
    fv2 = flags.FlagValues()
    cli.define_config_flags(fv2)
    fv2(["prog", "--select_on=reward"])
