"""SAC against analytic values on probe problems, a small learning task, and no re-tracing."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from probe_envs import PointReach

from mjx_capture.agents.replay import Transition
from mjx_capture.agents.sac import losses as sac
from mjx_capture.config import RunConfig, SACConfig, TrainConfig
from mjx_capture.training.trainer import Trainer

# Temperature held (practically) fixed and tiny, so soft values equal plain values.
PROBE = SACConfig(actor_hidden=(64, 64), critic_hidden=(64, 64), actor_lr=1e-3, critic_lr=1e-3,
                  alpha_lr=1e-12, init_alpha=1e-4, gamma=0.9, tau=0.05, batch_size=256,
                  buffer_size=256, target_entropy=-1.0)


def _fit(make_batch, steps=1500, obs_size=1, action_size=1, cfg=PROBE):
  nets = sac.Networks(cfg, obs_size, action_size)
  update = sac.make_update(cfg, nets)

  @jax.jit
  def run(key):
    k0, k1 = jax.random.split(key)
    state = sac.init(cfg, nets, k0)

    def f(s, k):
      kb, ku = jax.random.split(k)
      return update(s, make_batch(kb), ku)
    return jax.lax.scan(f, state, jax.random.split(k1, steps))

  state, metrics = run(jax.random.PRNGKey(0))
  q = lambda o, a: nets.q(state.critic_params, jnp.asarray(o, jnp.float32), jnp.asarray(a, jnp.float32))
  return state, nets, q, metrics


def _batch(obs, act, reward, next_obs, discount):
  return Transition(obs, act, reward, next_obs, discount, jnp.ones_like(reward))


def test_constant_reward_terminal():
  def mk(k):
    o = jax.random.uniform(k, (256, 1), minval=-1)
    a = jax.random.uniform(jax.random.fold_in(k, 1), (256, 1), minval=-1)
    return _batch(o, a, jnp.ones(256), o, jnp.zeros(256))
  _, _, q, _ = _fit(mk)
  grid = np.linspace(-1, 1, 9)[:, None]
  np.testing.assert_allclose(np.asarray(q(grid, grid[::-1])), 1.0, atol=0.03)


def test_reward_equals_observation():
  def mk(k):
    o = jax.random.uniform(k, (256, 1), minval=-1)
    a = jax.random.uniform(jax.random.fold_in(k, 1), (256, 1), minval=-1)
    return _batch(o, a, o[:, 0], o, jnp.zeros(256))
  _, _, q, _ = _fit(mk, steps=2500)
  grid = np.linspace(-0.9, 0.9, 7)[:, None]
  np.testing.assert_allclose(np.asarray(q(grid, np.zeros_like(grid))), np.tile(grid[:, 0], (2, 1)), atol=0.05)


def _two_steps(k):
  """State 0 -> reward 0, then state 1 -> reward 1, terminal."""
  o = jax.random.bernoulli(k, 0.5, (256, 1)).astype(jnp.float32)
  a = jax.random.uniform(jax.random.fold_in(k, 1), (256, 1), minval=-1)
  first = o[:, 0] == 0
  return _batch(o, a, jnp.where(first, 0.0, 1.0), jnp.ones_like(o), jnp.where(first, 1.0, 0.0))


def test_two_step_discounting():
  """State 0 -> reward 0, then state 1 -> reward 1, terminal: Q(0) = gamma, Q(1) = 1."""
  _, _, q, _ = _fit(_two_steps, steps=3000)
  a = np.zeros((1, 1))
  np.testing.assert_allclose(np.asarray(q([[1.0]], a)), 1.0, atol=0.03)
  np.testing.assert_allclose(np.asarray(q([[0.0]], a)), PROBE.gamma, atol=0.04)


# The distributional critic (SACConfig.critic_atoms) on the same probes: atoms 0.1 apart.
DIST = SACConfig(**{**{f: getattr(PROBE, f) for f in ("actor_hidden", "critic_hidden", "actor_lr", "critic_lr",
                                                       "alpha_lr", "init_alpha", "gamma", "tau", "batch_size",
                                                       "buffer_size", "target_entropy")},
                    "critic_atoms": 31, "critic_v_min": -1.0, "critic_v_max": 2.0})


def test_distributional_two_step_discounting():
  """The two-step probe with a C51 critic: its means are Q(1) = 1, Q(0) = gamma."""
  _, _, q, _ = _fit(_two_steps, steps=3000, cfg=DIST)
  a = np.zeros((1, 1))
  np.testing.assert_allclose(np.asarray(q([[1.0]], a)), 1.0, atol=0.03)
  np.testing.assert_allclose(np.asarray(q([[0.0]], a)), PROBE.gamma, atol=0.04)


def test_distributional_critic_learns_the_return_distribution_not_only_its_mean():
  """A terminal reward of 1 with probability 0.3, else 0: each critic puts 0.7 on the atom at 0
  and 0.3 on the atom at 1 (what a scalar critic cannot show), and its mean is 0.3. One step
  from it (reward 0, discount gamma): 0.7 at 0 and 0.3 at gamma, which lies between atoms and
  is split between its two neighbours."""
  def mk(k):
    o = jax.random.bernoulli(k, 0.5, (256, 1)).astype(jnp.float32)
    a = jax.random.uniform(jax.random.fold_in(k, 1), (256, 1), minval=-1)
    last = o[:, 0] == 1
    r = jnp.where(last, jax.random.bernoulli(jax.random.fold_in(k, 2), 0.3, (256,)).astype(jnp.float32), 0.0)
    return _batch(o, a, r, jnp.ones_like(o), jnp.where(last, 0.0, 1.0))
  state, nets, q, _ = _fit(mk, steps=3000, cfg=DIST)
  z = np.asarray(nets.support)
  p = np.asarray(jax.nn.softmax(nets.critic.apply(state.critic_params, jnp.array([[1.0], [0.0]]),
                                                  jnp.zeros((2, 1))), axis=-1))  # (2 critics, 2 states, K)
  at = lambda v: int(np.argmin(np.abs(z - v)))
  np.testing.assert_allclose(p[:, 0, at(0.0)], 0.7, atol=0.05)
  np.testing.assert_allclose(p[:, 0, at(1.0)], 0.3, atol=0.05)
  np.testing.assert_allclose(np.asarray(q([[1.0]], [[0.0]])), 0.3, atol=0.04)
  np.testing.assert_allclose(np.asarray(q([[0.0]], [[0.0]])), 0.3 * PROBE.gamma, atol=0.04)
  lo = at(0.9)  # gamma = 0.9 falls on an atom at spacing 0.1: all its mass there
  np.testing.assert_allclose(p[:, 1, lo], 0.3, atol=0.05)


def test_action_dependent_reward_and_policy_optimum():
  """Reward -(a - 0.5)^2, one step: Q(s, a) equals it and the actor's mean action -> 0.5."""
  def mk(k):
    o = jnp.zeros((256, 1))
    a = jax.random.uniform(jax.random.fold_in(k, 1), (256, 1), minval=-1)
    return _batch(o, a, -(a[:, 0] - 0.5) ** 2, o, jnp.zeros(256))
  state, nets, q, _ = _fit(mk, steps=3000)
  acts = np.linspace(-1, 1, 9)[:, None]
  expected = np.tile(-(acts[:, 0] - 0.5) ** 2, (2, 1))
  np.testing.assert_allclose(np.asarray(q(np.zeros_like(acts), acts)), expected, atol=0.05)
  mean, _ = nets.actor.apply(state.actor_params, jnp.zeros((1, 1)))
  assert abs(float(jnp.tanh(mean[0, 0])) - 0.5) < 0.1


