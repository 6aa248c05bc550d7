"""Single-instance geometry: rotations, key points, point-in-hull. Vmapped at the call sites.

Quaternions are (w, x, y, z), MuJoCo's convention. Host-side helpers (NumPy/SciPy, run once at
load time) are prefixed `np_`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def quat_mul(a: jax.Array, b: jax.Array) -> jax.Array:
  aw, ax, ay, az = a[0], a[1], a[2], a[3]
  bw, bx, by, bz = b[0], b[1], b[2], b[3]
  return jnp.stack([
      aw * bw - ax * bx - ay * by - az * bz,
      aw * bx + ax * bw + ay * bz - az * by,
      aw * by - ax * bz + ay * bw + az * bx,
      aw * bz + ax * by - ay * bx + az * bw,
  ])


def quat_conj(q: jax.Array) -> jax.Array:
  return q * jnp.array([1.0, -1.0, -1.0, -1.0], q.dtype)


def quat_normalize(q: jax.Array) -> jax.Array:
  return q / jnp.linalg.norm(q)


def quat_to_mat(q: jax.Array) -> jax.Array:
  w, x, y, z = q[0], q[1], q[2], q[3]
  return jnp.array([
      [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
  ])


def quat_from_rotvec(v: jax.Array) -> jax.Array:
  """Exponential map: rotation vector (axis * angle) -> unit quaternion; smooth at 0."""
  angle = jnp.linalg.norm(v)
  half = 0.5 * angle
  # sin(half)/angle -> 1/2 as angle -> 0; the safe branch avoids 0/0.
  safe = jnp.where(angle > 1e-9, angle, 1.0)
  scale = jnp.where(angle > 1e-9, jnp.sin(half) / safe, 0.5)
  return jnp.concatenate([jnp.cos(half)[None], v * scale])


def quat_to_rotvec(q: jax.Array) -> jax.Array:
  """Logarithmic map of the shortest rotation (w >= 0 hemisphere)."""
  q = jnp.where(q[0] < 0, -q, q)
  s = jnp.linalg.norm(q[1:])
  angle = 2 * jnp.arctan2(s, q[0])
  scale = jnp.where(s > 1e-9, angle / jnp.where(s > 1e-9, s, 1.0), 2.0)
  return q[1:] * scale


def geodesic_angle(q1: jax.Array, q2: jax.Array) -> jax.Array:
  """Angle in [0, pi] of the rotation taking q1 to q2 (sign-invariant, stable near 0 and pi)."""
  d = quat_mul(quat_conj(q1), q2)
  return 2 * jnp.arctan2(jnp.linalg.norm(d[1:]), jnp.abs(d[0]))


def quat_to_euler(q: jax.Array) -> jax.Array:
  """Roll, pitch, yaw with R = Rz(yaw) Ry(pitch) Rx(roll): PyBullet's getEulerFromQuaternion,
  the reference observation's convention (SciPy: Rotation.as_euler('xyz'))."""
  w, x, y, z = q[0], q[1], q[2], q[3]
  roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
  pitch = jnp.arcsin(jnp.clip(2 * (w * y - z * x), -1.0, 1.0))
  yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
  return jnp.stack([roll, pitch, yaw])


def mat_to_rot6d(mat: jax.Array) -> jax.Array:
  """First two columns of a rotation matrix: a continuous rotation representation (Zhou 2019)."""
  return jnp.concatenate([mat[:, 0], mat[:, 1]])


def quat_angvel(q0: jax.Array, q1: jax.Array, dt: float) -> jax.Array:
  """World-frame angular velocity that takes q0 to q1 in dt."""
  return quat_to_rotvec(quat_mul(q1, quat_conj(q0))) / dt


def closest_point_on_box(point: jax.Array, center: jax.Array, rot: jax.Array,
                         half_size: jax.Array) -> jax.Array:
  """Closest point of a solid box (centre, rotation matrix, half extents) to `point`, world."""
  local = rot.T @ (point - center)
  return center + rot @ jnp.clip(local, -half_size, half_size)


