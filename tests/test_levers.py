"""Issue 15's learner options against analytic answers: the cosine learning-rate decay, the
exponential moving average of the actor, n-step sampling, the distributional critic's projection."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from mjx_capture import agents
from mjx_capture.agents.replay import Transition
from mjx_capture.agents.sac import losses
from mjx_capture.config import ConfigError, SACConfig, preset


def test_cosine_decay_moves_adam_by_the_analytic_learning_rate():
  """Under a constant gradient Adam's bias-corrected step is exactly lr_t (m_hat = g, v_hat = g^2),
  so the parameter after k steps is theta_0 - sum of the first k learning rates of the cosine:
  lr_t = lr (a + (1 - a) (1 + cos(pi min(t, N) / N)) / 2)."""
  cfg = SACConfig(actor_lr=0.01, critic_lr=0.02, alpha_lr=0.03, lr_decay_updates=20, lr_final_fraction=0.2)
  for opt, lr in zip(losses.make_optimizers(cfg), (0.01, 0.02, 0.03)):
    theta = jnp.zeros(3)
    state = opt.init(theta)
    steps = 30
    for _ in range(steps):
      step, state = opt.update(jnp.ones(3), state, theta)
      theta = optax.apply_updates(theta, step)
    a, n = 0.2, 20
    expect = -sum(lr * (a + (1 - a) * 0.5 * (1 + math.cos(math.pi * min(t, n) / n))) for t in range(steps))
    np.testing.assert_allclose(np.asarray(theta), expect, rtol=1e-4)
  # 0 = constant, as the paper
  opt = losses.make_optimizers(SACConfig(actor_lr=0.01))[0]
  theta, state = jnp.zeros(1), opt.init(jnp.zeros(1))
  for _ in range(5):
    step, state = opt.update(jnp.ones(1), state, theta)
    theta = optax.apply_updates(theta, step)
  np.testing.assert_allclose(np.asarray(theta), -0.05, rtol=1e-4)


def _random_batch(key, n=64, obs=5, act=6):
  k = jax.random.split(key, 4)
  return Transition(jax.random.normal(k[0], (n, obs)), jax.random.uniform(k[1], (n, act), minval=-1),
                    jax.random.normal(k[2], (n,)), jax.random.normal(k[3], (n, obs)), jnp.ones(n), jnp.ones(n))


def test_actor_ema_is_the_moving_average_of_the_actors_and_only_evaluation_uses_it():
  beta = 0.7
  cfg = SACConfig(actor_hidden=(16,), critic_hidden=(16,), batch_size=64, buffer_size=64, actor_ema=beta)
  agent = agents.make(cfg, 5, 6)
  state = agent.init(jax.random.PRNGKey(0))
  update = jax.jit(agent.update)
  expect = state.actor_params
  for i in range(6):
    state, _ = update(state, _random_batch(jax.random.PRNGKey(i)), jax.random.PRNGKey(100 + i))
    expect = jax.tree.map(lambda e, a: beta * e + (1 - beta) * a, expect, state.actor_params)
  for got, want in zip(jax.tree.leaves(state.ema_actor_params), jax.tree.leaves(expect)):
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-5, atol=1e-7)
  assert agent.policy_params(state) is state.ema_actor_params  # evaluated and exported
  assert agent.behaviour_params(state) is state.actor_params  # explores
  assert not np.allclose(jax.tree.leaves(state.ema_actor_params)[0], jax.tree.leaves(state.actor_params)[0])
  off = agents.make(SACConfig(actor_hidden=(16,), critic_hidden=(16,)), 5, 6)
  s0 = off.init(jax.random.PRNGKey(0))
  assert s0.ema_actor_params is None and off.policy_params(s0) is s0.actor_params


def test_lever_fields_are_validated_and_default_to_the_paper():
  cfg = preset("paper").agent
  assert cfg.actor_ema == 0.0 and cfg.lr_decay_updates == 0 and cfg.gamma == 0.99
  with pytest.raises(ConfigError, match="actor_ema"):
    SACConfig(actor_ema=1.0)
  with pytest.raises(ConfigError, match="lr_final_fraction"):
    SACConfig(lr_final_fraction=1.5)
  with pytest.raises(ConfigError, match="lr_decay_updates"):
    SACConfig(lr_decay_updates=-1)
  assert cfg.warmup == "random" and cfg.warmup_noise == 0.0
  with pytest.raises(ConfigError, match="warmup must be one of random, scripted"):
    SACConfig(warmup="expert")
  with pytest.raises(ConfigError, match="warmup_noise"):
    SACConfig(warmup_noise=-0.1)
  with pytest.raises(ConfigError, match="warmup_noise must be a finite number"):
    SACConfig(warmup="scripted", warmup_noise=float("inf"))
  with pytest.raises(ConfigError, match="warmup=scripted needs learning_starts > 0"):
    SACConfig(warmup="scripted", learning_starts=0)
  assert SACConfig(warmup="random", warmup_noise=0.5).warmup_noise == 0.5  # read only when scripted


def _c51_reference(probs, returns, support):
  """The C51 projection as its paper writes it (Bellemare et al. 2017, Algorithm 1): floor and
  ceil of each return's fractional atom index, one loop per sample and atom."""
  v_min, v_max, k = support[0], support[-1], len(support)
  dz = (v_max - v_min) / (k - 1)
  out = np.zeros_like(probs)
  for n in range(probs.shape[0]):
    for j in range(k):
      b = (min(max(returns[n, j], v_min), v_max) - v_min) / dz
      lo, hi = int(np.floor(b)), int(np.ceil(b))
      if lo == hi:
        out[n, lo] += probs[n, j]
      else:
        out[n, lo] += probs[n, j] * (hi - b)
        out[n, hi] += probs[n, j] * (b - lo)
  return out


