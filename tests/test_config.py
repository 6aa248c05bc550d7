import dataclasses
import json
import math
import re

import pytest

from mjx_capture import cli
from mjx_capture.config import (
  PRESETS,
  SCHEDULING_FIELDS,
  ConfigError,
  EnvConfig,
  RandomizationConfig,
  RewardConfig,
  RunConfig,
  TrainConfig,
  preset,
)
from mjx_capture.task import observation, reward_terms


def test_defaults_are_valid_and_roundtrip_json():
  cfg = EnvConfig(tactile=True)
  again = EnvConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
  assert again == cfg


@pytest.mark.parametrize("make, words", [
    (lambda: EnvConfig(obs_mode="quaternion"), "obs_mode must be one of paper, rot6d, got 'quaternion'"),
    (lambda: RewardConfig(key_point_lattice=0), "key_point_lattice"),
    (lambda: RandomizationConfig(target_lin_vel_max=-0.1), "target_lin_vel_max"),
    (lambda: RandomizationConfig(target_pos_half_range=(0.3, -0.2, 0.2)), "target_pos_half_range"),
    (lambda: RandomizationConfig(target_mass_range=(100.0, 10.0)), "low <= high"),
    (lambda: RandomizationConfig(target_mass_range=(0.0, 10.0)), "> 0"),
    (lambda: RandomizationConfig(gripper_max_angle=4.0), "gripper_max_angle"),
    (lambda: RandomizationConfig(action_noise=1.5), "action_noise"),
    (lambda: EnvConfig(timestep=0.0), "timestep"),
    (lambda: EnvConfig(condim=4), "condim"),
    (lambda: EnvConfig(episode_length=100), "success_steps"),
    (lambda: RewardConfig(capture_quat=(1.0, 1.0, 0.0, 0.0)), "unit quaternion"),
    (lambda: RewardConfig(contact_penetration=0.002), "contact_penetration must be finite and <= 0"),
    (lambda: RewardConfig(term_scales=(1.0, 1.0)), "term_scales must have 4 values"),
    (lambda: RewardConfig(success_threshold=3.5), "success_threshold must be in [-1, 3]"),
    # The bound follows the scales: distance and alignment at 2 make a total of 5 reachable.
    (lambda: RewardConfig(term_scales=(2.0, 2.0, 1.0, 1.0), success_threshold=5.5), "in [-1, 5]"),
])
def test_invalid_config_fails_at_construction(make, words):
  with pytest.raises(ConfigError, match=re.escape(words)):
    make()


def test_unknown_field_in_dict_is_named():
  d = EnvConfig().to_dict()
  d["randomization"]["target_speed"] = 1.0
  with pytest.raises(ConfigError, match="target_speed"):
    EnvConfig.from_dict(d)


def test_frozen():
  with pytest.raises(dataclasses.FrozenInstanceError):
    EnvConfig().tactile = True


def test_observation_layout_sizes_and_contiguity():
  assert observation.size("paper", False) == 39
  assert observation.size("paper", True) == 40
  assert observation.size("rot6d", False) == 48
  assert observation.size("rot6d", True) == 49
  for mode in ("paper", "rot6d"):
    lay = observation.layout(mode, True)
    assert lay[0].start == 0
    for a, b in zip(lay, lay[1:]):
      assert a.stop == b.start
    assert lay[-1].name == "touch"
  # The reference's documented index ranges (reference-notes.md).
  idx = {e.name: (e.start, e.stop) for e in observation.layout("paper", True)}
  assert idx["target_pos"] == (12, 15) and idx["closest_vec"] == (36, 39) and idx["touch"] == (39, 40)
  assert math.isclose(EnvConfig().control_dt, 1 / 240)


def test_reward_registry_bounds_and_the_success_threshold():
  assert reward_terms.NAMES == ("distance", "alignment", "surrounding", "contact")
  assert reward_terms.bounds((1.0, 1.0, 1.0, 1.0)) == (-1.0, 3.0)  # the paper's range
  assert reward_terms.bounds((0.5, 1.0, 2.0, 3.0)) == (-3.0, 3.5)
  assert reward_terms.bounds((-1.0, 1.0, 1.0, 1.0)) == (-2.0, 2.0)  # a negative scale flips a term
  RewardConfig(term_scales=(2.0, 2.0, 1.0, 1.0), success_threshold=4.5)


