"""Reward terms at both ends of their ranges, bounds, success logic, the scripted approach."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import scripted_rollout

from mjx_capture.task import geometry, rewards

IDENT = jnp.array([1.0, 0, 0, 0])


def _terms(env, g_pos, g_quat, t_pos, t_quat, contact=False):
  return {k: float(v) for k, v in env.reward_terms(None, jnp.asarray(g_pos, jnp.float32), g_quat,
                                                   jnp.asarray(t_pos, jnp.float32), t_quat,
                                                   jnp.asarray(contact)).items()}


def test_terms_hit_both_ends(clean_env):
  env = clean_env.env
  cap = env.scene.capture_pos
  best = _terms(env, np.zeros(3), IDENT, cap, IDENT)
  assert best["distance"] == pytest.approx(1.0, abs=1e-6)
  assert best["alignment"] == pytest.approx(1.0, abs=1e-6)
  assert best["surrounding"] == 1.0 and best["contact"] == 0.0
  assert rewards.total(best) == pytest.approx(3.0, abs=1e-5)

  flipped = geometry.quat_from_rotvec(jnp.array([0.0, 0.0, np.pi]))
  worst = _terms(env, np.zeros(3), IDENT, (1e3, 0, 0), flipped, contact=True)
  assert worst["distance"] == pytest.approx(0.0, abs=1e-6)
  # 1 - tanh(pi) = 0.0037 is the alignment term's lower end (the angle cannot exceed pi).
  assert worst["alignment"] == pytest.approx(1 - np.tanh(np.pi), abs=1e-5)
  assert worst["surrounding"] == 0.0 and worst["contact"] == -1.0
  assert rewards.total(worst) == pytest.approx(-1 + (1 - np.tanh(np.pi)), abs=1e-4)


def test_total_is_bounded_on_random_states(clean_env):
  env = clean_env.env
  k = jax.random.split(jax.random.PRNGKey(0), 5)
  n = 4000
  g_pos = jax.random.uniform(k[0], (n, 3), minval=-0.3, maxval=0.3)
  t_pos = jnp.asarray(env.scene.capture_pos) + jax.random.uniform(k[1], (n, 3), minval=-0.3, maxval=0.3)
  q = jax.random.normal(k[2], (n, 2, 4))
  q = q / jnp.linalg.norm(q, axis=-1, keepdims=True)
  c = jax.random.bernoulli(k[3], 0.5, (n,))
  f = jax.jit(jax.vmap(lambda a, b, c_, d, e: rewards.total(env.reward_terms(None, a, b, c_, d, e))))
  tot = np.asarray(f(g_pos, q[:, 0], t_pos, q[:, 1], c))
  assert tot.min() >= -1.0 and tot.max() <= 3.0
  assert tot.max() > 1.0 and tot.min() < 0.0


def _run_streak(seq, needed=200, thr=2.0):
  def f(s, xs):
    r, i = xs
    s = rewards.streak_update(s, r, i, thr, needed)
    return s, s.current
  seq = jnp.asarray(seq, jnp.float32)
  steps = jnp.arange(1, len(seq) + 1, dtype=jnp.int32)
  s, cur = jax.lax.scan(f, rewards.streak_init(), (seq, steps))
  return s, np.asarray(cur)


def test_success_needs_200_consecutive_steps():
  s, _ = _run_streak([0.0] * 10 + [2.5] * 199 + [0.0] * 291)
  assert not bool(s.success) and int(s.longest) == 199 and int(s.first_success_step) == -1
  s, _ = _run_streak([0.0] * 10 + [2.5] * 200 + [0.0] * 290)
  assert bool(s.success) and int(s.first_success_step) == 210 and int(s.longest) == 200
  # A streak broken once does not add up.
  s, cur = _run_streak([2.5] * 150 + [1.0] + [2.5] * 150 + [0.0] * 199)
  assert not bool(s.success) and int(s.longest) == 150 and cur[150] == 0
  # Exactly 2 is not "more than 2"; once reached, success stays.
  s, _ = _run_streak([2.0] * 500)
  assert not bool(s.success)
  s, _ = _run_streak([3.0] * 250 + [-1.0] * 250)
  assert bool(s.success) and int(s.current) == 0 and int(s.first_success_step) == 200


def test_scripted_approach_captures_without_contact(clean_env):
  """Parking the target at the capture point earns > 2 per step without contact, and succeeds."""
  env = clean_env.env
  m = scripted_rollout(env, 8, jax.random.PRNGKey(5))
  last = slice(-150, None)
  assert m["total"][last].min() > 2.0
  assert m["in_contact"][last].max() == 0.0
  assert m["enclosed"][last].min() == 1.0
  assert m["success"][-1].min() == 1.0
  assert np.all(m["first_success_step"][-1] >= env.cfg.reward.success_steps)
  assert m["total"].max() <= 3.0 and m["total"].min() >= -1.0