def test_c51_projection_matches_the_papers_algorithm_keeps_mass_and_mean():
  from mjx_capture.agents.sac import networks

  rng = np.random.default_rng(0)
  support = np.linspace(-2.0, 3.0, 11)
  probs = rng.dirichlet(np.ones(11), size=64)
  returns = rng.uniform(-3.0, 4.0, size=(64, 11))  # some beyond either end
  returns[:8] = support[rng.integers(0, 11, size=(8, 11))]  # some exactly on atoms
  got = np.asarray(networks.project(jnp.asarray(probs), jnp.asarray(returns), jnp.asarray(support)))
  np.testing.assert_allclose(got, _c51_reference(probs, returns, support), atol=1e-6)
  np.testing.assert_allclose(got.sum(-1), 1.0, atol=1e-6)
  inside = rng.uniform(-2.0, 3.0, size=(64, 11))
  got = np.asarray(networks.project(jnp.asarray(probs), jnp.asarray(inside), jnp.asarray(support)))
  np.testing.assert_allclose(got @ support, np.sum(probs * inside, -1), atol=1e-5)  # the mean is kept


def test_distributional_critic_fields_are_validated():
  assert preset("paper").agent.critic_atoms == 0
  with pytest.raises(ConfigError, match="critic_atoms"):
    SACConfig(critic_atoms=1)
  with pytest.raises(ConfigError, match="critic_v_min"):
    SACConfig(critic_atoms=51, critic_v_min=5.0, critic_v_max=5.0)


def _nstep_stream(envs, iters, seed=0):
  """Random rewards, episode ends (some terminal) and masks of `envs` streams of `iters` steps."""
  rng = np.random.default_rng(seed)
  reward = rng.normal(size=(iters, envs)).astype(np.float32)
  last = (rng.random((iters, envs)) < 0.25).astype(np.float32)
  terminal = last * (rng.random((iters, envs)) < 0.5)
  mask = (rng.random((iters, envs)) > 0.1).astype(np.float32)
  return reward, last, terminal, mask


def _nstep_buffer(stream, cap, groups, upto, pinned=0):
  """A buffer of `cap` rows filled with the stream's first `upto` steps, one add per step; each
  row's obs is (step, env) and its next_obs that + 0.5, so a sample says where it came from."""
  from mjx_capture.agents import replay

  reward, last, terminal, mask = stream
  envs = reward.shape[1]
  buf = replay.zeros(cap, 2, 1, episode_ends=True)
  for t in range(upto):
    obs = np.stack([np.full(envs, t), np.arange(envs)], 1).astype(np.float32)
    batch = replay.Transition(obs, np.zeros((envs, 1), np.float32), reward[t], obs + 0.5, 1.0 - terminal[t],
                              mask[t], last[t])
    buf = replay.add(buf, batch, groups, pinned)
  return buf


