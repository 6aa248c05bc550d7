"""Device-resident ring replay buffer: a pytree of preallocated arrays, jitted add and sample.

The buffer may be split into `groups` equal rings (SACConfig.replay_groups): group g is the
contiguous block [g * capacity / groups, (g + 1) * capacity / groups) of every array and takes
the transitions of the g-th equal slice of the envs; a sample draws batch / groups from each.
Contiguous blocks are what a leading-axis sharding over devices hands to each device, so in a
sharded run (mjx_capture/training/mesh.py) every insert and gather stays on its device. `ptr` and
`size` count per group; with one group this is a plain ring buffer.

`pinned` rows at the start of every group (SACConfig.replay_pinned / groups) may be kept for
good: the first `pinned` transitions written stay there, and once the group is full the write
pointer wraps to row `pinned`, not 0, so the ring is the rest. Uniform sampling over the filled
rows is unchanged; an n-step window is never read across the seam between the pinned rows and the
ring once the ring has overwritten what followed them.
"""

from __future__ import annotations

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
  last: jax.Array = None  # 1 where the episode ended here (kept only for n-step returns)


@flax.struct.dataclass
class ReplayState:
  data: Transition  # leaves shaped (capacity, ...): `groups` contiguous blocks
  ptr: jax.Array  # next write position within each group
  size: jax.Array  # filled entries per group (<= capacity / groups)


def zeros(capacity: int, obs_size: int, action_size: int, episode_ends: bool = False) -> ReplayState:
  """The empty buffer (traceable: used inside a sharded init); `episode_ends` keeps `last`."""

  def z(*shape):
    return jnp.zeros((capacity, *shape), jnp.float32)

  data = Transition(z(obs_size), z(action_size), z(), z(obs_size), z(), z(), z() if episode_ends else None)
  return ReplayState(data, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))


def capacity(state: ReplayState) -> int:
  return state.data.reward.shape[0]


def add(state: ReplayState, batch: Transition, groups: int = 1, pinned: int = 0) -> ReplayState:
  """Inserts a batch (leading dim n, n / groups <= capacity / groups - pinned) at the write
  pointer of every group, wrapping around to row `pinned` of the group (0: a plain ring); rows
  [g * n / groups, (g + 1) * n / groups) go to group g."""
  cap = capacity(state) // groups
  n = batch.reward.shape[0] // groups
  if not 0 <= pinned < cap:
    raise ValueError(f"pinned rows ({pinned}) must be in [0, group capacity {cap})")
  if n > cap - pinned:
    raise ValueError(f"cannot add {n} transitions per group to groups of capacity {cap}"
                     + (f" with {pinned} pinned rows" if pinned else ""))
  if pinned == 0:
    idx = (state.ptr + jnp.arange(n)) % cap
    new_ptr = (state.ptr + n) % cap
  else:  # past the end, rows go on from `pinned` (ptr + n < 2 cap - pinned: one wrap at most)
    wrap = lambda p: jnp.where(p < cap, p, p - (cap - pinned))
    idx, new_ptr = wrap(state.ptr + jnp.arange(n)), wrap(state.ptr + n)

  def put(buf, x):
    buf_g = buf.reshape(groups, cap, *buf.shape[1:])
    x_g = x.reshape(groups, n, *x.shape[1:])
    return jax.vmap(lambda b, v: b.at[idx].set(v))(buf_g, x_g).reshape(buf.shape)

  data = jax.tree.map(put, state.data, batch)
  return ReplayState(data, new_ptr, jnp.minimum(state.size + n, cap))


def sample(state: ReplayState, key: jax.Array, batch_size: int, groups: int = 1) -> Transition:
  """Uniform sample (with replacement) among the filled entries, batch_size / groups from each
  group (rows ordered by group)."""
  # With one group this draws the same indices as a (batch_size,) draw: threefry numbers
  # follow the flat index, so shape (1, b) and (b,) agree.
  cap, per = capacity(state) // groups, batch_size // groups
  idx = jax.random.randint(key, (groups, per), 0, jnp.maximum(state.size, 1))

  def take(buf):
    buf_g = buf.reshape(groups, cap, *buf.shape[1:])
    rows = jax.vmap(lambda b, i: b[i])(buf_g, idx)
    return rows.reshape(batch_size, *buf.shape[1:])

  return jax.tree.map(take, state.data)


