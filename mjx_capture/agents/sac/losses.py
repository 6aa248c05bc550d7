"""Soft Actor-Critic: state, loss factories returning pure closures, and one pure update step.

Follows brax's `sac/losses.py` shape: `make_losses(...)` builds closures over the networks and
the config; `make_update(...)` returns `update(state, batch, key) -> (state, metrics)`, pure and
jittable, to be scanned by the trainer. Observations arrive already normalised.
"""

from __future__ import annotations

import contextlib
from typing import Any, Callable

import flax.struct
import jax
import jax.numpy as jnp
import optax

from mjx_capture.agents.flat import FlatLayout
from mjx_capture.agents.replay import Transition
from mjx_capture.agents.sac import networks
from mjx_capture.agents.sac.config import SACConfig


@flax.struct.dataclass
class SACState:
  actor_params: Any
  critic_params: Any
  target_critic_params: Any
  log_alpha: jax.Array
  actor_opt: Any
  critic_opt: Any
  alpha_opt: Any
  updates: jax.Array  # gradient steps taken
  ema_actor_params: Any = None  # SACConfig.actor_ema's average (None when off)


class Networks:
  """The actor and twin critic modules of a config (no parameters: those live in SACState), and
  the distributional critic's atoms (SACConfig.critic_atoms; None for a scalar critic)."""

  def __init__(self, cfg: SACConfig, obs_size: int, action_size: int):
    self.obs_size, self.action_size = obs_size, action_size
    self.actor = networks.Actor(action_size, tuple(cfg.actor_hidden))
    self.distributional = cfg.critic_atoms > 1
    self.critic = networks.TwinCritic(tuple(cfg.critic_hidden), cfg.critic_layer_norm,
                                      cfg.critic_atoms if self.distributional else 1)
    self.support = (jnp.linspace(cfg.critic_v_min, cfg.critic_v_max, cfg.critic_atoms, dtype=jnp.float32)
                    if self.distributional else None)

  def q(self, critic_params, obs, action):
    """Both critics' Q values, (2, B): the outputs, or the means of their distributions."""
    out = self.critic.apply(critic_params, obs, action)
    return jnp.sum(jax.nn.softmax(out, axis=-1) * self.support, axis=-1) if self.distributional else out


def learning_rate(cfg: SACConfig, lr: float):
  """`lr`, or its cosine decay to lr_final_fraction * lr over lr_decay_updates updates."""
  if cfg.lr_decay_updates == 0:
    return lr
  return optax.cosine_decay_schedule(lr, cfg.lr_decay_updates, alpha=cfg.lr_final_fraction)


def _adam(lr, max_grad_norm: float, flat: bool):
  opt = optax.adam(lr)
  opt = optax.chain(optax.clip_by_global_norm(max_grad_norm), opt) if max_grad_norm > 0 else opt
  return optax.flatten(opt) if flat else opt


def make_optimizers(cfg: SACConfig, flat: bool | None = None):
  """The actor's, critics' and temperature's optimisers; `flat` (default cfg.flat_optimizer):
  the first two through optax.flatten, on the parameter trees. make_packed's vectors take them
  with flat False: the same Adam, on vectors already."""
  flat = cfg.flat_optimizer if flat is None else flat
  return (_adam(learning_rate(cfg, cfg.actor_lr), cfg.max_grad_norm, flat),
          _adam(learning_rate(cfg, cfg.critic_lr), cfg.max_grad_norm, flat),
          optax.adam(learning_rate(cfg, cfg.alpha_lr)))


def init(cfg: SACConfig, nets: Networks, key: jax.Array) -> SACState:
  ka, kc = jax.random.split(key)
  obs = jnp.zeros((1, nets.obs_size))
  act = jnp.zeros((1, nets.action_size))
  actor_params = nets.actor.init(ka, obs)
  critic_params = networks.init_twins(nets.critic, kc, obs, act)
  log_alpha = jnp.log(jnp.asarray(cfg.init_alpha, jnp.float32))
  actor_opt, critic_opt, alpha_opt = make_optimizers(cfg)
  return SACState(actor_params, critic_params, critic_params, log_alpha,
                  actor_opt.init(actor_params), critic_opt.init(critic_params), alpha_opt.init(log_alpha),
                  jnp.zeros((), jnp.int32), actor_params if cfg.actor_ema > 0 else None)