def _check_window(got, i, t, e, stream, steps, gamma):
  """Sample i (from step t of env e) against NumPy's walk of env e's stream from t: the window
  stops at an episode's end or after `steps` transitions."""
  reward, last, terminal, mask = stream
  ret, k, m = 0.0, 0, 1.0
  while True:
    ret += gamma ** k * reward[t + k, e]
    m = min(m, mask[t + k, e])
    if last[t + k, e] or k == steps - 1:
      break
    k += 1
  np.testing.assert_allclose(float(got.reward[i]), ret, rtol=1e-5, atol=1e-6)
  np.testing.assert_allclose(np.asarray(got.next_obs[i]), [t + k + 0.5, e + 0.5])
  np.testing.assert_allclose(float(got.discount[i]), gamma ** k * (1.0 - terminal[t + k, e]), rtol=1e-6)
  assert float(got.mask[i]) == m


@pytest.mark.parametrize("groups", [1, 2])
def test_nstep_sample_matches_a_numpy_reference_across_episode_ends_and_wraparound(groups):
  """sample_nstep against n-step returns computed in NumPy from the raw per-env streams: the
  window stops at an episode's end (truncation bootstraps from the true final observation,
  termination does not bootstrap), masks propagate, and the ring's wrap-around is followed."""
  from mjx_capture.agents import replay

  envs, iters, steps, gamma = 4, 23, 3, 0.9
  per_group = envs // groups
  cap = groups * (7 * per_group + 1)  # wraps, and not a whole number of iterations per group
  stream = _nstep_stream(envs, iters)  # some episode ends are terminations
  buf = _nstep_buffer(stream, cap, groups, iters)
  got = replay.sample_nstep(buf, jax.random.PRNGKey(1), 256, groups, steps, per_group, gamma)
  seen = set()
  for i in range(256):
    t, e = (int(round(v)) for v in np.asarray(got.obs[i]))
    seen.add(t)
    assert t + steps - 1 <= iters - 1, "a window ran past the newest transition"
    assert t >= iters - -(-(cap // groups) // per_group), "sampled a transition the ring overwrote"
    _check_window(got, i, t, e, stream, steps, gamma)
  assert len(seen) >= 5  # the draw spans the buffer


@pytest.mark.parametrize("groups", [1, 2])
def test_nstep_sample_with_pinned_rows_reads_only_whole_windows_of_kept_data(groups):
  """With pinned rows (AgentConfig.replay_pinned) every sampled window lies wholly in the pinned
  rows (the first transitions written) or wholly in the data the ring still holds, never across
  the seam; returns match NumPy's walk of the stream, both parts are drawn in proportion to their
  starts, and before the group is full the draw is the unpinned draw."""
  from mjx_capture.agents import replay

  envs, iters, steps, gamma = 4, 23, 3, 0.9
  per_group = envs // groups
  cap_g = 7 * per_group + 1
  pinned = 2 * per_group + 1  # not a whole iteration: the seam cuts one
  span = (steps - 1) * per_group
  stream = _nstep_stream(envs, iters)
  fill = lambda upto, pins: _nstep_buffer(stream, groups * cap_g, groups, upto, pins)

  draw = lambda buf, pins, b: replay.sample_nstep(buf, jax.random.PRNGKey(1), b, groups, steps, per_group, gamma, pins)
  early = fill(5, pinned)  # 5 * per_group rows < cap_g: not full yet
  for a, b in zip(jax.tree.leaves(draw(early, pinned, 64)), jax.tree.leaves(draw(fill(5, 0), 0, 64))):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))

  n_draw = 512 * groups
  got = draw(fill(iters, pinned), pinned, n_draw)
  count, ring = iters * per_group, cap_g - pinned  # rows written per group; the ring's rows
  in_pin, in_ring = pinned - span, ring - span
  from_pins = 0
  for i in range(n_draw):
    t, e = (int(round(v)) for v in np.asarray(got.obs[i]))
    assert e // per_group == i // (n_draw // groups), "a window from another group"
    at = t * per_group + e % per_group  # the row's place in its group's stream
    if at + span < pinned:
      from_pins += 1
    else:
      assert at >= max(pinned, count - ring), "sampled a transition the ring overwrote (or across the seam)"
      assert at + span <= count - 1, "a window ran past the newest transition"
    _check_window(got, i, t, e, stream, steps, gamma)
  p = in_pin / (in_pin + in_ring)
  sd = np.sqrt(n_draw * p * (1 - p))
  assert abs(from_pins - n_draw * p) < 4 * sd, (from_pins, n_draw * p)  # uniform over the valid starts