def test_temperature_tuning_moves_toward_target_entropy():
  cfg = SACConfig(actor_hidden=(32,), critic_hidden=(32,), batch_size=64, buffer_size=64,
                  alpha_lr=1e-2, target_entropy=-1.0)

  def mk(k):
    o = jnp.zeros((64, 1))
    a = jax.random.uniform(k, (64, 1), minval=-1)
    return _batch(o, a, jnp.zeros(64), o, jnp.zeros(64))
  _, _, _, m = _fit(mk, steps=400, cfg=cfg)
  # A zero reward leaves the max-entropy policy (entropy > target): alpha must shrink.
  assert float(m["alpha"][-1]) < float(m["alpha"][0]) * 0.5


@pytest.fixture(scope="module")
def reach_trainer():
  cfg = RunConfig(
      agent=SACConfig(actor_hidden=(64, 64), critic_hidden=(64, 64), batch_size=128,
                    buffer_size=20_000, utd=0.25, learning_starts=1000, actor_lr=1e-3,
                    critic_lr=1e-3),
      train=TrainConfig(num_envs=16, iters_per_chunk=125, total_steps=24_000))
  return Trainer(cfg, PointReach())


def test_sac_learns_point_reach_without_retracing(reach_trainer):
  tr = reach_trainer
  ts = tr.init(jax.random.PRNGKey(1))
  key = jax.random.PRNGKey(7)
  before = float(tr.evaluate(ts.agent.actor_params, ts.obs_stats, key, 64)["mean_total"].mean())
  while int(ts.env_steps) < tr.cfg.train.total_steps:
    ts, m = tr.train_chunk(ts)
  after = float(tr.evaluate(ts.agent.actor_params, ts.obs_stats, key, 64)["mean_total"].mean())
  assert tr.trace_count == 1, "train_chunk re-traced"
  # 4 updates per iteration of 16 envs (utd 0.25), from the first iteration that ends at or
  # beyond learning_starts: iterations 63 (1,008 transitions) to 1,500.
  n, iters = tr.cfg.train.num_envs, tr.cfg.train.total_steps // tr.cfg.train.num_envs
  first = -(-tr.cfg.agent.learning_starts // n)
  assert int(ts.agent.updates) == (iters - first + 1) * 4
  # Optimal mean per-step reward is ~0.9 (the first steps are spent reaching the origin).
  assert before < 0.5 and after > 0.8, (before, after)


def test_flat_optimizer_takes_the_same_steps_as_per_leaf_adam():
  """optax.flatten's Adam on the raveled parameters is the per-leaf Adam, element for element:
  after 50 updates of a probe fit the actor, both critics, their targets and the temperature
  agree to float rounding."""
  import dataclasses

  def mk(k):
    o = jax.random.uniform(k, (256, 1), minval=-1)
    return _batch(o, jax.random.uniform(jax.random.fold_in(k, 1), (256, 1), minval=-1), o[:, 0],
                  o, jnp.full((256,), 0.9))

  cfg = dataclasses.replace(PROBE, alpha_lr=3e-4, init_alpha=0.1)
  per_leaf, _, _, _ = _fit(mk, steps=50, cfg=cfg)
  flat, _, _, _ = _fit(mk, steps=50, cfg=dataclasses.replace(cfg, flat_optimizer=True))
  for field in ("actor_params", "critic_params", "target_critic_params", "log_alpha"):
    for a, b in zip(jax.tree.leaves(getattr(per_leaf, field)), jax.tree.leaves(getattr(flat, field))):
      np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6, err_msg=field)
  assert jax.tree.leaves(flat.critic_opt)[1].ndim == 1  # the moments are one vector
  start = sac.init(cfg, sac.Networks(cfg, 1, 1), jax.random.split(jax.random.PRNGKey(0))[0])
  moved = np.abs(np.asarray(jax.tree.leaves(flat.actor_params)[0]) - np.asarray(jax.tree.leaves(start.actor_params)[0]))
  assert moved.max() > 1e-3  # the updates did something to compare


