"""Scene loading: MJCF -> MuJoCo model -> MJX model, ids and precomputed geometry (host, once).

Everything that never changes during training is resolved here in NumPy: body/geom/site/sensor
ids, the convex hull of the rigid fingers as half-spaces in the gripper frame, the target's key
point lattice and the capture point. Nothing here runs inside jit.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Optional

import mujoco
import numpy as np

from mjx_capture.config import EnvConfig
from mjx_capture.task import geometry

_MODELS_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "models")
DEFAULT_MODEL = os.path.join(_MODELS_DIR, "capture_scene.xml")

GRIPPER_BODY = "gripper"
TARGET_BODY = "target"
TARGET_GEOM = "target"
TARGET_JOINT = "target"
PALM_GEOM = "palm"
FINGER_PREFIXES = ("f0_", "f1_", "f2_")
TOTAL_TOUCH_SENSOR = "touch_gripper"
# The per-link touch sensors, in the order of the per-link touch observation
# (EnvConfig.touch_per_link): the palm, then each finger's proximal, middle and distal link.
# observation.py sizes its layout from this list without loading the model; load_scene orders
# the model's link sensors by it, and refuses touch_per_link for a scene without them.
LINK_TOUCH_SENSORS = ("touch_palm",) + tuple(f"touch_f{i}_{link}" for i in range(3)
                                             for link in ("prox", "mid", "dist"))
CAPTURE_SITE = "capture"
PALM_FRONT_SITE = "palm_front"


@dataclasses.dataclass(frozen=True)
class SceneIds:
  """Ids and addresses resolved once from names (NumPy ints, static under jit)."""

  gripper_body: int
  target_body: int
  target_geom: int
  mocap: int
  target_qpos: int  # first of 7 (pos, quat)
  target_qvel: int  # first of 6 (linear world, angular body)
  gripper_geoms: np.ndarray
  finger_geoms: np.ndarray
  total_touch_adr: int
  link_touch_adr: np.ndarray
  link_touch_names: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class Scene:
  """A loaded scene: the C model, its MJX twin, ids and precomputed geometry."""

  mj_model: mujoco.MjModel
  mjx_model: object
  ids: SceneIds
  hull_a: np.ndarray  # (F, 3) unit normals, gripper frame
  hull_b: np.ndarray  # (F,) offsets: inside iff hull_a @ p < hull_b
  hull_vertices: np.ndarray  # (V, 3) gripper frame, for plots
  key_points: np.ndarray  # (K, 3) target frame
  capture_pos: np.ndarray  # (3,) capture point, gripper frame
  palm_front_pos: np.ndarray  # (3,) gripper frame
  target_half_size: np.ndarray  # (3,)
  palm_pos: Optional[np.ndarray]  # (3,) palm box centre, gripper frame (None: the scene has none)
  palm_rot: Optional[np.ndarray]  # (3, 3) palm box orientation, gripper frame
  palm_half_size: Optional[np.ndarray]  # (3,)
  target_unit_inertia: np.ndarray  # (3,) box inertia per kg of mass
  target_mass0: float  # mass the model was compiled with (invweight0 refers to it)


def _box_unit_inertia(full: np.ndarray) -> np.ndarray:
  a, b, c = full
  return np.array([b * b + c * c, a * a + c * c, a * a + b * b]) / 12.0


def approach_weights(cfg: EnvConfig) -> np.ndarray:
  """|row 1| of the capture orientation's rotation: a captured box of half extents h reaches
  approach_weights @ h along the approach axis (the gripper's y) from its centre (its support
  along that axis). The capture point is linear in h through it (env.reward_geometry_for)."""
  rot = np.zeros(9)
  mujoco.mju_quat2Mat(rot, np.asarray(cfg.reward.capture_quat, float))
  return np.abs(rot.reshape(3, 3)[1])


def _patched_spec(cfg: EnvConfig, path: str) -> mujoco.MjSpec:
  """Applies the config's physical values to the MJCF before compiling, so that derived
  quantities (bounding radii, inertia-dependent constants) are consistent."""
  spec = mujoco.MjSpec.from_file(path)
  spec.option.timestep = cfg.timestep
  spec.option.iterations = cfg.solver_iterations
  spec.option.ls_iterations = cfg.solver_ls_iterations
  half = np.asarray(cfg.target_size, float) / 2
  target = spec.geom(TARGET_GEOM)
  if target is None:
    raise ValueError(f"{path}: no geom named {TARGET_GEOM!r}")
  target.size = half
  lo, hi = cfg.randomization.target_mass_range
  target.mass = 0.5 * (lo + hi)
  for g in spec.geoms:
    g.condim = cfg.condim
    g.friction = [cfg.friction, g.friction[1], g.friction[2]]
  capture = spec.site(CAPTURE_SITE)
  palm_front = spec.site(PALM_FRONT_SITE)
  if capture is None or palm_front is None:
    raise ValueError(f"{path}: sites {CAPTURE_SITE!r} and {PALM_FRONT_SITE!r} are required")
  # Target centre sits clearance + half its approach-axis extent (its y in capture orientation)
  # in front of the palm face.
  approach_extent = float(approach_weights(cfg) @ half)
  capture.pos = [0.0, palm_front.pos[1] + cfg.reward.capture_clearance + approach_extent, 0.0]
  return spec


def model_bytes(m: mujoco.MjModel) -> bytes:
  """The compiled model as MuJoCo's binary MJB: every number of it, whatever files it came from."""
  buf = np.zeros(mujoco.mj_sizeModel(m), np.uint8)
  mujoco.mj_saveModel(m, None, buf)
  return buf.tobytes()


