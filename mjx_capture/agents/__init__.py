"""Learners and the pieces they share (replay, observation normalisation).

`REGISTRY` names every agent: its config class (an `agents.config.AgentConfig`, importable
without JAX) and the module with its `make_agent(cfg, obs_size, action_size)` and
`inference(meta)`. `make(cfg, ...)` builds the agent a config is for; `inference(meta)` rebuilds an
exported policy's deterministic action from its policy.json. Agents are imported on use:
importing this package loads no JAX. A new agent is one folder and one line here.
"""

from __future__ import annotations

import importlib

from mjx_capture.validation import ConfigError

# name -> (config class as "module:Class", module with make_agent and inference)
REGISTRY = {"sac": ("mjx_capture.agents.sac.config:SACConfig", "mjx_capture.agents.sac.agent")}
DEFAULT = "sac"


def _entry(name: str):
  if name not in REGISTRY:
    raise ConfigError(f"unknown agent {name!r}; known: {', '.join(REGISTRY)}")
  return REGISTRY[name]


def config_class(name: str):
  """The config dataclass of the agent registered as `name`."""
  module, cls = _entry(name)[0].split(":")
  return getattr(importlib.import_module(module), cls)


def _module(name: str):
  return importlib.import_module(_entry(name)[1])


def make(cfg, obs_size: int, action_size: int):
  return _module(cfg.name).make_agent(cfg, obs_size, action_size)


def inference(meta: dict):
  # Policies exported before agents were named are SAC's (the only agent then).
  return _module(meta.get("agent", "sac")).inference(meta)