def make_losses(cfg: SACConfig, nets: Networks) -> tuple[Callable, Callable, Callable]:
  """Critic, actor and temperature losses as pure functions of their own parameters."""
  actor, critic = nets.actor, nets.critic

  def policy(actor_params, obs, key):
    mean, log_std = actor.apply(actor_params, obs)
    return networks.sample_action(mean, log_std, key)

  def distributional_critic_loss(critic_params, target_params, actor_params, alpha, batch: Transition, key):
    next_a, next_logp = policy(actor_params, batch.next_obs, key)
    p_next = jax.nn.softmax(critic.apply(target_params, batch.next_obs, next_a), axis=-1)  # (2, B, K)
    z = nets.support
    lower = jnp.sum(p_next[0] * z, -1) <= jnp.sum(p_next[1] * z, -1)  # clipped double Q, per sample
    p_sel = jnp.where(lower[:, None], p_next[0], p_next[1])
    # The soft return of each atom, r + gamma^n (z_j - alpha log pi(a'|s')), projected back onto z.
    returns = batch.reward[:, None] + cfg.gamma * batch.discount[:, None] * (z - alpha * next_logp[:, None])
    target = jax.lax.stop_gradient(networks.project(p_sel, returns, z))
    logits = critic.apply(critic_params, batch.obs, batch.action)  # (2, B, K)
    ce = -jnp.sum(target[None] * jax.nn.log_softmax(logits, axis=-1), axis=-1) * batch.mask[None]
    loss = jnp.sum(jnp.mean(ce, axis=1))
    q = jnp.sum(jax.nn.softmax(logits, axis=-1) * z, axis=-1)
    return loss, {"critic_loss": loss, "q_mean": jnp.mean(q), "target_q": jnp.mean(jnp.sum(target * z, -1))}

  def critic_loss(critic_params, target_params, actor_params, alpha, batch: Transition, key):
    if nets.distributional:
      return distributional_critic_loss(critic_params, target_params, actor_params, alpha, batch, key)
    next_a, next_logp = policy(actor_params, batch.next_obs, key)
    q_next = critic.apply(target_params, batch.next_obs, next_a)
    q = critic.apply(critic_params, batch.obs, batch.action)  # (2, B)
    return td_loss(cfg, q, q_next, next_logp, alpha, batch)

  def actor_loss(actor_params, critic_params, alpha, batch: Transition, key):
    a, logp = policy(actor_params, batch.obs, key)
    return policy_loss(nets.q(critic_params, batch.obs, a), logp, alpha)

  def alpha_loss(log_alpha, logp):
    loss = -jnp.mean(log_alpha * jax.lax.stop_gradient(logp + cfg.target_entropy))
    return loss, {"alpha_loss": loss}

  return critic_loss, actor_loss, alpha_loss


def td_loss(cfg: SACConfig, q, q_next, next_logp, alpha, batch: Transition):
  """The twin critics' soft TD loss: q (2, B) the online critics at the batch's actions, q_next
  (2, B) the target critics at the next actions, whose log-probabilities are next_logp (B,)."""
  v_next = jnp.min(q_next, axis=0) - alpha * next_logp
  target = jax.lax.stop_gradient(batch.reward + cfg.gamma * batch.discount * v_next)
  err = (q - target[None]) * batch.mask[None]
  # SB3's form: 0.5 * sum over the two critics of their mean squared error.
  loss = 0.5 * jnp.sum(jnp.mean(err ** 2, axis=1))
  return loss, {"critic_loss": loss, "q_mean": jnp.mean(q), "target_q": jnp.mean(target)}


def policy_loss(q, logp, alpha):
  """The actor's loss from the twin critics' Q (2, B) at its sampled actions, whose
  log-probabilities are logp (B,)."""
  loss = jnp.mean(alpha * logp - jnp.min(q, axis=0))
  return loss, {"actor_loss": loss, "entropy": -jnp.mean(logp), "logp": logp}


def precision(cfg: SACConfig):
  """The context the networks are traced in (SACConfig.network_precision)."""
  return precision_context(cfg.network_precision)


_DOT_ALGORITHMS = {"bf16": "BF16_BF16_F32"}
"""network_precision values that name one of jax's dot algorithms (jax.lax.DotAlgorithmPreset)."""


def precision_context(name: str):
  """jax.default_matmul_precision(name) (a dot algorithm for "bf16"), or no change for "" (the
  process default)."""
  return jax.default_matmul_precision(_DOT_ALGORITHMS.get(name, name)) if name else contextlib.nullcontext()


def precision_notes(name: str, backend: str) -> tuple[str, ...]:
  """What a run on `backend` should say of network_precision `name`: XLA's CPU backend ignores a
  dot algorithm and multiplies in float32, so "bf16" there trains as the process default."""
  if name in _DOT_ALGORITHMS and backend == "cpu":
    return (f"network_precision={name}: XLA's CPU backend ignores its dot algorithm "
            f"({_DOT_ALGORITHMS[name]}) and multiplies in float32",)
  return ()


def make_update(cfg: SACConfig, nets: Networks) -> Callable:
  """update(state, batch, key) -> (state, metrics): one critic, actor, temperature and target
  step (SB3's order: critics on the current temperature, then actor, then temperature; with
  SACConfig.update_order "brax" the actor's gradient is taken on the critics before their step)."""
  return _make_step(cfg, nets, lambda p: p, lambda p: p, *make_optimizers(cfg))


