"""Issue 15's learner options against analytic answers: the cosine learning-rate decay and the
exponential moving average of the actor."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from mjx_capture import agents
from mjx_capture.agents.replay import Transition
from mjx_capture.agents.sac import losses
from mjx_capture.config import ConfigError, SACConfig, preset


def test_cosine_decay_moves_adam_by_the_analytic_learning_rate():
  """Under a constant gradient Adam's bias-corrected step is exactly lr_t (m_hat = g, v_hat = g^2),
  so the parameter after k steps is theta_0 - sum of the first k learning rates of the cosine:
  lr_t = lr (a + (1 - a) (1 + cos(pi min(t, N) / N)) / 2)."""
  cfg = SACConfig(actor_lr=0.01, critic_lr=0.02, alpha_lr=0.03, lr_decay_updates=20, lr_final_fraction=0.2)
  for opt, lr in zip(losses.make_optimizers(cfg), (0.01, 0.02, 0.03)):
    theta = jnp.zeros(3)
    state = opt.init(theta)
    steps = 30
    for _ in range(steps):
      step, state = opt.update(jnp.ones(3), state, theta)
      theta = optax.apply_updates(theta, step)
    a, n = 0.2, 20
    expect = -sum(lr * (a + (1 - a) * 0.5 * (1 + math.cos(math.pi * min(t, n) / n))) for t in range(steps))
    np.testing.assert_allclose(np.asarray(theta), expect, rtol=1e-4)
  # 0 = constant, as the paper
  opt = losses.make_optimizers(SACConfig(actor_lr=0.01))[0]
  theta, state = jnp.zeros(1), opt.init(jnp.zeros(1))
  for _ in range(5):
    step, state = opt.update(jnp.ones(1), state, theta)
    theta = optax.apply_updates(theta, step)
  np.testing.assert_allclose(np.asarray(theta), -0.05, rtol=1e-4)


def _random_batch(key, n=64, obs=5, act=6):
  k = jax.random.split(key, 4)
  return Transition(jax.random.normal(k[0], (n, obs)), jax.random.uniform(k[1], (n, act), minval=-1),
                    jax.random.normal(k[2], (n,)), jax.random.normal(k[3], (n, obs)), jnp.ones(n), jnp.ones(n))


def test_actor_ema_is_the_moving_average_of_the_actors_and_only_evaluation_uses_it():
  beta = 0.7
  cfg = SACConfig(actor_hidden=(16,), critic_hidden=(16,), batch_size=64, buffer_size=64, actor_ema=beta)
  agent = agents.make(cfg, 5, 6)
  state = agent.init(jax.random.PRNGKey(0))
  update = jax.jit(agent.update)
  expect = state.actor_params
  for i in range(6):
    state, _ = update(state, _random_batch(jax.random.PRNGKey(i)), jax.random.PRNGKey(100 + i))
    expect = jax.tree.map(lambda e, a: beta * e + (1 - beta) * a, expect, state.actor_params)
  for got, want in zip(jax.tree.leaves(state.ema_actor_params), jax.tree.leaves(expect)):
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-5, atol=1e-7)
  assert agent.policy_params(state) is state.ema_actor_params  # evaluated and exported
  assert agent.behaviour_params(state) is state.actor_params  # explores
  assert not np.allclose(jax.tree.leaves(state.ema_actor_params)[0], jax.tree.leaves(state.actor_params)[0])
  off = agents.make(SACConfig(actor_hidden=(16,), critic_hidden=(16,)), 5, 6)
  s0 = off.init(jax.random.PRNGKey(0))
  assert s0.ema_actor_params is None and off.policy_params(s0) is s0.actor_params


def test_lever_fields_are_validated_and_default_to_the_paper():
  cfg = preset("paper").agent
  assert cfg.actor_ema == 0.0 and cfg.lr_decay_updates == 0 and cfg.gamma == 0.99
  with pytest.raises(ConfigError, match="actor_ema"):
    SACConfig(actor_ema=1.0)
  with pytest.raises(ConfigError, match="lr_final_fraction"):
    SACConfig(lr_final_fraction=1.5)
  with pytest.raises(ConfigError, match="lr_decay_updates"):
    SACConfig(lr_decay_updates=-1)