def test_flat_optimizer_clips_by_the_same_global_norm():
  """With gradient clipping, one sequence of gradients (some above the clip, some below) gives
  the same parameter steps flat and per leaf. (Inside a training loop the two drift apart by
  rounding: the norm sums in another order and Adam magnifies it where moments are small.)"""
  params = {"a": {"w": jnp.ones((5, 3)), "b": jnp.zeros(3)}, "c": jnp.full((2, 2), 0.5)}
  per_leaf, flat = sac._adam(1e-3, 0.5, False), sac._adam(1e-3, 0.5, True)
  s1, s2 = per_leaf.init(params), flat.init(params)
  for i in range(20):
    k = jax.random.PRNGKey(i)
    grads = jax.tree.map(lambda p, j: jax.random.normal(jax.random.fold_in(k, j), p.shape) * (0.05 if i % 2 else 3.0),
                         params, {"a": {"w": 0, "b": 1}, "c": 2})
    u1, s1 = per_leaf.update(grads, s1, params)
    u2, s2 = flat.update(grads, s2, params)
    for a, b in zip(jax.tree.leaves(u1), jax.tree.leaves(u2)):
      np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-9)
    assert jax.tree.structure(u2) == jax.tree.structure(params)


@pytest.mark.parametrize("order", ["sb3", "brax"])
def test_update_order_says_which_critics_the_actor_steps_on(order):
  """One update of each SACConfig.update_order against the same step built by hand from the loss
  functions and optax: the critics' step is the same in both; the actor's is taken on the stepped
  critics (sb3) or on those the update started from (brax). So with "brax" the reward, which
  reaches the actor only through the critics' step, does not move the actor's step."""
  import dataclasses

  import optax

  cfg = dataclasses.replace(PROBE, update_order=order, alpha_lr=3e-4, init_alpha=0.1)
  nets = sac.Networks(cfg, 2, 1)
  update = jax.jit(sac.make_update(cfg, nets))
  state = sac.init(cfg, nets, jax.random.PRNGKey(3))
  k = jax.random.split(jax.random.PRNGKey(4), 4)
  o = jax.random.uniform(k[0], (256, 2), minval=-1)
  batch = _batch(o, jax.random.uniform(k[1], (256, 1), minval=-1), jax.random.normal(k[2], (256,)),
                 o[::-1], jnp.full((256,), 0.9))
  new, metrics = update(state, batch, k[3])

  critic_loss, actor_loss, _ = sac.make_losses(cfg, nets)
  actor_opt, critic_opt, _ = sac.make_optimizers(cfg)
  k_critic, k_actor = jax.random.split(k[3])
  alpha = jnp.exp(state.log_alpha)
  grad = jax.grad(lambda p: critic_loss(p, state.target_critic_params, state.actor_params, alpha, batch,
                                        k_critic)[0])(state.critic_params)
  step, _ = critic_opt.update(grad, state.critic_opt, state.critic_params)
  critics = optax.apply_updates(state.critic_params, step)
  on = critics if order == "sb3" else state.critic_params
  loss, grad = jax.value_and_grad(lambda p: actor_loss(p, on, alpha, batch, k_actor)[0])(state.actor_params)
  step, _ = actor_opt.update(grad, state.actor_opt, state.actor_params)
  actor = optax.apply_updates(state.actor_params, step)
  off = state.critic_params if order == "sb3" else critics  # the other order's critics
  assert float(metrics["actor_loss"]) == pytest.approx(float(loss), rel=1e-5)
  assert abs(float(actor_loss(state.actor_params, off, alpha, batch, k_actor)[0]) - float(loss)) > 1e-3
  for got, want in ((new.critic_params, critics), (new.actor_params, actor)):
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
      np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-7)

  other, _ = update(state, batch.replace(reward=batch.reward + 5.0), k[3])
  same_actor = all(np.array_equal(np.asarray(a), np.asarray(b))
                   for a, b in zip(jax.tree.leaves(new.actor_params), jax.tree.leaves(other.actor_params)))
  assert same_actor == (order == "brax")
  assert not np.allclose(np.asarray(jax.tree.leaves(new.critic_params)[0]),
                         np.asarray(jax.tree.leaves(other.critic_params)[0]))  # the reward moved the critics
  assert float(new.log_alpha) == float(other.log_alpha)  # the temperature follows the actor alone


