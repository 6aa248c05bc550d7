"""Geometry against independent references: SciPy's Delaunay hull test and Rotation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import Delaunay
from scipy.spatial.transform import Rotation

from mjx_capture.config import EnvConfig
from mjx_capture.task import geometry, randomize
from mjx_capture.task.scene import load_scene


@pytest.fixture(scope="module")
def scene():
  return load_scene(EnvConfig(), mjx_impl=None)


def _wxyz(r: Rotation) -> np.ndarray:
  return np.roll(r.as_quat(), 1, axis=-1)


def test_hull_matches_scipy_delaunay(scene):
  rng = np.random.default_rng(0)
  v = scene.hull_vertices
  lo, hi = v.min(0), v.max(0)
  pad = 0.2 * (hi - lo)
  uniform = rng.uniform(lo - pad, hi + pad, size=(5000, 3))
  # Points 1e-4 m either side of the boundary, along random rays from interior points.
  a, b = scene.hull_a, scene.hull_b
  centre = v.mean(0)
  q = centre + 0.3 * (rng.uniform(lo, hi, size=(2000, 3)) - centre)
  assert np.all(q @ a.T < b), "ray origins must be interior"
  u = rng.normal(size=(2000, 3))
  u /= np.linalg.norm(u, axis=1, keepdims=True)
  au = u @ a.T
  s = np.where(au > 0, (b - q @ a.T) / np.where(au > 0, au, 1), np.inf).min(1)
  near = np.concatenate([q + (s - 1e-4)[:, None] * u, q + (s + 1e-4)[:, None] * u])
  pts = np.concatenate([uniform, near])
  ref = Delaunay(v).find_simplex(pts) >= 0
  got = np.asarray(jax.jit(geometry.points_in_hull)(jnp.asarray(pts, jnp.float32),
                                                     jnp.asarray(a, jnp.float32),
                                                     jnp.asarray(b, jnp.float32)))
  assert ref[:5000].any() and not ref[:5000].all()
  assert ref[5000:7000].all() and not ref[7000:].any()
  np.testing.assert_array_equal(got, ref)


def test_hull_encloses_finger_gap(scene):
  """The capture region: points between the fingers are inside, points beyond them are not."""
  a, b = scene.hull_a, scene.hull_b
  inside = np.array([[0, 0.08, 0], [0, 0.12, 0.05], [0.02, 0.15, -0.05]])
  outside = np.array([[0, 0.2, 0], [0, 0.03, 0], [0.08, 0.1, 0], [0, 0.1, 0.13]])
  assert np.all(np.all(inside @ a.T < b, axis=1))
  assert not np.any(np.all(outside @ a.T < b, axis=1))


def test_euler_matches_scipy():
  r = Rotation.random(500, random_state=1)
  got = jax.vmap(geometry.quat_to_euler)(jnp.asarray(_wxyz(r), jnp.float32))
  ref = r.as_euler("xyz")  # extrinsic x-y-z: R = Rz Ry Rx
  # Compare rotations built from the angles (angle triples are not unique near gimbal lock).
  back = Rotation.from_euler("xyz", np.asarray(got, np.float64))
  assert np.max((back.inv() * r).magnitude()) < 1e-3
  ok = np.abs(ref[:, 1]) < 1.4
  np.testing.assert_allclose(np.asarray(got)[ok], ref[ok], atol=1e-4)


def test_quaternion_ops_match_scipy():
  r1, r2 = Rotation.random(200, random_state=2), Rotation.random(200, random_state=3)
  q1, q2 = jnp.asarray(_wxyz(r1), jnp.float32), jnp.asarray(_wxyz(r2), jnp.float32)
  np.testing.assert_allclose(np.asarray(jax.vmap(geometry.quat_to_mat)(q1)), r1.as_matrix(), atol=1e-5)
  prod = Rotation.from_quat(np.roll(np.asarray(jax.vmap(geometry.quat_mul)(q1, q2)), -1, axis=-1))
  assert np.max((prod.inv() * (r1 * r2)).magnitude()) < 1e-4
  ang = np.asarray(jax.vmap(geometry.geodesic_angle)(q1, q2))
  np.testing.assert_allclose(ang, (r1.inv() * r2).magnitude(), atol=2e-3)
  rv = r1.as_rotvec()
  np.testing.assert_allclose(np.asarray(jax.vmap(geometry.quat_from_rotvec)(jnp.asarray(rv, jnp.float32))),
                             _wxyz(Rotation.from_rotvec(rv)) * np.sign(_wxyz(Rotation.from_rotvec(rv))[:, :1]),
                             atol=1e-5)
  np.testing.assert_allclose(np.asarray(jax.vmap(geometry.quat_to_rotvec)(q1)), rv, atol=2e-4)


def test_rotation_cone_is_uniform_and_bounded():
  keys = jax.random.split(jax.random.PRNGKey(0), 4000)
  full = jax.vmap(lambda k: randomize.rotation_in_cone(k, np.pi))(keys)
  ang = np.asarray(jax.vmap(lambda q: geometry.geodesic_angle(jnp.array([1.0, 0, 0, 0]), q))(full))
  # Haar measure: E[angle] = pi/2 + 2/pi, P(angle < pi/2) = (pi/2 - 1)/pi.
  assert abs(ang.mean() - (np.pi / 2 + 2 / np.pi)) < 0.03
  assert abs((ang < np.pi / 2).mean() - (np.pi / 2 - 1) / np.pi) < 0.025
  cone = jax.vmap(lambda k: randomize.rotation_in_cone(k, 0.5))(keys)
  ang = np.asarray(jax.vmap(lambda q: geometry.geodesic_angle(jnp.array([1.0, 0, 0, 0]), q))(cone))
  assert ang.max() <= 0.5 + 1e-5 and ang.max() > 0.48


def test_key_point_lattice():
  kp = geometry.np_key_point_lattice(3, np.array([0.1, 0.1, 0.02]))
  assert kp.shape == (27, 3)
  assert {tuple(p) for p in np.round(kp, 6)} >= {(0, 0, 0), (0.1, 0.1, 0.02), (0, -0.1, 0)}
  assert geometry.np_key_point_lattice(1, np.ones(3)).tolist() == [[0, 0, 0]]
  with pytest.raises(ValueError):
    geometry.np_key_point_lattice(0, np.ones(3))