def box_geom_bounds(half_size, xp=jnp):
  """A box geom's (geom_size, geom_rbound, geom_aabb[3:]) as MuJoCo compiles them at these half
  extents (the AABB's centre, geom_aabb[:3], stays 0): the one rule for the simulated model of a
  drawn box (env.model_for_episode) and its replay model (render.episode_model). xp: jnp or np."""
  return half_size, xp.linalg.norm(half_size), half_size


def _unit_box_edges() -> tuple[np.ndarray, np.ndarray]:
  """The 12 edges of the box [-1, 1]^3 as segment end points, (12, 3) each: for each axis k,
  the 4 edges along it."""
  starts = []
  for k in range(3):
    others = [i for i in range(3) if i != k]
    for si in (-1.0, 1.0):
      for sj in (-1.0, 1.0):
        lo = np.zeros(3)
        lo[others[0]], lo[others[1]], lo[k] = si, sj, -1.0
        starts.append(lo)
  starts = np.stack(starts)
  ends = starts + 2.0 * np.repeat(np.eye(3), 4, axis=0)
  return starts, ends


# Host constants (NumPy: importing this module must not start a JAX backend, which
# jax.distributed.initialize forbids before it runs).
_CORNERS = np.array([[sx, sy, sz] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0) for sz in (-1.0, 1.0)])
_EDGE_STARTS, _EDGE_ENDS = _unit_box_edges()


def _scaled(unit: np.ndarray, half) -> jax.Array:
  return jnp.asarray(unit, jnp.float32) * jnp.asarray(half)


def _box_corners(center, rot, half):
  return center + _scaled(_CORNERS, half) @ rot.T  # (8, 3)


def _box_edges(center, rot, half):
  return center + _scaled(_EDGE_STARTS, half) @ rot.T, center + _scaled(_EDGE_ENDS, half) @ rot.T


def _segment_distance(p1, q1, p2, q2):
  """Distance between segments p1-q1 and p2-q2 (Ericson, Real-Time Collision Detection 5.1.9),
  parallel segments included."""
  d1, d2, r = q1 - p1, q2 - p2, p1 - p2
  a, e, f = d1 @ d1, d2 @ d2, d2 @ r
  c, b = d1 @ r, d1 @ d2
  denom = a * e - b * b
  s = jnp.where(denom > 1e-12 * a * e, jnp.clip((b * f - c * e) / jnp.where(denom > 0, denom, 1.0), 0.0, 1.0), 0.0)
  t = (b * s + f) / e
  s = jnp.where(t < 0, jnp.clip(-c / a, 0.0, 1.0), jnp.where(t > 1, jnp.clip((b - c) / a, 0.0, 1.0), s))
  t = jnp.clip(t, 0.0, 1.0)
  return jnp.linalg.norm(p1 + d1 * s - (p2 + d2 * t))


def _point_box_distance(point, center, rot, half):
  return jnp.linalg.norm(point - closest_point_on_box(point, center, rot, half))


