"""The learner alone: SAC gradient updates per second, and transitions learned per second.

  python bench/update_rate.py --batch_sizes 1024,2048,4096,8192 [--updates 256] [--repeats 5]
  XLA_FLAGS=--xla_gpu_enable_command_buffer=... python bench/update_rate.py --tag cmdbuf
  python bench/update_rate.py --code_root=old_tree --tag old_code      # another checkout's learner

What is timed is the trainer's own update loop (training/trainer.py `update_loop`: draw the
minibatches from a full replay buffer, normalise, scan the agent's update), `--updates` updates
per jitted call, the agent built from the `--preset`'s learner config at each batch size with
`--hidden` networks. One call is compiled and run untimed first; the median of `--repeats` timed
calls is reported, and the work items of one iteration of the compiled update loop
(bench/common.py `loop_body_ops`: on a GPU about the kernel launches per update). No env is
stepped. A checkout whose trainer has no `update_loop` (before issue 18) is timed with the loop
it had: one draw per update inside the scan. `--profile_dir` traces one more call per batch size
and prints its kernels per update (bench/profile_summary.py); on a GPU it adds the rows
device_us_per_update_b<batch> (kernel time per update) and device_busy_share_b<batch> (that time
over the timed wall time per update: how much of the card's timeline the learner fills).
"""

from __future__ import annotations

import os
import sys
import time


