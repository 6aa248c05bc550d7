"""A second agent for tests: a linear deterministic policy trained by regressing onto the
replayed actions scaled by their reward sign. It shares nothing with SAC but the interface, to show
that the trainer, the loop, the registry and export need no edit for a new learner."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import flax.struct
import jax
import jax.numpy as jnp

from mjx_capture.agents.base import Agent
from mjx_capture.agents.config import AgentConfig


@dataclasses.dataclass(frozen=True)
class ToyConfig(AgentConfig):
  """A linear policy (test only)."""

  name: ClassVar[str] = "toy"

  step_size: float = 0.1
  """Gradient step of the regression."""


@flax.struct.dataclass
class ToyState:
  weights: jax.Array
  updates: jax.Array


def make_agent(cfg: ToyConfig, obs_size: int, action_size: int) -> Agent:
  def act(w, obs):
    return jnp.tanh(obs @ w)

  def update(state, batch, key):
    def loss(w):
      target = jnp.sign(batch.reward)[:, None] * batch.action
      return jnp.mean((act(w, batch.obs) - target) ** 2)

    value, grad = jax.value_and_grad(loss)(state.weights)
    return ToyState(state.weights - cfg.step_size * grad, state.updates + 1), {"toy_loss": value}

  return Agent(
      init=lambda key: ToyState(0.01 * jax.random.normal(key, (obs_size, action_size)), jnp.zeros((), jnp.int32)),
      update=update,
      explore=lambda w, obs, key: jnp.clip(act(w, obs) + 0.3 * jax.random.normal(key, (obs.shape[0], action_size)),
                                           -1, 1),
      act=act,
      policy_params=lambda state: state.weights,
      policy_meta={"agent": "toy", "action_size": action_size},
  )


def inference(meta: dict):
  def init_params(key, obs_size: int):
    return jnp.zeros((obs_size, meta["action_size"]))

  return init_params, lambda w, obs: jnp.tanh(obs @ w)
