"""The SAC trainer as pure jitted functions: `init(key)` and `train_chunk(state)`.

One chunk = `iters_per_chunk` iterations of (act in every env, step them all, insert the
transitions, run the updates due), fused in a single `lax.scan` under one `jax.jit` with the state
donated. Python only calls it between chunks to log, evaluate and checkpoint. Both functions are
pure over an explicit `TrainerState`, so they can be vmapped over seeds. With
`cfg.train.devices > 1` the same program is sharded over a device mesh (mjx_capture/parallel.py).
"""

from __future__ import annotations

from typing import Any, Optional

import flax.struct
import jax
import jax.numpy as jnp
from jax.sharding import Mesh

from mjx_capture import evaluate, normalization, parallel, replay, sac
from mjx_capture.config import RunConfig
from mjx_capture.env import AutoReset

# Episode quantities averaged over the episodes that finish in a chunk.
EPISODE_KEYS = tuple(k for k in evaluate.PER_EPISODE_KEYS if k != "first_success_step")


@flax.struct.dataclass
class TrainerState:
  sac: sac.SACState
  env_state: Any  # batched brax State
  buffer: replay.ReplayState
  obs_stats: normalization.RunningStats
  key: jax.Array
  env_steps: jax.Array  # transitions collected so far
  iteration: jax.Array


def update_schedule(num_envs: int, utd: float) -> tuple[int, int]:
  """(updates per update-iteration, iterations between updates) that realise `utd` updates per
  transition with `num_envs` transitions per iteration."""
  per_iter = num_envs * utd
  if per_iter >= 1:
    return int(round(per_iter)), 1
  return 1, int(round(1 / per_iter))


def episode_stats(done: jax.Array, episode: dict) -> dict:
  """Sums over finished episodes (done mask (n,)) of the EPISODE_KEYS present, and their count;
  `first_success_step` is summed over the successful ones only."""
  out = {"episodes": jnp.sum(done)}
  for k in EPISODE_KEYS:
    if k in episode:
      out[k] = jnp.sum(done * episode[k])
  if "first_success_step" in episode and "success" in episode:
    out["first_success_step"] = jnp.sum(done * episode["success"] * episode["first_success_step"])
  return out


def finalize_stats(sums: dict) -> dict:
  """Turns episode_stats sums into means."""
  n = sums["episodes"]
  out = {"episodes": n}
  for k, v in sums.items():
    if k == "episodes":
      continue
    denom = sums.get("success", n) if k == "first_success_step" else n
    out[k] = jnp.where(denom > 0, v / jnp.maximum(denom, 1), jnp.nan)
  return out


