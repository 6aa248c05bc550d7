"""Shared helpers for the benchmark scripts: device naming and results.csv rows."""

from __future__ import annotations

import contextlib
import csv
import datetime
import fcntl
import json
import os
import platform
import re
import shlex
import sys
import time

import jax
import numpy as np

from mjx_capture.task.env import AutoReset
from mjx_capture.training import mesh as mesh_lib

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results.csv")
COLUMNS = ("date", "device", "benchmark", "num_envs", "metric", "value", "command")


def device_name() -> str:
  """The accelerator's own name (e.g. 'NVIDIA H100 80GB HBM3'), or the CPU model."""
  d = jax.devices()[0]
  if d.platform != "cpu":
    return d.device_kind
  try:
    with open("/proc/cpuinfo") as f:
      for line in f:
        if line.startswith("model name"):
          return f"{line.split(':', 1)[1].strip()} ({os.cpu_count()} cores)"
  except OSError:
    pass
  return platform.processor() or "cpu"


def command_line() -> str:
  return "python " + " ".join(shlex.quote(a) for a in sys.argv)


def append_rows(rows, path: str = RESULTS, device: str = "") -> None:
  """Appends (benchmark, num_envs, metric, value) rows, stamped with date, device and command.

  `device` names the card that made the figures when they are computed elsewhere (e.g. from a
  GPU run's files on the CPU); by default it is this process's own device.
  """
  new = not os.path.exists(path)
  date = datetime.date.today().isoformat()
  dev, cmd = device or device_name(), command_line()
  with open(path, "a", newline="") as f:
    w = csv.writer(f)
    if new:
      w.writerow(COLUMNS)
    for bench, n, metric, value in rows:
      w.writerow([date, dev, bench, n, metric, f"{value:.6g}", cmd])


def report(rows, out: str, note: str = "") -> None:
  """A parent benchmark's last step: this process's device name (with `note` after it) printed,
  and `rows` appended to the results file `out` ('' = printed only). A script that times child
  processes calls it at its end, so that its own JAX takes the device only after them."""
  device = device_name()
  print(f"{device}{note}")
  if out:
    append_rows(rows, out, device=device)


@contextlib.contextmanager
def timing_gate():
  """Holds the file lock named by $BENCH_GATE (if set) while timing.

  Lets several benchmark processes compile side by side on the host's cores while only one at a
  time runs its timed part on the accelerator (bench/gpu_call.sh's `bench` stage); without the
  variable this does nothing.
  """
  path = os.environ.get("BENCH_GATE")
  if not path:
    yield
    return
  with open(path, "a") as f:
    fcntl.flock(f, fcntl.LOCK_EX)
    try:
      yield
    finally:
      fcntl.flock(f, fcntl.LOCK_UN)


def time_compiled(compiled, *args, repeats):
  """Median seconds per call of a compiled program, after one warm-up call."""
  jax.block_until_ready(compiled(*args))
  times = []
  for _ in range(repeats):
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(*args))
    times.append(time.perf_counter() - t0)
  return float(np.median(times))


def time_fn(fn, *args, repeats):
  """(compile seconds, median seconds per call) of a jitted fn, compiled ahead of time so that
  the compile never runs the program; the timed calls run inside `timing_gate`."""
  t0 = time.perf_counter()
  compiled = fn.lower(*args).compile()
  compile_s = time.perf_counter() - t0
  with timing_gate():
    return compile_s, time_compiled(compiled, *args, repeats=repeats)


def env_rollout(env, n, steps, mesh=None):
  """(jitted scan of `steps` auto-resetting env steps under random actions, its start state),
  the envs split over `mesh` when given (mjx_capture/training/mesh.py)."""
  benv = AutoReset(env)
  split = mesh_lib.batch_sharding(mesh)
  reset = jax.jit(mesh_lib.partitioned(jax.vmap(benv.reset), mesh))
  step = mesh_lib.partitioned(jax.vmap(benv.step), mesh)

  @jax.jit
  def run(s, key):
    def f(s, k):
      a = mesh_lib.constrain(jax.random.uniform(k, (n, benv.action_size), minval=-1.0), split)
      s = step(s, a)
      return s, s.reward.mean()
    return jax.lax.scan(f, s, jax.random.split(key, steps))

  return run, reset(mesh_lib.constrain(jax.random.split(jax.random.PRNGKey(0), n), split))


