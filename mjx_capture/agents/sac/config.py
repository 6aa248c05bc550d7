"""Soft Actor-Critic hyperparameters: typed, frozen, validated (paper Table I unless said)."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

from mjx_capture.agents.config import AgentConfig
from mjx_capture.validation import check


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
  """LayerNorm after each critic hidden layer (not in the paper; FastTD3/FastSAC use it)."""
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
  gamma: float = 0.99
  """Discount factor (paper: 0.99)."""
  tau: float = 0.005
  """Target critic soft-update rate per gradient step (paper: 0.005)."""
  max_grad_norm: float = 0.0
  """Global gradient-norm clip; 0 = off (the paper and SB3 do not clip)."""

  def __post_init__(self):
    super().__post_init__()
    for name in ("actor_lr", "critic_lr", "alpha_lr", "init_alpha"):
      check(getattr(self, name) > 0, f"{name} must be > 0, got {getattr(self, name)}")
    check(0 <= self.gamma < 1, f"gamma must be in [0, 1), got {self.gamma}")
    check(0 < self.tau <= 1, f"tau must be in (0, 1], got {self.tau}")
    check(self.max_grad_norm >= 0, "max_grad_norm must be >= 0")
    check(all(h >= 1 for h in self.actor_hidden + self.critic_hidden), "hidden sizes must be >= 1")