def test_every_config_field_is_a_documented_flag():
  """The command line is generated from the dataclasses: each field has a flag of its name whose
  help is the field's docstring, and a set flag lands in the field it names."""
  from absl import flags

  fv = flags.FlagValues()
  cli.define_config_flags(fv)
  for _, cls in cli.CONFIG_SECTIONS:
    docs = cli.field_docs(cls)
    for f in dataclasses.fields(cls):
      if dataclasses.is_dataclass(f.default):
        continue
      assert docs.get(f.name), f"{cls.__name__}.{f.name} has no docstring"
      assert f.name in fv and docs[f.name][:40] in fv[f.name].help, f.name
  assert "cpu: 32" in fv["num_envs"].help and "gpu: 256" in fv["num_envs"].help  # the presets' values
  fv(["prog", "--tactile=true", "--action_noise=0.2", "--term_scales=1,1,1,2", "--gamma=0.995",
      "--critic_hidden=64,64", "--seeds=2", "--obs_mode=rot6d"])
  over = cli.config_overrides(fv)
  cfg = preset("cpu", **over)
  assert cfg.env.tactile and cfg.env.obs_mode == "rot6d" and cfg.env.randomization.action_noise == 0.2
  assert cfg.env.reward.term_scales == (1.0, 1.0, 1.0, 2.0) and cfg.agent.gamma == 0.995
  assert cfg.agent.critic_hidden == (64, 64) and cfg.train.seeds == 2
  assert cfg.agent.batch_size == PRESETS["cpu"]["agent"]["batch_size"]  # unset flags keep the preset's


def test_preset_overrides_nest_and_name_unknown_fields():
  cfg = preset("gpu", env={"randomization": {"target_lin_vel_max": 0.1}}, train={"seeds": 3})
  assert cfg.env.randomization.target_lin_vel_max == 0.1 and cfg.env.randomization.action_noise == 0.1
  with pytest.raises(ConfigError, match="SACConfig has no field 'gammma'; its fields are .*gamma, n_step"):
    preset("gpu", agent={"gammma": 0.9})
  # a nested section names its own class and fields, so a typo there is found as fast
  with pytest.raises(ConfigError, match="RandomizationConfig has no field 'bias'; its fields .*obs_target_pos_bias"):
    preset("cpu", env={"randomization": {"bias": 0.02}})
  with pytest.raises(ConfigError, match="seeds .* runs on one device"):
    preset("gpu", train={"seeds": 2, "devices": 2, "num_envs": 256})


@pytest.mark.parametrize("name, changed, train_changed", [
    ("gpu_horizon", {"gamma": 0.995, "n_step": 3, "network_precision": "default"}, {}),
    ("gpu_nstep", {"n_step": 3, "network_precision": "default"}, {}),
    ("gpu_demo", {"gamma": 0.995, "n_step": 3, "network_precision": "default", "buffer_size": 10_000_000,
                  "warmup": "scripted", "warmup_noise": 0.5, "learning_starts": 256_000},
     {"total_steps": 10_000_000}),  # a run the replay holds whole
])
def test_gpu_variants_change_only_their_documented_learner_fields(name, changed, train_changed):
  # The task stays the task (issue 15): a variant of the `gpu` preset may change the learner and
  # its schedule only.
  base, cfg = preset("gpu"), preset(name)
  assert cfg.env == base.env
  assert {f.name: getattr(cfg.train, f.name) for f in dataclasses.fields(cfg.train)
          if getattr(cfg.train, f.name) != getattr(base.train, f.name)} == train_changed
  diff = {f.name: getattr(cfg.agent, f.name) for f in dataclasses.fields(cfg.agent)
          if getattr(cfg.agent, f.name) != getattr(base.agent, f.name)}
  assert diff == changed
  assert cfg.agent.buffer_size >= cfg.train.total_steps or name != "gpu_demo"


def test_gpu_demo_is_the_configuration_of_its_committed_run():
  # The preset is what session 28 ran as `gpu_horizon` plus flags (results/gpu_session28):
  # its learner and task are the run's, field by field (the run's schedule was its own).
  import os

  path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                      "results", "gpu_session28", "keep_both", "config.json")
  with open(path) as f:
    ran = RunConfig.from_dict(json.load(f)).to_dict()
  cfg = preset("gpu_demo", env={"tactile": True}).to_dict()  # the run was tactile (blind seeds in train)
  assert cfg["agent"] == ran["agent"] and cfg["env"] == ran["env"]


