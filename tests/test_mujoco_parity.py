"""MJX scene vs C MuJoCo: observation indices, rollouts, touch sensors, zero gravity."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import assert_bounce_tracks_c_mujoco
from mujoco import mjx
from scipy.spatial.transform import Rotation

from mjx_capture.task import observation


def _xyzw(q):
  return np.roll(np.asarray(q, np.float64), -1)


def _c_data_from(env, state, mass):
  """A C MjModel/MjData holding the same state (mass set, constants recomputed by C)."""
  m = env.scene.mj_model.__copy__()
  t = env.scene.ids.target_body
  m.body_mass[t] = mass
  m.body_inertia[t] = mass * env.scene.target_unit_inertia
  d = mujoco.MjData(m)
  mujoco.mj_setConst(m, d)
  ps = state.pipeline_state
  d.qpos[:] = np.asarray(ps.qpos)
  d.qvel[:] = np.asarray(ps.qvel)
  d.mocap_pos[:] = np.asarray(ps.mocap_pos)
  d.mocap_quat[:] = np.asarray(ps.mocap_quat)
  return m, d


def _apply_action_c(env, d, a):
  """The documented action semantics, in C MuJoCo's own quaternion routines."""
  cfg = env.cfg
  q0 = d.mocap_quat[0].copy()
  rot = np.zeros(9)
  mujoco.mju_quat2Mat(rot, q0)
  d.mocap_pos[0] = d.mocap_pos[0] + rot.reshape(3, 3) @ (cfg.max_translation * a[:3])
  dq = np.zeros(4)
  rv = cfg.max_rotation * a[3:]
  ang = np.linalg.norm(rv)
  mujoco.mju_axisAngle2Quat(dq, rv / max(ang, 1e-12), ang)
  q1 = np.zeros(4)
  mujoco.mju_mulQuat(q1, q0, dq)
  d.mocap_quat[0] = q1 / np.linalg.norm(q1)


def test_every_observation_index_matches_c_mujoco(clean_env):
  env = clean_env.env
  s = clean_env.reset(jax.random.PRNGKey(3))
  rng = np.random.default_rng(0)
  for _ in range(5):  # move so that velocities are non-zero
    s = clean_env.step(s, jnp.asarray(rng.uniform(-1, 1, 6), jnp.float32))
  a = rng.uniform(-1, 1, 6)
  m, d = _c_data_from(env, s, float(s.info["target_mass"]))
  g_pos0, g_quat0 = d.mocap_pos[0].copy(), d.mocap_quat[0].copy()
  _apply_action_c(env, d, a)
  mujoco.mj_step(m, d)
  s1 = clean_env.step(s, jnp.asarray(a, jnp.float32))
  obs = np.asarray(s1.obs, np.float64)

  dt = env.cfg.control_dt
  tid = env.scene.ids.target_body
  rg, rt = Rotation.from_quat(_xyzw(d.mocap_quat[0])), Rotation.from_quat(_xyzw(d.xquat[tid]))
  vel6 = np.zeros(6)
  mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, tid, vel6, 0)  # world: (ang, lin)
  # mj_objectVelocity reports the body frame origin's velocity at the *start* of the step; the
  # free body has no contacts here, so it equals the post-step velocity.
  g_lin = (d.mocap_pos[0] - g_pos0) / dt
  g_ang = (Rotation.from_quat(_xyzw(d.mocap_quat[0])) * Rotation.from_quat(_xyzw(g_quat0)).inv()).as_rotvec() / dt
  palm_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "palm_front")
  mujoco.mj_kinematics(m, d)  # site and geom poses at the post-step qpos
  palm = d.site_xpos[palm_site]
  gid = env.scene.ids.target_geom
  local = d.geom_xmat[gid].reshape(3, 3).T @ (palm - d.geom_xpos[gid])
  closest = d.geom_xpos[gid] + d.geom_xmat[gid].reshape(3, 3) @ np.clip(local, -m.geom_size[gid], m.geom_size[gid])
  expected = {
      "gripper_pos": d.mocap_pos[0],
      "gripper_rot": rg.as_euler("xyz"),
      "gripper_linvel": g_lin,
      "gripper_angvel": g_ang,
      "target_pos": d.xpos[tid],
      "target_rot": rt.as_euler("xyz"),
      "rel_pos": d.xpos[tid] - d.mocap_pos[0],
      "rel_rot": rt.as_euler("xyz") - rg.as_euler("xyz"),
      "target_linvel": vel6[3:],
      "target_angvel": vel6[:3],
      "rel_linvel": vel6[3:] - g_lin,
      "rel_angvel": vel6[:3] - g_ang,
      "closest_vec": closest - palm,
      "touch": d.sensordata[env.scene.ids.total_touch_adr:env.scene.ids.total_touch_adr + 1],
  }
  lay = observation.layout("paper", True)
  assert obs.shape == (40,) and {e.name for e in lay} == set(expected)
  for e in lay:
    np.testing.assert_allclose(obs[e.start:e.stop], expected[e.name], atol=2e-4, rtol=1e-4,
                               err_msg=f"observation {e.name} [{e.start}:{e.stop}]")


