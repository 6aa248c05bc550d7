"""Small pieces of the package against independent references: NumPy statistics, a NumPy ring
buffer, SciPy's normal density and Wilson interval, and C MuJoCo's mj_setConst."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import scipy.stats

from mjx_capture.agents import normalization, replay
from mjx_capture.agents.sac import networks
from mjx_capture.training import evaluation

# --------------------------------------------------------------------------- normalisation


def test_running_stats_equal_numpy_over_the_concatenated_batches():
  rng = np.random.default_rng(0)
  size = 5
  centre = rng.uniform(-50, 50, size)
  # Batches of different sizes, each with its own offset and scale around non-zero means.
  batches = [centre + rng.uniform(-3, 3) + rng.uniform(0.1, 10, size) * rng.standard_normal((n, size))
             for n in (1, 7, 64, 3, 200, 31)]
  update = jax.jit(normalization.update)
  s = normalization.init(size)
  for b in batches:
    s = update(s, jnp.asarray(b, jnp.float32))
  # The reference sees the float32 values the update saw, in float64.
  allx = np.concatenate([np.asarray(b, np.float32) for b in batches]).astype(np.float64)
  assert float(s.count) == len(allx)
  np.testing.assert_allclose(np.asarray(s.mean), allx.mean(0), rtol=1e-5, atol=1e-4)
  np.testing.assert_allclose(np.asarray(s.var), allx.var(0), rtol=1e-4)

  x = np.concatenate([allx[:50], allx.mean(0) + 30 * np.sqrt(allx.var(0)) * np.array([[1.0], [-1.0]])])
  expected = np.clip((x - allx.mean(0)) / np.sqrt(allx.var(0) + normalization.EPS),
                     -normalization.CLIP, normalization.CLIP)
  got = np.asarray(jax.jit(normalization.normalize)(s, jnp.asarray(x, jnp.float32)))
  np.testing.assert_allclose(got, expected, atol=1e-3)
  assert np.all(np.abs(got[-2:]) == normalization.CLIP)  # 30 std out: clipped on both sides


# --------------------------------------------------------------------------- replay ring

OBS, ACT = 3, 2


class NumpyRing:
  """The documented layout written out row by row: `groups` contiguous rings, each with its own
  write position (all equal, since every add gives each group the same number of rows), the
  first `pinned` rows of each group written once and then never again."""

  def __init__(self, cap, groups, pinned=0):
    self.cap, self.groups, self.per, self.pinned = cap, groups, cap // groups, pinned
    self.rows = np.zeros((cap, 2 * OBS + ACT + 3), np.float32)
    self.ptr = self.size = 0

  def add(self, rows):
    n = len(rows) // self.groups
    for i in range(n):
      for g in range(self.groups):
        self.rows[g * self.per + self.ptr] = rows[g * n + i]
      self.ptr += 1
      if self.ptr == self.per:  # the end of the group: on from the first row not pinned
        self.ptr = self.pinned
    self.size = min(self.size + n, self.per)

  def filled(self, g):
    return self.rows[g * self.per:g * self.per + self.size]


def _transition(rows):
  """A Transition whose fields are column slices of `rows` (every row carries a unique id)."""
  r = jnp.asarray(rows)
  return replay.Transition(obs=r[:, :OBS], action=r[:, OBS:OBS + ACT], reward=r[:, OBS + ACT],
                           next_obs=r[:, OBS + ACT + 1:2 * OBS + ACT + 1], discount=r[:, -2], mask=r[:, -1])


def _rows_of(t: replay.Transition):
  return np.concatenate([np.asarray(t.obs), np.asarray(t.action), np.asarray(t.reward)[:, None],
                         np.asarray(t.next_obs), np.asarray(t.discount)[:, None],
                         np.asarray(t.mask)[:, None]], axis=1)


def _new_rows(start, n):
  """n rows, ids start + 1 ... start + n (never 0, the value of an empty slot), each field a
  different function of the id so that a row mixed from two transitions is detected."""
  ids = np.arange(start + 1, start + n + 1, dtype=np.float32)[:, None]
  return ids * np.arange(1, 2 * OBS + ACT + 4, dtype=np.float32)


@pytest.mark.parametrize("groups", [1, 2, 4])
def test_replay_add_matches_a_numpy_ring_through_wrap_around(groups):
  cap = 24
  per = cap // groups
  state = replay.zeros(cap, OBS, ACT)
  ref = NumpyRing(cap, groups)
  add = jax.jit(replay.add, static_argnums=2)
  written = 0
  # Per-group batch sizes: partial fills, exact fills (n == per) and several wrap-arounds.
  for n in [2, 1, per - 1, 3, per, 2, per - 2, 1, 3]:
    rows = _new_rows(written, n * groups)
    written += n * groups
    state = add(state, _transition(rows), groups)
    ref.add(rows)
    np.testing.assert_array_equal(_rows_of(state.data), ref.rows)
    assert int(state.ptr) == ref.ptr and int(state.size) == ref.size
  assert written > 2 * cap  # wrapped more than once


@pytest.mark.parametrize("groups", [1, 2])
@pytest.mark.parametrize("pinned", [1, 5])
def test_replay_add_keeps_the_pinned_rows_and_rings_the_rest_as_numpy_does(groups, pinned):
  cap = 24
  per = cap // groups
  state = replay.zeros(cap, OBS, ACT)
  ref = NumpyRing(cap, groups, pinned)
  add = jax.jit(replay.add, static_argnums=(2, 3))
  written = 0
  for n in [2, 1, per - pinned - 1, 3, per - pinned, 2, per - pinned - 2, 1, 3, per - pinned]:
    rows = _new_rows(written, n * groups)
    written += n * groups
    state = add(state, _transition(rows), groups, pinned)
    ref.add(rows)
    np.testing.assert_array_equal(_rows_of(state.data), ref.rows)
    assert int(state.ptr) == ref.ptr and int(state.size) == ref.size
  assert written > 3 * cap
  first = _new_rows(0, 2 * groups)  # the first add: 2 rows per group, the first `pinned` stay
  for g in range(groups):
    kept = [first[g * 2 + i] for i in range(min(pinned, 2))]
    np.testing.assert_array_equal(_rows_of(state.data)[g * per:g * per + len(kept)], kept)


def test_replay_add_refuses_more_rows_than_a_group_holds():
  state = replay.zeros(8, OBS, ACT)
  with pytest.raises(ValueError, match="capacity 4"):
    replay.add(state, _transition(_new_rows(0, 10)), groups=2)
  with pytest.raises(ValueError, match="capacity 8 with 5 pinned rows"):
    replay.add(state, _transition(_new_rows(0, 4)), groups=1, pinned=5)
  with pytest.raises(ValueError, match="pinned rows"):
    replay.add(state, _transition(_new_rows(0, 1)), groups=1, pinned=8)


@pytest.mark.parametrize("groups", [1, 2, 4])
@pytest.mark.parametrize("adds", [1, 5])  # partly filled (empty slots present) / wrapped
def test_replay_sample_draws_filled_rows_of_each_group_in_group_order(groups, adds):
  cap = 24
  n = cap // groups // 3 + 1
  state = replay.zeros(cap, OBS, ACT)
  ref = NumpyRing(cap, groups)
  for i in range(adds):
    rows = _new_rows(i * n * groups, n * groups)
    state = replay.add(state, _transition(rows), groups)
    ref.add(rows)
  assert (ref.size < cap // groups) == (adds == 1)
  per = 400
  batch = jax.jit(replay.sample, static_argnums=(2, 3))(state, jax.random.PRNGKey(3), per * groups, groups)
  got = _rows_of(batch)
  assert got.shape == (per * groups, 2 * OBS + ACT + 3)
  for g in range(groups):
    filled = {tuple(r) for r in ref.filled(g)}
    drawn = [tuple(r) for r in got[g * per:(g + 1) * per]]
    assert set(drawn) <= filled, f"group {g}: rows drawn that are not filled rows of the group"
    assert set(drawn) == filled  # 400 draws from <= 24 rows reach each of them


def test_replay_sample_with_one_group_is_a_plain_uniform_index_draw():
  # replay.sample's comment: with one group it draws the same indices as a (batch,) draw.
  state = replay.zeros(16, OBS, ACT)
  rows = _new_rows(0, 11)
  state = replay.add(state, _transition(rows), 1)
  key = jax.random.PRNGKey(5)
  idx = np.asarray(jax.random.randint(key, (64,), 0, 11))
  np.testing.assert_array_equal(_rows_of(replay.sample(state, key, 64, 1)), rows[idx])


# --------------------------------------------------------------------------- tanh-Gaussian


def _reference_logp(u, mean, std):
  """log density of a = tanh(u), u ~ N(mean, std^2), by change of variables (float64)."""
  return (scipy.stats.norm.logpdf(u, mean, std).sum(-1) - np.log(1 - np.tanh(u) ** 2).sum(-1))


def test_tanh_gaussian_log_prob_equals_scipy():
  rng = np.random.default_rng(1)
  mean = rng.uniform(-0.8, 0.8, (64, 6))
  log_std = rng.uniform(-2.0, -0.5, (64, 6))
  a, logp = jax.jit(networks.sample_action)(jnp.asarray(mean, jnp.float32), jnp.asarray(log_std, jnp.float32),
                                            jax.random.PRNGKey(0))
  a = np.asarray(a, np.float64)
  u = np.arctanh(a)
  assert np.abs(u).max() < 3  # atanh of a float32 action is well conditioned here
  np.testing.assert_allclose(np.asarray(logp), _reference_logp(u, mean, np.exp(log_std)), rtol=1e-4, atol=2e-3)


def test_tanh_gaussian_log_prob_stays_finite_and_exact_where_tanh_saturates():
  # |u| ~ 8: tanh(u) rounds to 1 in float32, so log(1 - tanh^2) computed naively would be -inf.
  mean = jnp.array([[8.0, -8.0, 6.0]])
  log_std = jnp.full((1, 3), networks.LOG_STD_MIN)
  key = jax.random.PRNGKey(2)
  a, logp = networks.sample_action(mean, log_std, key)
  u = np.asarray(mean, np.float64) + np.exp(networks.LOG_STD_MIN) * np.asarray(
      jax.random.normal(key, mean.shape), np.float64)  # the draw sample_action makes, in float64
  assert np.all(np.abs(np.asarray(a)) <= 1) and np.isfinite(float(logp[0]))
  np.testing.assert_allclose(float(logp[0]), _reference_logp(u, np.asarray(mean), np.exp(networks.LOG_STD_MIN))[0],
                             rtol=1e-4)


def test_tanh_gaussian_density_integrates_to_one():
  # 1-D, std 1: most of the mass of a = tanh(u) sits near +-1, where the Jacobian matters most.
  # Trapezoidal quadrature of exp(logp) over the sorted sampled actions covers (-1, 1) but for
  # the tails beyond the extreme samples.
  n = 50_000
  mean = jnp.full((n, 1), 0.3)
  a, logp = jax.jit(networks.sample_action)(mean, jnp.zeros((n, 1)), jax.random.PRNGKey(4))
  a = np.asarray(a[:, 0], np.float64)
  order = np.argsort(a)
  total = np.trapezoid(np.exp(np.asarray(logp, np.float64)[order]), a[order])
  assert abs(total - 1) < 5e-3, total


# --------------------------------------------------------------------------- Wilson interval


@pytest.mark.parametrize("k, n", [(0, 1), (1, 1), (0, 10), (3, 10), (10, 10), (0, 64), (61, 64), (64, 64),
                                  (945, 1000), (500, 1000)])
def test_wilson_interval_equals_scipy(k, n):
  ci = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
  np.testing.assert_allclose(evaluation.wilson_interval(k, n), (ci.low, ci.high), atol=1e-7)
  np.testing.assert_allclose(evaluation.wilson_interval(float(k), n), (ci.low, ci.high), atol=1e-7)


def test_wilson_interval_of_no_episodes_is_nan():
  assert np.all(np.isnan(evaluation.wilson_interval(0, 0)))


# --------------------------------------------------------------------------- mass-dependent model


@pytest.fixture(scope="module")
def env():
  from mjx_capture.config import EnvConfig
  from mjx_capture.task.env import CaptureEnv
  return CaptureEnv(EnvConfig())


def test_model_for_episode_mass_equals_c_mujoco_set_const(env):
  """mj_setConst on the C model with the new mass and inertia is the reference for every body's
  and dof's inverse weight (only the target's should move), at the ends and inside the range."""
  sc, t = env.scene, env.scene.ids.target_body
  lo, hi = env.cfg.randomization.target_mass_range
  model_for_episode = jax.jit(env.model_for_episode)
  for mass in (lo, hi, sc.target_mass0, lo + 0.137 * (hi - lo), lo + 0.81 * (hi - lo)):
    m = sc.mj_model.__copy__()
    m.body_mass[t] = mass
    m.body_inertia[t] = mass * sc.target_unit_inertia
    mujoco.mj_setConst(m, mujoco.MjData(m))
    mx = model_for_episode(jnp.float32(mass))
    for field in ("body_mass", "body_inertia", "body_invweight0", "dof_invweight0"):
      np.testing.assert_allclose(np.asarray(getattr(mx, field)), getattr(m, field), rtol=1e-5, atol=1e-7,
                                 err_msg=f"{field} at mass {mass}")
