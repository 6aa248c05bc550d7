"""Shared fixtures: each jitted env function is compiled once per test session."""

import os

os.environ.setdefault("JAX_DEFAULT_MATMUL_PRECISION", "highest")  # parity tests need full fp32

import jax  # noqa: E402
import pytest  # noqa: E402

from mjx_capture.config import EnvConfig, RandomizationConfig  # noqa: E402
from mjx_capture.env import CaptureEnv  # noqa: E402

NOISE_FREE = RandomizationConfig(obs_target_pos_noise=0.0, obs_target_vel_noise=0.0, action_noise=0.0)


class Jitted:
  """An env with its reset/step jitted once."""

  def __init__(self, env):
    self.env = env
    self.reset = jax.jit(env.reset)
    self.step = jax.jit(env.step)


@pytest.fixture(scope="session")
def clean_env():
  """Tactile env with observation and action noise off, for exact comparisons."""
  return Jitted(CaptureEnv(EnvConfig(tactile=True, randomization=NOISE_FREE)))


@pytest.fixture(scope="session")
def default_env():
  """The default (paper) configuration, non-tactile."""
  return Jitted(CaptureEnv(EnvConfig()))
