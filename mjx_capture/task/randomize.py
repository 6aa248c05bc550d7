"""Per-episode domain randomisation draws (single instance; ranges from RandomizationConfig), and
the per-step update of the observed position's drift."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_capture.config import RandomizationConfig
from mjx_capture.task import geometry

# fold_in tags of the key streams the regimes add. With JAX's partitionable threefry (the default
# since 0.5) fold_in(k, i) is split(k, n)[i], so a tag below 7 would replay one of draw()'s seven
# streams (a bias tied to the yaw, a drift to the spin): each tag is outside every split here.
STREAM_SIZE = 101  # draw(): the box's size
STREAM_BIAS = 102  # CaptureEnv.reset: the per-episode position bias
STREAM_DRIFT = 103  # CaptureEnv.reset: the drift's start; CaptureEnv.step: its innovation


class EpisodeParams(NamedTuple):
  """Everything random about one episode's start."""

  target_pos: jax.Array  # (3,) world
  target_quat: jax.Array  # (4,)
  target_linvel: jax.Array  # (3,) world
  target_angvel: jax.Array  # (3,) world
  target_mass: jax.Array  # ()
  gripper_quat: jax.Array  # (4,)
  target_half_size: jax.Array  # (3,) the box's half extents (nominal unless a size regime is on)


def uniform_axis(key: jax.Array) -> jax.Array:
  v = jax.random.normal(key, (3,))
  return v / jnp.maximum(jnp.linalg.norm(v), 1e-12)


def rotation_in_cone(key: jax.Array, max_angle: float) -> jax.Array:
  """A rotation drawn uniformly (Haar measure) among those with geodesic angle <= max_angle.

  The Haar density of the angle is proportional to 1 - cos(theta); its CDF
  (theta - sin theta) / (a - sin a) is inverted by bisection (monotone, 40 halvings = exact to
  float precision). max_angle = pi gives a uniform rotation."""
  k_axis, k_u = jax.random.split(key)
  if max_angle <= 0:
    return jnp.array([1.0, 0.0, 0.0, 0.0])
  u = jax.random.uniform(k_u) * (max_angle - jnp.sin(max_angle))

  def bisect(_, lo_hi):
    lo, hi = lo_hi
    mid = 0.5 * (lo + hi)
    below = (mid - jnp.sin(mid)) < u
    return jnp.where(below, mid, lo), jnp.where(below, hi, mid)

  lo, hi = jax.lax.fori_loop(0, 40, bisect, (jnp.zeros(()), jnp.full((), max_angle)))
  return geometry.quat_from_rotvec(uniform_axis(k_axis) * 0.5 * (lo + hi))


def target_half_size(key: jax.Array, cfg: RandomizationConfig, nominal_half) -> jax.Array:
  """The box's half extents: the nominal ones, with the sides and the thickness that a size
  regime (target_side_range, target_thickness_range) turns on drawn uniform in their ranges."""
  half = jnp.asarray(nominal_half, jnp.float32)
  k_side, k_thick = jax.random.split(key)
  if cfg.size_range_on(cfg.target_side_range):
    lo, hi = cfg.target_side_range
    half = half.at[:2].set(0.5 * jax.random.uniform(k_side, (2,), minval=lo, maxval=hi))
  if cfg.size_range_on(cfg.target_thickness_range):
    lo, hi = cfg.target_thickness_range
    half = half.at[2].set(0.5 * jax.random.uniform(k_thick, minval=lo, maxval=hi))
  return half


def half_size_bounds(cfg: RandomizationConfig, nominal_half) -> tuple[np.ndarray, np.ndarray]:
  """(smallest, largest) half extents target_half_size can draw, per axis (host)."""
  lo, hi = np.array(nominal_half, np.float64), np.array(nominal_half, np.float64)
  for axes, rng in (((0, 1), cfg.target_side_range), ((2,), cfg.target_thickness_range)):
    if cfg.size_range_on(rng):
      lo[list(axes)], hi[list(axes)] = rng[0] / 2, rng[1] / 2
  return lo, hi


def drift_step(key: jax.Array, cfg: RandomizationConfig, drift: jax.Array) -> jax.Array:
  """One control step of the position-drift process (obs_target_pos_drift): an AR(1) update
  e <- rho e + sigma sqrt(1 - rho^2) n, rho = exp(-1 / obs_target_drift_steps), which keeps
  the stationary standard deviation sigma and decorrelates to 1/e over that many steps."""
  rho = float(np.exp(-1.0 / cfg.obs_target_drift_steps))
  return rho * drift + cfg.obs_target_pos_drift * float(np.sqrt(1 - rho * rho)) * jax.random.normal(key, (3,))


def draw(key: jax.Array, cfg: RandomizationConfig, capture_quat: jax.Array, nominal_half) -> EpisodeParams:
  """One episode's start. The size draw has its own stream (STREAM_SIZE), so turning a size
  regime on leaves every other draw of the same key as it was."""
  keys = jax.random.split(key, 7)
  half = jnp.asarray(cfg.target_pos_half_range)
  pos = jnp.asarray(cfg.target_pos_center) + jax.random.uniform(keys[0], (3,), minval=-1) * half
  yaw = jax.random.uniform(keys[1], minval=cfg.target_yaw_range[0], maxval=cfg.target_yaw_range[1])
  target_quat = jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)])
  linvel = jax.random.uniform(keys[2], (3,), minval=-1) * cfg.target_lin_vel_max
  rate = jax.random.uniform(keys[3]) * cfg.target_ang_vel_max
  angvel = uniform_axis(keys[4]) * rate
  mass = jax.random.uniform(keys[5], minval=cfg.target_mass_range[0], maxval=cfg.target_mass_range[1])
  # The aligned gripper orientation satisfies q_g * q_capture = q_target; perturb it in a cone.
  aligned = geometry.quat_mul(target_quat, geometry.quat_conj(capture_quat))
  gripper_quat = geometry.quat_mul(aligned, rotation_in_cone(keys[6], cfg.gripper_max_angle))
  half = target_half_size(jax.random.fold_in(key, STREAM_SIZE), cfg, nominal_half)
  return EpisodeParams(pos, target_quat, linvel, angvel, mass, gripper_quat, half)
