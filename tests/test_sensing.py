"""Sensing regimes (issue 16): a biased, noisy, delayed, held target estimate, or none of its
velocity, against the true target state the physics holds. Off by default (the paper's exact
observation, which tests/test_reference_run.py pins)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import NOISE_FREE

from mjx_capture.config import ConfigError, EnvConfig, RandomizationConfig
from mjx_capture.task import geometry, observation, randomize
from mjx_capture.task.env import CaptureEnv

STEPS = 11


def _rollout(rc, obs_mode="paper"):
  """(observations, true target pos, true target quat, gripper pos, gripper quat) per step 0..STEPS."""
  env = CaptureEnv(EnvConfig(tactile=True, obs_mode=obs_mode, randomization=rc))
  reset, step = jax.jit(env.reset), jax.jit(env.step)
  s = reset(jax.random.PRNGKey(4))
  out = []
  for t in range(STEPS + 1):
    if t:
      s = step(s, jnp.zeros(6))
    ps = s.pipeline_state
    pos, quat, _, _ = env.target_state(ps)
    ids = env.scene.ids
    out.append((np.asarray(s.obs), np.asarray(pos), np.asarray(quat), np.asarray(ps.mocap_pos[ids.mocap]),
                np.asarray(ps.mocap_quat[ids.mocap])))
  return env, [np.stack(x) for x in zip(*out)]


def _part(env, obs, name):
  e = next(e for e in observation.layout(env.cfg.obs_mode, env.cfg.tactile, env.cfg.touch_per_link)
           if e.name == name)
  return obs[:, e.start:e.stop]


def test_bias_delay_and_no_velocity():
  d, b = 3, 0.03
  env, (obs, pos, quat, g_pos, g_quat) = _rollout(dataclasses.replace(
      NOISE_FREE,       obs_target_pos_bias=b, obs_target_delay_steps=d, observe_target_velocity=False))
  seen = _part(env, obs, "target_pos")
  lag = np.maximum(np.arange(STEPS + 1) - d, 0)
  bias = seen - pos[lag]
  np.testing.assert_allclose(bias, np.broadcast_to(bias[0], bias.shape), atol=1e-6)  # one bias per episode
  assert np.all(np.abs(bias[0]) <= b) and np.linalg.norm(bias[0]) > 1e-3
  assert np.abs(pos[-1] - pos[0]).max() > 1e-4  # the target drifted, so the lag is visible
  for name in ("target_linvel", "target_angvel"):
    np.testing.assert_array_equal(_part(env, obs, name), 0.0)
  # The closest-point vector comes from the delayed, biased estimate; the palm is today's.
  palm = np.asarray(env.scene.palm_front_pos)
  for t in (0, 5, STEPS):
    p = g_pos[t] + np.asarray(geometry.quat_to_mat(g_quat[t])) @ palm
    want = np.asarray(geometry.closest_point_on_box(p, seen[t], geometry.quat_to_mat(quat[lag[t]]),
                                                    np.asarray(env.scene.target_half_size))) - p
    np.testing.assert_allclose(_part(env, obs, "closest_vec")[t], want, atol=1e-5)
  # The gripper's own state is not delayed.
  np.testing.assert_allclose(_part(env, obs, "gripper_pos"), g_pos, atol=1e-6)


def test_sample_and_hold_with_orientation_noise():
  h, n = 4, 0.05
  rc = dataclasses.replace(NOISE_FREE, obs_target_hold_steps=h, obs_target_rot_noise=n)
  env, (obs, pos, quat, _, _) = _rollout(rc, obs_mode="rot6d")
  seen = _part(env, obs, "target_pos")
  fresh = (np.arange(STEPS + 1) // h) * h  # refreshed at steps 0, 4, 8
  np.testing.assert_allclose(seen, pos[fresh], atol=1e-6)
  r6 = _part(env, obs, "target_rot")
  angles = []
  for t in range(STEPS + 1):
    c0, c1 = r6[t, :3], r6[t, 3:]
    seen_rot = np.stack([c0, c1, np.cross(c0, c1)], axis=1)
    true_rot = np.asarray(geometry.quat_to_mat(quat[fresh[t]]))
    cos = np.clip((np.trace(true_rot.T @ seen_rot) - 1) / 2, -1, 1)
    angles.append(np.arccos(cos))
  angles = np.array(angles)
  assert np.all(angles <= n * np.sqrt(3) + 1e-4) and np.all(angles[::h] > 1e-3)
  assert len({round(a, 6) for a in angles}) == len(set(fresh))  # one draw per refresh, held between


def test_position_drift_is_a_gauss_markov_process_of_the_configured_law():
  """The drift's AR(1) step, from its stationary law, against the analytic process: standard
  deviation sigma at every step, autocorrelation rho at lag 1 and 1/e at the correlation time."""
  sigma, tau = 0.02, 60
  env = CaptureEnv(EnvConfig(randomization=dataclasses.replace(NOISE_FREE, obs_target_pos_drift=sigma,
                                                               obs_target_drift_steps=tau)))
  n, steps = 4096, 2 * tau

  @jax.jit
  def chains(key):
    e0 = sigma * jax.random.normal(key, (n, 3))
    step = jax.vmap(lambda k, e: randomize.drift_step(k, env.cfg.randomization, e))
    def f(e, k):
      e = step(jax.random.split(k, n), e)
      return e, e
    _, path = jax.lax.scan(f, e0, jax.random.split(jax.random.fold_in(key, 1), steps))
    return jnp.concatenate([e0[None], path])  # (steps + 1, n, 3)

  e = np.asarray(chains(jax.random.PRNGKey(0)), np.float64).reshape(steps + 1, -1)
  np.testing.assert_allclose(e.std(axis=1)[[0, tau, steps]], sigma, rtol=0.03)
  corr = lambda lag: np.mean(e[0] * e[lag]) / np.sqrt(np.mean(e[0] ** 2) * np.mean(e[lag] ** 2))
  np.testing.assert_allclose(corr(1), np.exp(-1 / tau), atol=0.002)
  np.testing.assert_allclose(corr(tau), np.exp(-1), atol=0.03)
  np.testing.assert_allclose(corr(2 * tau), np.exp(-2), atol=0.03)


def test_position_drift_is_what_the_observation_is_off_by():
  """With white noise off, the observed target position is the true one plus the episode's
  drift state, which changes every step, slowly; off, the state carries no drift."""
  env, (obs, pos, _, _, _) = _rollout(dataclasses.replace(NOISE_FREE, obs_target_pos_drift=0.02))
  err = _part(env, obs, "target_pos") - pos
  steps = np.linalg.norm(np.diff(err, axis=0), axis=1)
  assert np.linalg.norm(err[0]) > 1e-3 and np.all(steps > 0) and steps.max() < 0.01
  s = jax.jit(env.reset)(jax.random.PRNGKey(4))
  np.testing.assert_allclose(np.asarray(s.info["sensing"]["drift"]), err[0], atol=1e-6)
  assert "drift" not in CaptureEnv(EnvConfig(randomization=NOISE_FREE)).reset(jax.random.PRNGKey(4)).info["sensing"]


def test_regime_draws_are_independent_of_the_episode_start():
  """The bias, the drift's start and the box size come from streams of their own: over 4096
  resets none correlates with the start draws (yaw, spin rate, speed, mass), and turning them on
  leaves those draws as they were."""
  rc = dataclasses.replace(NOISE_FREE, target_yaw_range=(-1.0, 1.0), target_ang_vel_max=0.1,
                           obs_target_pos_bias=0.02, obs_target_pos_drift=0.02,
                           target_side_range=(0.15, 0.25), target_thickness_range=(0.02, 0.08))
  keys = jax.random.split(jax.random.PRNGKey(8), 4096)
  s = jax.jit(jax.vmap(CaptureEnv(EnvConfig(randomization=rc)).reset))(keys)
  plain = jax.jit(jax.vmap(CaptureEnv(EnvConfig(randomization=dataclasses.replace(
      NOISE_FREE, target_yaw_range=(-1.0, 1.0), target_ang_vel_max=0.1))).reset))(keys)
  np.testing.assert_array_equal(np.asarray(s.pipeline_state.qpos), np.asarray(plain.pipeline_state.qpos))
  np.testing.assert_array_equal(np.asarray(s.pipeline_state.qvel), np.asarray(plain.pipeline_state.qvel))
  qpos, qvel = np.asarray(s.pipeline_state.qpos, np.float64), np.asarray(s.pipeline_state.qvel, np.float64)
  start = {"yaw": 2 * np.arctan2(qpos[:, 6], qpos[:, 3]), "spin": np.linalg.norm(qvel[:, 3:6], axis=1),
           "vx": qvel[:, 0], "vy": qvel[:, 1], "mass": np.asarray(s.info["target_mass"], np.float64)}
  regime = {"bias": np.asarray(s.info["obs_bias"]), "drift": np.asarray(s.info["sensing"]["drift"]),
            "size": np.asarray(s.info["target_half_size"])}
  for rname, r in regime.items():
    for axis in range(3):
      for sname, x in start.items():
        c = np.corrcoef(r[:, axis], x)[0, 1]
        assert abs(c) < 0.07, f"{rname}[{axis}] correlates with {sname}: {c:.3f}"


def test_sensing_fields_are_validated():
  for bad, match in (({"obs_target_delay_steps": -1}, "obs_target_delay_steps"),
                     ({"obs_target_hold_steps": 0}, "obs_target_hold_steps"),
                     ({"obs_target_pos_bias": -0.01}, "obs_target_pos_bias"),
                     ({"obs_target_rot_noise": -1.0}, "obs_target_rot_noise"),
                     ({"obs_target_pos_drift": -0.01}, "obs_target_pos_drift"),
                     ({"obs_target_drift_steps": 0}, "obs_target_drift_steps")):
    with pytest.raises(ConfigError, match=match):
      RandomizationConfig(**bad)


def _pressed_into_palm(env):
  """The plate 2 mm into the unrotated gripper's palm at its start (tests/test_contacts.py's
  "palm"), and the jitted step."""
  reset, step = jax.jit(env.reset), jax.jit(env.step)
  s = reset(jax.random.PRNGKey(0))
  ids, ps = env.scene.ids, s.pipeline_state
  g = np.asarray(env.cfg.randomization.gripper_start_pos)
  unrotated = jnp.array([1.0, 0, 0, 0])
  qpos = ps.qpos.at[ids.target_qpos:ids.target_qpos + 3].set(g + env.scene.capture_pos + np.array([0, -0.032, 0]))
  qpos = qpos.at[ids.target_qpos + 3:ids.target_qpos + 7].set(unrotated)
  return s.replace(pipeline_state=ps.replace(
      qpos=qpos, qvel=jnp.zeros_like(ps.qvel),
      mocap_pos=ps.mocap_pos.at[ids.mocap].set(g), mocap_quat=ps.mocap_quat.at[ids.mocap].set(unrotated))), step


def test_touch_trace_is_a_leaky_peak_hold_of_the_force():
  """With touch_trace_decay the policy sees m_k = max(touch_k, decay * m_(k-1)): a contact stays
  visible after the gripper has backed off; the force metrics stay the instantaneous force."""
  decay = 0.8
  env = CaptureEnv(EnvConfig(tactile=True, touch_trace_decay=decay, randomization=NOISE_FREE))
  s, step = _pressed_into_palm(env)
  back = jnp.array([0.0, -1.0, 0, 0, 0, 0])  # away from the plate, 6 mm per step
  raw, seen = [], []
  for a in [jnp.zeros(6)] * 3 + [back] * 8:
    s = step(s, a)
    raw.append(float(s.metrics["touch"]))
    seen.append(float(_part(env, np.asarray(s.obs)[None], "touch")[0, 0]))
  raw, seen = np.array(raw), np.array(seen)
  assert raw[0] > 1.0 and np.all(raw[-4:] == 0), raw  # pressed, then clear of the plate
  want, m = [], 0.0
  for f in raw:
    m = max(f, decay * m)
    want.append(m)
  np.testing.assert_allclose(seen, want, rtol=1e-5)
  assert seen[-1] > 0  # still visible after contact ended
  # Off (the default): the instantaneous force, nothing kept in the state.
  plain = CaptureEnv(EnvConfig(tactile=True, randomization=NOISE_FREE))
  assert "touch_trace" not in plain.reset(jax.random.PRNGKey(0)).info["sensing"]


def test_per_link_touch_observes_each_links_sensor():
  """touch_per_link: the touch entry is the 10 link sensors in scene.LINK_TOUCH_SENSORS' order
  (looked up here by name in the C model), a push into the palm shows on the palm alone, the
  reward's touch stays the summed force, and a trace decays per link."""
  import mujoco

  from mjx_capture.task.scene import LINK_TOUCH_SENSORS

  decay = 0.8
  env = CaptureEnv(EnvConfig(tactile=True, touch_per_link=True, touch_trace_decay=decay, randomization=NOISE_FREE))
  assert env.observation_size == observation.size("paper", True) + len(LINK_TOUCH_SENSORS) - 1 == 49
  assert observation.layout("paper", True, True)[-1].stop - observation.layout("paper", True, True)[-1].start == 10
  m = env.scene.mj_model
  adr = [m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, n)] for n in LINK_TOUCH_SENSORS]
  s, step = _pressed_into_palm(env)
  assert np.all(_part(env, np.asarray(s.obs)[None], "touch") == 0)  # nothing felt at reset
  back = jnp.array([0.0, -1.0, 0, 0, 0, 0])
  m_want = np.zeros(len(adr))
  for t, a in enumerate([jnp.zeros(6)] * 3 + [back] * 8):
    s = step(s, a)
    links = np.asarray(s.pipeline_state.sensordata)[adr]
    m_want = np.maximum(links, decay * m_want)
    np.testing.assert_allclose(_part(env, np.asarray(s.obs)[None], "touch")[0], m_want, rtol=1e-5, atol=1e-6)
    total = float(s.pipeline_state.sensordata[env.scene.ids.total_touch_adr])
    np.testing.assert_allclose(float(s.metrics["touch"]), total, rtol=1e-6)
    if t == 0:
      assert links[0] > 1.0 and np.all(links[1:] == 0), links  # the palm, no finger link
  assert np.all(links == 0) and m_want[0] > 0  # clear of the plate, the palm's trace still shows
  # A blind seed's touch gain holds all ten at 0.
  blind = np.asarray(observation.scale_touch(np.asarray(s.obs)[None], 0.0, "paper"))
  assert np.all(blind[0, 39:] == 0) and np.array_equal(blind[0, :39], np.asarray(s.obs)[:39])


