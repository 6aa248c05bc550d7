"""What XLA's compiler flags do to the env step: its compile time, its speed and its numerics.

  python bench/compile_flags.py [--variants=O2,O0,O1,cheap_llvm] [--programs=env_step,mjx_step,rollout] \
      [--repeats=1] [--out=bench/results.csv]

Each (variant, program, repeat) runs as its own process, one after another, with the variant's
flags added to XLA_FLAGS before JAX starts and the persistent compilation cache off, so that every
compile is paid in full and no two overlap. The programs, all of the tactile env:
- env_step: `jax.jit(jax.vmap(env.step))` on 4 envs, lowered then compiled (the compile timed);
- mjx_step: `jax.jit(jax.vmap(mjx.step))` of the scene's model alone: MJX's share of env_step;
- rollout: a 100-step `lax.scan` of env.step on 64 envs, random actions: its compile, its env steps/s (the second
  call, after one call of warm-up), and how far its final qpos lies from the default flags' (max
  absolute difference; the variant that changes numerics shows here before any test fails).
Every repeat's final qpos must equal the first's (a variant whose rollout is not deterministic is
reported, not averaged). Rows (with --out), stamped with the device the children ran on:
compile_cpu/{program}_{variant} compile_s (mean over repeats), and
env_cpu/rollout_random_{variant} env_steps_per_s (median over repeats) and qpos_max_abs_diff.
bench/RESULTS.md discusses them.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402
from absl import app, flags  # noqa: E402

# One source of truth for the variants: name -> the XLA flags it adds.
VARIANTS = {
    "O2": "",  # XLA's default backend optimisation level
    "O1": "--xla_backend_optimization_level=1",
    "O0": "--xla_backend_optimization_level=0",
    "cheap_llvm": "--xla_llvm_disable_expensive_passes=true",
}
ENVS = {"env_step": 4, "mjx_step": 4, "rollout": 64}  # program -> batch of envs
PROGRAMS = tuple(ENVS)
ROLLOUT_STEPS = 100

FLAGS = flags.FLAGS
flags.DEFINE_list("variants", list(VARIANTS), f"Flag variants, in this order: {', '.join(VARIANTS)}.")
flags.DEFINE_list("programs", list(PROGRAMS), f"Programs to compile: {', '.join(PROGRAMS)}.")
flags.DEFINE_integer("repeats", 1, "Processes per (variant, program); compile_s is their mean.")
flags.DEFINE_string("out", "", "Also append rows to this results.csv ('' = print only).")
flags.DEFINE_float("timeout_s", 600, "Give up on one process after this long.")
flags.DEFINE_string("child", "", "Internal: run one program in this process and print its JSON.")
flags.DEFINE_string("qpos_out", "", "Internal: where the rollout child saves its final qpos (.npy).")


def _child(program: str) -> dict:
  """One program, compiled and (rollout) run in this process; XLA_FLAGS are already set."""
  import jax
  import jax.numpy as jnp
  from mujoco import mjx

  from bench import common
  from mjx_capture.config import EnvConfig
  from mjx_capture.task.env import CaptureEnv

  env = CaptureEnv(EnvConfig(tactile=True))
  n = ENVS[program]
  state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), n))
  action = jnp.zeros((n, env.action_size))
  if program == "env_step":
    fn, args = jax.jit(jax.vmap(env.step)), (state, action)
  elif program == "mjx_step":
    model = env.scene.mjx_model
    fn, args = jax.jit(jax.vmap(lambda d: mjx.step(model, d))), (state.pipeline_state,)
  else:
    def roll(s):  # random actions (one fixed stream), so that the gripper moves and the dynamics are exercised
      def step(s, t):
        a = jax.random.uniform(jax.random.fold_in(jax.random.PRNGKey(1), t), action.shape, minval=-1.0, maxval=1.0)
        return jax.vmap(env.step)(s, a), None
      return jax.lax.scan(step, s, jnp.arange(ROLLOUT_STEPS))[0]
    fn, args = jax.jit(roll), (state,)
  t0 = time.perf_counter()
  lowered = fn.lower(*args)
  t1 = time.perf_counter()
  compiled = lowered.compile()
  out = {"lower_s": t1 - t0, "compile_s": time.perf_counter() - t1,
         "cache_enabled": bool(jax.config.jax_enable_compilation_cache), "device": common.device_name()}
  if program == "rollout":
    s = jax.block_until_ready(compiled(state))  # warm-up call
    t = time.perf_counter()
    s = jax.block_until_ready(compiled(s))
    out["env_steps_per_s"] = n * ROLLOUT_STEPS / (time.perf_counter() - t)
    np.save(FLAGS.qpos_out, np.asarray(s.pipeline_state.qpos))
  return out


def _run(variant: str, program: str, qpos_out: str) -> dict:
  # The CPU alone (the rows say compile_cpu), and no persistent cache: every compile paid in full.
  env = dict(os.environ, JAX_ENABLE_COMPILATION_CACHE="false", JAX_PLATFORMS="cpu")
  env["XLA_FLAGS"] = " ".join(f for f in (os.environ.get("XLA_FLAGS", ""), VARIANTS[variant]) if f)
  cmd = [sys.executable, os.path.abspath(__file__), f"--child={program}", f"--qpos_out={qpos_out}"]
  try:
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=FLAGS.timeout_s)
  except subprocess.TimeoutExpired:
    raise SystemExit(f"compile_flags.py: {program} under {variant} took over {FLAGS.timeout_s:.0f} s")
  lines = [ln for ln in done.stdout.splitlines() if ln.startswith("{")]
  if done.returncode != 0 or not lines:
    last = (done.stderr.strip().splitlines() or ["(no stderr)"])[-1][-300:]
    raise SystemExit(f"compile_flags.py: {program} under {variant} ended with rc {done.returncode}: {last}")
  out = json.loads(lines[-1])
  if out.pop("cache_enabled"):
    raise SystemExit(f"compile_flags.py: {program} under {variant} ran with the compilation cache on")
  return out


def _measure(work: str) -> tuple[list, str]:
  """Every (variant, program, repeat) as its own process; the rows to record and the device."""
  rows, qpos, devices = [], {}, set()
  for variant in sorted(FLAGS.variants, key=lambda v: v != "O2"):  # O2 first: the reference qpos
    for program in FLAGS.programs:
      runs = []
      for r in range(FLAGS.repeats):
        path = os.path.join(work, f"{variant}_{r}.npy")
        runs.append(_run(variant, program, path))
        devices.add(runs[-1].pop("device"))
        print(f"{variant:>10} {program:>8} #{r}: lower {runs[-1]['lower_s']:5.1f} s  compile "
              f"{runs[-1]['compile_s']:5.1f} s" + (f"  {runs[-1]['env_steps_per_s']:8,.0f} env steps/s"
                                                   if "env_steps_per_s" in runs[-1] else ""), flush=True)
      n = ENVS[program]
      rows.append((f"compile_cpu/{program}_{variant}", n, "compile_s", float(np.mean([x["compile_s"] for x in runs]))))
      if program == "rollout":
        repeats = [np.load(os.path.join(work, f"{variant}_{r}.npy")) for r in range(FLAGS.repeats)]
        if any(not np.array_equal(q, repeats[0]) for q in repeats[1:]):
          raise SystemExit(f"compile_flags.py: the rollout under {variant} is not deterministic: "
                           "its repeats end in different qpos")
        qpos[variant] = repeats[0]
        diff = float(np.max(np.abs(qpos[variant] - qpos["O2"])))
        speed = float(np.median([x["env_steps_per_s"] for x in runs]))
        print(f"{variant:>10}  rollout: {speed:,.0f} env steps/s, final qpos within {diff:.2e} of O2's", flush=True)
        rows += [(f"env_cpu/rollout_random_{variant}", n, "env_steps_per_s", speed),
                 (f"env_cpu/rollout_random_{variant}", n, "qpos_max_abs_diff", diff)]
  if len(devices) != 1:
    raise SystemExit(f"compile_flags.py: the children ran on different devices: {sorted(devices)}")
  return rows, devices.pop()


def main(argv):
  if len(argv) > 1:
    raise SystemExit(f"compile_flags.py: unexpected arguments {' '.join(argv[1:])}")
  if FLAGS.child:
    from mjx_capture import cli

    cli.xla_workarounds()
    print(json.dumps(_child(FLAGS.child)), flush=True)
    return
  bad = [v for v in FLAGS.variants if v not in VARIANTS] + [p for p in FLAGS.programs if p not in PROGRAMS]
  if bad:
    raise SystemExit(f"compile_flags.py: unknown variant or program {', '.join(bad)} "
                     f"(variants: {', '.join(VARIANTS)}; programs: {', '.join(PROGRAMS)})")
  if FLAGS.repeats < 1:
    raise SystemExit(f"compile_flags.py: --repeats must be >= 1, got {FLAGS.repeats}")
  if not FLAGS.timeout_s > 0:
    raise SystemExit(f"compile_flags.py: --timeout_s must be > 0, got {FLAGS.timeout_s}")
  if "rollout" in FLAGS.programs and "O2" not in FLAGS.variants:
    raise SystemExit("compile_flags.py: the rollout's numerics are compared with O2's: include O2 in --variants")
  work = tempfile.mkdtemp(prefix="compile_flags_")
  try:
    rows, device = _measure(work)
  finally:
    shutil.rmtree(work, ignore_errors=True)
  import jax  # only now: JAX must not start in this process while the children run

  from bench import common

  print(f"{device}  jax {jax.__version__}")
  if FLAGS.out:
    common.append_rows(rows, FLAGS.out, device=device)  # the children's device, forced to the CPU


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