def time_chunks(trainer, ts, chunks):
  """(compile s, median s per chunk, median gradient updates per chunk, per seed) of
  trainer.train_chunk from state `ts`: compiled ahead of time, one warm-up chunk, then `chunks` timed chunks, all
  inside `timing_gate`."""
  t0 = time.perf_counter()
  chunk = trainer.train_chunk.lower(ts).compile()
  compile_s = time.perf_counter() - t0
  times, upd = [], []
  with timing_gate():
    ts, m = chunk(ts)
    jax.block_until_ready(m)
    for _ in range(chunks):
      u0 = np.asarray(ts.agent.updates)  # (seeds,) in a several-seed trainer: each seed's own count
      t0 = time.perf_counter()
      ts, m = chunk(ts)
      jax.block_until_ready(m)
      times.append(time.perf_counter() - t0)
      upd.append(int(np.max(np.asarray(ts.agent.updates) - u0)))
  return compile_s, float(np.median(times)), float(np.median(upd))


@contextlib.contextmanager
def config_errors_in_one_line(prog: str):
  """A config a bench tool's flags build (--agent_set, --env_set, --preset) that the config
  refuses, or a value parse_overrides cannot read, ends the process with one line naming `prog`
  (as train.py's refusals do), not a traceback."""
  from mjx_capture.config import ConfigError

  try:
    yield
  except (ConfigError, ValueError) as e:
    raise SystemExit(f"{prog}: {e}") from None


def parse_overrides(items) -> dict:
  """name=JSON items (--agent_set, --env_set) as a flat mapping; JSON lists become tuples."""
  out = {}
  for item in items:
    k, _, v = item.partition("=")
    try:
      value = json.loads(v) if v not in ("true", "false") else v == "true"
    except ValueError:
      raise ValueError(f"{item!r}: the value after = must be JSON (a number, true/false, \"text\", [a, b])") from None
    out[k] = tuple(value) if isinstance(value, list) else value
  return out


# Instructions of an optimised HLO computation that launch no work of their own (control flow
# is counted through the computations it runs).
_NO_WORK_OPS = frozenset({"parameter", "get-tuple-element", "tuple", "constant", "bitcast", "after-all",
                          "partition-id", "replica-id", "opt-barrier", "while", "call", "conditional"})
_BODY = re.compile(r"body=%?([\w.\-]+)")
# A conditional's branches: true_computation=/false_computation= (a predicate), or
# branch_computations={a, b, ...} (an index); one pattern, one group per form.
_BRANCHES = re.compile(r"(?:true_computation|false_computation)=%?([\w.\-]+)|branch_computations=\{([^}]*)\}")
_CALLED = re.compile(r"to_apply=%?([\w.\-]+)")
_OPCODE = re.compile(r"\s([a-z][\w\-]*)\(")  # after a result's type, which may be a tuple


def loop_body_ops(hlo_text: str) -> int:
  """Work items of one iteration of a compiled program's largest loop: the instructions of that
  while loop's body, and of the computations its calls, conditionals and inner loops run, that do
  work of their own (a fusion's inside is one item, the fusion; a reduction's scalar computation
  is not followed). On a GPU each item is about one kernel launch (a fusion, a cuBLAS call, a
  copy), so the update loop's count is the kernels per SAC update. Approximations: an inner
  loop's body counts once whatever its trip count, a conditional counts all its branches (an
  upper bound of what one iteration runs), and loop conditions are not counted (on a GPU each
  is a kernel and a copy to the host per iteration)."""
  ops, runs, bodies, current = {}, {}, [], None
  for line in hlo_text.splitlines():
    if line.endswith("{") and not line.startswith(" ") and " = " not in line:
      current = line.split(" (", 1)[0].split()[-1].lstrip("%")
      ops[current], runs[current] = [], []
    elif current is not None and " = " in line:
      found = _OPCODE.search(line.split(" = ", 1)[1])
      if not found:
        continue
      opcode = found.group(1)
      ops[current].append(opcode)
      if opcode == "call":
        runs[current] += _CALLED.findall(line)
      elif opcode == "while":
        body = _BODY.findall(line)
        runs[current] += body
        bodies += body
      elif opcode == "conditional":
        for one, group in _BRANCHES.findall(line):
          runs[current] += [one] if one else [c.strip().lstrip("%") for c in group.split(",")]
  if not bodies:
    raise ValueError("the program has no while loop")

  def count(name):  # at every call site: HLO has no recursion, and a shared computation runs twice
    if name not in ops:
      raise ValueError(f"the program runs computation {name!r}, which its text does not define")
    return sum(op not in _NO_WORK_OPS for op in ops[name]) + sum(count(c) for c in runs[name])

  return max(count(b) for b in bodies)
