"""Data-parallel training over several devices with jax.sharding: one mesh axis, `env`.

What is split over the devices: the environments (every leaf of the batched env state along its
leading axis) and the replay buffer (along its capacity axis, whole replay groups per device; see
mjx_capture/agents/replay.py). Everything else (network parameters, optimiser and temperature state,
observation statistics, counters, keys) is replicated. The trainer's chunk stays one global
program under `jax.jit`; XLA partitions it from these shardings, so the minibatch rows of each
group are gathered, pushed through the networks and differentiated on the device that holds the
group, and the loss mean becomes a cross-device all-reduce of the gradients: one set of
parameters, averaged gradients. The env reset and step are pinned to the split sharding on
both sides, so MJX's per-env work (solver loops included) is partitioned along the env axis.

Random numbers are drawn by the global program (threefry is partitionable), so a sharded run
draws the same numbers as the one-device run of the same config: the two agree up to float
summation order (tests/test_sharding.py).

Several hosts: call `jax.distributed.initialize()` first (train.py --distributed); `jax.devices()`
then lists every host's devices and the same code runs as one program over all of them.
"""

from __future__ import annotations

from typing import Any, Optional

import jax
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

AXIS = "env"


def make_mesh(num_devices: int) -> Mesh:
  """A 1-D mesh over the first `num_devices` devices (all hosts' devices after distributed init)."""
  devices = jax.devices()
  if num_devices > len(devices):
    raise ValueError(f"--devices={num_devices} but only {len(devices)} device(s) are visible "
                     f"({devices[0].platform}); lower --devices")
  return Mesh(devices[:num_devices], (AXIS,))


def replicated(mesh: Optional[Mesh]) -> Optional[NamedSharding]:
  return None if mesh is None else NamedSharding(mesh, P())


def batch_sharding(mesh: Optional[Mesh]) -> Optional[NamedSharding]:
  """Leading axis split over the devices."""
  return None if mesh is None else NamedSharding(mesh, P(AXIS))


def trainer_state_shardings(abstract_state: Any, mesh: Mesh) -> Any:
  """The sharding of every leaf of a TrainerState (given as its jax.eval_shape)."""
  rep, sp = replicated(mesh), batch_sharding(mesh)
  return abstract_state.replace(
      agent=jax.tree.map(lambda _: rep, abstract_state.agent),
      env_state=jax.tree.map(lambda _: sp, abstract_state.env_state),
      buffer=abstract_state.buffer.replace(
          data=jax.tree.map(lambda _: sp, abstract_state.buffer.data),
          ptr=rep, size=rep),
      obs_stats=jax.tree.map(lambda _: rep, abstract_state.obs_stats),
      key=rep, env_steps=rep, iteration=rep, touch_gain=rep)


def partitioned(fn, mesh: Optional[Mesh]):
  """`fn` over a batch (leading axis), with its inputs and outputs pinned to the split sharding
  so that XLA partitions the batched work along that axis; the identity when there is no mesh.

  (`jax.shard_map` would state the same more strongly, but XLA's CPU compiler crashes on the
  sharded MJX reset in jax 0.11.2, and its varying-axis checks reject the scans of randomize.py.)
  """
  if mesh is None:
    return fn
  sp = batch_sharding(mesh)

  def wrapped(*args):
    return constrain(fn(*constrain(args, sp)), sp)

  return wrapped


def constrain(x: Any, sharding: Optional[NamedSharding]) -> Any:
  return x if sharding is None else jax.lax.with_sharding_constraint(x, sharding)