def test_update_order_is_checked():
  from mjx_capture.config import ConfigError

  with pytest.raises(ConfigError, match="update_order must be one of sb3, brax, got 'jax'"):
    SACConfig(update_order="jax")
  with pytest.raises(ConfigError, match="network_precision must be one of"):
    SACConfig(network_precision="fp8")


def _numpy_layer_norm_grads(x, scale, bias, dy, eps=1e-6):
  """LayerNorm's output and its scale, bias and input gradients, by hand in float64."""
  x, scale, dy = (np.asarray(a, np.float64) for a in (x, scale, dy))
  mean = x.mean(-1, keepdims=True)
  var = (x * x).mean(-1, keepdims=True) - mean ** 2
  xhat = (x - mean) / np.sqrt(var + eps)
  dxhat = dy * scale
  dx = (dxhat - dxhat.mean(-1, keepdims=True) - xhat * (dxhat * xhat).mean(-1, keepdims=True)) / np.sqrt(var + eps)
  return xhat * scale + np.asarray(bias, np.float64), (dy * xhat).sum(0), dy.sum(0), dx


@pytest.mark.parametrize("rows", [1, 20, 128, 384, 1024])
def test_layer_norm_matches_flax_forward_and_numpy_gradients(rows):
  """networks.LayerNorm is flax's LayerNorm in the forward pass (same parameters, same values
  bit for bit op by op) and in its gradients to float rounding (against flax's and a float64
  derivation); its scale and bias gradients are summed in two stages (sum_rows) at whole blocks
  of SUM_ROWS_BLOCK rows, two or more."""
  import flax.linen as nn

  from mjx_capture.agents.sac import networks

  x = 2.0 * jax.random.normal(jax.random.PRNGKey(0), (rows, 48)) + 0.5
  ref = nn.LayerNorm().init(jax.random.PRNGKey(1), x)
  params = networks.LayerNorm().init(jax.random.PRNGKey(1), x)
  assert jax.tree.map(lambda a, b: (a.shape, bool((a == b).all())), ref, params) == \
      jax.tree.map(lambda a: (a.shape, True), ref)
  params = jax.tree.map(lambda a: a + 0.3 * jax.random.normal(jax.random.PRNGKey(2), a.shape), params)
  with jax.disable_jit():
    np.testing.assert_array_equal(networks.LayerNorm().apply(params, x), nn.LayerNorm().apply(params, x))
  dy = jax.random.normal(jax.random.PRNGKey(3), x.shape)
  y, vjp = jax.vjp(lambda p, x: networks.LayerNorm().apply(p, x), params, x)
  (grads, dx) = jax.jit(vjp)(dy)
  want_y, want_scale, want_bias, want_dx = _numpy_layer_norm_grads(
      x, params["params"]["scale"], params["params"]["bias"], dy)
  np.testing.assert_allclose(y, want_y, rtol=1e-5, atol=1e-5)
  np.testing.assert_allclose(grads["params"]["scale"], want_scale, rtol=1e-4, atol=1e-4)
  np.testing.assert_allclose(grads["params"]["bias"], want_bias, rtol=1e-4, atol=1e-4)
  np.testing.assert_allclose(dx, want_dx, rtol=1e-4, atol=1e-4)
  _, flax_vjp = jax.vjp(lambda p, x: nn.LayerNorm().apply(p, x), params, x)
  flax_grads, flax_dx = jax.jit(flax_vjp)(dy)
  jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5), grads, flax_grads)
  np.testing.assert_allclose(dx, flax_dx, rtol=1e-5, atol=1e-5)
  # The two stages reach the compiled gradient only where the rows are whole blocks (sum_rows).
  grad_hlo = jax.jit(lambda p: jax.grad(lambda p: jnp.sum(networks.LayerNorm().apply(p, x) * dy))(p)).lower(
      params).as_text()
  two_stage = rows % (networks.SUM_ROWS_BLOCK * jax.device_count()) == 0 and rows > networks.SUM_ROWS_BLOCK
  assert ("optimization_barrier" in grad_hlo) == two_stage


