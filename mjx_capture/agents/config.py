"""What every learner's config has: the fields the training loop reads (batch, replay, schedule).

An agent's own config subclasses `AgentConfig`, adds its hyperparameters and names itself in the
class variable `name` (the key of agents/__init__.py's registry and of config.json's `agent.name`).
The trainer reads only the fields below; everything else belongs to the agent.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

from mjx_capture.validation import check, check_choices

WARMUPS = ("random", "scripted")


@dataclasses.dataclass(frozen=True)
class AgentConfig:
  """Replay, batching and update schedule: the learner fields the training loop reads."""

  name: ClassVar[str] = ""  # the registry name of the agent this config builds

  batch_size: int = 1024
  """Minibatch size of each gradient step (paper: 1024)."""
  buffer_size: int = 1_000_000
  """Replay capacity in transitions (paper: 1,000,000); one buffer per seed."""
  utd: float = 0.25
  """Gradient updates per environment transition. The paper's "train frequency 4" with one
  gradient step means one update per 4 transitions (0.25); the reference code, with 4 envs
  sharing that schedule, did one per 16 (0.0625)."""
  learning_starts: int = 10_000
  """Transitions collected before learning starts, acted as `warmup` says (SB3: 100 for one env;
  a batched collector fills far faster, so we warm the buffer more). Counted in whole iterations
  of num_envs transitions: the warm-up lasts ceil(learning_starts / num_envs) iterations."""
  warmup: str = dataclasses.field(default="random", metadata={"choices": WARMUPS})
  """Who acts for those first learning_starts transitions: "random" = uniform actions (SB3, the
  paper); "scripted" = the privileged scripted controller (task/scripted.py, which reads the true
  simulator state), plus `warmup_noise`, so the buffer starts with demonstrations of the whole
  capture. Only the data changes: the agent still observes its own observation, and after the
  warm-up it acts alone."""
  warmup_noise: float = 0.0
  """Standard deviation of Gaussian noise added to each scripted warm-up action (then clipped to
  [-1, 1]), so that the demonstrations also show actions around the controller's. Read only when
  warmup="scripted" (uniform actions need no noise), so a preset's value may stay when
  `--warmup=random` overrides it."""
  gamma: float = 0.99
  """Discount factor (paper: 0.99); n-step returns discount by it too."""
  n_step: int = 1
  """Transitions summed into each replayed return: 1 = one-step TD (the paper); n > 1 replays
  sum_{k<n} gamma^k r_k and bootstraps gamma^n V from the n-th next observation, the window
  cut exactly at the end of an episode (agents/replay.py sample_nstep)."""
  replay_pinned: int = 0
  """The first replay_pinned transitions written stay in the buffer for the whole run: once it is
  full, the ring wraps behind them and overwrites only the other buffer_size - replay_pinned
  (0 = a plain ring, the paper). Set to the warm-up's length (learning_starts rounded up to
  whole iterations of num_envs) it keeps the demonstrations of warmup="scripted" without a buffer
  as long as the run. Split among replay_groups like the buffer, so a multiple of them."""
  obs_norm: bool = False
  """Normalise observations by running mean/std (not in the paper). Without it a tactile agent
  sees the summed touch force raw, in N (RunConfig.notes says what that did at 20M steps)."""
  replay_groups: int = 1
  """The replay buffer is split by environment into this many equal groups (env j belongs to
  group j * groups // num_envs), each a ring of buffer_size / groups transitions, and every update
  draws batch_size / groups transitions uniformly from each group. All groups fill at the same
  rate, so this is stratified uniform replay, the same distribution as one group (1 = plain
  uniform replay). A run sharded over D devices keeps each group on one device (groups must be a
  multiple of D); train.py sets it to D unless told otherwise."""

  def __post_init__(self):
    check_choices(self)
    check(self.batch_size >= 1, f"batch_size must be >= 1, got {self.batch_size}")
    check(self.buffer_size >= self.batch_size,
          f"buffer_size ({self.buffer_size}) must be >= batch_size ({self.batch_size})")
    check(self.utd > 0, f"utd must be > 0, got {self.utd}")
    check(self.learning_starts >= 0, "learning_starts must be >= 0")
    check(math.isfinite(self.warmup_noise) and self.warmup_noise >= 0,
          f"warmup_noise must be a finite number >= 0, got {self.warmup_noise}")
    check(self.warmup != "scripted" or self.learning_starts > 0,
          "warmup=scripted needs learning_starts > 0: the demonstrations are the first learning_starts transitions")
    check(0 <= self.gamma < 1, f"gamma must be in [0, 1), got {self.gamma}")
    check(isinstance(self.n_step, int) and self.n_step >= 1, f"n_step must be an integer >= 1, got {self.n_step!r}")
    check(self.replay_groups >= 1, f"replay_groups must be >= 1, got {self.replay_groups}")
    check(self.batch_size % self.replay_groups == 0,
          f"batch_size ({self.batch_size}) must be a multiple of replay_groups ({self.replay_groups})")
    check(self.buffer_size % self.replay_groups == 0,
          f"buffer_size ({self.buffer_size}) must be a multiple of replay_groups ({self.replay_groups})")
    check(isinstance(self.replay_pinned, int) and 0 <= self.replay_pinned < self.buffer_size,
          f"replay_pinned must be an integer in [0, buffer_size={self.buffer_size}), got {self.replay_pinned!r}")
    check(self.replay_pinned % self.replay_groups == 0,
          f"replay_pinned ({self.replay_pinned}) must be a multiple of replay_groups ({self.replay_groups})")