def box_box_signed_distance(ca, ra, ha, cb, rb, hb) -> jax.Array:
  """Signed distance between two solid boxes (centre, rotation matrix, half extents): the gap
  when apart, minus the penetration depth when they overlap (the reference code's palm-target
  distance, PyBullet's closest points; MJX's box-box collider reports no gap). Apart, the
  closest features are a corner against the other box or two edges, so the gap is the least of
  16 point-box and 144 segment distances; overlapping, the depth is the least overlap over the
  15 separating axes (face normals and edge cross products), exact for boxes."""
  corners_a, corners_b = _box_corners(ca, ra, ha), _box_corners(cb, rb, hb)
  pa, qa = _box_edges(ca, ra, ha)
  pb, qb = _box_edges(cb, rb, hb)
  corner_gap = jnp.minimum(
      jnp.min(jax.vmap(lambda p: _point_box_distance(p, cb, rb, hb))(corners_a)),
      jnp.min(jax.vmap(lambda p: _point_box_distance(p, ca, ra, ha))(corners_b)))
  edge_gap = jnp.min(jax.vmap(lambda p1, q1: jnp.min(jax.vmap(
      lambda p2, q2: _segment_distance(p1, q1, p2, q2))(pb, qb)))(pa, qa))
  gap = jnp.minimum(corner_gap, edge_gap)
  cross = jnp.cross(ra.T[:, None, :], rb.T[None, :, :]).reshape(9, 3)
  norm = jnp.linalg.norm(cross, axis=-1, keepdims=True)
  valid = norm[:, 0] > 1e-6  # parallel edge pairs give no axis of their own
  axes = jnp.concatenate([ra.T, rb.T, cross / jnp.where(valid[:, None], norm, 1.0)])  # (15, 3)
  radius = lambda r, h: jnp.abs(axes @ r) @ h  # the box's half width along each axis
  separation = jnp.abs(axes @ (cb - ca)) - radius(ra, ha) - radius(rb, hb)
  separation = jnp.where(jnp.concatenate([jnp.ones(6, bool), valid]), separation, -jnp.inf)
  depth = jnp.max(separation)  # < 0: overlapping, minus the least overlap
  return jnp.where(depth > 0, gap, depth)


def points_in_hull(points: jax.Array, a: jax.Array, b: jax.Array) -> jax.Array:
  """Strict inside test of points (n, 3) against the half-spaces {p : A p <= b}; (n,) bools."""
  return jnp.all(points @ a.T < b, axis=-1)


# ----------------------------------------------------------------------------- host (NumPy)


def np_key_point_lattice(n: int, half_size: np.ndarray) -> np.ndarray:
  """An n x n x n lattice over a box of the given half extents, in the box frame, (n^3, 3).
  n = 1 is the centre alone; n = 3 gives corners, edge and face midpoints and the centre."""
  if n < 1:
    raise ValueError(f"key point lattice needs n >= 1, got {n}")
  axis = np.zeros(1) if n == 1 else np.linspace(-1.0, 1.0, n)
  grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
  return grid * np.asarray(half_size, dtype=np.float64)


def np_capsule_surface_points(p0: np.ndarray, p1: np.ndarray, radius: float,
                              n_ring: int = 16) -> np.ndarray:
  """Points on the two end spheres of a capsule (rings + poles): their hull is the capsule's
  hull to within radius * (1 - cos(pi / n_ring))."""
  p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
  axis = p1 - p0
  axis = axis / np.linalg.norm(axis)
  helper = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
  u = np.cross(axis, helper)
  u /= np.linalg.norm(u)
  v = np.cross(axis, u)
  pts = []
  for centre in (p0, p1):
    for lat in np.linspace(-np.pi / 2, np.pi / 2, n_ring // 2 + 1):
      for lon in np.linspace(0, 2 * np.pi, n_ring, endpoint=False):
        d = np.cos(lat) * (np.cos(lon) * u + np.sin(lon) * v) + np.sin(lat) * axis
        pts.append(centre + radius * d)
  return np.unique(np.round(np.array(pts), 12), axis=0)


def np_hull_halfspaces(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """Convex hull of points as half-spaces A p <= b (unit normals), plus the hull vertices."""
  from scipy.spatial import ConvexHull  # host-only dependency, loaded when a scene is built

  hull = ConvexHull(points)
  eq = hull.equations  # rows (n, c): n . p + c <= 0 inside, n unit length
  # Merge coplanar facets (triangulated faces repeat their plane).
  eq = np.unique(np.round(eq, 10), axis=0)
  return eq[:, :3].copy(), -eq[:, 3].copy(), points[hull.vertices]