def test_sum_rows_is_the_column_sum_in_two_stages():
  from mjx_capture.agents.sac import networks

  for n in (1, 31, 128, 256, 300, 4096):
    g = np.random.default_rng(n).normal(size=(n, 3, 5)).astype(np.float32)
    got = jax.jit(networks.sum_rows)(g)
    np.testing.assert_allclose(got, g.astype(np.float64).sum(0), rtol=1e-5, atol=1e-4)
  hlo = jax.jit(networks.sum_rows).lower(jnp.ones((1024, 8))).as_text()
  assert hlo.count("reduce") >= 2 and "optimization_barrier" in hlo  # two sums, kept apart


def test_layer_norm_critics_keep_their_parameters_and_values():
  """The twin critics with networks.LayerNorm have the parameter tree, initial values and Q
  values of the same critics built on flax's LayerNorm (checkpoints load across the change)."""
  import flax.linen as nn

  from mjx_capture.agents.sac import networks

  class FlaxMLP(nn.Module):
    hidden: tuple
    out: int
    layer_norm: bool = True

    @nn.compact
    def __call__(self, x):
      for h in self.hidden:
        x = nn.relu(nn.LayerNorm()(nn.Dense(h)(x)))
      return nn.Dense(self.out)(x)

  obs, act = jax.random.normal(jax.random.PRNGKey(4), (64, 40)), jax.random.uniform(jax.random.PRNGKey(5), (64, 6))
  x = jnp.concatenate([obs, act], -1)
  ours = networks.MLP((32, 32), 1, True).init(jax.random.PRNGKey(6), x)
  theirs = FlaxMLP((32, 32), 1).init(jax.random.PRNGKey(6), x)
  assert jax.tree.structure(ours) == jax.tree.structure(theirs)
  jax.tree.map(np.testing.assert_array_equal, ours, theirs)
  np.testing.assert_allclose(networks.MLP((32, 32), 1, True).apply(ours, x), FlaxMLP((32, 32), 1).apply(theirs, x),
                             rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("rows", [300, 1024])
def test_layer_norm_twin_critics_have_flax_gradients(rows):
  """The twin critics (one nn.vmap ensemble) with networks.LayerNorm against the same ensemble
  built on flax's LayerNorm: the same Q values and parameter gradients to float rounding, at a
  batch of whole blocks (1024: two stages) and one that is not (300: one stage)."""
  import flax.linen as nn

  from mjx_capture.agents.sac import networks

  class FlaxMLP(nn.Module):
    @nn.compact
    def __call__(self, x):
      for h in (64, 64):
        x = nn.relu(nn.LayerNorm()(nn.Dense(h)(x)))
      return nn.Dense(1)(x)

  class FlaxTwins(nn.Module):
    @nn.compact
    def __call__(self, obs, action):
      x = jnp.concatenate([obs, action], axis=-1)
      ensemble = nn.vmap(FlaxMLP, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None,
                         out_axes=0, axis_size=2)
      return ensemble(name="q")(x)[..., 0]

  obs, act = jax.random.normal(jax.random.PRNGKey(7), (rows, 40)), jax.random.uniform(jax.random.PRNGKey(8), (rows, 6))
  critic = networks.TwinCritic((64, 64), True)
  params = networks.init_twins(critic, jax.random.PRNGKey(9), obs[:1], act[:1])
  params = jax.tree.map(lambda a: a + 0.1 * jax.random.normal(jax.random.PRNGKey(10), a.shape), params)
  target = jax.random.normal(jax.random.PRNGKey(11), (2, rows))

  def loss(module):
    return jax.jit(jax.value_and_grad(lambda p: jnp.mean((module.apply(p, obs, act) - target) ** 2)))

  (ours, g_ours), (theirs, g_theirs) = loss(critic)(params), loss(FlaxTwins())(params)
  np.testing.assert_allclose(ours, theirs, rtol=1e-6)
  jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=2e-5, atol=1e-6), g_ours, g_theirs)


