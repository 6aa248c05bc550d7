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
from mjx_capture.task import geometry, observation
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
  e = next(e for e in observation.layout(env.cfg.obs_mode, env.cfg.tactile) if e.name == name)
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


def test_sensing_fields_are_validated():
  for bad, match in (({"obs_target_delay_steps": -1}, "obs_target_delay_steps"),
                     ({"obs_target_hold_steps": 0}, "obs_target_hold_steps"),
                     ({"obs_target_pos_bias": -0.01}, "obs_target_pos_bias"),
                     ({"obs_target_rot_noise": -1.0}, "obs_target_rot_noise")):
    with pytest.raises(ConfigError, match=match):
      RandomizationConfig(**bad)


def test_touch_trace_is_a_leaky_peak_hold_of_the_force():
  """With touch_trace_decay the policy sees m_k = max(touch_k, decay * m_(k-1)): a contact stays
  visible after the gripper has backed off; the force metrics stay the instantaneous force."""
  decay = 0.8
  env = CaptureEnv(EnvConfig(tactile=True, touch_trace_decay=decay, randomization=NOISE_FREE))
  reset, step = jax.jit(env.reset), jax.jit(env.step)
  s = reset(jax.random.PRNGKey(0))
  ids, ps = env.scene.ids, s.pipeline_state
  g = np.asarray(env.cfg.randomization.gripper_start_pos)
  # Gripper unrotated at its start, the plate 2 mm into its palm (tests/test_contacts.py's "palm").
  unrotated = jnp.array([1.0, 0, 0, 0])
  qpos = ps.qpos.at[ids.target_qpos:ids.target_qpos + 3].set(g + env.scene.capture_pos + np.array([0, -0.032, 0]))
  qpos = qpos.at[ids.target_qpos + 3:ids.target_qpos + 7].set(unrotated)
  s = s.replace(pipeline_state=ps.replace(
      qpos=qpos, qvel=jnp.zeros_like(ps.qvel),
      mocap_pos=ps.mocap_pos.at[ids.mocap].set(g), mocap_quat=ps.mocap_quat.at[ids.mocap].set(unrotated)))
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


def test_touch_trace_is_validated():
  with pytest.raises(ConfigError, match="touch_trace_decay must be in"):
    EnvConfig(tactile=True, touch_trace_decay=1.0)
  with pytest.raises(ConfigError, match="needs tactile=true"):
    EnvConfig(tactile=False, touch_trace_decay=0.5)