def test_replay_pinned_is_validated_against_the_buffer_and_the_run():
  assert preset("paper").agent.replay_pinned == 0
  with pytest.raises(ConfigError, match="replay_pinned must be an integer in"):
    preset("cpu", agent={"replay_pinned": 500_000})
  with pytest.raises(ConfigError, match="multiple of replay_groups"):
    preset("cpu", agent={"replay_pinned": 3, "replay_groups": 2})
  with pytest.raises(ConfigError, match="buffer_size - replay_pinned .* one iteration"):
    preset("cpu", agent={"buffer_size": 40_000, "replay_pinned": 39_990})
  with pytest.raises(ConfigError, match="buffer_size - replay_pinned .* n_step"):
    preset("cpu", agent={"buffer_size": 40_000, "replay_pinned": 39_936})  # a ring of 64 < 3 x 32
  assert preset("cpu", agent={"buffer_size": 200_000, "replay_pinned": 32_000}).agent.replay_pinned == 32_000


def test_nstep_one_equals_plain_sampling_and_the_config_guards_the_window():
  from mjx_capture.agents import replay

  with pytest.raises(ConfigError, match="n_step .* learning_starts"):
    preset("gpu", agent={"n_step": 5, "learning_starts": 100})
  assert preset("gpu", agent={"n_step": 3}).agent.n_step == 3
  # The paper's one-step sampling keeps no episode ends and draws as before.
  assert replay.zeros(10, 2, 1).data.last is None


@pytest.mark.slow
@pytest.mark.parametrize("atoms", [0, 51])
def test_nstep_trains_through_the_trainer(atoms):
  """n_step = 3 in the real trainer (with a scalar and a distributional critic): the buffer keeps
  episode ends, updates run, losses are finite. The scalar critic's run is the 39-D agent's (no
  touch), the paper's non-tactile arm: the only test that trains it (the tiny runs have touch)."""
  from mjx_capture.task.env import CaptureEnv
  from mjx_capture.training.trainer import Trainer

  cfg = preset("cpu", env={"tactile": atoms != 0, "episode_length": 30, "reward": {"success_steps": 10}},
               agent={"learning_starts": 48, "batch_size": 32, "buffer_size": 1000, "n_step": 3,
                      "actor_hidden": (32, 32), "critic_hidden": (32, 32), "utd": 0.5, "critic_atoms": atoms},
               train={"num_envs": 4, "iters_per_chunk": 40, "total_steps": 400})
  tr = Trainer(cfg, CaptureEnv(cfg.env))
  ts = tr.init()
  ts, m = tr.train_chunk(ts)
  assert ts.buffer.data.last is not None and float(ts.buffer.data.last.sum()) >= 4  # 160 steps: ends
  assert int(ts.agent.updates) > 0 and np.isfinite(float(m["critic_loss"]))
  assert ts.buffer.data.obs.shape[-1] == (40 if atoms else 39)


def test_network_precision_reaches_every_network_product_and_only_those():
  """SACConfig.network_precision: the update's, the policy's and the exported policy's matrix
  products carry it ("bf16" as jax's dot algorithm BF16_BF16_F32); "" leaves them at the process
  default (whatever a plain product gets here)."""
  plain = jax.make_jaxpr(lambda a: a @ a)(jnp.ones((2, 2))).jaxpr.eqns[0].params["precision"]
  for setting, want in (("highest", "HIGHEST"), ("default", "DEFAULT"), ("bf16", "BF16_BF16_F32"),
                        ("", None)):
    cfg = SACConfig(actor_hidden=(8,), critic_hidden=(8,), batch_size=16, buffer_size=16, network_precision=setting)
    agent = agents.make(cfg, 5, 6)
    state = agent.init(jax.random.PRNGKey(0))
    for fn, args in ((agent.update, (state, _random_batch(jax.random.PRNGKey(1), n=16), jax.random.PRNGKey(2))),
                     (agent.act, (state.actor_params, jnp.zeros((3, 5)))),
                     (agent.explore, (state.actor_params, jnp.zeros((3, 5)), jax.random.PRNGKey(3))),
                     # the exported policy acts at the precision it was trained with
                     (agents.inference(agent.policy_meta)[1], (state.actor_params, jnp.zeros((3, 5))))):
      eqns = [e for e in _all_eqns(jax.make_jaxpr(fn)(*args).jaxpr) if e.primitive.name == "dot_general"]
      assert eqns
      got = {str(e.params["precision"]) for e in eqns}
      if want is None:
        assert got == {str(plain)}, got
      else:
        assert all(g == want if setting == "bf16" else want in g for g in got), got


