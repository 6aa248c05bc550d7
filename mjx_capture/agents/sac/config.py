"""Soft Actor-Critic hyperparameters: typed, frozen, validated (paper Table I unless said)."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

from mjx_capture.agents.config import AgentConfig
from mjx_capture.validation import check

NETWORK_PRECISIONS = ("", "default", "high", "highest", "bf16")
"""SACConfig.network_precision's values: "" (the process default), a jax matmul precision, or
"bf16" (jax's dot algorithm BF16_BF16_F32: bfloat16 operands, float32 sums)."""
UPDATE_ORDERS = ("sb3", "brax")
"""SACConfig.update_order's values."""


@dataclasses.dataclass(frozen=True)
class SACConfig(AgentConfig):
  """Soft Actor-Critic hyperparameters (paper Table I unless said otherwise); the replay and
  schedule fields it shares with every agent are AgentConfig's."""

  name: ClassVar[str] = "sac"

  actor_hidden: tuple[int, ...] = (256, 256)
  """Actor MLP hidden sizes (paper: s x 256 x 256 x a, ReLU, tanh output)."""
  critic_hidden: tuple[int, ...] = (256, 256)
  """Each twin critic's hidden sizes (paper: (s+a) x 256 x 256 x 1)."""
  critic_layer_norm: bool = False
  """LayerNorm after each critic hidden layer (not in the paper; FastTD3/FastSAC use it). Its
  scale and bias gradients are summed over the minibatch in blocks (networks.sum_rows), faster on
  a GPU where batch_size is a multiple of 128 x devices; other sizes take the one-stage sum."""
  actor_lr: float = 3e-4
  """Actor Adam learning rate (paper: 3e-4)."""
  critic_lr: float = 3e-4
  """Critic Adam learning rate (paper: 3e-4)."""
  alpha_lr: float = 3e-4
  """Temperature learning rate (SB3, the reference's library, uses the actor's 3e-4)."""
  init_alpha: float = 1.0
  """Initial entropy temperature (SB3's 'auto' starts at 1.0)."""
  target_entropy: float = -6.0
  """Entropy target of automatic tuning; -|A| = -6 is SB3's default, the reference's value."""
  tau: float = 0.005
  """Target critic soft-update rate per gradient step (paper: 0.005)."""
  max_grad_norm: float = 0.0
  """Global gradient-norm clip; 0 = off (the paper and SB3 do not clip)."""
  lr_decay_updates: int = 0
  """0 = constant learning rates (the paper). > 0: the actor, critic and temperature learning rates
  follow a cosine from their value down to lr_final_fraction of it over this many gradient
  updates, then stay there (late updates refine instead of re-learning)."""
  lr_final_fraction: float = 0.1
  """Where the cosine decay of the learning rates ends, as a fraction of each start value."""
  network_precision: str = dataclasses.field(default="", metadata={"choices": NETWORK_PRECISIONS})
  """Matrix-product precision of the actor and critics (their updates and actions): "" = the
  process default (JAX_DEFAULT_MATMUL_PRECISION, which our GPU runs set to highest for MJX's
  contact maths); "default" lets the GPU use TF32 in the networks alone (H200: 5,738 vs 4,015
  updates/s at batch 1024, bench/RESULTS.md) while the physics keeps the process's precision;
  "bf16" multiplies bfloat16-rounded operands with float32 sums (parameters, optimiser and
  activations stay float32) on a GPU's tensor cores. Every product traced in the update takes
  the precision, a C51 critic's projection of its target included. XLA's CPU backend ignores that algorithm
  and multiplies in float32, so "bf16" changes nothing there (a run says so at its start)."""
  flat_optimizer: bool = False
  """Adam (and the gradient clip) run on each network's parameters raveled into one vector
  (optax.flatten) instead of leaf by leaf: the same update rule in a few large kernels instead
  of a few per layer (issue 18's launch-bound update). Inside a loop of updates the parameters
  stay vectors too (Agent.loop_form, losses.make_packed), so that the optimiser's step and the
  Polyak average are one pass per network and the parameters' ravel is paid once per loop (each
  update still gathers its gradient vector from the layers' pieces). Without a clip
  the steps are the same to float rounding; with one, the global norm sums in another order, so
  long runs drift apart by rounding. False = per leaf, as optax and brax do; on an H100 the loop
  form was 2% slower in the learner and 3% in the trainer (bench/RESULTS.md, session 44): the
  gradient's gather into a vector costs what the fused steps save."""
  update_order: str = dataclasses.field(default="sb3", metadata={"choices": UPDATE_ORDERS})
  """Which critics the actor's step of an update is taken on. "sb3" (SB3, the reference's
  library): the critics' step first, then the actor's on the stepped critics. "brax" (brax's
  SAC, `sgd_step`): the actor's on the critics before their step, so that all three gradients
  (critics, actor, temperature) come from the parameters the update starts from; they are then
  independent, and XLA may schedule and fuse them together (issue 18's launch-bound update); the
  actor lags the critics by one update. In both, the temperature's step uses the log-probabilities
  of the actor the update starts from, at the current temperature."""
  critic_atoms: int = 0
  """0 = each twin critic outputs one Q value (the paper). > 1: a distributional critic (C51, as
  FastTD3 and FastSAC use): each twin outputs a categorical distribution over this many evenly
  spaced returns in [critic_v_min, critic_v_max], trained by cross-entropy towards the soft
  Bellman target distribution projected onto those atoms (the twin whose target mean is lower
  gives it, as clipped double Q); Q is the distribution's mean. A rare lost enclosure or contact
  keeps its own mass instead of being averaged into one number (issue 15's failure analysis)."""
  critic_v_min: float = -100.0
  """Lowest atom of the distributional critic: this task's per-step reward is >= -1 (the contact
  term), so returns at gamma 0.99 are >= -100. Targets outside the range are clipped onto it:
  SAC's soft targets also add -alpha log pi per step, which at the start (alpha 1, a wide
  policy) exceeds the range until the temperature has fallen, in the first few thousand
  updates."""
  critic_v_max: float = 300.0
  """Highest atom: the per-step reward is <= 3 (distance, alignment, surrounding), so returns at
  gamma 0.99 are <= 300 (raise it with gamma: 3 / (1 - gamma))."""
  actor_ema: float = 0.0
  """Evaluation and export act with an exponential moving average of the actor's parameters,
  ema <- actor_ema * ema + (1 - actor_ema) * actor after every update (started at the initial
  actor); exploration always uses the current actor. 0 = off (the paper: the actor itself)."""

  def __post_init__(self):
    super().__post_init__()  # with the choice fields, this class's too (validation.check_choices)
    for name in ("actor_lr", "critic_lr", "alpha_lr", "init_alpha"):
      check(getattr(self, name) > 0, f"{name} must be > 0, got {getattr(self, name)}")
    check(0 < self.tau <= 1, f"tau must be in (0, 1], got {self.tau}")
    check(self.max_grad_norm >= 0, "max_grad_norm must be >= 0")
    check(self.lr_decay_updates >= 0, f"lr_decay_updates must be >= 0, got {self.lr_decay_updates}")
    check(0 <= self.lr_final_fraction <= 1, f"lr_final_fraction must be in [0, 1], got {self.lr_final_fraction}")
    check(0 <= self.actor_ema < 1, f"actor_ema must be in [0, 1), got {self.actor_ema}")
    check(self.critic_atoms == 0 or self.critic_atoms >= 2,
          f"critic_atoms must be 0 (a scalar critic) or >= 2, got {self.critic_atoms}")
    check(self.critic_v_min < self.critic_v_max,
          f"critic_v_min ({self.critic_v_min}) must be below critic_v_max ({self.critic_v_max})")
    check(all(h >= 1 for h in self.actor_hidden + self.critic_hidden), "hidden sizes must be >= 1")
