"""bench/common.py `loop_body_ops`: the work items of one iteration of a compiled program's loop
(update_rate.py's kernels-per-update figure), counted on programs whose count is known."""

import jax
import jax.numpy as jnp
import pytest

from bench import common


def _ops(body, carry, steps=8):
  fn = jax.jit(lambda c: jax.lax.scan(lambda c, _: (body(c), None), c, None, steps)[0])
  return common.loop_body_ops(fn.lower(carry).compile().as_text())


def _chain(m):
  def body(c):
    for _ in range(m):
      c = jnp.tanh(c @ c)
    return c
  return body


def test_each_product_and_its_activation_count_once_per_iteration():
  """On the CPU (jax 0.11.2's XLA, which does not fuse a product with what follows it) a product
  is its own item and its tanh a fusion: m of them cost 2m items, plus the loop counter's. The
  loop's trip count does not change the count."""
  x = jnp.ones((4, 4))
  counts = [_ops(_chain(m), x) for m in (1, 2, 5)]
  assert counts[1] - counts[0] == 2 and counts[2] - counts[0] == 8, counts
  assert _ops(_chain(2), x, steps=50) == counts[1]


def test_a_conditional_counts_the_work_of_both_branches():
  x = jnp.ones((4, 4))
  plain = _ops(_chain(1), x)

  def body(c):
    c = jnp.tanh(c @ c)
    return jax.lax.cond(c[0, 0] > 0, _chain(2), _chain(3), c)

  assert _ops(body, x) == plain + 2 * 2 + 2 * 3 + 1  # both branches, and the predicate's fusion


def test_an_inner_loop_counts_its_body_once_whatever_its_trip_count():
  x = jnp.ones((4, 4))

  def body(trips):
    return lambda c: jax.lax.fori_loop(0, trips, lambda i, c: _chain(2)(c), jnp.tanh(c @ c))

  counts = [_ops(body(trips), x) for trips in (3, 9)]
  assert counts[0] == counts[1] > _ops(_chain(1), x) + 2 * 2  # the inner body's items are in it


def test_a_computation_the_text_does_not_define_is_refused():
  text = jax.jit(lambda c: jax.lax.fori_loop(0, 3, lambda i, c: jnp.tanh(c), c)).lower(jnp.ones(3)).compile().as_text()
  body = text.split("body=", 1)[1].split(",")[0].lstrip("%")
  with pytest.raises(ValueError, match="does not define"):
    common.loop_body_ops(text.replace(f"body=%{body}", "body=%gone"))


def test_a_program_without_a_loop_is_refused():
  text = jax.jit(lambda c: c * 2).lower(jnp.ones(3)).compile().as_text()
  with pytest.raises(ValueError, match="no while loop"):
    common.loop_body_ops(text)


def test_both_spellings_of_a_conditionals_branches_count_alike():
  """XLA prints a two-way conditional's branches as branch_computations={a, b} (what jax 0.11.2
  compiles) or as true_computation=a, false_computation=b (a predicate's form in other HLO
  text); either way both branches count."""
  import re

  def body(c):
    return jax.lax.cond(c[0, 0] > 0, _chain(2), _chain(3), jnp.tanh(c @ c))

  fn = jax.jit(lambda c: jax.lax.scan(lambda c, _: (body(c), None), c, None, 4)[0])
  text = fn.lower(jnp.ones((4, 4))).compile().as_text()
  pattern = re.compile(r"branch_computations=\{%?([\w.\-]+), %?([\w.\-]+)\}")
  assert len(pattern.findall(text)) == 1
  predicate_form = pattern.sub(r"true_computation=%\1, false_computation=%\2", text)
  assert common.loop_body_ops(predicate_form) == common.loop_body_ops(text) > _ops(_chain(1), jnp.ones((4, 4)))


def test_time_chunks_counts_each_seeds_updates_not_their_sum():
  """bench/common.py `time_chunks` on a several-seed state (train_throughput.py --seeds): the
  updates per chunk are each seed's (the per-seed rate), whether the counter is a scalar (one
  seed) or has a seed axis."""
  from types import SimpleNamespace

  from flax import struct

  @struct.dataclass
  class Agent:
    updates: jax.Array

  @struct.dataclass
  class State:
    agent: Agent

  for updates in (jnp.int32(0), jnp.zeros((3,), jnp.int32)):
    chunk = jax.jit(lambda ts: (State(Agent(ts.agent.updates + 7)), {"loss": jnp.float32(0)}))
    compile_s, t, upd = common.time_chunks(SimpleNamespace(train_chunk=chunk), State(Agent(updates)), 3)
    assert upd == 7 and t > 0 and compile_s >= 0
