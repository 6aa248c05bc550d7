import dataclasses
import json
import math

import pytest

from mjx_capture.config import ConfigError, EnvConfig, RandomizationConfig, RewardConfig
from mjx_capture.task import observation


def test_defaults_are_valid_and_roundtrip_json():
  cfg = EnvConfig(tactile=True)
  again = EnvConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
  assert again == cfg


@pytest.mark.parametrize("make, words", [
    (lambda: EnvConfig(obs_mode="quaternion"), "unknown obs_mode 'quaternion'"),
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
])
def test_invalid_config_fails_at_construction(make, words):
  with pytest.raises(ConfigError, match=words.replace("(", r"\(").replace(")", r"\)")):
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
