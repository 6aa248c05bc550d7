"""Will the run fit? The memory the trainer state and the evaluation batch need, before any of
it is allocated, against what the device has.

Sizes come from `jax.eval_shape` of the trainer's own init (every leaf of the env batch, replay
buffer, agent and statistics, times the seeds) and of a batch of env resets for the largest
evaluation, so they follow the code rather than a formula. Available memory: the accelerator's
`memory_stats()` (limit minus in use), or on the CPU the host's MemAvailable.
"""

from __future__ import annotations

import math

import jax
import numpy as np

# Stepping a batch of envs holds, besides the batch itself, MJX's per-step intermediates
# (collision candidates, constraint rows, the solver's work arrays) and the new batch: the peak
# host memory of a CPU training chunk grows by about 66 KB per env against an env state of 11 KB
# (512 vs 4096 envs, jax 0.11.2; bench/RESULTS.md, "Memory"), i.e. six copies of the batch.
ENV_STEP_COPIES = 6
# On the CPU the arrays share host memory with XLA's compiler and runtime: a 512-env chunk peaks
# at 1.54 GiB RSS beyond its arrays, 0.31 GiB of it already in use when the check runs.
CPU_RUNTIME_BYTES = int(1.2 * 2**30)
WARN_WITHIN = 0.10  # warn when the estimate is within 10% of what is available


def tree_bytes(shapes) -> int:
  return int(sum(math.prod(x.shape) * np.dtype(x.dtype).itemsize for x in jax.tree.leaves(shapes)))


def available_bytes(device=None) -> tuple[int, str]:
  """(bytes free, what they are) of the device the run uses."""
  dev = device or jax.devices()[0]
  stats = dev.memory_stats() if hasattr(dev, "memory_stats") else None
  if stats and "bytes_limit" in stats:
    return int(stats["bytes_limit"] - stats.get("bytes_in_use", 0)), f"{dev.device_kind} memory"
  with open("/proc/meminfo") as f:
    info = {line.split(":")[0]: line.split()[1] for line in f}
  return int(info["MemAvailable"]) * 1024, "available host memory"


def estimate(trainer) -> dict:
  """Bytes the run needs: its trainer state (all seeds), the env batch's stepping copies, the
  minibatches of one iteration, and the largest evaluation batch with its own."""
  cfg = trainer.cfg
  seeds, devices = cfg.train.seeds, cfg.train.devices
  state = jax.eval_shape(trainer.init_state, jax.random.PRNGKey(0))
  per_seed = tree_bytes(state)
  env_batch = tree_bytes(state.env_state)
  buffer = tree_bytes(state.buffer)
  episodes = max(cfg.train.eval_episodes, cfg.train.heldout_episodes)
  # Every leaf of the env batch has the env axis first: an evaluation batch is the same per env.
  eval_batch = env_batch // cfg.train.num_envs * episodes * seeds
  # An iteration's minibatches are drawn at once (trainer.py): buffer rows, batch x updates.
  minibatches = buffer // cfg.agent.buffer_size * cfg.agent.batch_size * trainer.updates_per_iter
  need = (per_seed + (ENV_STEP_COPIES - 1) * env_batch + minibatches) * seeds + ENV_STEP_COPIES * eval_batch
  # A sharded run splits envs, buffer and evaluation episodes over its devices.
  return {"need": need // devices, "buffer": buffer * seeds // devices, "env_batch": env_batch * seeds // devices,
          "eval_batch": eval_batch // devices}


def check(trainer, device=None) -> str:
  """Raises MemoryError (one line: needed vs available, and the flag to change) when the run
  cannot fit; returns a warning line when it is within WARN_WITHIN of the limit, else ''."""
  est = estimate(trainer)
  free, what = available_bytes(device)
  if what == "available host memory":
    est["need"] += CPU_RUNTIME_BYTES
  gib = lambda b: f"{b / 2**30:.2f} GiB"  # noqa: E731
  parts = {"the env batch": (est["env_batch"], "--num_envs"), "the replay buffer": (est["buffer"], "--buffer_size"),
           "the evaluation batch": (est["eval_batch"], "--eval_episodes")}
  biggest = max(parts, key=lambda k: parts[k][0])
  detail = ", ".join(f"{k} {gib(v)}" for k, (v, _) in parts.items())
  if est["need"] > free:
    raise MemoryError(f"this run needs about {gib(est['need'])} ({detail}) but {gib(free)} of {what} is free; "
                      f"lower {parts[biggest][1]} (the largest part is {biggest})")
  if est["need"] > (1 - WARN_WITHIN) * free:
    return (f"warning: this run needs about {gib(est['need'])} of {gib(free)} free ({what}); "
            f"it may not fit once XLA adds its work space (lower {parts[biggest][1]} if it fails)")
  return ""
