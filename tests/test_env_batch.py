"""Determinism, randomisation ranges, vmap equivalence, bad numerics, auto-reset."""

import jax
import jax.numpy as jnp
import numpy as np

from mjx_capture.task import geometry
from mjx_capture.task.env import AutoReset

N = 64


def _rollout(j, key, actions):
  s = j.reset(key)
  out = [s.obs]
  for a in actions:
    s = j.step(s, a)
    out.append(s.obs)
  return np.stack(out)


def test_same_key_same_trajectory_different_keys_differ(default_env):
  acts = jax.random.uniform(jax.random.PRNGKey(9), (10, 6), minval=-1)
  a = _rollout(default_env, jax.random.PRNGKey(1), acts)
  b = _rollout(default_env, jax.random.PRNGKey(1), acts)
  c = _rollout(default_env, jax.random.PRNGKey(2), acts)
  np.testing.assert_array_equal(a, b)
  assert np.abs(a[0] - c[0]).max() > 1e-3


def test_starts_lie_inside_the_ranges(default_env):
  env = default_env.env
  rc = env.cfg.randomization
  s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 512))
  ps = s.pipeline_state
  pos = np.asarray(ps.qpos[:, :3])
  lo = np.asarray(rc.target_pos_center) - rc.target_pos_half_range
  hi = np.asarray(rc.target_pos_center) + rc.target_pos_half_range
  assert np.all(pos >= lo) and np.all(pos <= hi)
  assert np.all(pos.std(0) > 0.5 * np.asarray(rc.target_pos_half_range) / np.sqrt(3))
  v = np.asarray(ps.qvel[:, :3])
  assert np.abs(v).max() <= rc.target_lin_vel_max and np.abs(v).max() > 0.9 * rc.target_lin_vel_max
  assert np.all(np.asarray(ps.qvel[:, 3:]) == 0)  # no spin by default
  mass = np.asarray(s.info["target_mass"])
  assert mass.min() >= rc.target_mass_range[0] and mass.max() <= rc.target_mass_range[1]
  assert mass.std() > 10
  gq = np.asarray(ps.mocap_quat[:, 0])
  np.testing.assert_allclose(np.linalg.norm(gq, axis=1), 1, atol=1e-5)
  np.testing.assert_allclose(np.asarray(ps.mocap_pos[:, 0]), np.tile(rc.gripper_start_pos, (512, 1)))
  assert len(np.unique(np.round(gq, 4), axis=0)) == 512


def test_vmap_equals_single_envs(default_env):
  env = default_env.env
  keys = jax.random.split(jax.random.PRNGKey(4), N)
  acts = jax.random.uniform(jax.random.PRNGKey(5), (N, 6), minval=-1)
  bs = jax.jit(jax.vmap(env.step))(jax.jit(jax.vmap(env.reset))(keys), acts)
  for i in range(N):
    si = default_env.step(default_env.reset(keys[i]), acts[i])
    np.testing.assert_allclose(np.asarray(bs.obs[i]), np.asarray(si.obs), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(float(bs.reward[i]), float(si.reward), atol=1e-5)


def test_bad_numerics_reset_only_that_env(default_env):
  env = AutoReset(default_env.env)
  reset = jax.jit(jax.vmap(env.reset))
  step = jax.jit(jax.vmap(env.step))
  s = reset(jax.random.split(jax.random.PRNGKey(0), 4))
  s = step(s, jnp.zeros((4, 6)))
  ps = s.pipeline_state
  s = s.replace(pipeline_state=ps.replace(qvel=ps.qvel.at[1].set(jnp.nan)))
  before = np.asarray(s.obs)
  s2 = step(s, jnp.zeros((4, 6)))
  assert np.all(np.isfinite(np.asarray(s2.obs)))
  assert np.all(np.isfinite(np.asarray(s2.pipeline_state.qvel)))
  nan = np.asarray(s2.metrics["nan_reset"])
  assert nan.tolist() == [0, 1, 0, 0]
  assert np.asarray(s2.info["truncation"]).tolist() == [0, 1, 0, 0]
  assert np.asarray(s2.info["terminated"]).tolist() == [0, 0, 0, 0]
  assert int(s2.info["step"][1]) == 0 and int(s2.info["step"][0]) == 2  # only env 1 restarted
  assert float(s2.reward[1]) == 0.0
  assert np.abs(np.asarray(s2.obs[1]) - before[1]).max() > 1e-3  # a fresh start


def test_truncation_at_episode_length_with_final_obs(default_env):
  env = AutoReset(default_env.env)
  n_steps = default_env.env.cfg.episode_length

  @jax.jit
  def run(key):
    s = env.reset(key)

    def f(s, _):
      raw = env.env.step(s, jnp.zeros(6))  # what the unwrapped env returns this step
      s = env.step(s, jnp.zeros(6))
      return s, (s.done, s.info["truncation"], s.info["terminated"], s.info["step"],
                 raw.obs, s.info["final_obs"], s.obs)
    return jax.lax.scan(f, s, None, n_steps + 3)

  s, (done, trunc, term, step, raw_obs, final_obs, obs) = run(jax.random.PRNGKey(0))
  done, trunc, term, step = map(np.asarray, (done, trunc, term, step))
  t = n_steps - 1
  # At truncation the learner sees the true last observation, the env already the next start.
  np.testing.assert_array_equal(np.asarray(final_obs[t]), np.asarray(raw_obs[t]))
  assert np.abs(np.asarray(obs[t]) - np.asarray(final_obs[t])).max() > 1e-2
  assert done[n_steps - 1] == 1 and trunc[n_steps - 1] == 1 and done[:n_steps - 1].max() == 0
  assert term.max() == 0
  assert step[n_steps - 1] == 0 and step[n_steps] == 1  # reset in place, then continues


def test_spin_option_and_body_frame_actions(default_env):
  from mjx_capture.config import EnvConfig, RandomizationConfig
  from mjx_capture.task.env import CaptureEnv
  env = CaptureEnv(EnvConfig(randomization=RandomizationConfig(target_ang_vel_max=np.radians(5),
                                                                 action_noise=0.0)),
                   scene=default_env.env.scene)
  s = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 256))
  rate = np.linalg.norm(np.asarray(s.pipeline_state.qvel[:, 3:]), axis=1)
  assert rate.max() <= np.radians(5) + 1e-6 and rate.max() > np.radians(4.5)
  # A pure +y action moves the gripper along its own y axis.
  s1 = jax.jit(env.step)(jax.tree.map(lambda x: x[0], s), jnp.array([0, 1.0, 0, 0, 0, 0]))
  q = s.pipeline_state.mocap_quat[0, 0]
  moved = np.asarray(s1.pipeline_state.mocap_pos[0] - s.pipeline_state.mocap_pos[0, 0])
  np.testing.assert_allclose(moved, np.asarray(geometry.quat_to_mat(q))[:, 1] * env.cfg.max_translation, atol=1e-6)
