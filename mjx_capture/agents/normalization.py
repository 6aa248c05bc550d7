"""Running mean/variance of observations (parallel Welford), for optional normalisation."""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp

EPS = 1e-8
CLIP = 10.0  # normalised values beyond +-10 std are clipped (FastTD3/SB3 VecNormalize default)


@flax.struct.dataclass
class RunningStats:
  mean: jax.Array
  var: jax.Array
  count: jax.Array


def init(size: int) -> RunningStats:
  return RunningStats(jnp.zeros(size), jnp.ones(size), jnp.zeros(()))


def update(s: RunningStats, batch: jax.Array) -> RunningStats:
  n = batch.shape[0]
  b_mean = jnp.mean(batch, axis=0)
  b_var = jnp.var(batch, axis=0)
  total = s.count + n
  delta = b_mean - s.mean
  mean = s.mean + delta * n / total
  m2 = s.var * s.count + b_var * n + delta ** 2 * s.count * n / total
  return RunningStats(mean, m2 / total, total)


def normalize(s: RunningStats, x: jax.Array) -> jax.Array:
  return jnp.clip((x - s.mean) / jnp.sqrt(s.var + EPS), -CLIP, CLIP)
