"""Learners and the pieces they share (replay, observation normalisation).

`make(cfg, obs_size, action_size)` builds the agent a config names (its class's `agent`);
`inference(meta)` rebuilds an exported policy's deterministic action from its policy.json.
Agents are imported on use: importing this package loads no JAX.
"""

from __future__ import annotations

import importlib

# Config name -> module with make_agent(cfg, obs_size, action_size) and inference(meta).
REGISTRY = {"sac": "mjx_capture.agents.sac.agent"}


def _module(name: str):
  if name not in REGISTRY:
    raise ValueError(f"unknown agent {name!r}; known: {', '.join(REGISTRY)}")
  return importlib.import_module(REGISTRY[name])


def make(cfg, obs_size: int, action_size: int):
  return _module(cfg.agent).make_agent(cfg, obs_size, action_size)


def inference(meta: dict):
  # Policies exported before agents were named are SAC's (the only agent then).
  return _module(meta.get("agent", "sac")).inference(meta)
