"""Device-resident ring replay buffer: a pytree of preallocated arrays, jitted add and sample."""

from __future__ import annotations

from typing import Any

import flax.struct
import jax
import jax.numpy as jnp


@flax.struct.dataclass
class Transition:
  obs: jax.Array
  action: jax.Array
  reward: jax.Array
  next_obs: jax.Array  # the true next observation, also at truncation (never a reset obs)
  discount: jax.Array  # 0 at a true terminal, 1 otherwise (truncation bootstraps)
  mask: jax.Array  # 0 for transitions to ignore (a step discarded for bad numerics)


@flax.struct.dataclass
class ReplayState:
  data: Transition  # leaves shaped (capacity, ...)
  ptr: jax.Array  # next write position
  size: jax.Array  # filled entries (<= capacity)


def bytes_needed(capacity: int, obs_size: int, action_size: int) -> int:
  return capacity * 4 * (2 * obs_size + action_size + 3)


def init(capacity: int, obs_size: int, action_size: int, device: Any = None) -> ReplayState:
  """Allocates the buffer; refuses clearly if it cannot fit in the device's memory."""
  need = bytes_needed(capacity, obs_size, action_size)
  dev = device or jax.devices()[0]
  stats = dev.memory_stats() if hasattr(dev, "memory_stats") else None
  if stats and "bytes_limit" in stats:
    free = stats["bytes_limit"] - stats.get("bytes_in_use", 0)
    if need > 0.8 * free:
      raise MemoryError(
          f"replay buffer of {capacity:,} transitions needs {need / 2**30:.2f} GiB but "
          f"{dev.device_kind} has {free / 2**30:.2f} GiB free; lower --buffer_size")

  def z(*shape):
    return jnp.zeros((capacity, *shape), jnp.float32)

  data = Transition(z(obs_size), z(action_size), z(), z(obs_size), z(), z())
  return ReplayState(data, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))


def capacity(state: ReplayState) -> int:
  return state.data.reward.shape[0]


def add(state: ReplayState, batch: Transition) -> ReplayState:
  """Inserts a batch (leading dim n <= capacity) at the write pointer, wrapping around."""
  cap = capacity(state)
  n = batch.reward.shape[0]
  if n > cap:
    raise ValueError(f"cannot add {n} transitions to a buffer of capacity {cap}")
  idx = (state.ptr + jnp.arange(n)) % cap
  data = jax.tree.map(lambda buf, x: buf.at[idx].set(x), state.data, batch)
  return ReplayState(data, (state.ptr + n) % cap, jnp.minimum(state.size + n, cap))


def sample(state: ReplayState, key: jax.Array, batch_size: int) -> Transition:
  """Uniform sample (with replacement) among the filled entries."""
  idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(state.size, 1))
  return jax.tree.map(lambda buf: buf[idx], state.data)