def make_packed(cfg: SACConfig, nets: Networks) -> tuple[Callable, Callable, Callable]:
  """SACConfig.flat_optimizer's form of a loop of updates: (pack, packed_update, unpack).
  pack(state) holds each network's parameters (the actor's, the critics', the target critics',
  the averaged actor's) as one vector (agents/flat.py), in which the optimiser's state already
  is (optax.flatten's); packed_update steps that form with the update rule of make_update, so
  that Adam, its step and the Polyak average are one elementwise pass per network instead of a
  few per layer, and the vectors are raveled once per loop rather than in every update (what
  optax.flatten alone does; each update still gathers its gradient vector from the layers'
  pieces); unpack(packed) is the state again."""
  if not cfg.flat_optimizer:  # the packed form steps vectors: its optimiser state must be one
    raise ValueError("make_packed is flat_optimizer's loop form: its optimiser state is over one vector")
  shapes = jax.eval_shape(lambda: init(cfg, nets, jax.random.PRNGKey(0)))
  actor, critic = FlatLayout.of(shapes.actor_params), FlatLayout.of(shapes.critic_params)

  def convert(state: SACState, a, c) -> SACState:
    ema = None if state.ema_actor_params is None else a(state.ema_actor_params)
    return state.replace(actor_params=a(state.actor_params), critic_params=c(state.critic_params),
                         target_critic_params=c(state.target_critic_params), ema_actor_params=ema)

  def pack(state: SACState) -> SACState:
    return convert(state, actor.ravel, critic.ravel)

  def unpack(packed: SACState) -> SACState:
    return convert(packed, actor.unravel, critic.unravel)

  return pack, _make_step(cfg, nets, actor.unravel, critic.unravel, *make_optimizers(cfg, flat=False)), unpack


def _make_step(cfg: SACConfig, nets: Networks, actor_tree: Callable, critic_tree: Callable,
               actor_opt, critic_opt, alpha_opt) -> Callable:
  """The update of a state whose parameters actor_tree / critic_tree turn into the networks'
  trees (the identity, or FlatLayout.unravel for make_packed's vectors); the optimisers step the
  parameters as stored."""
  critic_loss, actor_loss, alpha_loss = make_losses(cfg, nets)

  def update(state: SACState, batch: Transition, key: jax.Array):
    with precision(cfg):
      return _update(state, batch, key)

  def _update(state: SACState, batch: Transition, key: jax.Array):
    k_critic, k_actor = jax.random.split(key)
    alpha = jnp.exp(state.log_alpha)

    (_, critic_metrics), critic_grad = jax.value_and_grad(
        lambda c: critic_loss(critic_tree(c), critic_tree(state.target_critic_params), actor_tree(state.actor_params),
                              alpha, batch, k_critic), has_aux=True)(state.critic_params)
    step, critic_opt_state = critic_opt.update(critic_grad, state.critic_opt, state.critic_params)
    critic_params = optax.apply_updates(state.critic_params, step)

    actor_critics = critic_params if cfg.update_order == "sb3" else state.critic_params
    (_, actor_metrics), actor_grad = jax.value_and_grad(
        lambda a: actor_loss(actor_tree(a), critic_tree(actor_critics), alpha, batch, k_actor),
        has_aux=True)(state.actor_params)
    step, actor_opt_state = actor_opt.update(actor_grad, state.actor_opt, state.actor_params)
    actor_params = optax.apply_updates(state.actor_params, step)

    logp = actor_metrics.pop("logp")
    (_, alpha_metrics), alpha_grad = jax.value_and_grad(alpha_loss, has_aux=True)(state.log_alpha, logp)
    step, alpha_opt_state = alpha_opt.update(alpha_grad, state.alpha_opt, state.log_alpha)
    log_alpha = optax.apply_updates(state.log_alpha, step)

    target = optax.incremental_update(critic_params, state.target_critic_params, cfg.tau)
    ema = None if state.ema_actor_params is None else optax.incremental_update(
        actor_params, state.ema_actor_params, 1.0 - cfg.actor_ema)
    new = SACState(actor_params, critic_params, target, log_alpha, actor_opt_state, critic_opt_state,
                   alpha_opt_state, state.updates + 1, ema)
    return new, {**critic_metrics, **actor_metrics, **alpha_metrics, "alpha": alpha}

  return update


def make_policy(nets: Networks, deterministic: bool, cfg: SACConfig) -> Callable:
  """policy(actor_params, obs, key) -> action in [-1, 1]."""

  def policy(actor_params, obs, key):
    with precision(cfg):
      mean, log_std = nets.actor.apply(actor_params, obs)
    if deterministic:
      return networks.deterministic_action(mean)
    return networks.sample_action(mean, log_std, key)[0]

  return policy
