"""Issue 16's reference regime: the reference code's palm-distance reward (its box-box signed
distance checked against C MuJoCo's mj_geomDistance) with its measured action scale."""

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import NOISE_FREE, Jitted
from scipy.spatial.transform import Rotation

from mjx_capture.config import EnvConfig, RewardConfig
from mjx_capture.task import geometry
from mjx_capture.task.env import CaptureEnv
from mjx_capture.validation import ConfigError

TWO_BOXES = """<mujoco><worldbody>
  <body><freejoint/><geom type="box" size="0.065 0.0525 0.0665"/></body>
  <body pos="0 0.5 0"><freejoint/><geom type="box" size="0.1 0.1 0.02"/></body>
</worldbody></mujoco>"""


def test_box_box_signed_distance_equals_c_mujoco():
  """Random poses, a fifth of them with parallel faces, apart and overlapping: the gap and the
  penetration depth both equal mj_geomDistance's."""
  m = mujoco.MjModel.from_xml_string(TWO_BOXES)
  d = mujoco.MjData(m)
  f = jax.jit(jax.vmap(geometry.box_box_signed_distance, in_axes=(0, 0, None, 0, 0, None)))
  rng = np.random.default_rng(0)
  n = 200
  pa = rng.uniform(-0.1, 0.1, (n, 3))
  pb = pa + rng.uniform(-0.25, 0.25, (n, 3))
  ra, rb = Rotation.random(n, random_state=1), Rotation.random(n, random_state=2)
  rb = Rotation.from_quat(np.where(np.arange(n)[:, None] % 5 == 0, ra.as_quat(), rb.as_quat()))
  ref = np.empty(n)
  for i in range(n):
    d.qpos[:] = np.concatenate([pa[i], np.roll(ra[i].as_quat(), 1), pb[i], np.roll(rb[i].as_quat(), 1)])
    mujoco.mj_forward(m, d)
    ref[i] = mujoco.mj_geomDistance(m, d, 0, 1, 10.0, None)
  got = np.asarray(f(jnp.asarray(pa, jnp.float32), jnp.asarray(ra.as_matrix(), jnp.float32),
                     jnp.asarray(m.geom_size[0], jnp.float32), jnp.asarray(pb, jnp.float32),
                     jnp.asarray(rb.as_matrix(), jnp.float32), jnp.asarray(m.geom_size[1], jnp.float32)))
  assert (ref < 0).sum() > 20 and (ref > 0).sum() > 100  # both sides of contact are exercised
  np.testing.assert_allclose(got, ref, atol=1e-6)


@pytest.fixture(scope="module")
def palm_env():
  return Jitted(CaptureEnv(EnvConfig(tactile=True, randomization=NOISE_FREE, max_translation=0.002,
                                     max_rotation=0.02, reward=RewardConfig(distance_from="palm"))))


def test_palm_distance_term_follows_c_mujocos_palm_to_target_distance(palm_env):
  """Along a rollout the distance term is 1 - tanh(|d - 0.04|) with d C MuJoCo's own distance
  between the palm geom and the target geom at the same state; the logged distance_m stays the
  capture-point distance."""
  env = palm_env.env
  m = env.scene.mj_model
  d = mujoco.MjData(m)
  palm = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "palm")
  rng = np.random.default_rng(3)
  checked = 0
  for seed in range(3):
    s = palm_env.reset(jax.random.PRNGKey(seed))
    for _ in range(4):
      s = palm_env.step(s, jnp.asarray(rng.uniform(-1, 1, 6), jnp.float32))
      ps = s.pipeline_state
      d.qpos[:], d.mocap_pos[:], d.mocap_quat[:] = ps.qpos, ps.mocap_pos, ps.mocap_quat
      mujoco.mj_forward(m, d)
      gap = mujoco.mj_geomDistance(m, d, palm, env.scene.ids.target_geom, 10.0, None)
      np.testing.assert_allclose(float(s.metrics["distance"]), 1 - np.tanh(abs(gap - 0.04)), atol=2e-6)
      capture = d.mocap_pos[0] + d.xmat[env.scene.ids.gripper_body].reshape(3, 3) @ env.scene.capture_pos
      np.testing.assert_allclose(float(s.metrics["distance_m"]), np.linalg.norm(d.qpos[:3] - capture), rtol=1e-5)
      checked += 1
  assert checked == 12


def test_palm_term_peaks_at_the_offset_and_the_default_is_unchanged(palm_env, clean_env):
  """With the target parked 0.04 m in front of the palm face the palm term is 1; the default
  env's distance term at the same state is the capture-point one."""
  env = palm_env.env
  s = palm_env.reset(jax.random.PRNGKey(0))
  g_pos, g_quat = jnp.zeros(3), jnp.array([1.0, 0, 0, 0])
  front = env.scene.palm_pos[1] + env.scene.palm_half_size[1]
  t_pos = jnp.array([0.0, front + 0.04 + env.scene.target_half_size[1], 0.0])
  terms = env.reward_terms(None, g_pos, g_quat, t_pos, g_quat, jnp.zeros((), bool))
  np.testing.assert_allclose(float(terms["distance"]), 1.0, atol=1e-6)
  default = clean_env.env.reward_terms(None, g_pos, g_quat, t_pos, g_quat, jnp.zeros((), bool))
  np.testing.assert_allclose(float(default["distance"]), 1 - np.tanh(float(default["distance_m"])), atol=1e-7)
  assert float(default["distance"]) < 1.0
  # The regime's action scale moves the gripper 2 mm per step at full action.
  s1 = palm_env.step(s, jnp.asarray([1.0, 0, 0, 0, 0, 0]))
  moved = np.linalg.norm(np.asarray(s1.pipeline_state.mocap_pos[0] - s.pipeline_state.mocap_pos[0]))
  np.testing.assert_allclose(moved, 0.002, rtol=1e-5)


def test_distance_from_is_validated():
  with pytest.raises(ConfigError, match="distance_from must be one of capture_point, palm") as e:
    RewardConfig(distance_from="palms")
  assert "\n" not in str(e.value)
  with pytest.raises(ConfigError, match="palm_distance_offset"):
    dataclasses.replace(RewardConfig(), palm_distance_offset=-0.01)


def test_a_scene_without_a_palm_box_loads_but_refuses_the_palm_reward(tmp_path):
  """Only the palm-distance reward needs the box geom "palm": another scene (model_path)
  without one loads and steps as before, and distance_from=palm is refused in one line."""
  from mjx_capture.task import scene as scene_lib

  xml = open(scene_lib.DEFAULT_MODEL).read()
  renamed = xml.replace('<geom name="palm"', '<geom name="palm_plate"')
  assert renamed != xml
  path = tmp_path / "scene.xml"
  path.write_text(renamed)
  sc = scene_lib.load_scene(EnvConfig(model_path=str(path)), mjx_impl=None)
  assert sc.palm_pos is None
  env = CaptureEnv(EnvConfig(model_path=str(path)))
  s = jax.jit(env.step)(jax.jit(env.reset)(jax.random.PRNGKey(0)), jnp.zeros(6))
  assert np.isfinite(float(s.reward))
  with pytest.raises(ValueError, match="distance_from=palm needs a box geom 'palm'") as e:
    scene_lib.load_scene(EnvConfig(model_path=str(path), reward=RewardConfig(distance_from="palm")), mjx_impl=None)
  assert "\n" not in str(e.value)
