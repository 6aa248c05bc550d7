"""Issue 16's target-size regime: the episode's box against C MuJoCo compiled at that size, the
reward geometry against the scene built for it, the observation blind to it, the draws."""

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import NOISE_FREE, Jitted, assert_bounce_tracks_c_mujoco, scripted_rollout

from mjx_capture.config import EnvConfig, RandomizationConfig, RewardConfig
from mjx_capture.task import geometry
from mjx_capture.task.env import CaptureEnv
from mjx_capture.task.scene import load_scene
from mjx_capture.validation import ConfigError

SIDES, THICKNESS = (0.15, 0.25), (0.02, 0.08)


def _sized(randomization=NOISE_FREE, **kw) -> EnvConfig:
  return EnvConfig(tactile=True, randomization=dataclasses.replace(
      randomization, target_side_range=SIDES, target_thickness_range=THICKNESS), **kw)


@pytest.fixture(scope="module")
def sized_env():
  return Jitted(CaptureEnv(_sized()))


def _c_model_for(env, mass, half):
  """The scene compiled by C MuJoCo with this box, its target mass set (the inertia C derived
  from the box scaled with it, as a change of density does) and its constants redone."""
  m = load_scene(dataclasses.replace(env.cfg, target_size=tuple(2 * np.asarray(half, float))),
                 mjx_impl=None).mj_model
  t = env.scene.ids.target_body
  m.body_inertia[t] *= mass / m.body_mass[t]
  m.body_mass[t] = mass
  mujoco.mj_setConst(m, mujoco.MjData(m))
  return m


# Model fields the episode's model leaves at the compiled values, and why that is safe: MJX reads
# no `stat` entry; body_subtreemass and dof_M0 only for subtree-velocity sensors (none here);
# cameras' and lights' centre-of-mass offsets only for rendering; site_pos differs at the capture
# site alone, whose episode position the reward takes from reward_geometry_for (tested below).
UNCHANGED_BY_DESIGN = (".stat.", ".body_subtreemass", ".dof_M0", ".cam_poscom0", ".light_poscom0", ".site_pos")


CASES = [(10.0, (0.075, 0.125, 0.04)), (100.0, (0.125, 0.075, 0.01)), (37.3, (0.1, 0.1, 0.02)),
         (64.0, (0.0913, 0.118, 0.0271))]


@pytest.mark.parametrize("mass, half", CASES)
def test_episode_model_equals_c_mujoco_compiled_at_that_size(sized_env, mass, half):
  """Every array of the episode's MJX model equals mjx.put_model of the scene C MuJoCo compiles
  with that box (its inertia, inverse weights, box size and bounds included), but for the few
  fields left compiled by design."""
  from mujoco import mjx

  env = sized_env.env
  mx = jax.jit(env.model_for_episode)(jnp.float32(mass), jnp.asarray(half, jnp.float32))
  ref = mjx.put_model(_c_model_for(env, mass, half), impl="jax")
  named = lambda model: {jax.tree_util.keystr(p): np.asarray(v)
                         for p, v in jax.tree_util.tree_flatten_with_path(model)[0]}
  got, want = named(mx), named(ref)
  assert got.keys() == want.keys() and len(got) > 100
  compared = 0
  for k in got:
    if any(k.startswith(prefix) for prefix in UNCHANGED_BY_DESIGN):
      continue
    np.testing.assert_allclose(got[k], want[k], rtol=2e-5, atol=1e-7, err_msg=f"{k} at mass {mass}, half {half}")
    compared += 1
  assert compared > 100


def test_reward_geometry_equals_the_scene_built_for_that_box(sized_env):
  """Key points and capture point of an episode's box, computed in jit, against the host-side
  scene compiled with that box (its lattice and its capture site)."""
  env = sized_env.env
  for _, half in CASES:
    geom = env.reward_geometry_for(jnp.asarray(half, jnp.float32))
    sc = load_scene(dataclasses.replace(env.cfg, target_size=tuple(2 * np.asarray(half))), mjx_impl=None)
    np.testing.assert_allclose(np.asarray(geom.key_points), sc.key_points, atol=1e-7)
    np.testing.assert_allclose(np.asarray(geom.capture_pos), sc.capture_pos, atol=1e-7)
  assert env.reward_geometry_for(None) is env.reward_geometry


TURNED = (float(np.cos(np.pi / 8)), 0.0, 0.0, -float(np.sin(np.pi / 8)))  # -45 deg about z


@pytest.mark.parametrize("half, capture_quat", [((0.125, 0.075, 0.04), (1.0, 0.0, 0.0, 0.0)),
                                                ((0.075, 0.125, 0.01), (1.0, 0.0, 0.0, 0.0)),
                                                ((0.12, 0.08, 0.03), TURNED)])
