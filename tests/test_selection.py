"""TrainConfig.select_on: which periodic evaluation's policy becomes policy_best/, the sidecar
that carries the choice over a resume, and the run folder's best seed under that rule."""

import json
import os

import pytest

from mjx_capture import policy as policy_lib
from mjx_capture.config import SELECTION_METRICS, ConfigError, TrainConfig
from mjx_capture.training.checkpoint import CheckpointError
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


def test_equal_scores_go_to_the_higher_success_then_the_later_policy():
  sel = Selection("clean_success_rate", seeds=1)
  assert sel.offer(0, {"success_rate": 0.95, "clean_success_rate": 0.90}, 100, 1.0)
  assert not sel.offer(0, {"success_rate": 0.93, "clean_success_rate": 0.90}, 200, 2.0)  # as clean, fewer captures
  assert sel.offer(0, {"success_rate": 0.95, "clean_success_rate": 0.90}, 300, 3.0)  # a full tie: the later
  assert sel.at_env_steps == [300]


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
  two = Selection("success_rate", 2)  # a multi-seed sidecar of then: lists
  two.restore({"best_success": [0.5, 0.6], "at_env_steps": [100, 200], "at_wall_s": [1.0, 2.0], "wall_s": 9.0})
  assert (two.best_score, two.at_env_steps) == ([0.5, 0.6], [100, 200])
  with pytest.raises(CheckpointError, match="selected on success_rate, this run on clean_success_rate"):
    Selection("clean_success_rate", 1).restore({"best_success": 0.75, "at_env_steps": 5, "at_wall_s": 1.0})


@pytest.mark.parametrize("content, message", [
    ('{"best_score": [0.5], "best_success": [0.5], "at_env_steps": [1], "at_wall_s": [1.0]}', "is not 2 number"),
    ('{"best_score": [0.5, "x"], "best_success": [0.5, 0.5], "at_env_steps": [1, 1], "at_wall_s": [1, 1]}',
     "is not 2 number"),
    ('{"best_sc', "is unreadable"), ("[1, 2]", "is not a JSON object")])
def test_a_damaged_sidecar_is_refused_in_one_line(tmp_path, content, message):
  path = tmp_path / "best.json"
  path.write_text(content)
  with pytest.raises(CheckpointError, match=message):
    Selection("success_rate", 2).load(str(path))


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


@pytest.mark.slow
def test_the_training_loop_exports_the_evaluation_select_on_picks(tmp_path, monkeypatch):
  """A tiny run with three evaluations whose scores are scripted (the real summary with its two
  rates replaced): selecting on clean captures exports the first policy, where success would
  have taken the last; best.json and policy.json say so."""
  import dataclasses

  from test_training import tiny_config

  from mjx_capture.training import loop

  script = iter([(0.5, 0.4), (0.9, 0.3), (0.9, 0.35)])  # (success, clean) at 100, 200, 300 env steps
  real = loop.summarize

  def scripted(per_episode):
    success, clean = next(script)
    return {**real(per_episode), "success_rate": success, "clean_success_rate": clean}
  monkeypatch.setattr(loop, "summarize", scripted)
  cfg = tiny_config()
  cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, eval_every=100, select_on="clean_success_rate"))
  loop.train(cfg, str(tmp_path), progress=False)
  meta = policy_lib.load_policy(os.path.join(tmp_path, "policy_best")).meta
  assert meta["trained_env_steps"] == 100 and meta["eval"]["clean_success_rate"] == 0.4
  with open(os.path.join(tmp_path, "checkpoints", "best.json")) as f:
    saved = json.load(f)
  assert saved["metric"] == "clean_success_rate" and saved["at_env_steps"] == 100 and saved["best_score"] == 0.4
  assert policy_lib.load_policy(os.path.join(tmp_path, "policy_final")).meta["trained_env_steps"] == 300
