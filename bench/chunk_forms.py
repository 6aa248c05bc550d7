"""The multi-seed training chunk in three forms, timed in the warm-up and after it.

  python bench/chunk_forms.py --preset gpu_demo --seeds 3 --form shared   [--out bench/results.csv]
  python bench/chunk_forms.py --preset gpu_demo --seeds 3 --form vmapped  [--out ...]
  python bench/chunk_forms.py --preset gpu_demo --seeds 3 --form lockstep [--out ...]

`shared` is Trainer.train_chunk for seeds > 1 (Trainer.chunk_seeds: the one-seed chunk vmapped
with the step counters, which all seeds share, unbatched, so the warm-up's scripted actions and
the updates stay conds). `vmapped` is the form it replaced, jit(vmap(one-seed chunk)): there the
phase's predicates are batched and each cond runs both branches as a select (updates in every
warm-up iteration, the scripted controller in every later one). `lockstep` was the first fix
tried: the scan outside the seed axis, each iteration vmapped with the counters shared. All three
compute the same values (to float rounding; tests/test_seeds.py). Run each form as its own
process, one after the other: each compiles, then times --chunks chunks of the warm-up (the
preset's learning_starts) and --chunks after it, each chunk timed to completion.
"""

from __future__ import annotations

import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from absl import app, flags  # noqa: E402

FLAGS = flags.FLAGS


def _define_flags():
  """Only when run as a script (absl's flags are global)."""
  flags.DEFINE_string("preset", "gpu_demo", "Trainer preset (its warm-up must span more than --chunks + 1 chunks).")
  flags.DEFINE_integer("seeds", 3, "Seeds in the program (> 1).")
  flags.DEFINE_enum("form", "shared", ["shared", "vmapped", "lockstep"], "Which chunk to time.")
  flags.DEFINE_integer("chunks", 5, "Chunks timed in each phase (after one untimed chunk that compiles).")
  flags.DEFINE_string("out", "", "Also append rows to this results.csv ('' = print only).")


def lockstep_chunk(tr, ts):
  """The scan outside the seed axis: each iteration vmapped over the seeds, the step counters
  shared (unbatched, as Trainer.chunk_seeds has them)."""
  import jax
  import jax.numpy as jnp

  axes = tr.seed_axes(ts)
  step = jax.vmap(tr.iteration, in_axes=(axes, None), out_axes=(axes, 0))
  ts, out = jax.lax.scan(step, tr.share_counters(ts), None, tr.cfg.train.iters_per_chunk)
  out = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), out)  # (iterations, seeds, ...) -> seeds first
  ts = tr.split_counters(ts)
  return ts, jax.vmap(tr.chunk_metrics)(ts, *out)


def main(_):
  import jax
  import numpy as np

  from bench import common
  from mjx_capture.config import preset
  from mjx_capture.task.env import CaptureEnv
  from mjx_capture.training.trainer import Trainer

  if FLAGS.seeds < 2:
    raise SystemExit("chunk_forms.py: --seeds must be > 1 (one seed has one form)")
  with common.config_errors_in_one_line("chunk_forms.py"):  # an unknown preset or a config it refuses
    cfg = preset(FLAGS.preset, env={"tactile": True}, train={"seeds": FLAGS.seeds})
  per_chunk, starts = cfg.train.steps_per_chunk, cfg.agent.learning_starts
  # Chunk k covers env steps [k, k + 1) * per_chunk; its updates start in the iteration whose
  # steps reach learning_starts. Pure warm-up: (k + 1) * per_chunk < starts; pure learning:
  # k * per_chunk >= starts; the chunk between is mixed and not timed.
  warm_chunks = -(-starts // per_chunk) - 1  # the pure warm-up chunks: ceil(starts / per_chunk) - 1
  if warm_chunks < FLAGS.chunks + 1:
    raise SystemExit(f"chunk_forms.py: the preset's warm-up holds {warm_chunks} whole chunks before its first "
                     f"update; --chunks {FLAGS.chunks} needs at least {FLAGS.chunks + 1}")
  tr = Trainer(cfg, CaptureEnv(cfg.env))
  chunk = {"shared": lambda: tr.train_chunk, "vmapped": lambda: jax.jit(jax.vmap(tr.chunk), donate_argnums=0),
           "lockstep": lambda: jax.jit(lambda ts: lockstep_chunk(tr, ts), donate_argnums=0)}[FLAGS.form]()
  ts = tr.init()
  t = time.perf_counter()
  ts, m = chunk(ts)
  jax.block_until_ready(m)
  compile_s = time.perf_counter() - t
  timed = {"warmup": [], "learning": []}
  done = 1
  while len(timed["learning"]) < FLAGS.chunks:
    phase = ("warmup" if (done + 1) * per_chunk < starts else
             "learning" if done * per_chunk >= starts else None)  # None: the mixed chunk
    t = time.perf_counter()
    ts, m = chunk(ts)
    jax.block_until_ready(m)
    if phase == "learning" or (phase == "warmup" and len(timed["warmup"]) < FLAGS.chunks):
      timed[phase].append(time.perf_counter() - t)
    done += 1
  name, n = f"chunk_forms/{FLAGS.preset}/{FLAGS.form}", cfg.train.num_envs
  rows = [(name, n, "first_chunk_s_incl_compile", compile_s)]
  for phase, ts_ in timed.items():
    med = float(np.median(ts_))
    rows += [(name, n, f"{phase}_chunk_s_median", med),
             (name, n, f"{phase}_env_steps_per_s_all_seeds", FLAGS.seeds * per_chunk / med)]
    print(f"{FLAGS.form:>8}  {phase:>8}: median chunk {med:.3f} s ({len(ts_)} chunks), "
          f"{FLAGS.seeds * per_chunk / med:,.0f} env steps/s for {FLAGS.seeds} seeds", flush=True)
  print(f"{common.device_name()}; first chunk (compile) {compile_s:.1f} s", flush=True)
  if FLAGS.out:
    common.append_rows(rows, FLAGS.out)


if __name__ == "__main__":
  _define_flags()
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