@pytest.mark.parametrize("rows", [1, 20, 384, 1024])
def test_dense_matches_flax_forward_and_numpy_gradients(rows):
  """networks.Dense is flax's Dense: the same parameters (names, shapes, initial values), the
  same outputs bit for bit op by op, and gradients equal to flax's and to float64 ones (x^T dy,
  the column sums of dy, dy W^T); the bias' column sum is taken in two stages (sum_rows) only at
  whole blocks of SUM_ROWS_BLOCK rows, two or more."""
  import flax.linen as nn

  from mjx_capture.agents.sac import networks

  x = jax.random.normal(jax.random.PRNGKey(0), (rows, 46))
  ref = nn.Dense(32).init(jax.random.PRNGKey(1), x)
  params = networks.Dense(32).init(jax.random.PRNGKey(1), x)
  assert jax.tree.structure(ref) == jax.tree.structure(params)
  jax.tree.map(np.testing.assert_array_equal, ref, params)
  params = jax.tree.map(lambda a: a + 0.3 * jax.random.normal(jax.random.PRNGKey(2), a.shape), params)
  with jax.disable_jit():
    np.testing.assert_array_equal(networks.Dense(32).apply(params, x), nn.Dense(32).apply(params, x))
  dy = jax.random.normal(jax.random.PRNGKey(3), (rows, 32))
  _, vjp = jax.vjp(lambda p, x: networks.Dense(32).apply(p, x), params, x)
  grads, dx = jax.jit(vjp)(dy)
  x64, dy64 = np.asarray(x, np.float64), np.asarray(dy, np.float64)
  w64 = np.asarray(params["params"]["kernel"], np.float64)
  np.testing.assert_allclose(grads["params"]["kernel"], x64.T @ dy64, rtol=1e-4, atol=1e-4)
  np.testing.assert_allclose(grads["params"]["bias"], dy64.sum(0), rtol=1e-4, atol=1e-4)
  np.testing.assert_allclose(dx, dy64 @ w64.T, rtol=1e-4, atol=1e-4)
  _, flax_vjp = jax.vjp(lambda p, x: nn.Dense(32).apply(p, x), params, x)
  flax_grads, flax_dx = jax.jit(flax_vjp)(dy)
  jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5), grads, flax_grads)
  np.testing.assert_allclose(dx, flax_dx, rtol=1e-5, atol=1e-5)
  grad_hlo = jax.jit(lambda p: jax.grad(lambda p: jnp.sum(networks.Dense(32).apply(p, x) * dy))(p)).lower(
      params).as_text()
  two_stage = rows % (networks.SUM_ROWS_BLOCK * jax.device_count()) == 0 and rows > networks.SUM_ROWS_BLOCK
  assert ("optimization_barrier" in grad_hlo) == two_stage