def load_scene(cfg: EnvConfig, mjx_impl: Optional[str] = "jax") -> Scene:
  """Compiles the scene for `cfg` and precomputes ids and geometry. `mjx_impl=None` skips the
  MJX model (C-only uses such as rendering)."""
  path = cfg.model_path or DEFAULT_MODEL
  if not os.path.exists(path):
    raise FileNotFoundError(f"scene file not found: {path}")
  m = _patched_spec(cfg, path).compile()

  def name2id(kind, name):
    i = mujoco.mj_name2id(m, kind, name)
    if i < 0:
      raise ValueError(f"{path}: no {kind.name.lower()[4:]} named {name!r}")
    return i

  gripper = name2id(mujoco.mjtObj.mjOBJ_BODY, GRIPPER_BODY)
  target = name2id(mujoco.mjtObj.mjOBJ_BODY, TARGET_BODY)
  if m.body_mocapid[gripper] < 0:
    raise ValueError(f"{path}: body {GRIPPER_BODY!r} must be a mocap body")
  joint = name2id(mujoco.mjtObj.mjOBJ_JOINT, TARGET_JOINT)
  if m.jnt_type[joint] != mujoco.mjtJoint.mjJNT_FREE:
    raise ValueError(f"{path}: joint {TARGET_JOINT!r} must be a free joint")

  gripper_geoms = np.flatnonzero(m.geom_bodyid == gripper)
  finger_geoms = np.array([g for g in gripper_geoms
                           if mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g).startswith(FINGER_PREFIXES)])
  if len(finger_geoms) == 0:
    raise ValueError(f"{path}: no finger geoms (names starting with {FINGER_PREFIXES})")

  touch = np.flatnonzero(m.sensor_type == mujoco.mjtSensor.mjSENS_TOUCH)
  total = name2id(mujoco.mjtObj.mjOBJ_SENSOR, TOTAL_TOUCH_SENSOR)
  links = [s for s in touch if s != total]
  names = tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SENSOR, s) or f"<unnamed sensor {s}>" for s in links)
  if sorted(names) == sorted(LINK_TOUCH_SENSORS):
    links, names = [links[names.index(n)] for n in LINK_TOUCH_SENSORS], LINK_TOUCH_SENSORS
  elif cfg.touch_per_link:  # another scene (model_path) may carry other link sensors otherwise
    raise ValueError(f"{path}: touch_per_link needs the touch sensors {', '.join(LINK_TOUCH_SENSORS)} "
                     f"(scene.LINK_TOUCH_SENSORS); this scene has {', '.join(names) or 'none'}")
  ids = SceneIds(
      gripper_body=gripper,
      target_body=target,
      target_geom=name2id(mujoco.mjtObj.mjOBJ_GEOM, TARGET_GEOM),
      mocap=int(m.body_mocapid[gripper]),
      target_qpos=int(m.jnt_qposadr[joint]),
      target_qvel=int(m.jnt_dofadr[joint]),
      gripper_geoms=gripper_geoms,
      finger_geoms=finger_geoms,
      total_touch_adr=int(m.sensor_adr[total]),
      link_touch_adr=np.array([m.sensor_adr[s] for s in links]),
      link_touch_names=tuple(names),
  )

  # Finger hull in the gripper frame, from the rigid finger geometry (body-relative poses).
  pts = []
  for g in finger_geoms:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.geom_quat[g])
    rot = rot.reshape(3, 3)
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
      r, h = m.geom_size[g][:2]
      p0 = m.geom_pos[g] - rot[:, 2] * h
      p1 = m.geom_pos[g] + rot[:, 2] * h
      pts.append(geometry.np_capsule_surface_points(p0, p1, r))
    elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
      corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
      pts.append(m.geom_pos[g] + (corners * m.geom_size[g]) @ rot.T)
    else:
      raise ValueError(f"finger geom {g}: only capsules and boxes are supported for the hull")
  hull_a, hull_b, hull_v = geometry.np_hull_halfspaces(np.concatenate(pts))

  half = np.asarray(cfg.target_size, float) / 2
  # The palm box is needed only by the reference regime's palm-distance reward; another scene
  # (model_path) without one loads for every other use.
  palm = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, PALM_GEOM)
  palm_ok = palm >= 0 and m.geom_bodyid[palm] == gripper and m.geom_type[palm] == mujoco.mjtGeom.mjGEOM_BOX
  if not palm_ok and cfg.reward.distance_from == "palm":
    raise ValueError(f"{path}: distance_from=palm needs a box geom {PALM_GEOM!r} of body {GRIPPER_BODY!r}")
  palm_rot = np.zeros(9)
  if palm_ok:
    mujoco.mju_quat2Mat(palm_rot, m.geom_quat[palm])
  mjx_model = None
  if mjx_impl is not None:
    from mujoco import mjx  # heavy import, only when a batched model is wanted
    mjx_model = mjx.put_model(m, impl=mjx_impl)

  return Scene(
      mj_model=m,
      mjx_model=mjx_model,
      ids=ids,
      hull_a=hull_a,
      hull_b=hull_b,
      hull_vertices=hull_v,
      key_points=geometry.np_key_point_lattice(cfg.reward.key_point_lattice, half),
      capture_pos=m.site_pos[name2id(mujoco.mjtObj.mjOBJ_SITE, CAPTURE_SITE)].copy(),
      palm_front_pos=m.site_pos[name2id(mujoco.mjtObj.mjOBJ_SITE, PALM_FRONT_SITE)].copy(),
      target_half_size=half,
      palm_pos=m.geom_pos[palm].copy() if palm_ok else None,
      palm_rot=palm_rot.reshape(3, 3) if palm_ok else None,
      palm_half_size=m.geom_size[palm].copy() if palm_ok else None,
      target_unit_inertia=_box_unit_inertia(2 * half),
      target_mass0=float(m.body_mass[target]),
  )