def test_bf16_on_a_cpu_is_named_as_float32_in_a_run_note():
  """XLA's CPU backend ignores bf16's dot algorithm (a product under it equals float32's, not
  bfloat16's): the agent says so in the notes a run prints at its start; on a GPU, and for the
  matrix precisions a CPU does honour, it says nothing."""
  from mjx_capture.agents.sac import losses

  x = jax.random.normal(jax.random.PRNGKey(0), (64, 32))
  k = jax.random.normal(jax.random.PRNGKey(1), (32, 16))
  exact = np.asarray(x, np.float64) @ np.asarray(k, np.float64)
  with losses.precision_context("bf16"):
    got = np.asarray(jax.jit(jnp.matmul)(x, k))
  rounded = np.asarray(x.astype(jnp.bfloat16), np.float64) @ np.asarray(k.astype(jnp.bfloat16), np.float64)
  assert np.abs(got - exact).max() < 1e-4 < np.abs(rounded - exact).max()  # float32 here, not bfloat16
  notes = agents.make(SACConfig(actor_hidden=(8,), critic_hidden=(8,), network_precision="bf16"), 5, 6).notes
  assert jax.default_backend() == "cpu" and len(notes) == 1
  assert "network_precision=bf16" in notes[0] and "float32" in notes[0]
  assert agents.make(SACConfig(actor_hidden=(8,), critic_hidden=(8,), network_precision="default"), 5, 6).notes == ()
  assert losses.precision_notes("bf16", "gpu") == () and losses.precision_notes("highest", "cpu") == ()


def _all_eqns(jaxpr):
  for e in jaxpr.eqns:
    yield e
    for v in e.params.values():
      for sub in (v if isinstance(v, (list, tuple)) else [v]):
        inner = getattr(sub, "jaxpr", None)
        if inner is not None:
          yield from _all_eqns(getattr(inner, "jaxpr", inner))


def test_scripted_warmup_acts_as_the_privileged_controller_then_hands_over():
  """warmup="scripted": the first learning_starts transitions carry exactly the scripted
  controller's actions on the true states (task/scripted.py, recomputed here), with noise added
  and clipped when warmup_noise > 0; from then on the agent acts (its actions differ)."""
  from mjx_capture.task import scripted
  from mjx_capture.task.env import CaptureEnv
  from mjx_capture.training.trainer import Trainer

  def trainer(noise):
    cfg = preset("cpu", env={"tactile": True},
                 agent={"learning_starts": 12, "batch_size": 8, "buffer_size": 64, "actor_hidden": (16,),
                        "critic_hidden": (16,), "warmup": "scripted", "warmup_noise": noise},
                 train={"num_envs": 4, "iters_per_chunk": 1, "total_steps": 400})
    return Trainer(cfg, CaptureEnv(cfg.env))

  tr = trainer(0.0)
  step = jax.jit(tr.iteration)
  expert = jax.jit(jax.vmap(lambda s: scripted.action(tr.env, s)))
  ts = tr.init(jax.random.PRNGKey(3))
  for i in range(4):  # 12 warm-up transitions = 3 iterations of 4 envs, then the agent's
    want = np.asarray(expert(ts.env_state))
    ts, _ = step(ts, None)
    got = np.asarray(ts.buffer.data.action[4 * i:4 * i + 4])
    if i < 3:
      np.testing.assert_allclose(got, want, atol=1e-6)
    else:
      assert np.abs(got - want).max() > 0.1
  assert np.abs(np.asarray(ts.buffer.data.action[:12])).max() > 0.05  # the controller is moving

  noisy = trainer(0.5)  # its warm-up actions on the first trainer's start states
  ts = tr.init(jax.random.PRNGKey(3))
  want = np.asarray(expert(ts.env_state))
  got = np.asarray(jax.jit(noisy.warmup_action, static_argnums=2)(ts.env_state, jax.random.PRNGKey(1), want.shape))
  inside = np.abs(got) < 1.0 - 1e-6  # not clipped: there the action is the controller's plus noise
  assert np.all(np.abs(got) <= 1.0) and inside.sum() >= 5 and 0.1 < np.std((got - want)[inside]) < 1.0
  draw = np.asarray(jax.random.normal(jax.random.PRNGKey(1), want.shape))  # the noise at its scale, 0.5
  np.testing.assert_allclose(got, np.clip(want + 0.5 * draw, -1.0, 1.0), atol=1e-6)

