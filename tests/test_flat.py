"""agents/flat.py FlatLayout (one vector per pytree) against jax's ravel_pytree and optax.flatten,
and SACConfig.flat_optimizer's loop form (Agent.loop_form: each network's parameters one vector
through a loop of updates) against the same updates on the tree state."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from jax.flatten_util import ravel_pytree

from bench import common
from mjx_capture import agents, config
from mjx_capture.agents import replay
from mjx_capture.agents.flat import FlatLayout
from mjx_capture.training.trainer import update_loop


def _tree():
  k = jax.random.split(jax.random.PRNGKey(0), 3)
  return {"b": {"w": jax.random.normal(k[0], (5, 3)), "v": jax.random.normal(k[1], (3,))},
          "a": jax.random.normal(k[2], (2, 2, 2))}


def test_ravel_and_unravel_are_jax_ravel_pytree_and_invert_each_other():
  tree = _tree()
  layout = FlatLayout.of(jax.eval_shape(lambda: tree))  # from shapes alone
  flat = layout.ravel(tree)
  want, _ = ravel_pytree(tree)
  np.testing.assert_array_equal(flat, want)
  assert layout.size == flat.size == 5 * 3 + 3 + 8
  back = layout.unravel(flat)
  assert jax.tree.structure(back) == jax.tree.structure(tree)
  jax.tree.map(np.testing.assert_array_equal, back, tree)


def test_the_vector_is_in_optax_flattens_order():
  # optax.flatten's Adam state over the tree is an Adam state over this vector: one step of each
  # from the same gradients gives the same moments and the same parameter step.
  tree, grads = _tree(), jax.tree.map(lambda x: 0.1 * x + 0.3, _tree())
  layout = FlatLayout.of(tree)
  wrapped, plain = optax.flatten(optax.adam(1e-2)), optax.adam(1e-2)
  u1, s1 = wrapped.update(grads, wrapped.init(tree), tree)
  u2, s2 = plain.update(layout.ravel(grads), plain.init(layout.ravel(tree)), layout.ravel(tree))
  jax.tree.map(np.testing.assert_array_equal, s1, s2)
  np.testing.assert_array_equal(layout.ravel(u1), u2)


def test_mixed_dtypes_are_refused():
  with pytest.raises(ValueError, match="leaves of one dtype"):
    FlatLayout.of({"a": jnp.zeros(2), "b": jnp.zeros(2, jnp.int32)})


def _buffer(n=4096):
  ks = jax.random.split(jax.random.PRNGKey(1), 4)
  data = replay.Transition(obs=jax.random.normal(ks[0], (n, 40)),
                           action=jax.random.uniform(ks[1], (n, 6), minval=-1, maxval=1),
                           reward=jax.random.normal(ks[2], (n,)), next_obs=jax.random.normal(ks[3], (n, 40)),
                           discount=jnp.full((n,), 0.99), mask=jnp.ones((n,)))
  return replay.ReplayState(data, jnp.zeros((), jnp.int32), jnp.asarray(n, jnp.int32))


@pytest.mark.parametrize("agent_set", [
    {"update_order": "sb3", "critic_atoms": 51},
    {"update_order": "brax", "actor_ema": 0.99, "max_grad_norm": 1.0, "lr_decay_updates": 100}])
def test_flat_optimizers_loop_form_takes_the_tree_states_steps(agent_set):
  """16 updates of the gpu preset's learner in a loop, in flat_optimizer's loop form and as the
  tree state it comes from (the same agent without its loop form): the same state to float
  rounding, in the tree form, with fewer work items per update (the optimiser, its step and the
  Polyak average one pass per network). Both orders; the distributional critic; the averaged
  actor, the gradient clip (its chain's state) and the learning-rate schedule."""
  cfg = config.preset("gpu", agent={"batch_size": 256, "flat_optimizer": True, **agent_set}).agent
  agent = agents.make(cfg, 40, 6)
  assert agent.loop_form is not None
  assert agents.make(dataclasses.replace(cfg, flat_optimizer=False), 40, 6).loop_form is None
  tree_form = dataclasses.replace(agent, loop_form=None)
  state, buffer = agent.init(jax.random.PRNGKey(0)), _buffer()
  pack, _, unpack = agent.loop_form
  jax.tree.map(np.testing.assert_array_equal, unpack(pack(state)), state)
  outs, ops = [], []
  for a in (agent, tree_form):
    run = jax.jit(lambda s, a=a: update_loop(a, s, buffer, jax.random.PRNGKey(2), 16, 256)).lower(state).compile()
    ops.append(common.loop_body_ops(run.as_text()))
    outs.append(jax.device_get(run(state)))
  assert jax.tree.structure(outs[0]) == jax.tree.structure(outs[1])
  # Rounding apart only (2e-7 in most leaves): Adam's steps are scale-free, so where a moment is
  # near zero a rounding moves a whole step, and the distributional critic's choice of twin
  # flips with it (up to 2e-5 after 16 updates; 0.1% of a zero-started bias). So each leaf is
  # compared against its own largest value: a vector unravelled in another order is off by
  # about that value itself.
  for a, b in zip(jax.tree.leaves(outs[0]), jax.tree.leaves(outs[1])):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    assert np.max(np.abs(a - b), initial=0.0) <= 1e-2 * max(np.max(np.abs(b), initial=0.0), 1e-4)
  moved = np.abs(np.asarray(outs[0][0].actor_params["params"]["MLP_0"]["Dense_0"]["kernel"])
                 - np.asarray(state.actor_params["params"]["MLP_0"]["Dense_0"]["kernel"]))
  assert moved.max() > 1e-3 and int(outs[0][0].updates) == 16
  assert ops[0] < ops[1], ops


def test_the_loop_form_is_refused_without_flat_optimizer():
  # A per-leaf optimiser's state is a tree of moments, which the vectors' Adam cannot step.
  from mjx_capture.agents.sac import losses

  cfg = config.preset("gpu").agent
  with pytest.raises(ValueError, match="flat_optimizer's loop form"):
    losses.make_packed(cfg, losses.Networks(cfg, 40, 6))