def _contact_state(env, offset):
  """Gripper at the origin (identity), target at the capture point shifted by `offset`."""
  m = env.scene.mj_model
  d = mujoco.MjData(m)
  d.mocap_pos[0] = 0
  d.mocap_quat[0] = [1, 0, 0, 0]
  d.qpos[:3] = env.scene.capture_pos + np.asarray(offset)
  d.qpos[3:7] = [1, 0, 0, 0]
  return m, d


def _penetrating_offset(env, direction, depth=1e-3):
  """Offset along `direction` at which the target penetrates the gripper by `depth` (bisection
  on C MuJoCo's own contact distances)."""
  direction = np.asarray(direction, float)
  lo, hi = 0.0, 0.2
  for _ in range(50):
    mid = 0.5 * (lo + hi)
    m, d = _contact_state(env, mid * direction)
    mujoco.mj_forward(m, d)
    pen = -min([c.dist for c in d.contact[:d.ncon]], default=1.0)
    lo, hi = (lo, mid) if pen > depth else (mid, hi)
  return 0.5 * (lo + hi) * direction


def _c_normal_force_sum(m, d):
  f = np.zeros(6)
  total = 0.0
  for i in range(d.ncon):
    mujoco.mj_contactForce(m, d, i, f)
    total += f[0]
  return total


@pytest.mark.parametrize("direction, link", [((0, -1, 0), "touch_palm"), ((0, 0, 1), None)])
def test_touch_equals_summed_normal_force(clean_env, direction, link):
  env = clean_env.env
  ids = env.scene.ids
  m, d = _contact_state(env, (0, 0.5, 0))  # far: no contact
  mujoco.mj_forward(m, d)
  assert d.ncon == 0 and d.sensordata[ids.total_touch_adr] == 0

  m, d = _contact_state(env, _penetrating_offset(env, direction))
  mujoco.mj_forward(m, d)
  assert d.ncon > 0
  ref = _c_normal_force_sum(m, d)
  assert ref > 0
  np.testing.assert_allclose(d.sensordata[ids.total_touch_adr], ref, rtol=1e-6)
  links = d.sensordata[ids.link_touch_adr]
  np.testing.assert_allclose(links.sum(), ref, rtol=1e-6)  # each contact on exactly one link
  if link is not None:
    np.testing.assert_allclose(links[ids.link_touch_names.index(link)], ref, rtol=1e-6)

  dx = mjx.forward(env.scene.mjx_model, mjx.put_data(m, d))
  np.testing.assert_allclose(float(dx.sensordata[ids.total_touch_adr]), ref, rtol=0.03)
  assert bool(env.in_contact(dx))


def test_rollout_with_contact_matches_c_mujoco(clean_env):
  """The target drifts into the palm and bounces: MJX tracks C MuJoCo through the contact."""
  env = clean_env.env
  m, d = _contact_state(env, (0, -0.027, 0.0))  # 3 mm in front of the palm face
  assert_bounce_tracks_c_mujoco(m, d, env.scene.mjx_model)


def test_zero_gravity_keeps_momentum(clean_env):
  env = clean_env.env
  s = clean_env.reset(jax.random.PRNGKey(11))
  ps = s.pipeline_state
  v0 = np.asarray(ps.qvel[:3])
  p0 = np.asarray(ps.qpos[:3])
  assert np.linalg.norm(v0) > 0.01
  zero = jnp.zeros(6)
  n = 200
  for _ in range(n):
    s = clean_env.step(s, zero)
  assert float(s.metrics["in_contact"]) == 0
  np.testing.assert_allclose(np.asarray(s.pipeline_state.qvel[:3]), v0, atol=1e-6)
  np.testing.assert_allclose(np.asarray(s.pipeline_state.qpos[:3]), p0 + v0 * n * env.cfg.control_dt, atol=1e-5)
