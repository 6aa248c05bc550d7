"""Soft Actor-Critic hyperparameters: typed, frozen, validated (paper Table I unless said)."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

from mjx_capture.validation import check


@dataclasses.dataclass(frozen=True)
class SACConfig:
  """Soft Actor-Critic hyperparameters (paper Table I unless said otherwise)."""

  agent: ClassVar[str] = "sac"  # the name this config's agent is registered under (agents/__init__.py)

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
  batch_size: int = 1024
  """Minibatch size of each gradient step (paper: 1024)."""
  buffer_size: int = 1_000_000
  """Replay capacity in transitions (paper: 1,000,000); one buffer per seed."""
  utd: float = 0.25
  """Gradient updates per environment transition. The paper's "train frequency 4" with one
  gradient step means one update per 4 transitions (0.25); the reference code, with 4 envs
  sharing that schedule, did one per 16 (0.0625)."""
  learning_starts: int = 10_000
  """Transitions collected with uniform random actions before learning starts (SB3: 100 for
  one env; a batched collector fills far faster, so we warm the buffer more)."""
  obs_norm: bool = False
  """Normalise observations by running mean/std (not in the paper)."""
  max_grad_norm: float = 0.0
  """Global gradient-norm clip; 0 = off (the paper and SB3 do not clip)."""
  replay_groups: int = 1
  """The replay buffer is split by environment into this many equal groups (env j belongs to
  group j * groups // num_envs), each a ring of buffer_size / groups transitions, and every update
  draws batch_size / groups transitions uniformly from each group. All groups fill at the same
  rate, so this is stratified uniform replay, the same distribution as one group (1 = plain
  uniform replay). A run sharded over D devices keeps each group on one device (groups must be a
  multiple of D); train.py sets it to D unless told otherwise."""

  def __post_init__(self):
    for name in ("actor_lr", "critic_lr", "alpha_lr", "init_alpha"):
      check(getattr(self, name) > 0, f"{name} must be > 0, got {getattr(self, name)}")
    check(0 <= self.gamma < 1, f"gamma must be in [0, 1), got {self.gamma}")
    check(0 < self.tau <= 1, f"tau must be in (0, 1], got {self.tau}")
    check(self.batch_size >= 1, f"batch_size must be >= 1, got {self.batch_size}")
    check(self.buffer_size >= self.batch_size,
           f"buffer_size ({self.buffer_size}) must be >= batch_size ({self.batch_size})")
    check(self.utd > 0, f"utd must be > 0, got {self.utd}")
    check(self.learning_starts >= 0, "learning_starts must be >= 0")
    check(self.max_grad_norm >= 0, "max_grad_norm must be >= 0")
    check(all(h >= 1 for h in self.actor_hidden + self.critic_hidden), "hidden sizes must be >= 1")
    check(self.replay_groups >= 1, f"replay_groups must be >= 1, got {self.replay_groups}")
    check(self.batch_size % self.replay_groups == 0,
           f"batch_size ({self.batch_size}) must be a multiple of replay_groups ({self.replay_groups})")
    check(self.buffer_size % self.replay_groups == 0,
           f"buffer_size ({self.buffer_size}) must be a multiple of replay_groups ({self.replay_groups})")
