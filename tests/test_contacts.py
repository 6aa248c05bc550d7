"""mjx_capture/task/contacts.py reads MJX's private contact list: it must agree with C MuJoCo's
contacts in the same state, and refuse loudly when MJX no longer keeps contacts there."""

import types

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_capture.task import contacts

# Target offsets from the capture point (gripper at the origin, both unrotated; the target is a
# 0.2 x 0.2 x 0.04 plate whose edge faces the palm, 30 mm from it at the capture point), and the
# gripper geoms C MuJoCo finds penetrating it there.
POSES = {
    "palm": ((0.0, -0.032, 0.0), {"palm"}),  # 2 mm deep
    "palm_and_finger": ((0.0, -0.032, 0.03), {"palm", "f0_prox"}),
    "fingers": ((0.0, -0.02, 0.1), {"f0_prox", "f0_mid", "f0_dist"}),
    "near": ((0.0, -0.029, 0.0), set()),  # 1 mm gap to the palm
    "far": ((0.0, 0.5, 0.0), set()),
}


def _c_state(env, offset, quat=(1.0, 0.0, 0.0, 0.0)):
  m = env.scene.mj_model
  d = mujoco.MjData(m)
  d.mocap_pos[0] = 0
  d.mocap_quat[0] = [1, 0, 0, 0]
  d.qpos[:3] = env.scene.capture_pos + np.asarray(offset)
  d.qpos[3:7] = quat
  mujoco.mj_forward(m, d)
  return m, d


@pytest.fixture(scope="module")
def collide(clean_env):
  """MJX's contact list for a C state. Kinematics then collision is the part of mjx.forward that
  writes the contact list (it compiles in a third of forward's time)."""
  mx = clean_env.env.scene.mjx_model
  f = jax.jit(lambda dx: mjx.collision(mx, mjx.kinematics(mx, dx)))
  return lambda m, d: f(mjx.put_data(m, d))


def _pairs(geom_pairs, dists, geoms_a, geom_b):
  """{(gripper geom, target geom): deepest distance} over penetrating gripper-target contacts."""
  out = {}
  for (g0, g1), dist in zip(np.asarray(geom_pairs), np.asarray(dists)):
    g0, g1 = int(g0), int(g1)
    if g1 in geoms_a and g0 == geom_b:
      g0, g1 = g1, g0
    if dist < 0 and g0 in geoms_a and g1 == geom_b:
      out[(g0, g1)] = min(float(dist), out.get((g0, g1), np.inf))
  return out


def _c_pairs(env, d):
  ids = env.scene.ids
  c = d.contact[:d.ncon]
  return _pairs(np.stack([c.geom1, c.geom2], 1), c.dist, set(ids.gripper_geoms.tolist()), ids.target_geom)


@pytest.mark.parametrize("pose", list(POSES))
def test_mjx_contact_list_matches_c_mujoco(clean_env, collide, pose):
  env = clean_env.env
  ids = env.scene.ids
  offset, touched = POSES[pose]
  m, d = _c_state(env, offset)
  dx = collide(m, d)
  geom, dist = contacts.contact_list(dx)
  assert geom.ndim == 2 and geom.shape[1] == 2 and dist.shape == geom.shape[:1]
  assert jnp.issubdtype(geom.dtype, jnp.integer) and jnp.issubdtype(dist.dtype, jnp.floating)
  g = np.asarray(geom)
  assert g.min() >= 0 and g.max() < m.ngeom
  # Every gripper-target pair is a candidate: the reward's contact term can see any of them.
  listed = {tuple(sorted(p)) for p in g.tolist()}
  assert {tuple(sorted((int(a), ids.target_geom))) for a in ids.gripper_geoms} <= listed

  ref = _c_pairs(env, d)
  got = _pairs(geom, dist, set(ids.gripper_geoms.tolist()), ids.target_geom)
  assert {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, a) for a, _ in ref} == touched, ref
  assert set(got) == set(ref)
  # C and MJX may pick different contact points for one pair (box-box: 1 vs 4, capsule-box: 1 vs
  # 2), but the deepest penetration of each pair is the same.
  for pair, depth in ref.items():
    assert got[pair] == pytest.approx(depth, abs=1e-4), pair


def test_between_selects_geoms_and_threshold(clean_env, collide):
  env = clean_env.env
  ids = env.scene.ids
  palm = np.array([g for g in ids.gripper_geoms if g not in ids.finger_geoms])
  between = lambda dx, geoms, below: bool(contacts.between(dx, geoms, ids.target_geom, below))

  for pose, (offset, touched) in POSES.items():
    m, d = _c_state(env, offset)
    dx = collide(m, d)
    ref = _c_pairs(env, d)
    assert between(dx, ids.gripper_geoms, 0.0) == bool(touched), pose
    assert between(dx, palm, 0.0) == any(p[0] in palm for p in ref), pose
    assert between(dx, ids.finger_geoms, 0.0) == any(p[0] in ids.finger_geoms for p in ref), pose
    assert bool(env.in_contact(dx)) == between(dx, ids.gripper_geoms, env.cfg.reward.contact_penetration)

  m, d = _c_state(env, POSES["palm"][0])  # 2 mm deep: the threshold decides
  dx = collide(m, d)
  assert between(dx, ids.gripper_geoms, -0.0015) and not between(dx, ids.gripper_geoms, -0.0025)
  # The geom order within a pair does not matter.
  assert bool(contacts.between(dx, np.array([ids.target_geom]), int(palm[0]), 0.0))


def test_rotated_target_on_a_finger_matches_c_mujoco(clean_env, collide):
  """Capsule-box contacts of a tilted target (not only axis-aligned faces)."""
  env = clean_env.env
  ids = env.scene.ids
  quat = np.zeros(4)
  mujoco.mju_axisAngle2Quat(quat, np.array([1.0, 0.3, 0.0]) / np.hypot(1.0, 0.3), 0.25)
  m, d = _c_state(env, (0.0, -0.02, 0.1), quat)
  ref = _c_pairs(env, d)
  assert len(ref) >= 2
  got = _pairs(*contacts.contact_list(collide(m, d)), set(ids.gripper_geoms.tolist()), ids.target_geom)
  assert set(got) == set(ref)
  for pair, depth in ref.items():
    assert got[pair] == pytest.approx(depth, abs=1e-4), pair


@pytest.mark.parametrize("data", [
    types.SimpleNamespace(),
    types.SimpleNamespace(_impl=types.SimpleNamespace()),
    types.SimpleNamespace(_impl=types.SimpleNamespace(contact=types.SimpleNamespace(geom=np.zeros((1, 2))))),
], ids=["no _impl", "no contact", "no dist"])
def test_contact_list_fails_loudly_when_mjx_moves_its_contacts(data):
  with pytest.raises(RuntimeError, match="mjx_capture/task/contacts.py"):
    contacts.contact_list(data)
