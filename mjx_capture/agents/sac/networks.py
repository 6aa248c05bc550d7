"""Flax networks of SAC (paper Table I): tanh-squashed Gaussian actor and twin Q critics."""

from __future__ import annotations

import functools
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0  # keeps exp(log_std) in a numerically safe band


# Rows summed per partial sum in the gradients of the layers' biases and LayerNorm's scale and
# bias (sum_rows); chosen by timing 32 against 128 on the GPU (bench/RESULTS.md, session 42).
SUM_ROWS_BLOCK = 128


@functools.partial(jax.custom_vjp, nondiff_argnums=(1,))
def broadcast_rows(v, lead: tuple[int, ...]):
  """v (F,) repeated over the leading axes `lead`, shape lead + (F,), whose gradient sums
  over those axes in two stages (sum_rows)."""
  return jnp.broadcast_to(v, lead + v.shape)


def _broadcast_rows_fwd(v, lead):
  return broadcast_rows(v, lead), None


def _broadcast_rows_bwd(lead, _, g):
  return (sum_rows(g.reshape((-1,) + g.shape[len(lead):])),)


broadcast_rows.defvjp(_broadcast_rows_fwd, _broadcast_rows_bwd)


def sum_rows(g):
  """g (n, ...) summed over its first axis: blocks of SUM_ROWS_BLOCK rows first, then the
  blocks' sums; the same sum as g.sum(0) to float rounding.

  Why two stages: the one-stage column sum of LayerNorm's parameter gradients over a minibatch is
  fused by XLA with its elementwise producers into a GPU kernel of only 4-8 thread blocks (one
  per 64-128 output columns), which dominated the update; the first stage has n / SUM_ROWS_BLOCK
  times the outputs to spread over the card. The layers' bias gradients (Dense) are the same
  column sums, smaller (bench/RESULTS.md, sessions 42-43). The barrier keeps XLA from folding the two sums
  back into one. The minibatch's rows may be split over every device of the process
  (training/mesh.py), so the blocks are used only where each device's rows are whole blocks (a
  block across two devices makes XLA gather the whole gradient on each); other row counts
  (not a multiple of SUM_ROWS_BLOCK x devices) take the one-stage sum.
  """
  n = g.shape[0]
  if n % (SUM_ROWS_BLOCK * jax.device_count()) or n <= SUM_ROWS_BLOCK:
    return g.sum(0)
  partial = g.reshape((n // SUM_ROWS_BLOCK, SUM_ROWS_BLOCK) + g.shape[1:]).sum(1)
  return jax.lax.optimization_barrier(partial).sum(0)


class LayerNorm(nn.Module):
  """flax.linen.LayerNorm at its defaults (over the last axis, epsilon 1e-6, the fast variance
  E[x^2] - E[x]^2 in at least float32, a learned scale and bias under the same names and
  initial values), its forward pass computed in the same operations in the same order; only
  the scale's and bias' gradients differ: summed over the batch by sum_rows."""

  epsilon: float = 1e-6

  @nn.compact
  def __call__(self, x):
    lead, f = x.shape[:-1], x.shape[-1]
    scale = self.param("scale", nn.initializers.ones, (f,), jnp.float32)
    bias = self.param("bias", nn.initializers.zeros, (f,), jnp.float32)
    stats = x.astype(jnp.promote_types(x.dtype, jnp.float32))  # flax's statistics are never half precision
    mean = jnp.mean(stats, -1, keepdims=True)
    var = jnp.maximum(0.0, jnp.mean(jax.lax.square(stats), -1, keepdims=True) - jax.lax.square(mean))
    mul = jax.lax.rsqrt(var + self.epsilon) * broadcast_rows(scale, lead)
    return (x - mean) * mul + broadcast_rows(bias, lead)


class Dense(nn.Module):
  """flax.linen.Dense at its defaults (a LeCun-normal kernel and a zero bias under the same names,
  the same product and sum in the forward pass); only the bias' gradient differs: summed over
  the batch by sum_rows, in every network whatever its config (where the rows are whole blocks:
  sum_rows). That column sum over the minibatch is the same narrow reduction as LayerNorm's (one
  per layer of every network, each backward pass)."""

  features: int

  @nn.compact
  def __call__(self, x):
    kernel = self.param("kernel", nn.initializers.lecun_normal(), (x.shape[-1], self.features), jnp.float32)
    bias = self.param("bias", nn.initializers.zeros_init(), (self.features,), jnp.float32)
    x, kernel, bias = nn.dtypes.promote_dtype(x, kernel, bias)
    y = jax.lax.dot_general(x, kernel, (((x.ndim - 1,), (0,)), ((), ())))
    return y + broadcast_rows(bias, y.shape[:-1])


class MLP(nn.Module):
  hidden: Sequence[int]
  out: int
  layer_norm: bool = False

  @nn.compact
  def __call__(self, x):
    for h in self.hidden:
      x = Dense(h)(x)
      if self.layer_norm:
        x = LayerNorm()(x)
      x = nn.relu(x)
    return Dense(self.out)(x)


class Actor(nn.Module):
  """s -> (mean, log_std) of a Gaussian whose samples are squashed by tanh into [-1, 1]."""

  action_size: int
  hidden: Sequence[int] = (256, 256)

  @nn.compact
  def __call__(self, obs):
    out = MLP(self.hidden, 2 * self.action_size)(obs)
    mean, log_std = jnp.split(out, 2, axis=-1)
    return mean, jnp.clip(log_std, LOG_STD_MIN, LOG_STD_MAX)


class TwinCritic(nn.Module):
  """(s, a) -> Q values of two independent critics, shape (2, ...); with `out` > 1, each
  critic's `out` logits of a distributional critic, shape (2, ..., out).

  The two critics are one ensemble: their parameters are stacked on a leading axis of 2 and
  applied by one vmapped MLP, so each layer is one batched matrix product instead of two (half
  the kernels of an update's critic passes). `init_twins` initialises them exactly as two separate
  MLPs named q0 and q1 would be (the layout before the ensemble), so a seed gives the same
  critics as before.
  """

  hidden: Sequence[int] = (256, 256)
  layer_norm: bool = False
  out: int = 1

  @nn.compact
  def __call__(self, obs, action):
    x = jnp.concatenate([obs, action], axis=-1)
    ensemble = nn.vmap(MLP, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None,
                       out_axes=0, axis_size=2)
    y = ensemble(self.hidden, self.out, self.layer_norm, name="q")(x)
    return y[..., 0] if self.out == 1 else y


class _SeparateTwins(nn.Module):
  """Two critics as two modules: only to draw `init_twins`' initial parameters."""

  hidden: Sequence[int]
  layer_norm: bool
  out: int

  @nn.compact
  def __call__(self, x):
    return [MLP(self.hidden, self.out, self.layer_norm, name=f"q{i}")(x) for i in range(2)]


def init_twins(critic: TwinCritic, key, obs, action):
  """TwinCritic parameters: q0 and q1 initialised as independent modules, stacked."""
  x = jnp.concatenate([obs, action], axis=-1)
  sep = _SeparateTwins(tuple(critic.hidden), critic.layer_norm, critic.out).init(key, x)["params"]
  return {"params": {"q": jax.tree.map(lambda a, b: jnp.stack([a, b]), sep["q0"], sep["q1"])}}


def project(probs, returns, support):
  """The categorical (C51) projection: the distribution putting `probs[..., j]` on `returns[...,
  j]`, moved onto the evenly spaced `support` (K,) by splitting each mass between its two
  neighbouring atoms in proportion to closeness; returns beyond the ends go to the end atoms.
  Keeps total mass, and the mean where no return is clipped. probs, returns: (..., K)."""
  v_min, v_max, k = support[0], support[-1], support.shape[0]
  b = (jnp.clip(returns, v_min, v_max) - v_min) / ((v_max - v_min) / (k - 1))  # fractional atom index
  # Atom i receives mass p_j * max(0, 1 - |b_j - i|): linear interpolation, exact at b_j = i.
  w = jnp.clip(1.0 - jnp.abs(b[..., :, None] - jnp.arange(k, dtype=b.dtype)), 0.0, 1.0)
  return jnp.einsum("...j,...ji->...i", probs, w)


def sample_action(mean, log_std, key):
  """Reparameterised tanh-Gaussian sample and its log-probability (change of variables)."""
  std = jnp.exp(log_std)
  u = mean + std * jax.random.normal(key, mean.shape)
  logp = jnp.sum(-0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * jnp.log(2 * jnp.pi), axis=-1)
  # log(1 - tanh(u)^2) written stably: 2 (log 2 - u - softplus(-2u)).
  logp -= jnp.sum(2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u)), axis=-1)
  return jnp.tanh(u), logp


def deterministic_action(mean):
  return jnp.tanh(mean)
