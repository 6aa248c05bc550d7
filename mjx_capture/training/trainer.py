"""The trainer as pure jitted functions: `init(key)` and `train_chunk(state)`, for any agent.

One chunk = `iters_per_chunk` iterations of (act in every env, step them all, insert the
transitions, run the updates due), fused in a single `lax.scan` under one `jax.jit` with the state
donated. Python only calls it between chunks to log, evaluate and checkpoint (training/loop.py).
The learner is an `agents.base.Agent`; the trainer never looks inside its state. With
`cfg.train.seeds > 1` every function carries a leading seed axis (vmapped, as purejaxrl does);
with `cfg.train.devices > 1` the one-seed program is sharded over a device mesh (mesh.py).
"""

from __future__ import annotations

import functools
import threading
from concurrent.futures import Future
from typing import Any, Optional, Sequence

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh

from mjx_capture import agents, program_store
from mjx_capture.agents import normalization, replay
from mjx_capture.config import UNTRACED_TRAIN_FIELDS, RunConfig
from mjx_capture.program_store import ProgramKey, ProgramStore
from mjx_capture.task import observation, scripted
from mjx_capture.task import scene as scene_lib
from mjx_capture.task.env import EPISODE_METRICS, AutoReset
from mjx_capture.training import evaluation, memory
from mjx_capture.training import mesh as mesh_lib

COMPILE_THREAD = "compile-evaluations"  # the background thread of Trainer.compile_evaluations
INIT_THREAD = "compile-init"  # Trainer.init_ahead's: the start state's compile and run
CHUNK_THREAD = "compile-chunk"  # Trainer.prepare's, with a store: the chunk's compile


def in_background(fn, name: str) -> Future:
  """`fn()` in a thread of its own, its result or exception in the returned future. Only work
  without tracing goes there (XLA compiles and runs programs with Python's lock released), so
  that every trace keeps its order in the caller's thread. Not a daemon: one torn down inside
  XLA's compiler at interpreter exit can abort the process, so an interrupted run waits for the
  compile in flight (seconds) before it exits."""
  future = Future()

  def work():
    try:
      future.set_result(fn())
    except BaseException as e:  # noqa: BLE001 - handed to the caller through the future
      future.set_exception(e)
  threading.Thread(target=work, name=name).start()
  return future


@flax.struct.dataclass
class TrainerState:
  agent: Any  # the agent's own state (parameters, optimisers, an `updates` counter)
  env_state: Any  # batched brax State
  buffer: replay.ReplayState
  obs_stats: normalization.RunningStats
  key: jax.Array
  env_steps: jax.Array  # transitions collected so far
  iteration: jax.Array
  touch_gain: jax.Array  # 1, or 0 for a blind-arm seed (TrainConfig.blind_touch_seeds)


def update_schedule(num_envs: int, utd: float) -> tuple[int, int]:
  """(updates per update-iteration, iterations between updates) that realise `utd` updates per
  transition with `num_envs` transitions per iteration."""
  per_iter = num_envs * utd
  if per_iter >= 1:
    return int(round(per_iter)), 1
  return 1, int(round(1 / per_iter))


def episode_stats(done: jax.Array, episode: dict) -> dict:
  """Sums over finished episodes (done mask (n,)) of the env's episode metrics present, and their
  count; a metric with a condition (EPISODE_METRICS) is summed over the episodes that meet it."""
  out = {"episodes": jnp.sum(done)}
  for k, cond in sorted(EPISODE_METRICS.items(), key=lambda kv: kv[1] is not None):
    if k in episode and (cond is None or cond in episode):
      weight = done * episode[cond] if cond else done
      out[k] = jnp.sum(weight * episode[k])
  return out


def finalize_stats(sums: dict) -> dict:
  """Turns episode_stats sums into means (over the episodes each metric's condition selects)."""
  n = sums["episodes"]
  out = {"episodes": n}
  for k, v in sums.items():
    if k == "episodes":
      continue
    cond = EPISODE_METRICS.get(k)
    denom = sums.get(cond, n) if cond else n
    out[k] = jnp.where(denom > 0, v / jnp.maximum(denom, 1), jnp.nan)
  return out


