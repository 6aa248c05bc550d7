"""The SAC learner as an `Agent` (agents/base.py): networks, losses and update bundled."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_capture.agents.base import Agent
from mjx_capture.agents.sac import losses, networks
from mjx_capture.agents.sac.config import NETWORK_PRECISIONS, SACConfig


def make_agent(cfg: SACConfig, obs_size: int, action_size: int) -> Agent:
  nets = losses.Networks(cfg, obs_size, action_size)
  deterministic = losses.make_policy(nets, deterministic=True, cfg=cfg)
  return Agent(
      init=lambda key: losses.init(cfg, nets, key),
      update=losses.make_update(cfg, nets),
      explore=losses.make_policy(nets, deterministic=False, cfg=cfg),
      act=lambda params, obs: deterministic(params, obs, None),
      # With actor_ema, evaluation and export use the average; exploration the current actor.
      policy_params=lambda state: state.actor_params if state.ema_actor_params is None else state.ema_actor_params,
      behaviour_params=lambda state: state.actor_params,
      loop_form=losses.make_packed(cfg, nets) if cfg.flat_optimizer else None,
      policy_meta={"agent": cfg.name, "action_size": action_size, "actor_hidden": list(cfg.actor_hidden),
                   "network_precision": cfg.network_precision},
      notes=losses.precision_notes(cfg.network_precision, jax.default_backend()),
  )


def inference(meta: dict):
  """(init_params(key, obs_size), act(params, obs)) of an exported SAC policy's actor, at the
  matrix precision it was trained with (policies from before the field: the process default)."""
  actor = networks.Actor(meta["action_size"], tuple(meta["actor_hidden"]))
  precision = str(meta.get("network_precision", ""))
  if precision not in NETWORK_PRECISIONS:
    raise ValueError(f"unknown network_precision {precision!r}")

  def init_params(key, obs_size: int):
    return actor.init(key, jnp.zeros((1, obs_size)))

  def act(params, obs):
    with losses.precision_context(precision):
      mean, _ = actor.apply(params, obs)
    return networks.deterministic_action(mean)

  return init_params, act
