"""Shared fixtures: each jitted env function is compiled once per test session."""

import os

os.environ.setdefault("JAX_DEFAULT_MATMUL_PRECISION", "highest")  # parity tests need full fp32
# Identical programs compiled again (other Trainer instances, subprocesses of train.py/eval.py)
# come from the persistent cache instead of a fresh 20-40 s CPU compile.
_CACHE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), ".jax_cache")
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _CACHE)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")

from mjx_capture import cli  # noqa: E402  (imports no jax)

cli.xla_workarounds()

import jax  # noqa: E402
import pytest  # noqa: E402

from mjx_capture.config import EnvConfig, RandomizationConfig  # noqa: E402
from mjx_capture.task.env import CaptureEnv  # noqa: E402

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