def test_a_resume_may_change_what_its_checkpoints_hold_but_not_what_it_learns():
  """A run kept with full checkpoints resumes from a stripped copy with its own flags, and a
  bufferless run may go on with full checkpoints (training/portable.py): checkpoint_buffer is no
  difference that forbids a resume; the env count still is."""
  from mjx_capture.training.loop import config_differences
  saved = preset("paper", env={"tactile": True}).to_dict()
  assert config_differences(saved, preset("paper", env={"tactile": True}, train={"checkpoint_buffer": False})) == []
  assert config_differences(saved, preset("paper", env={"tactile": True}, train={"num_envs": 256})) == [
      "train.num_envs: checkpoint 512 vs now 256"]


def test_scheduling_fields_name_train_fields_that_resume_and_pool_may_change():
  from docs.science_table import POOL_MAY_DIFFER
  from mjx_capture.training.loop import RESUMABLE_CHANGES
  fields = {f.name for f in dataclasses.fields(TrainConfig)}
  assert SCHEDULING_FIELDS == {"checkpoint_every", "keep_checkpoints", "time_limit_s", "devices", "update_unroll"}
  assert SCHEDULING_FIELDS <= fields and RESUMABLE_CHANGES <= fields and set(POOL_MAY_DIFFER) <= fields
  # beyond the schedule, a resume may change the budget, the evaluations and what its checkpoints
  # hold (training/portable.py); pooled programs
  # their share of the arms and whether checkpoints hold the buffer
  assert RESUMABLE_CHANGES - SCHEDULING_FIELDS == {"total_steps", "eval_every", "eval_episodes", "heldout_episodes",
                                                   "checkpoint_buffer"}
  assert set(POOL_MAY_DIFFER) - SCHEDULING_FIELDS == {"seeds", "blind_touch_seeds", "checkpoint_buffer"}
  assert len(POOL_MAY_DIFFER) == len(set(POOL_MAY_DIFFER))


def _choice_fields():
  from mjx_capture.agents.sac.config import SACConfig

  for cls in (RandomizationConfig, RewardConfig, EnvConfig, TrainConfig, SACConfig):
    for f in dataclasses.fields(cls):
      if "choices" in f.metadata:
        yield cls, f


@pytest.mark.parametrize("cls, field", [pytest.param(c, f, id=f"{c.__name__}.{f.name}") for c, f in _choice_fields()])
def test_every_choice_field_refuses_a_value_outside_its_choices(cls, field):
  """The metadata that makes a flag an enum (cli.py) is also what a config built in code is
  checked against (validation.check_choices): every listed value passes, any other fails, named."""
  for value in field.metadata["choices"]:
    assert getattr(cls(**{field.name: value}), field.name) == value
  shown = ", ".join(c if c else "''" for c in field.metadata["choices"])
  with pytest.raises(ConfigError, match=re.escape(f"{field.name} must be one of {shown}, got 'bogus'")):
    cls(**{field.name: "bogus"})


def test_choice_fields_are_all_found():
  # The six choice fields of today's configs: a new one is tested above without a new test, and
  # named here so that a field whose metadata lost its choices is noticed.
  names = sorted(f.name for _, f in _choice_fields())
  assert names == ["distance_from", "network_precision", "obs_mode", "select_on", "update_order", "warmup"]


def test_a_run_seeing_raw_touch_is_told_so_and_no_other():
  """RunConfig.notes: the `paper` preset's tactile run feeds the networks the raw force (session
  45's diverging critic); normalised, without touch, or with every seed blind, nothing is said."""
  (note,) = preset("paper", env={"tactile": True}).notes()
  assert "--obs_norm=true" in note and "\n" not in note
  assert preset("paper", env={"tactile": False}).notes() == ()
  assert preset("paper", env={"tactile": True}, agent={"obs_norm": True}).notes() == ()
  assert preset("paper", env={"tactile": True}, train={"seeds": 2, "blind_touch_seeds": 2}).notes() == ()
  assert len(preset("paper", env={"tactile": True}, train={"seeds": 2, "blind_touch_seeds": 1}).notes()) == 1
  assert all(preset(name, env={"tactile": True}).notes() == () for name in PRESETS if name != "paper")