def seed_keys(seed: int, seeds: int) -> jax.Array:
  """The start key of each seed: PRNGKey(seed) for one seed, fold_in(PRNGKey(seed), i) for several."""
  base = jax.random.PRNGKey(seed)
  if seeds == 1:
    return base
  return jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.arange(seeds))


def update_loop(agent, agent_state, buffer: replay.ReplayState, key: jax.Array, n: int, batch_size: int,
                groups: int = 1, normalize=lambda obs: obs, shard_batch=lambda x: x, unroll: int = 1,
                n_step: int = 1, rows_per_add: int = 0, gamma: float = 0.99, pinned: int = 0):
  """`n` gradient steps on minibatches drawn uniformly from `buffer`: (agent state, mean metrics).

  All n minibatches are drawn and normalised at once (one gather, as brax does), with the key of
  update i being split(key, n)[i], as if each were drawn inside the loop; the loop is a lax.scan
  unrolled by `unroll` (TrainConfig.update_unroll). With n_step > 1 the minibatches are n-step
  transitions (replay.sample_nstep; `rows_per_add` = envs per replay group, `pinned` = the
  group's pinned rows). An agent with a `loop_form` is stepped in that form (Agent.loop_form)."""
  keys = jax.random.split(key, n)
  if n_step == 1:
    draw = lambda k: replay.sample(buffer, k, batch_size, groups)
  else:
    draw = lambda k: replay.sample_nstep(buffer, k, batch_size, groups, n_step, rows_per_add, gamma, pinned)
  batches = jax.vmap(lambda k: shard_batch(draw(k)))(keys)
  batches = batches.replace(obs=normalize(batches.obs), next_obs=normalize(batches.next_obs))

  pack, update, unpack = agent.loop_form or ((lambda s: s), agent.update, (lambda s: s))

  def one(s, xs):
    batch, k = xs
    return update(s, batch, jax.random.fold_in(k, 1))

  s, m = jax.lax.scan(one, pack(agent_state), (batches, keys), unroll=min(unroll, n))
  return unpack(s), jax.tree.map(jnp.mean, m)


