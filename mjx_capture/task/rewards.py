"""Reward terms (paper Sec. III-C) and the success streak (paper Sec. IV-A); single instance.

Each term is returned by name so it can be logged; the total is their sum, each scaled by its
entry of `RewardConfig.term_scales` (the registry: reward_terms.py; 1.0 each = the paper's sum).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_capture.task import geometry, reward_terms

TERMS = reward_terms.NAMES


class RewardGeometry(NamedTuple):
  """Constants the reward needs, precomputed on the host (see scene.py)."""

  capture_pos: jax.Array  # (3,) gripper frame
  capture_quat: jax.Array  # (4,) target orientation relative to the gripper at capture
  hull_a: jax.Array  # (F, 3) gripper frame
  hull_b: jax.Array  # (F,)
  key_points: jax.Array  # (K, 3) target frame
  palm_pos: jax.Array  # (3,) the palm box's centre, gripper frame
  palm_rot: jax.Array  # (3, 3) its orientation in the gripper frame
  palm_half: jax.Array  # (3,) its half extents
  target_half: jax.Array  # (3,) the target box's half extents


def enclosed(geom: RewardGeometry, gripper_pos, gripper_rot, target_pos, target_rot) -> jax.Array:
  """True when at least one key point of the target is strictly inside the finger hull."""
  world = target_pos + geom.key_points @ target_rot.T
  local = (world - gripper_pos) @ gripper_rot  # R^T (p - x) for each row
  return jnp.any(geometry.points_in_hull(local, geom.hull_a, geom.hull_b))


def palm_distance(geom: RewardGeometry, gripper_pos, gripper_rot, target_pos, target_rot) -> jax.Array:
  """Signed distance between the palm box and the target box, m (negative: overlapping)."""
  return geometry.box_box_signed_distance(gripper_pos + gripper_rot @ geom.palm_pos, gripper_rot @ geom.palm_rot,
                                          geom.palm_half, target_pos, target_rot, geom.target_half)


def terms(geom: RewardGeometry, gripper_pos, gripper_quat, target_pos, target_quat,
          in_contact, distance_from: str, palm_distance_offset: float) -> dict[str, jax.Array]:
  """The four named reward terms, from the true (noise-free) state (distance_from,
  palm_distance_offset: RewardConfig's, passed by CaptureEnv.reward_terms)."""
  rg = geometry.quat_to_mat(gripper_quat)
  rt = geometry.quat_to_mat(target_quat)
  capture = gripper_pos + rg @ geom.capture_pos
  dist = jnp.linalg.norm(target_pos - capture)
  near = dist if distance_from == "capture_point" else jnp.abs(
      palm_distance(geom, gripper_pos, rg, target_pos, rt) - palm_distance_offset)
  angle = geometry.geodesic_angle(geometry.quat_mul(gripper_quat, geom.capture_quat), target_quat)
  inside = enclosed(geom, gripper_pos, rg, target_pos, rt)
  return {
      "distance": 1.0 - jnp.tanh(near),
      "alignment": 1.0 - jnp.tanh(angle),
      "surrounding": inside.astype(jnp.float32),
      "contact": -in_contact.astype(jnp.float32),
      # Diagnostics (not summed): what drives the dense terms.
      "distance_m": dist,
      "angle_rad": angle,
  }


def total(named: dict[str, jax.Array], scales: tuple[float, ...] | None = None) -> jax.Array:
  """The scaled sum of the registry's terms (scales: RewardConfig.term_scales; None = 1.0 each)."""
  scales = scales or (1.0,) * len(TERMS)
  return sum(s * named[t] if s != 1.0 else named[t] for s, t in zip(scales, TERMS))


class Streak(NamedTuple):
  """Success bookkeeping carried through an episode."""

  current: jax.Array  # consecutive good steps ending now
  longest: jax.Array
  success: jax.Array  # bool: reached `success_steps` at some point (stays true)
  first_success_step: jax.Array  # step index (1-based) at which success was reached, -1 if not


def streak_init() -> Streak:
  return Streak(jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32), jnp.zeros((), bool),
                jnp.full((), -1, jnp.int32))


def streak_update(s: Streak, reward: jax.Array, step: jax.Array, threshold: float,
                  needed: int) -> Streak:
  """`step` is the 1-based index of the step that earned `reward`."""
  good = reward > threshold
  current = jnp.where(good, s.current + 1, 0)
  reached = current >= needed
  first = jnp.where(reached & ~s.success, step, s.first_success_step)
  return Streak(current, jnp.maximum(s.longest, current), s.success | reached, first)