def test_actor_keeps_flax_dense_parameters_and_actions():
  """The actor on networks.Dense has the parameter tree, initial values and outputs of the same
  actor on flax's Dense: checkpoints and exported policies from before it load and act alike."""
  import flax.linen as nn

  from mjx_capture.agents.sac import networks

  class MLP(nn.Module):  # flax names it MLP_0 inside the actor, as networks.MLP
    @nn.compact
    def __call__(self, x):
      for h in (64, 64):
        x = nn.relu(nn.Dense(h)(x))
      return nn.Dense(12)(x)

  class FlaxActor(nn.Module):
    @nn.compact
    def __call__(self, obs):
      mean, log_std = jnp.split(MLP()(obs), 2, axis=-1)
      return mean, jnp.clip(log_std, networks.LOG_STD_MIN, networks.LOG_STD_MAX)

  obs = jax.random.normal(jax.random.PRNGKey(4), (300, 40))
  ours = networks.Actor(6, (64, 64)).init(jax.random.PRNGKey(5), obs)
  theirs = FlaxActor().init(jax.random.PRNGKey(5), obs)
  assert jax.tree.structure(ours) == jax.tree.structure(theirs)
  jax.tree.map(np.testing.assert_array_equal, ours, theirs)
  with jax.disable_jit():
    jax.tree.map(np.testing.assert_array_equal, networks.Actor(6, (64, 64)).apply(theirs, obs),
                 FlaxActor().apply(theirs, obs))