class Trainer:
  """Builds the pure functions of a run for a brax-style env (see task/env.py CaptureEnv)."""

  def __init__(self, cfg: RunConfig, env, mesh: Optional[Mesh] = None):
    self.cfg, self.env = cfg, env
    if mesh is None and cfg.train.devices > 1:
      mesh = mesh_lib.make_mesh(cfg.train.devices)
    self.mesh = mesh
    batch = mesh_lib.batch_sharding(mesh)
    self.shard_batch = lambda x: mesh_lib.constrain(x, batch)  # batch axis over the devices (or as is)
    self.auto_env = AutoReset(env)
    self.agent = agents.make(cfg.agent, env.observation_size, env.action_size)
    self.behaviour_params = self.agent.behaviour_params or self.agent.policy_params
    self.updates_per_iter, self.update_every = update_schedule(cfg.train.num_envs, cfg.agent.utd)
    self.seeds = cfg.train.seeds
    self.trace_count = 0  # incremented each time the chunk is traced (tests assert it stays 1)
    self._step_envs = mesh_lib.partitioned(jax.vmap(self.auto_env.step), mesh)
    self._reset_envs = mesh_lib.partitioned(jax.vmap(self.auto_env.reset), mesh)
    self.state_shardings = None if mesh is None else mesh_lib.trainer_state_shardings(
        jax.eval_shape(self.init_state, jax.random.PRNGKey(0)), mesh)
    # On one device the state is committed to it from the start, as a restored checkpoint's
    # arrays are: jit keys its programs on committed placement, so an uncommitted fresh state
    # and a restored one would compile (and cache) the chunk and every evaluation twice.
    self.placement = jax.sharding.SingleDeviceSharding(jax.devices()[0]) if mesh is None else None
    init_out, chunk_out = ({"out_shardings": self.placement}, {}) if mesh is None else (
        {"out_shardings": self.state_shardings},
        {"out_shardings": (self.state_shardings, mesh_lib.replicated(mesh))})
    over_seeds = (lambda f, **kw: jax.vmap(f, **kw)) if self.seeds > 1 else (lambda f, **kw: f)
    self._init_jit = jax.jit(over_seeds(self.init_state), **init_out)
    self.train_chunk = jax.jit(self.chunk_seeds if self.seeds > 1 else self.chunk, donate_argnums=0, **chunk_out)
    collect_out = {} if mesh is None else {"out_shardings": self.state_shardings}
    self.collect_chunk = jax.jit(self._collect_seeds if self.seeds > 1 else self._collect, donate_argnums=0,
                                 **collect_out)
    self._evaluate = jax.jit(over_seeds(self.evaluate_one, in_axes=(0, 0, None, None, 0)), static_argnums=3)
    gains = jnp.asarray([0.0 if cfg.train.is_blind(i) else 1.0 for i in range(self.seeds)], jnp.float32)
    self.touch_gains = gains if self.seeds > 1 else gains[0]
    self._eval_ready: dict[int, Future] = {}  # episode count -> its background compile (compile_evaluations)
    self._eval_run: dict[int, Any] = {}  # episode count -> its stored program, compiled (prepare)
    self._chunk_run = None
    self._model_bytes: Optional[bytes] = None

  def touch_gain(self, seed: int) -> float:
    """1.0, or 0.0 where seed `seed` is of the blind arm."""
    return float(jnp.reshape(self.touch_gains, (-1,))[seed])

  def evaluate(self, policy_params, obs_stats, key, num_episodes: int):
    """Every seed's deterministic policy on `num_episodes` fresh episodes (its touch as it trained)."""
    pending = self._eval_ready.pop(num_episodes, None)
    if pending is not None:
      pending.exception()  # waits; a failed compile is left for the call below to meet and report
    if self.placement is not None:  # loaded policies and the run's own, placed alike: one program
      policy_params, obs_stats = jax.device_put((policy_params, obs_stats), self.placement)
    run = self._eval_run.get(num_episodes)
    if run is not None:
      try:
        return run(policy_params, obs_stats, key, self.touch_gains)
      except TypeError as e:  # arguments unlike the run's own: jit traces its own, from now on
        program_store.warn(f"the stored evaluation does not fit these arguments ({str(e).splitlines()[0]}); "
                           "tracing it")
        del self._eval_run[num_episodes]
    return self._evaluate(policy_params, obs_stats, key, num_episodes, self.touch_gains)

  def prepare(self, ts: TrainerState, episode_counts: Sequence[int] = (),
              store: Optional[ProgramStore] = None):
    """Traces the run's programs before its first chunk, from empty trace caches and in one
    thread: the chunk for `ts` (a state, or its shapes: init_ahead), then the evaluation for each
    of `episode_counts`, whose compile goes on in the background (compile_evaluations). JAX
    names and shares a program's helper functions by what its trace caches already hold, so
    the lowered text, which is the persistent cache's key, would otherwise depend on what the
    process traced before: a resumed run, or a second run in one process (tests, notebooks),
    would compile its programs again. Clearing the caches also drops the process's compiled
    programs from memory; they come back from the persistent cache. Returns the chunk's
    `jax.stages.Lowered`, which the first `train_chunk` call reuses.

    With a `store` (program_store.py; one device) each program is first looked up there by
    what it is built from: a hit is not traced at all, a miss is traced, exported and stored.
    `run_chunk` and `evaluate` then call these programs, compiled through JAX's cache; a program
    the store cannot hold is traced as without one. The stored chunk compiles in a background
    thread (CHUNK_THREAD) while the evaluations are traced here, and prepare returns when it is
    ready."""
    jax.clear_caches()
    store = store if self.mesh is None else None  # the store serves one device (program_store.py)
    if store is not None:
      chunk = program_store.find_or_export(store, lambda: self.program_key("train_chunk", (ts,)),
                                           self.train_chunk, (ts,))
      if chunk is not None:
        lowered = chunk.lower((ts,), donate=True)
        compiled = in_background(lowered.compile, CHUNK_THREAD)
        if episode_counts:
          self.compile_evaluations(ts, episode_counts, store)
        self._chunk_run = compiled.result()
        return lowered.lowered
    lowered = self.train_chunk.lower(ts)
    if episode_counts:
      self.compile_evaluations(ts, episode_counts, store)
    return lowered

  def program_key(self, name: str, args: Sequence[Any], static: Any = None) -> ProgramKey:
    """The store's key of this trainer's program `name` called with `args` (program_store.py):
    the run's config less the fields no program reads (config.UNTRACED_TRAIN_FIELDS), the env's
    own config and compiled model, and the code of env and learner."""
    if self._model_bytes is None:
      mj_model = getattr(getattr(self.env, "scene", None), "mj_model", None)
      self._model_bytes = b"" if mj_model is None else scene_lib.model_bytes(mj_model)
    config = self.cfg.to_dict()
    config["train"] = {k: v for k, v in config["train"].items() if k not in UNTRACED_TRAIN_FIELDS}
    env_cfg = getattr(self.env, "cfg", None)
    config["env_built_from"] = env_cfg.to_dict() if hasattr(env_cfg, "to_dict") else repr(env_cfg)
    return ProgramKey.of(name, args, config=config, model_bytes=self._model_bytes,
                         code_objects=(self.env, self.agent), static=static)

  def run_chunk(self, ts: TrainerState):
    """`train_chunk(ts)`, through the stored program `prepare` compiled where it did."""
    if self._chunk_run is not None:
      try:
        return self._chunk_run(ts)
      except TypeError as e:  # a state unlike the one it was stored for: jit traces its own
        program_store.warn(f"the stored chunk does not fit this state ({str(e).splitlines()[0]}); tracing it")
        self._chunk_run = None
    return self.train_chunk(ts)

  def compile_evaluations(self, ts: TrainerState, episode_counts: Sequence[int],
                          store: Optional[ProgramStore] = None) -> None:
    """Compiles the evaluation program for each episode count in a background thread, so that
    it is ready when the run first evaluates instead of being compiled then (the first chunk runs
    meanwhile; XLA compiles on the host, mostly on one core). jit's own cache receives the
    executables: `evaluate` runs the very same programs, so the numbers do not change. The programs
    are traced here, from `ts` before a chunk donates it, in the caller's thread, and only compiled
    in the background: two threads tracing at once fill JAX's trace caches in an order that varies
    from run to run, and with it the lowered text, which is the persistent cache's key. With a
    `store`, each program is taken from it or exported to it here, and its wrapper lowered here
    too (prepare); `evaluate` calls what the background compiles."""
    args = (self.policy_params(ts), ts.obs_stats, jax.random.PRNGKey(0))
    counts = [n for n in dict.fromkeys(episode_counts) if n > 0 and n not in self._eval_ready]
    futures = {n: Future() for n in counts}
    lowered = {}  # episode count -> (a jax.stages.Lowered or a LoweredProgram, which it is)
    for n in counts:
      try:
        program = None if store is None else program_store.find_or_export(
            store, lambda n=n: self.program_key("evaluate", (*args, self.touch_gains), static=n),
            functools.partial(self._eval_with_count, n), (*args, self.touch_gains))
        lowered[n] = (self._evaluate.lower(*args, n, self.touch_gains), False) if program is None else (
            program.lower((*args, self.touch_gains)), True)
      except Exception as e:  # noqa: BLE001 - handed to the caller through the future
        futures[n].set_exception(e)

    def work():
      for n, (low, stored) in lowered.items():
        try:
          compiled = low.compile()
          if stored:
            self._eval_run[n] = compiled
          futures[n].set_result(None)
        except BaseException as e:  # noqa: BLE001 - handed to the caller through the future
          futures[n].set_exception(e)

    self._eval_ready.update(futures)
    in_background(work, COMPILE_THREAD)

  def _eval_with_count(self, num_episodes: int, policy_params, obs_stats, key, touch_gains):
    return self._evaluate(policy_params, obs_stats, key, num_episodes, touch_gains)

  @property
  def effective_utd(self) -> float:
    return self.updates_per_iter / (self.update_every * self.cfg.train.num_envs)

  def policy_params(self, ts: TrainerState):
    return self.agent.policy_params(ts.agent)

  # ------------------------------------------------------------------ init
  def init(self, key: Optional[jax.Array] = None) -> TrainerState:
    """The start state; `key` defaults to the config's seed(s) (a (seeds, 2) key array for
    several seeds)."""
    return self._init_jit(self._start_key(key), self.touch_gains)

  def _start_key(self, key: Optional[jax.Array]) -> jax.Array:
    """init's and init_ahead's first step: refuse (MemoryError) a run that cannot fit the device
    before anything is allocated, then the key, the config's seed(s) by default."""
    self.memory_warning = memory.check(self)
    return seed_keys(self.cfg.train.seed, self.seeds) if key is None else key

  def restart_envs(self, ts: TrainerState, salt: int) -> TrainerState:
    """`ts` with its envs' state built anew from the start keys folded with `salt`, for a resume
    whose checkpoint left that state out: the restored template's envs would replay the run's
    first episodes, with the same random draws, at every such resume; with the resume's step
    count as `salt` each resume point draws its own. The start state's program (init's), so
    nothing new is compiled."""
    keys, fold = seed_keys(self.cfg.train.seed, self.seeds), lambda k: jax.random.fold_in(k, salt)
    return ts.replace(env_state=self.init(fold(keys) if self.seeds == 1 else jax.vmap(fold)(keys)).env_state)

  def init_ahead(self, key: Optional[jax.Array] = None) -> tuple[TrainerState, Future]:
    """`init`, split for a start: the state's shapes and shardings now, and the state itself in
    a future. The program is traced and lowered here, in the caller's thread, and compiled and
    run in a background thread (INIT_THREAD), so that its compile overlaps the tracing of the
    chunk, which needs only the shapes (prepare takes them). The same program as `init`'s, so
    the same entry of JAX's cache and the same state."""
    key = self._start_key(key)
    traced = self._init_jit.trace(key, self.touch_gains)
    lowered = traced.lower()
    # out_info has the shardings, the traced avals the weak types (which jit keys programs on).
    shapes = jax.tree.map(lambda x, aval: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding,
                                                               weak_type=aval.weak_type),
                          lowered.out_info, traced.out_avals)
    return shapes, in_background(lambda: lowered.compile()(key, self.touch_gains), INIT_THREAD)

  def seen(self, touch_gain, obs):
    """The observation as the agent sees it: its touch entry times the seed's gain (a blind seed
    sees 0); the identity unless the run has a blind arm."""
    if self.cfg.train.blind_touch_seeds == 0:
      return obs
    return observation.scale_touch(obs, touch_gain, self.cfg.env.obs_mode)

  def init_state(self, key: jax.Array, touch_gain=1.0) -> TrainerState:
    """One seed's start state as a traceable function (built straight into its shardings)."""
    k_agent, k_env, k_run = jax.random.split(key, 3)
    keys = self.shard_batch(jax.random.split(k_env, self.cfg.train.num_envs))
    return TrainerState(
        agent=self.agent.init(k_agent),
        env_state=self._reset_envs(keys),
        buffer=replay.zeros(self.cfg.agent.buffer_size, self.env.observation_size, self.env.action_size,
                            episode_ends=self.cfg.agent.n_step > 1),
        obs_stats=normalization.init(self.env.observation_size),
        key=k_run,
        env_steps=jnp.zeros((), jnp.int32),
        iteration=jnp.zeros((), jnp.int32),
        touch_gain=jnp.asarray(touch_gain, jnp.float32),
    )

  def normalize(self, stats, obs):
    return normalization.normalize(stats, obs) if self.cfg.agent.obs_norm else obs

  def warmup_action(self, env_state, key: jax.Array, shape) -> jax.Array:
    """The actions of the warm-up (AgentConfig.warmup): uniform, or the privileged scripted
    controller's on the true states, with warmup_noise."""
    ac = self.cfg.agent
    if ac.warmup == "random":
      return jax.random.uniform(key, shape, minval=-1.0, maxval=1.0)
    expert = jax.vmap(lambda s: scripted.action(self.env, s))(env_state)
    return jnp.clip(expert + ac.warmup_noise * jax.random.normal(key, shape), -1.0, 1.0)

  # ------------------------------------------------------------------ one chunk
  def phase(self, env_steps: jax.Array, iteration: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(warm, due) of the iteration that starts at `env_steps`: whether it still acts with the
    warm-up's actions, and whether its updates run."""
    ac = self.cfg.agent
    warm = env_steps < ac.learning_starts
    due = (env_steps + self.cfg.train.num_envs >= ac.learning_starts) & (iteration % self.update_every == 0)
    return warm, due

  def iteration(self, ts: TrainerState, _, learn: bool = True):
    """One iteration: every env steps once, its transitions go into the replay, and the updates
    run when due; with learn=False (collect_chunk) no update is traced at all."""
    ac, n = self.cfg.agent, self.cfg.train.num_envs
    key, k_act, k_rand, k_upd = jax.random.split(ts.key, 4)
    obs = self.seen(ts.touch_gain, ts.env_state.obs)
    learned = self.agent.explore(self.behaviour_params(ts.agent), self.normalize(ts.obs_stats, obs), k_act)
    warm, due = self.phase(ts.env_steps, ts.iteration)
    # cond: the scripted controller runs only in the warm-up, the updates only when due.
    action = jax.lax.cond(warm, lambda: self.warmup_action(ts.env_state, k_rand, learned.shape), lambda: learned)

    env_state = self._step_envs(ts.env_state, self.shard_batch(action))
    info = env_state.info
    trans = replay.Transition(
        obs=obs, action=action, reward=env_state.reward, next_obs=self.seen(ts.touch_gain, info["final_obs"]),
        discount=1.0 - info["terminated"],
        mask=1.0 - env_state.metrics.get("nan_reset", jnp.zeros(n)),
        last=env_state.done if ac.n_step > 1 else None)
    buffer = replay.add(ts.buffer, trans, ac.replay_groups, ac.replay_pinned // ac.replay_groups)
    stats = normalization.update(ts.obs_stats, obs) if ac.obs_norm else ts.obs_stats
    env_steps = ts.env_steps + n

    def do_updates(agent_state):
      s, m = update_loop(self.agent, agent_state, buffer, k_upd, self.updates_per_iter, ac.batch_size,
                         ac.replay_groups, lambda o: self.normalize(stats, o), self.shard_batch,
                         self.cfg.train.update_unroll, ac.n_step, n // ac.replay_groups, ac.gamma,
                         ac.replay_pinned // ac.replay_groups)
      return s, m, jnp.ones(())

    def skip(agent_state):
      shapes = jax.eval_shape(do_updates, agent_state)[1]
      return agent_state, jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes), jnp.zeros(())

    agent_state, losses, did = jax.lax.cond(due, do_updates, skip, ts.agent) if learn else skip(ts.agent)

    ep = episode_stats(env_state.done, info["episode"])
    new = TrainerState(agent_state, env_state, buffer, stats, key, env_steps, ts.iteration + 1, ts.touch_gain)
    return new, (ep, losses, did, jnp.mean(env_state.reward))

  def chunk(self, ts: TrainerState):
    """One seed's chunk as a traceable function (train_chunk is its jit)."""
    self.trace_count += 1
    return self._chunk(ts)

  def _chunk(self, ts: TrainerState):
    ts, out = jax.lax.scan(self.iteration, ts, None, self.cfg.train.iters_per_chunk)
    return ts, self.chunk_metrics(ts, *out)

  def chunk_seeds(self, ts: TrainerState):
    """Every seed's chunk (a leading seed axis; train_chunk is its jit when seeds > 1): the
    one-seed chunk vmapped over every field but the step counters, which all seeds share (they
    step in lockstep) and enter unbatched. With batched counters the warm-up's and the updates'
    predicates would be batched, and a batched cond is a select that runs both branches: every
    warm-up iteration would pay for the updates it discards, every later one for the scripted
    controller. The counters leave the chunk as one per seed again."""
    self.trace_count += 1
    return self._over_seeds(self._chunk, ts, with_metrics=True)

  def _over_seeds(self, chunk_fn, ts: TrainerState, with_metrics: bool):
    """One seed's `chunk_fn` (state -> state, or -> (state, metrics)) over a leading seed axis,
    the step counters entering shared and leaving one per seed."""
    axes = self.seed_axes(ts)
    out = jax.vmap(chunk_fn, in_axes=(axes,), out_axes=(axes, 0) if with_metrics else axes)(self.share_counters(ts))
    return (self.split_counters(out[0]), out[1]) if with_metrics else self.split_counters(out)

  def _collect(self, ts: TrainerState) -> TrainerState:
    """One seed's chunk of iterations without updates (collect_chunk is its jit; refill)."""
    return jax.lax.scan(functools.partial(self.iteration, learn=False), ts, None, self.cfg.train.iters_per_chunk)[0]

  def _collect_seeds(self, ts: TrainerState) -> TrainerState:
    """_collect over a leading seed axis, the step counters shared as in chunk_seeds."""
    return self._over_seeds(self._collect, ts, with_metrics=False)

  def refill(self, ts: TrainerState) -> tuple[TrainerState, int]:
    """A state restored without its replay (TrainConfig.checkpoint_buffer=False) gets one again:
    the restored policy acts, with no update, until the replay holds as many transitions as it did
    when saved (min(env steps, buffer_size), in whole chunks). The step counters are put back
    after, so the run's schedule, its logs and its step budget go on from the checkpoint: these
    transitions are not counted. Not the saved replay (its history is lost; a pinned head holds
    the policy's transitions, not the warm-up's), but no update learns from a near-empty one.
    Returns (state, transitions collected per seed)."""
    counters = [(np.asarray(jax.device_get(x)), x.sharding) for x in (ts.env_steps, ts.iteration)]
    chunks = self.refill_chunks(int(np.max(counters[0][0])))
    for _ in range(chunks):
      ts = self.collect_chunk(ts)
    (env_steps, iteration) = (jax.device_put(x, s) for x, s in counters)
    return ts.replace(env_steps=env_steps, iteration=iteration), chunks * self.cfg.train.steps_per_chunk

  def refill_chunks(self, env_steps: int) -> int:
    """Collect chunks `refill` runs for a state restored at `env_steps`: whole chunks that hold
    min(env_steps, buffer_size) transitions per seed."""
    return -(-min(env_steps, self.cfg.agent.buffer_size) // self.cfg.train.steps_per_chunk)

  @staticmethod
  def seed_axes(ts: TrainerState) -> TrainerState:
    """vmap axes of a multi-seed state whose step counters are shared (share_counters)."""
    return jax.tree.map(lambda _: 0, ts).replace(env_steps=None, iteration=None)

  @staticmethod
  def share_counters(ts: TrainerState) -> TrainerState:
    """The seeds' step counters as one (they step in lockstep: seed 0's are every seed's)."""
    return ts.replace(env_steps=ts.env_steps[0], iteration=ts.iteration[0])

  def split_counters(self, ts: TrainerState) -> TrainerState:
    """The shared step counters as one per seed again, as the state is kept and checkpointed."""
    per_seed = lambda x: jnp.broadcast_to(x, (self.seeds,))
    return ts.replace(env_steps=per_seed(ts.env_steps), iteration=per_seed(ts.iteration))

  def chunk_metrics(self, ts: TrainerState, ep, losses, did, reward) -> dict:
    """One seed's chunk summary from its per-iteration outputs (leading axis: iterations)."""
    n_upd = jnp.maximum(jnp.sum(did), 1)
    metrics = finalize_stats(jax.tree.map(jnp.sum, ep))
    metrics.update({k: jnp.sum(v) / n_upd for k, v in losses.items()})
    metrics["step_reward"] = jnp.mean(reward)
    metrics["updates"] = ts.agent.updates
    return metrics

  # ------------------------------------------------------------------ evaluation
  def evaluate_one(self, policy_params, obs_stats, key, num_episodes: int, touch_gain=1.0):
    """Deterministic policy on `num_episodes` fresh randomised episodes, one full episode each."""
    act = lambda obs: self.agent.act(policy_params, self.normalize(obs_stats, self.seen(touch_gain, obs)))
    split = self.mesh is not None and num_episodes % self.mesh.size == 0  # episodes over devices
    return evaluation.run_episodes(self.env, act, key, num_episodes,
                                   place=self.shard_batch if split else (lambda x: x))