def sample_nstep(state: ReplayState, key: jax.Array, batch_size: int, groups: int, steps: int,
                 rows_per_add: int, gamma: float, pinned: int = 0) -> Transition:
  """Uniform sample of n-step transitions (`steps` = n), batch_size / groups from each group.

  The buffer must hold `last` and be filled by `add` with `rows_per_add` rows per group each
  time (one per env), so an env's next transition sits rows_per_add rows further on. A start is
  drawn among the filled entries that have n - 1 successors; the window stops at the first
  transition whose episode ended (truncation or termination), so with m transitions used:
  reward = sum_{k<m} gamma^k r_k, next_obs = the m-th transition's next_obs (the true final
  observation at a truncation), and discount = gamma^(m-1) d_(m-1), so that the one-step target
  r + gamma * discount * V(next_obs) is the n-step target. mask: 0 if any used transition's is.
  With `pinned` rows (as `add` was given), a full group's starts are the ring's (whose window
  wraps from the last row to row `pinned`) and the pinned rows' whose window ends inside them."""
  cap, per = capacity(state) // groups, batch_size // groups
  span = (steps - 1) * rows_per_add
  succ = rows_per_add * jnp.arange(steps)
  if pinned == 0:
    newest = state.ptr - 1 - span  # the newest start whose n - 1 successors are written
    age = jax.random.randint(key, (groups, per), 0, jnp.maximum(state.size - span, 1))
    idx = (newest - age)[..., None] + succ  # (groups, per, steps)
    idx = idx % cap
  else:
    ring = cap - pinned
    full = state.size >= cap
    in_ring, in_pin = ring - span, max(pinned - span, 0)  # starts of a full group in each part
    u = jax.random.randint(key, (groups, per), 0, jnp.where(full, in_ring + in_pin, jnp.maximum(state.size - span, 1)))
    u = u[..., None]
    filling = state.ptr - 1 - span - u + succ  # before the first wrap: contiguous, as without pins
    ring_idx = pinned + (state.ptr - 1 - pinned - span - u + succ) % ring  # u = age - span
    pin_idx = u - in_ring + succ
    idx = jnp.where(full, jnp.where(u < in_ring, ring_idx, pin_idx), filling)

  def take(buf, at):  # rows `at` (groups, per[, steps]) of every group
    buf_g = buf.reshape(groups, cap, *buf.shape[1:])
    return jax.vmap(lambda b, i: b[i])(buf_g, at)

  d = state.data
  # Only the scalars are read over the whole window; observations at its two ends.
  last, reward, discount, mask = (take(x, idx) for x in (d.last, d.reward, d.discount, d.mask))
  ended_before = jnp.concatenate([jnp.zeros_like(last[..., :1]), last[..., :-1]], axis=-1)
  alive = jnp.cumprod(1.0 - ended_before, axis=-1)  # transition k is in the window
  used = jnp.sum(alive, axis=-1).astype(jnp.int32)  # m, 1..steps
  end = (used - 1)[..., None]
  at_end = lambda x: jnp.take_along_axis(x, end, axis=2)[..., 0]
  out = Transition(
      obs=take(d.obs, idx[..., 0]), action=take(d.action, idx[..., 0]),
      reward=jnp.sum(alive * gamma ** jnp.arange(steps) * reward, axis=-1),
      next_obs=take(d.next_obs, at_end(idx)),
      discount=gamma ** (used - 1).astype(jnp.float32) * at_end(discount),
      mask=jnp.min(jnp.where(alive > 0, mask, 1.0), axis=-1))
  return jax.tree.map(lambda x: x.reshape(batch_size, *x.shape[2:]), out)
