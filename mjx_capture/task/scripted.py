"""A privileged scripted approach (reads the true state): the baseline and test oracle.

It steers the gripper to the capture pose (target centre at the capture point, orientation at
the capture orientation), first to a stand-off point in front of the target until aligned, then
in, matching the target's drift. Not a learned policy: it sees the noise-free simulator state.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_capture.task import geometry
from mjx_capture.task.env import CaptureEnv


def capture_pose(env: CaptureEnv, target_pos, target_quat, half_size=None):
  """Gripper pose that puts the target centre at the capture point, aligned (for a box of
  `half_size`, the episode's under a size regime; None: the nominal box)."""
  geom = env.reward_geometry_for(half_size)
  q = geometry.quat_mul(target_quat, geometry.quat_conj(geom.capture_quat))
  pos = target_pos - geometry.quat_to_mat(q) @ geom.capture_pos
  return pos, q


def action(env: CaptureEnv, state, standoff: float = 0.12, align_tol: float = 0.15,
           lateral_tol: float = 0.01, gain: float = 1.0) -> jax.Array:
  """One action in [-1, 1]^6 for a single (unbatched) env state. It holds `standoff` m in front
  of the capture pose until within `align_tol` rad of the capture orientation and `lateral_tol` m
  of the approach line, then moves in; `gain` scales the proportional step."""
  cfg, ids = env.cfg, env.scene.ids
  d = state.pipeline_state
  g_pos, g_quat = d.mocap_pos[ids.mocap], d.mocap_quat[ids.mocap]
  t_pos, t_quat, t_vel, _ = env.target_state(d)
  # Aim where the target will be after this step.
  p_goal, q_goal = capture_pose(env, t_pos + t_vel * cfg.control_dt, t_quat, env.episode_half_size(state.info))
  rot_err = geometry.quat_to_rotvec(geometry.quat_mul(geometry.quat_conj(g_quat), q_goal))
  rg_goal = geometry.quat_to_mat(q_goal)
  # Back off along the approach axis while misaligned or far off the approach line.
  lateral = jnp.linalg.norm((rg_goal.T @ (g_pos - p_goal))[jnp.array([0, 2])])
  far = (jnp.linalg.norm(rot_err) > align_tol) | (lateral > lateral_tol)
  aim = p_goal - rg_goal[:, 1] * jnp.where(far, standoff, 0.0)
  move_body = geometry.quat_to_mat(g_quat).T @ (aim - g_pos)
  a_pos = gain * move_body / cfg.max_translation
  a_rot = gain * rot_err / cfg.max_rotation
  return jnp.clip(jnp.concatenate([a_pos, a_rot]), -1.0, 1.0)
