"""Small brax-style environments with known answers, for testing SAC (after rejax's probes)."""

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State


class _Cfg:
  def __init__(self, episode_length):
    self.episode_length = episode_length


class PointReach(Env):
  """A point in the plane moved by velocity actions; reward 1 - distance to the origin.
  Starts uniform in [-1, 1]^2; truncated after `episode_length` steps (never terminal)."""

  def __init__(self, episode_length: int = 50, speed: float = 0.1):
    self.cfg = _Cfg(episode_length)
    self.speed = speed

  @property
  def observation_size(self):
    return 2

  @property
  def action_size(self):
    return 2

  @property
  def backend(self):
    return "probe"

  def reset(self, rng):
    k, nxt = jax.random.split(rng)
    pos = jax.random.uniform(k, (2,), minval=-1.0, maxval=1.0)
    zero = jnp.zeros(())
    return State(pipeline_state=pos, obs=pos, reward=zero, done=zero,
                 metrics={"mean_total": zero},
                 info={"rng": nxt, "step": jnp.zeros((), jnp.int32), "truncation": zero,
                       "terminated": zero, "sums": {"total": zero}})

  def step(self, state, action):
    pos = jnp.clip(state.pipeline_state + self.speed * jnp.clip(action, -1, 1), -2.0, 2.0)
    reward = 1.0 - jnp.linalg.norm(pos)
    step = state.info["step"] + 1
    trunc = (step >= self.cfg.episode_length).astype(jnp.float32)
    sums = {"total": state.info["sums"]["total"] + reward}
    info = dict(state.info, step=step, truncation=trunc, sums=sums)
    return state.replace(pipeline_state=pos, obs=pos, reward=reward, done=trunc,
                         metrics={"mean_total": reward}, info=info)
