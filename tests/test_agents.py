"""The agent boundary: a config names its agent, config.json carries the name, and a second
registered agent trains through the same trainer and loop, exports and reloads, with no edit
outside its own module (tests/toy_agent.py) and one registry line."""

import json
import os

import numpy as np
import pytest

from mjx_capture import agents, cli
from mjx_capture import policy as policy_lib
from mjx_capture.agents.config import AgentConfig
from mjx_capture.agents.sac.config import SACConfig
from mjx_capture.config import ConfigError, RunConfig, preset


@pytest.fixture
def toy_registered(monkeypatch):
  monkeypatch.setitem(agents.REGISTRY, "toy", ("toy_agent:ToyConfig", "toy_agent"))


def test_agent_section_names_its_agent_and_reads_the_legacy_sac_section():
  cfg = preset("cpu", agent={"gamma": 0.995})
  assert isinstance(cfg.agent, SACConfig) and isinstance(cfg.agent, AgentConfig)
  d = json.loads(json.dumps(cfg.to_dict()))
  assert list(d) == ["env", "agent", "train"] and d["agent"]["name"] == "sac"
  assert RunConfig.from_dict(d) == cfg
  legacy = dict(d)
  legacy["sac"] = {k: v for k, v in legacy.pop("agent").items() if k != "name"}  # a session-6 config.json
  assert RunConfig.from_dict(legacy) == cfg
  with pytest.raises(ConfigError, match="both an `agent` and a legacy `sac`"):
    RunConfig.from_dict({**legacy, "agent": d["agent"]})
  with pytest.raises(ConfigError, match="unknown agent 'td9'"):
    preset("cpu", agent={"name": "td9"})
  with pytest.raises(ConfigError, match="unknown config section.*sac"):
    preset("cpu", sac={"gamma": 0.9})
  with pytest.raises(ConfigError, match="must be an agent's config"):
    RunConfig(agent={"gamma": 0.9})


def test_shared_fields_are_one_flag_and_agent_flag_selects(toy_registered):
  from absl import flags

  fv = flags.FlagValues()
  sections = [c for p, c in cli.CONFIG_SECTIONS if p == ("agent",)]
  assert sections == [SACConfig]  # CONFIG_SECTIONS was built at import, before the toy registered
  cli.define_config_flags(fv)
  assert "agent" in fv and "batch_size" in fv and "minibatch" not in fv
  assert "Minibatch size" in fv["batch_size"].help  # AgentConfig's docstring reaches SAC's flag
  fv(["prog", "--agent=sac", "--batch_size=64"])
  over = cli.config_overrides(fv)
  assert over["agent"] == {"name": "sac", "batch_size": 64}


@pytest.mark.slow
def test_second_agent_trains_exports_and_reloads_through_the_same_loop(tmp_path, toy_registered):
  from mjx_capture.training import loop

  cfg = preset("cpu", agent={"name": "toy", "learning_starts": 100, "batch_size": 32, "buffer_size": 1000,
                             "step_size": 0.5},
               train={"num_envs": 4, "iters_per_chunk": 25, "total_steps": 300, "eval_episodes": 4,
                      "eval_every": 200, "checkpoint_every": 100})
  assert type(cfg.agent).__name__ == "ToyConfig" and cfg.agent.step_size == 0.5
  assert cfg.agent.obs_norm  # the cpu preset's shared field carries over to another agent
  logdir = str(tmp_path / "run")
  loop.train(cfg, logdir)
  saved = json.load(open(os.path.join(logdir, "config.json")))
  assert saved["agent"]["name"] == "toy" and RunConfig.from_dict(saved) == cfg
  rows = open(os.path.join(logdir, "train.csv")).read().splitlines()
  assert "toy_loss" in rows[0].split(",")
  pol = policy_lib.load_policy(policy_lib.best_policy_dir(logdir))
  obs = np.zeros((3, pol.meta["obs_size"]), np.float32)
  assert np.asarray(pol.act(obs)).shape == (3, 6)
  loop.train(cfg.__class__.from_dict({**saved, "train": {**saved["train"], "total_steps": 400}}), logdir,
             resume=True)  # the toy's state restores from its checkpoint
  from mjx_capture.training import checkpoint

  assert checkpoint.latest_step(os.path.join(logdir, "checkpoints")) == 400