def test_touch_trace_is_validated():
  with pytest.raises(ConfigError, match="touch_trace_decay must be in"):
    EnvConfig(tactile=True, touch_trace_decay=1.0)
  with pytest.raises(ConfigError, match="needs tactile=true"):
    EnvConfig(tactile=False, touch_trace_decay=0.5)
  with pytest.raises(ConfigError, match="touch_per_link needs tactile=true"):
    EnvConfig(tactile=False, touch_per_link=True)


def test_a_scene_without_the_link_sensors_loads_but_refuses_per_link_touch(tmp_path):
  """Another scene (model_path) may lack the per-link sensors: it loads as before, and only
  touch_per_link is refused, in one line naming the sensors it needs."""
  import re

  from mjx_capture.task import scene as scene_lib

  xml = open(scene_lib.DEFAULT_MODEL).read()
  fewer = re.sub(r'\s*<touch name="touch_f2_dist"[^>]*/>', "", xml)
  assert fewer != xml
  path = tmp_path / "scene.xml"
  path.write_text(fewer)
  sc = scene_lib.load_scene(EnvConfig(tactile=True, model_path=str(path)), mjx_impl=None)
  assert len(sc.ids.link_touch_adr) == 9 and "touch_f2_dist" not in sc.ids.link_touch_names
  with pytest.raises(ValueError, match="touch_per_link needs the touch sensors touch_palm, .*touch_f2_dist") as e:
    scene_lib.load_scene(EnvConfig(tactile=True, touch_per_link=True, model_path=str(path)), mjx_impl=None)
  assert "\n" not in str(e.value)


def test_a_per_link_touch_run_trains_exports_and_evaluates(tmp_path):
  """The 49-D agent end to end: trained, exported with its layout, loaded and evaluated."""
  import os

  from mjx_capture.config import preset
  from mjx_capture.policy import load_policy
  from mjx_capture.training import evaluation, loop

  cfg = preset("cpu", env={"tactile": True, "touch_per_link": True},
               agent={"learning_starts": 100, "batch_size": 32, "buffer_size": 1000,
                      "actor_hidden": (32, 32), "critic_hidden": (32, 32)},
               train={"num_envs": 4, "iters_per_chunk": 25, "total_steps": 200, "eval_episodes": 4,
                      "eval_every": 200, "checkpoint_every": 200})
  loop.train(cfg, str(tmp_path), progress=False)
  policy = load_policy(os.path.join(str(tmp_path), "policy_final"))
  assert policy.meta["obs_size"] == 49 and policy.meta["obs_layout"][-1] == ["touch", 39, 49]
  per_ep, _ = evaluation.evaluate_policy(policy, policy.env_cfg, 2, seed=0)
  s = evaluation.summarize(per_ep)
  assert s["episodes"] == 2 and 0 <= s["success_rate"] <= 1 and np.isfinite(s["total"])