def test_capture_point_leaves_the_clearance_in_c_mujoco(sized_env, half, capture_quat):
  """With the box at the episode's capture pose (gripper at the origin), C MuJoCo's own
  distance from the palm to the box is the configured clearance, also for a capture orientation
  turned 45 degrees, where the box reaches forward with a corner."""
  env = sized_env.env
  if capture_quat != (1.0, 0.0, 0.0, 0.0):
    reward = dataclasses.replace(env.cfg.reward, capture_quat=capture_quat)
    env = CaptureEnv(dataclasses.replace(env.cfg, reward=reward))
  m = _c_model_for(env, 50.0, half)
  d = mujoco.MjData(m)
  d.mocap_pos[0], d.mocap_quat[0] = 0, [1, 0, 0, 0]
  d.qpos[:3] = np.asarray(env.reward_geometry_for(jnp.asarray(half, jnp.float32)).capture_pos)
  d.qpos[3:7] = capture_quat  # the target's orientation when captured by the unrotated gripper
  mujoco.mj_forward(m, d)
  palm = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "palm")
  dist = mujoco.mj_geomDistance(m, d, palm, env.scene.ids.target_geom, 1.0, None)
  np.testing.assert_allclose(dist, env.cfg.reward.capture_clearance, atol=1e-6)


def test_rollout_into_a_resized_box_matches_c_mujoco(sized_env):
  """A thick, wide box drifts into the palm and bounces: MJX with the episode's model tracks C
  MuJoCo compiled at that size (tolerances as tests/test_mujoco_parity.py's nominal rollout)."""
  env = sized_env.env
  mass, half = 20.0, (0.12, 0.08, 0.035)
  m = _c_model_for(env, mass, half)
  d = mujoco.MjData(m)
  d.mocap_pos[0], d.mocap_quat[0] = 0, [1, 0, 0, 0]
  capture = np.asarray(env.reward_geometry_for(jnp.asarray(half, jnp.float32)).capture_pos)
  d.qpos[:3] = capture - [0, env.cfg.reward.capture_clearance - 0.003, 0]  # 3 mm from the palm
  d.qpos[3:7] = [1, 0, 0, 0]
  assert_bounce_tracks_c_mujoco(m, d, env.model_for_episode(jnp.float32(mass), jnp.asarray(half, jnp.float32)))


def test_draws_cover_the_ranges_and_leave_the_rest_of_the_start(sized_env, clean_env):
  """Sizes fall in their ranges, the two sides independently; every other draw of the same key,
  and the observation (the nominal box's closest point), equal those of the regime off."""
  keys = jax.random.split(jax.random.PRNGKey(4), 256)
  s = jax.vmap(sized_env.env.reset)(keys)
  off = jax.vmap(clean_env.env.reset)(keys)
  half = np.asarray(s.info["target_half_size"])
  assert half.shape == (256, 3)
  for axis, (lo, hi) in ((0, SIDES), (1, SIDES), (2, THICKNESS)):
    assert lo / 2 <= half[:, axis].min() and half[:, axis].max() <= hi / 2
    assert half[:, axis].max() - half[:, axis].min() > 0.8 * (hi - lo) / 2  # spread over the range
  assert abs(np.corrcoef(half[:, 0], half[:, 1])[0, 1]) < 0.2
  np.testing.assert_array_equal(np.asarray(s.obs), np.asarray(off.obs))
  np.testing.assert_array_equal(np.asarray(s.pipeline_state.qpos), np.asarray(off.pipeline_state.qpos))
  np.testing.assert_array_equal(np.asarray(s.info["target_mass"]), np.asarray(off.info["target_mass"]))
  assert "target_half_size" not in off.info  # the default state keeps its structure
  # The reward does see the drawn box: its distance term measures to the episode's capture point.
  assert not np.allclose(np.asarray(s.metrics["distance_m"]), np.asarray(off.metrics["distance_m"]))


def test_observation_stays_nominal_while_the_reward_follows_the_box(sized_env, clean_env):
  """Stepped without contact, the resized and nominal episodes of one key see the same
  observations (the policy is not told the size), while the distance term differs by the
  shift of the capture point alone."""
  key = jax.random.PRNGKey(9)
  s, off = sized_env.reset(key), clean_env.reset(key)
  a = jnp.asarray([0.3, 0.2, -0.1, 0.05, 0.0, -0.02], jnp.float32)
  for _ in range(5):
    s, off = sized_env.step(s, a), clean_env.step(off, a)
  np.testing.assert_allclose(np.asarray(s.obs), np.asarray(off.obs), atol=1e-6)
  half = np.asarray(s.info["target_half_size"])
  env = sized_env.env
  g_pos, g_quat = s.pipeline_state.mocap_pos[0], s.pipeline_state.mocap_quat[0]
  t_pos = np.asarray(s.pipeline_state.qpos[:3])
  capture = np.asarray(g_pos) + np.asarray(geometry.quat_to_mat(g_quat)) @ np.asarray(
      env.reward_geometry_for(jnp.asarray(half)).capture_pos)
  np.testing.assert_allclose(float(s.metrics["distance_m"]), np.linalg.norm(t_pos - capture), rtol=1e-5)