def _code_root() -> None:
  """--code_root must take effect before mjx_capture is imported (absl parses later)."""
  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  for a in sys.argv[1:]:
    if a.startswith("--code_root="):
      root = os.path.abspath(a.split("=", 1)[1])
  sys.path.insert(0, root)
  sys.path.insert(1, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # bench/common


_code_root()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from absl import app, flags  # noqa: E402

FLAGS = flags.FLAGS
flags.DEFINE_list("batch_sizes", ["1024", "2048", "4096", "8192"], "Minibatch sizes to sweep.")
flags.DEFINE_list("hidden", ["256", "256"], "Actor and critic hidden sizes.")
flags.DEFINE_string("preset", "paper", "Preset whose learner config is used (batch and sizes overridden).")
flags.DEFINE_bool("layer_norm", False, "LayerNorm critics (the gpu preset's).")
flags.DEFINE_integer("updates", 256, "Updates per timed jitted call.")
flags.DEFINE_integer("repeats", 5, "Timed calls; the median is reported.")
flags.DEFINE_integer("unroll", 1, "update_unroll of the scan over updates (new code only).")
flags.DEFINE_integer("obs_size", 40, "Observation size (40: tactile).")
flags.DEFINE_integer("buffer", 200_000, "Filled replay transitions sampled from.")
flags.DEFINE_string("code_root", "", "Checkout whose mjx_capture is timed (default: this one).")
flags.DEFINE_string("tag", "", "Suffix of the benchmark name.")
flags.DEFINE_string("profile_dir", "", "Also trace one more call per batch size with jax.profiler into "
                    "<dir>/<benchmark>_b<batch>/ and print where its device time goes (bench/profile_summary.py).")
flags.DEFINE_multi_string("agent_set", [], "Another learner config field as name=JSON value, repeatable: "
                          "--agent_set=flat_optimizer=true --agent_set=network_precision=\"default\".")
flags.DEFINE_string("out", "", "Append rows to this results.csv ('' = print only).")


def learner_config(batch: int):
  from mjx_capture import config

  section = "agent" if "agent" in config.PRESETS["paper"] else "sac"  # checkouts before issue 13
  hidden = tuple(int(h) for h in FLAGS.hidden)
  overrides = {}
  if FLAGS.agent_set:  # this checkout's bench only: --code_root's may predate parse_overrides
    from bench import common
    overrides = common.parse_overrides(FLAGS.agent_set)
  cfg = config.preset(FLAGS.preset, **{section: {**overrides,
                                                 "batch_size": batch, "actor_hidden": hidden,
                                                 "critic_hidden": hidden, "critic_layer_norm": FLAGS.layer_norm,
                                                 "buffer_size": max(FLAGS.buffer, batch)}})
  return cfg.agent


def full_buffer(n: int, obs: int, act: int, key):
  from mjx_capture.agents import replay

  ks = jax.random.split(key, 4)
  data = replay.Transition(
      obs=jax.random.normal(ks[0], (n, obs)), action=jax.random.uniform(ks[1], (n, act), minval=-1, maxval=1),
      reward=jax.random.normal(ks[2], (n,)), next_obs=jax.random.normal(ks[3], (n, obs)),
      discount=jnp.ones((n,)), mask=jnp.ones((n,)))
  return replay.ReplayState(data, jnp.zeros((), jnp.int32), jnp.asarray(n, jnp.int32))


def make_loop(agent, batch: int):
  from mjx_capture.agents import replay
  from mjx_capture.training import trainer

  if hasattr(trainer, "update_loop"):
    def run(state, buffer, key):
      return trainer.update_loop(agent, state, buffer, key, FLAGS.updates, batch, unroll=FLAGS.unroll)
  else:
    def run(state, buffer, key):
      def one(s, k):
        return agent.update(s, replay.sample(buffer, k, batch), jax.random.fold_in(k, 1))
      s, m = jax.lax.scan(one, state, jax.random.split(key, FLAGS.updates))
      return s, jax.tree.map(jnp.mean, m)
  return jax.jit(run, donate_argnums=0)


def profile(run, state, buffer, key, name: str, batch: int, ups: float) -> list[tuple]:
  """Traces one more call under jax.profiler, after the timed ones; prints its kernels per update
  and returns the results.csv rows bench/profile_summary.rows makes of the trace."""
  from bench import profile_summary

  trace_dir = os.path.join(FLAGS.profile_dir, f"{name}_b{batch}")
  key = jax.block_until_ready(jax.random.fold_in(key, FLAGS.repeats + 1))  # not inside the trace
  with jax.profiler.trace(trace_dir):
    state, m = run(state, buffer, key)
    jax.block_until_ready(m)
  ops, rows = profile_summary.rows(profile_summary.load(profile_summary.find_trace(trace_dir)), name, batch,
                                   FLAGS.updates, ups)
  print(profile_summary.report(ops), flush=True)
  if not ops and jax.default_backend() == "gpu":
    print("warning: a GPU trace without device kernels: the profiler (CUPTI) recorded none", flush=True)
  return rows


def main(_):
  from bench import common
  from mjx_capture import agents

  if FLAGS.agent_set and FLAGS.code_root:
    raise app.UsageError("--agent_set times this checkout's learner options; leave out --code_root")

  device = common.device_name()
  print(f"device: {device}  jax {jax.__version__}  code {FLAGS.code_root or 'this checkout'}  "
        f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}", flush=True)
  print(f"{'batch':>6} {'compile_s':>9} {'updates/s':>10} {'ms/update':>9} {'transitions/s':>14} "
        f"{'ops/update':>14}", flush=True)
  rows, name = [], "update_rate" + (f"_{FLAGS.tag}" if FLAGS.tag else "")
  for batch in map(int, FLAGS.batch_sizes):
    with common.config_errors_in_one_line("update_rate.py"):  # an --agent_set the config refuses
      cfg = learner_config(batch)
    agent = agents.make(cfg, FLAGS.obs_size, 6)
    key = jax.random.PRNGKey(0)
    state = jax.tree.map(lambda x: jnp.array(x, copy=True), agent.init(key))  # no leaf shared: donated
    buffer = full_buffer(max(FLAGS.buffer, batch), FLAGS.obs_size, 6, key)
    t0 = time.perf_counter()
    run = make_loop(agent, batch).lower(state, buffer, key).compile()
    state, m = run(state, buffer, key)
    jax.block_until_ready(m)
    compile_s = time.perf_counter() - t0
    ops = common.loop_body_ops(run.as_text()) / min(FLAGS.unroll, FLAGS.updates)  # an iteration runs `unroll`
    times = []
    for r in range(FLAGS.repeats):
      t0 = time.perf_counter()
      state, m = run(state, buffer, jax.random.fold_in(key, r + 1))
      jax.block_until_ready(m)
      times.append(time.perf_counter() - t0)
    ups = FLAGS.updates / float(np.median(times))
    print(f"{batch:>6} {compile_s:>9.1f} {ups:>10,.0f} {1e3 / ups:>9.3f} {ups * batch:>14,.0f} {ops:>14.0f}",
          flush=True)
    rows += [(name, "", f"updates_per_s_b{batch}", ups), (name, "", f"transitions_per_s_b{batch}", ups * batch),
             (name, "", f"ops_per_update_b{batch}", ops)]
    if FLAGS.profile_dir:
      rows += profile(run, state, buffer, key, name, batch, ups)
  if FLAGS.out:
    common.append_rows(rows, FLAGS.out, device=device)


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