class Trainer:
  """Builds the pure functions of a run for a brax-style env (see env.CaptureEnv)."""

  def __init__(self, cfg: RunConfig, env, mesh: Optional[Mesh] = None):
    self.cfg, self.env = cfg, env
    if mesh is None and cfg.train.devices > 1:
      mesh = parallel.make_mesh(cfg.train.devices)
    self.mesh = mesh
    split = parallel.split(mesh)
    self._place = lambda x: parallel.constrain(x, split)  # batch axis over the devices (or as is)
    self.auto_env = AutoReset(env)
    self.nets = sac.Networks(cfg.sac, env.observation_size, env.action_size)
    self.update_fn = sac.make_update(cfg.sac, self.nets)
    self.sample_policy = sac.make_policy(self.nets, deterministic=False)
    self.eval_policy = sac.make_policy(self.nets, deterministic=True)
    self.updates_per_iter, self.update_every = update_schedule(cfg.train.num_envs, cfg.sac.utd)
    self.trace_count = 0  # incremented each time train_chunk is traced (tests assert it stays 1)
    self._step_envs = parallel.per_device(jax.vmap(self.auto_env.step), mesh)
    self._reset_envs = parallel.per_device(jax.vmap(self.auto_env.reset), mesh)
    self.state_shardings = None if mesh is None else parallel.trainer_state_shardings(
        jax.eval_shape(self._init_state, jax.random.PRNGKey(0)), mesh)
    init_out, chunk_out = ({}, {}) if mesh is None else (
        {"out_shardings": self.state_shardings},
        {"out_shardings": (self.state_shardings, parallel.replicated(mesh))})
    self._init_jit = jax.jit(self._init_state, **init_out)
    self.train_chunk = jax.jit(self._train_chunk, donate_argnums=0, **chunk_out)
    self.evaluate = jax.jit(self._evaluate, static_argnums=3)

  @property
  def effective_utd(self) -> float:
    return self.updates_per_iter / (self.update_every * self.cfg.train.num_envs)

  # ------------------------------------------------------------------ init
  def init(self, key: jax.Array) -> TrainerState:
    replay.check_fits(self.cfg.sac.buffer_size, self.env.observation_size, self.env.action_size,
                      shards=self.cfg.train.devices)
    return self._init_jit(key)

  def _init_state(self, key: jax.Array) -> TrainerState:
    """init's state as one traceable function (built straight into its shardings on a mesh)."""
    k_sac, k_env, k_run = jax.random.split(key, 3)
    keys = self._place(jax.random.split(k_env, self.cfg.train.num_envs))
    return TrainerState(
        sac=sac.init(self.cfg.sac, self.nets, k_sac),
        env_state=self._reset_envs(keys),
        buffer=replay.zeros(self.cfg.sac.buffer_size, self.env.observation_size, self.env.action_size),
        obs_stats=normalization.init(self.env.observation_size),
        key=k_run,
        env_steps=jnp.zeros((), jnp.int32),
        iteration=jnp.zeros((), jnp.int32),
    )

  def normalize(self, stats, obs):
    return normalization.normalize(stats, obs) if self.cfg.sac.obs_norm else obs

  # ------------------------------------------------------------------ one chunk
  def _iteration(self, ts: TrainerState, _):
    cfg = self.cfg
    n = cfg.train.num_envs
    key, k_act, k_rand, k_upd = jax.random.split(ts.key, 4)
    obs = ts.env_state.obs
    learned = self.sample_policy(ts.sac.actor_params, self.normalize(ts.obs_stats, obs), k_act)
    random = jax.random.uniform(k_rand, learned.shape, minval=-1.0, maxval=1.0)
    warm = ts.env_steps < cfg.sac.learning_starts
    action = jnp.where(warm, random, learned)

    env_state = self._step_envs(ts.env_state, self._place(action))
    info = env_state.info
    trans = replay.Transition(
        obs=obs, action=action, reward=env_state.reward, next_obs=info["final_obs"],
        discount=1.0 - info["terminated"],
        mask=1.0 - env_state.metrics.get("nan_reset", jnp.zeros(n)))
    buffer = replay.add(ts.buffer, trans, cfg.sac.replay_groups)
    stats = normalization.update(ts.obs_stats, obs) if cfg.sac.obs_norm else ts.obs_stats
    env_steps = ts.env_steps + n

    def do_updates(sac_state):
      def one(s, k):
        batch = self._place(replay.sample(buffer, k, cfg.sac.batch_size, cfg.sac.replay_groups))
        batch = batch.replace(obs=self.normalize(stats, batch.obs),
                              next_obs=self.normalize(stats, batch.next_obs))
        return self.update_fn(s, batch, jax.random.fold_in(k, 1))
      s, m = jax.lax.scan(one, sac_state, jax.random.split(k_upd, self.updates_per_iter))
      return s, jax.tree.map(jnp.mean, m), jnp.ones(())

    def skip(sac_state):
      shapes = jax.eval_shape(do_updates, sac_state)[1]
      return sac_state, jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes), jnp.zeros(())

    due = (env_steps >= cfg.sac.learning_starts) & (ts.iteration % self.update_every == 0)
    sac_state, losses, did = jax.lax.cond(due, do_updates, skip, ts.sac)

    ep = episode_stats(env_state.done, info["episode"])
    new = TrainerState(sac_state, env_state, buffer, stats, key, env_steps, ts.iteration + 1)
    return new, (ep, losses, did, jnp.mean(env_state.reward))

  def _train_chunk(self, ts: TrainerState):
    self.trace_count += 1
    ts, (ep, losses, did, reward) = jax.lax.scan(self._iteration, ts, None,
                                                 self.cfg.train.iters_per_chunk)
    n_upd = jnp.maximum(jnp.sum(did), 1)
    metrics = finalize_stats(jax.tree.map(jnp.sum, ep))
    metrics.update({k: jnp.sum(v) / n_upd for k, v in losses.items()})
    metrics["step_reward"] = jnp.mean(reward)
    metrics["updates"] = ts.sac.updates
    return ts, metrics

  # ------------------------------------------------------------------ evaluation
  def _evaluate(self, actor_params, obs_stats, key, num_episodes: int):
    """Deterministic policy on `num_episodes` fresh randomised episodes, one full episode each."""
    act = lambda obs: self.eval_policy(actor_params, self.normalize(obs_stats, obs), None)
    split = self.mesh is not None and num_episodes % self.mesh.size == 0  # episodes over devices
    return evaluate.run_episodes(self.env, act, key, num_episodes,
                                 place=self._place if split else (lambda x: x))