def test_scripted_controller_captures_boxes_at_the_ends_of_the_ranges():
  """The privileged controller, steering to each episode's capture point, captures without
  contact whether the box is thin and small or thick and large: the regime keeps the task
  possible."""
  corners = jnp.array(list(itertools.product((0.075, 0.125), (0.075, 0.125), (0.01, 0.04))))
  n = len(corners)
  env = CaptureEnv(_sized())
  m = scripted_rollout(env, n, jax.random.PRNGKey(5), info={"target_half_size": corners})
  assert m["success"][-1].min() == 1.0
  assert m["in_contact"][-150:].max() == 0.0
  assert m["enclosed"][-150:].min() == 1.0


@pytest.mark.parametrize("field, value, words", [
    ("target_side_range", (0.25, 0.15), "low <= high"),
    ("target_thickness_range", (-0.02, 0.08), "positive sizes"),
    ("target_side_range", (0.1, 0.2, 0.3), "pair"),
])
def test_bad_size_ranges_are_refused_in_one_line(field, value, words):
  with pytest.raises(ConfigError, match=words) as e:
    RandomizationConfig(**{field: value})
  assert "\n" not in str(e.value)
  assert not RandomizationConfig().randomizes_target_size
  assert RandomizationConfig(target_thickness_range=THICKNESS).randomizes_target_size


def test_failure_reach_bound_holds_for_every_box_the_ranges_draw(sized_env):
  """failures.Rules' never-reached distance is an upper bound for each drawn box, not only for
  the nominal one, and the start states carry the box's size."""
  from mjx_capture.task import failures

  env = sized_env.env
  rules = failures.Rules.for_env(env)
  nominal = failures.Rules.for_env(CaptureEnv(EnvConfig(tactile=True, randomization=NOISE_FREE)))
  assert rules.reach_distance_m > nominal.reach_distance_m
  s = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(2), 64))
  for half in np.asarray(s.info["target_half_size"]):
    geom = env.reward_geometry_for(jnp.asarray(half))
    own = failures.reach_distance(env.scene.hull_vertices, np.asarray(geom.capture_pos), np.asarray(geom.key_points))
    assert own <= rules.reach_distance_m + 1e-9
  start = failures.start_states(env, jax.random.PRNGKey(2), 64)
  assert start["target_thickness_m"].min() >= THICKNESS[0] and start["target_thickness_m"].max() <= THICKNESS[1]
  assert "target_side_m" not in failures.start_states(CaptureEnv(EnvConfig(randomization=NOISE_FREE)),
                                                      jax.random.PRNGKey(2), 4)


def _still(env):
  return lambda obs: jnp.zeros(obs.shape[:1] + (env.action_size,))


def test_a_recorded_episode_replays_in_a_model_of_its_own_box():
  """evaluation.run_episodes(record=True) keeps each episode's drawn box, and render's replay
  model has it: geom size and bounds as C MuJoCo compiles them at that size; the scene's own
  model is left as it was, and without a size regime the replay uses it unchanged."""
  from mjx_capture import render
  from mjx_capture.training import evaluation

  env = CaptureEnv(_sized(episode_length=3, reward=RewardConfig(success_steps=1)))
  _, traj = jax.jit(lambda k: evaluation.run_episodes(env, _still(env), k, 3, record=True))(jax.random.PRNGKey(4))
  halves = np.asarray(traj["target_half_size"])
  assert halves.shape == (3, 3, 3) and np.all(halves == halves[:1])  # one box per episode, kept over its steps
  assert len({tuple(h) for h in halves[0]}) == 3
  g, nominal = env.scene.ids.target_geom, env.scene.mj_model.geom_size[env.scene.ids.target_geom].copy()
  for e in range(3):
    m = render.episode_model(env, traj, e)
    ref = _c_model_for(env, 10.0, halves[0, e])
    for field in ("geom_size", "geom_rbound", "geom_aabb"):
      np.testing.assert_allclose(getattr(m, field)[g], getattr(ref, field)[g], rtol=1e-6, err_msg=field)
  np.testing.assert_array_equal(env.scene.mj_model.geom_size[g], nominal)
  short = dict(episode_length=3, reward=RewardConfig(success_steps=1))
  plain = CaptureEnv(EnvConfig(tactile=True, randomization=NOISE_FREE, **short))
  _, traj = jax.jit(lambda k: evaluation.run_episodes(plain, _still(plain), k, 2, record=True))(jax.random.PRNGKey(4))
  assert "target_half_size" not in traj and render.episode_model(plain, traj, 1) is plain.scene.mj_model
