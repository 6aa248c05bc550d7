"""Typed, frozen, validated configuration of the soft-capture task.

Every number the environment uses lives here, one documented field each. Objects are frozen
(never mutated at run time) and validated on construction, so a bad value fails at once with a
message naming the field. Units: metres, seconds, radians, kilograms, newtons.

Defaults follow the paper (../shared/seed/paper.md) and the notes on its reference code; where we
deviate, the field's comment says why and the `reference` presets reproduce the original.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any, Mapping

OBS_MODES = ("paper", "rot6d")


class ConfigError(ValueError):
  """A configuration value is out of its valid range."""


def _check(cond: bool, msg: str) -> None:
  if not cond:
    raise ConfigError(msg)


def _check_range(name: str, lo_hi: tuple[float, float], lo_min: float | None = None) -> None:
  _check(len(lo_hi) == 2, f"{name} must be a (low, high) pair, got {lo_hi!r}")
  lo, hi = lo_hi
  _check(math.isfinite(lo) and math.isfinite(hi), f"{name} must be finite, got {lo_hi!r}")
  _check(lo <= hi, f"{name} must have low <= high, got {lo_hi!r}")
  if lo_min is not None:
    _check(lo >= lo_min, f"{name} must be >= {lo_min}, got {lo_hi!r}")


def _check_nonneg(name: str, value: Any) -> None:
  values = value if isinstance(value, tuple) else (value,)
  for v in values:
    _check(math.isfinite(v) and v >= 0, f"{name} must be finite and >= 0, got {value!r}")


@dataclasses.dataclass(frozen=True)
class RandomizationConfig:
  """Per-episode domain randomisation (paper Sec. IV; ranges from the reference code)."""

  target_pos_center: tuple[float, float, float] = (0.0, 0.7, 1.0)
  """Centre of the target's start position (world). The gripper starts at `gripper_start_pos`."""
  target_pos_half_range: tuple[float, float, float] = (0.3, 0.2, 0.2)
  """Start position is uniform in centre +- this, per axis (reference: 0.3, 0.2, 0.2)."""
  target_lin_vel_max: float = 0.083
  """Target start linear velocity is uniform in [-max, max] per axis, m/s (reference: 0.083)."""
  target_ang_vel_max: float = 0.0
  """Target start spin: uniform random axis, rate uniform in [0, max] rad/s. The reference has
  none; math.radians(5) is the rate today's capture missions can handle (paper Sec. I)."""
  target_mass_range: tuple[float, float] = (10.0, 100.0)
  """Target mass, uniform, kg. The reference code draws 10-100 kg (its saved runs used 10,000).
  We keep 10-100: the paper's claim concerns *lightweight* targets that contact pushes away."""
  target_yaw_range: tuple[float, float] = (0.0, 0.0)
  """Target start yaw about world z, uniform, rad (reference: always 0)."""
  gripper_start_pos: tuple[float, float, float] = (0.0, 0.0, 1.0)
  """Gripper start position (world), fixed as in the reference."""
  gripper_max_angle: float = math.pi
  """Gripper start orientation: uniform over all rotations within this geodesic angle of the
  capture orientation (pi = uniform over SO(3), the intent of the reference's full Euler draw)."""
  obs_target_pos_noise: float = 0.005
  """Uniform noise in [-n, n] per axis added to the *observed* target position, m (paper: noisy
  target data; the reference code had it off). The physics stays noise-free."""
  obs_target_vel_noise: float = 0.01
  """Uniform noise in [-n, n] per axis on the observed target linear and angular velocity."""
  action_noise: float = 0.1
  """Each action component is scaled by (1 + u), u ~ U(-n, n): the paper's "up to 10%"."""

  def __post_init__(self):
    _check(len(self.target_pos_center) == 3, "target_pos_center must have 3 values")
    _check(len(self.target_pos_half_range) == 3, "target_pos_half_range must have 3 values")
    _check(len(self.gripper_start_pos) == 3, "gripper_start_pos must have 3 values")
    _check_nonneg("target_pos_half_range", tuple(self.target_pos_half_range))
    _check_nonneg("target_lin_vel_max", self.target_lin_vel_max)
    _check_nonneg("target_ang_vel_max", self.target_ang_vel_max)
    _check_range("target_mass_range", self.target_mass_range)
    _check(self.target_mass_range[0] > 0, f"target_mass_range must be > 0, got {self.target_mass_range}")
    _check_range("target_yaw_range", self.target_yaw_range)
    _check(0 <= self.gripper_max_angle <= math.pi,
           f"gripper_max_angle must be in [0, pi], got {self.gripper_max_angle}")
    _check_nonneg("obs_target_pos_noise", self.obs_target_pos_noise)
    _check_nonneg("obs_target_vel_noise", self.obs_target_vel_noise)
    _check(0 <= self.action_noise < 1, f"action_noise must be in [0, 1), got {self.action_noise}")


@dataclasses.dataclass(frozen=True)
class RewardConfig:
  """Reward terms (paper Sec. III-C) and the success rule (paper Sec. IV-A)."""

  key_point_lattice: int = 3
  """Key points form an n x n x n lattice over the target box (3: corners, edge and face
  midpoints, centre = 27 points; the reference used 5 = 125)."""
  capture_clearance: float = 0.03
  """Gap between the palm's front face and the target's near face at the capture point, m."""
  capture_quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
  """Target orientation relative to the gripper when captured (w, x, y, z). Identity: the
  target's thin axis (z) along the finger-opening axis (gripper z), approached along its y."""
  contact_penetration: float = 0.0
  """A gripper-target contact counts (reward -1) when its signed distance is below this, m.
  0: any touching or penetrating contact, i.e. exactly the contacts that can carry force."""
  success_threshold: float = 2.0
  """A step is good when the total reward exceeds this (paper: 2)."""
  success_steps: int = 200
  """Consecutive good steps needed for success (paper: 200)."""

  def __post_init__(self):
    _check(isinstance(self.key_point_lattice, int) and self.key_point_lattice >= 1,
           f"key_point_lattice must be an integer >= 1 (the key point count is its cube), "
           f"got {self.key_point_lattice!r}")
    _check_nonneg("capture_clearance", self.capture_clearance)
    _check(len(self.capture_quat) == 4, "capture_quat must have 4 values (w, x, y, z)")
    norm = math.sqrt(sum(q * q for q in self.capture_quat))
    _check(abs(norm - 1) < 1e-6, f"capture_quat must be a unit quaternion, got norm {norm}")
    _check(math.isfinite(self.contact_penetration), "contact_penetration must be finite")
    _check(-1 <= self.success_threshold <= 3, "success_threshold must be in [-1, 3]")
    _check(self.success_steps >= 1, f"success_steps must be >= 1, got {self.success_steps}")


@dataclasses.dataclass(frozen=True)
class EnvConfig:
  """The soft-capture environment: scene, control, observation and episode."""

  tactile: bool = False
  """Append the summed normal contact force on the gripper to the observation (40-D)."""
  obs_mode: str = "paper"
  """'paper': the reference's 39/40-D world-frame layout with Euler angles. 'rot6d': the same
  quantities with each Euler triple replaced by the first two rotation-matrix columns
  (continuous; 48/49-D). See observation.py for every index."""
  timestep: float = 1 / 240
  """Physics step, s (reference: 1/240). A free box in zero gravity with soft contacts is stable
  at this step; larger steps let fast contacts tunnel through the thin plate."""
  substeps: int = 1
  """Physics steps per control step (reference: 1, i.e. 240 Hz control)."""
  episode_length: int = 500
  """Control steps per episode; episodes end by truncation only (paper: 500)."""
  max_translation: float = 0.006
  """Gripper translation per control step at |action| = 1, m, in the gripper frame. 6 mm lets the
  gripper cover the largest start distance (~0.97 m) in about a third of an episode."""
  max_rotation: float = 0.03
  """Gripper rotation per control step at |action| = 1, rad (body frame): 180 deg in ~105 steps."""
  target_size: tuple[float, float, float] = (0.2, 0.2, 0.04)
  """Target box full extents, m (reference: 0.2 x 0.2 x 0.04; thin along its z)."""
  condim: int = 3
  """Contact dimensionality of gripper-target contacts: 1 frictionless, 3 with friction."""
  friction: float = 0.5
  """Sliding friction coefficient of gripper-target contacts (when condim = 3)."""
  solver_iterations: int = 4
  """Constraint solver (Newton) iterations; few suffice for at most a few contacts on 6 DoF."""
  solver_ls_iterations: int = 8
  """Line-search iterations of the constraint solver."""
  randomization: RandomizationConfig = RandomizationConfig()
  reward: RewardConfig = RewardConfig()
  model_path: str = ""
  """MJCF scene; empty = the packaged models/capture_scene.xml."""

  def __post_init__(self):
    _check(isinstance(self.tactile, bool), f"tactile must be a bool, got {self.tactile!r}")
    _check(self.obs_mode in OBS_MODES,
           f"unknown obs_mode {self.obs_mode!r}; choose one of {', '.join(OBS_MODES)}")
    _check(self.timestep > 0 and math.isfinite(self.timestep),
           f"timestep must be > 0, got {self.timestep}")
    _check(isinstance(self.substeps, int) and self.substeps >= 1,
           f"substeps must be an integer >= 1, got {self.substeps!r}")
    _check(isinstance(self.episode_length, int) and self.episode_length >= 1,
           f"episode_length must be an integer >= 1, got {self.episode_length!r}")
    _check(self.max_translation > 0, f"max_translation must be > 0, got {self.max_translation}")
    _check(self.max_rotation > 0, f"max_rotation must be > 0, got {self.max_rotation}")
    _check(len(self.target_size) == 3 and all(s > 0 for s in self.target_size),
           f"target_size must be 3 positive extents, got {self.target_size!r}")
    _check(self.condim in (1, 3), f"condim must be 1 or 3, got {self.condim}")
    _check_nonneg("friction", self.friction)
    _check(self.solver_iterations >= 1, "solver_iterations must be >= 1")
    _check(self.solver_ls_iterations >= 1, "solver_ls_iterations must be >= 1")
    _check(self.reward.success_steps <= self.episode_length,
           f"success_steps ({self.reward.success_steps}) cannot exceed episode_length "
           f"({self.episode_length})")

  @property
  def control_dt(self) -> float:
    return self.timestep * self.substeps

  def replace(self, **changes) -> "EnvConfig":
    return dataclasses.replace(self, **changes)

  def to_dict(self) -> dict:
    return dataclasses.asdict(self)

  @classmethod
  def from_dict(cls, d: Mapping[str, Any]) -> "EnvConfig":
    return _from_dict(cls, d)


def _from_dict(cls, d: Mapping[str, Any]):
  """Rebuilds a (nested) config dataclass from `dataclasses.asdict` output, e.g. read from JSON."""
  if not isinstance(d, Mapping):
    raise ConfigError(f"{cls.__name__} expects a mapping, got {type(d).__name__}")
  fields = {f.name: f for f in dataclasses.fields(cls)}
  unknown = set(d) - set(fields)
  if unknown:
    raise ConfigError(f"unknown {cls.__name__} field(s): {', '.join(sorted(unknown))}")
  kwargs = {}
  for name, value in d.items():
    fdefault = fields[name].default
    if dataclasses.is_dataclass(fdefault):
      kwargs[name] = _from_dict(type(fdefault), value)
    elif isinstance(value, list):
      kwargs[name] = tuple(value)
    else:
      kwargs[name] = value
  return cls(**kwargs)


def reference_env_config(tactile: bool = False) -> EnvConfig:
  """The reference code's setting where it differs from our defaults (noise off, 125 key points)."""
  return EnvConfig(
      tactile=tactile,
      randomization=RandomizationConfig(obs_target_pos_noise=0.0, obs_target_vel_noise=0.0,
                                        action_noise=0.0),
      reward=RewardConfig(key_point_lattice=5),
  )


def dumps(cfg) -> str:
  return json.dumps(dataclasses.asdict(cfg), indent=2, sort_keys=True)


@dataclasses.dataclass(frozen=True)
class SACConfig:
  """Soft Actor-Critic hyperparameters (paper Table I unless said otherwise)."""

  actor_hidden: tuple[int, ...] = (256, 256)
  """Actor MLP hidden sizes (paper: s x 256 x 256 x a, ReLU, tanh output)."""
  critic_hidden: tuple[int, ...] = (256, 256)
  """Each twin critic's hidden sizes (paper: (s+a) x 256 x 256 x 1)."""
  critic_layer_norm: bool = False
  """LayerNorm after each critic hidden layer (not in the paper; FastTD3/FastSAC use it)."""
  actor_lr: float = 3e-4
  critic_lr: float = 3e-4
  alpha_lr: float = 3e-4
  """Temperature learning rate (SB3, the reference's library, uses the actor's 3e-4)."""
  init_alpha: float = 1.0
  """Initial entropy temperature (SB3's 'auto' starts at 1.0)."""
  target_entropy: float = -6.0
  """Entropy target of automatic tuning; -|A| = -6 is SB3's default, the reference's value."""
  gamma: float = 0.99
  tau: float = 0.005
  batch_size: int = 1024
  buffer_size: int = 1_000_000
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
      _check(getattr(self, name) > 0, f"{name} must be > 0, got {getattr(self, name)}")
    _check(0 <= self.gamma < 1, f"gamma must be in [0, 1), got {self.gamma}")
    _check(0 < self.tau <= 1, f"tau must be in (0, 1], got {self.tau}")
    _check(self.batch_size >= 1, f"batch_size must be >= 1, got {self.batch_size}")
    _check(self.buffer_size >= self.batch_size,
           f"buffer_size ({self.buffer_size}) must be >= batch_size ({self.batch_size})")
    _check(self.utd > 0, f"utd must be > 0, got {self.utd}")
    _check(self.learning_starts >= 0, "learning_starts must be >= 0")
    _check(self.max_grad_norm >= 0, "max_grad_norm must be >= 0")
    _check(all(h >= 1 for h in self.actor_hidden + self.critic_hidden), "hidden sizes must be >= 1")
    _check(self.replay_groups >= 1, f"replay_groups must be >= 1, got {self.replay_groups}")
    _check(self.batch_size % self.replay_groups == 0,
           f"batch_size ({self.batch_size}) must be a multiple of replay_groups ({self.replay_groups})")
    _check(self.buffer_size % self.replay_groups == 0,
           f"buffer_size ({self.buffer_size}) must be a multiple of replay_groups ({self.replay_groups})")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
  """The training run: budget, batching, evaluation, checkpoints."""

  num_envs: int = 512
  """Environments stepped in parallel (one transition each per iteration)."""
  total_steps: int = 20_000_000
  """Environment transitions to collect (paper: 40,000 episodes x 500 steps = 20M)."""
  seed: int = 0
  iters_per_chunk: int = 200
  """Iterations (collect + insert + updates) fused into one jitted lax.scan between logs."""
  eval_every: int = 500_000
  """Env steps between deterministic evaluations (0 = only at the end)."""
  eval_episodes: int = 256
  """Randomised episodes per evaluation (a separate key stream from training)."""
  checkpoint_every: int = 1_000_000
  """Env steps between checkpoints (also written at the end and on Ctrl-C)."""
  keep_checkpoints: int = 3
  checkpoint_buffer: bool = True
  """Include the replay buffer in checkpoints (needed for an exact resume)."""
  time_limit_s: float = 0.0
  """Wall-clock budget of the run, compile included; when reached the run ends as if its step
  budget were spent (final evaluation, export, checkpoint). 0 = no limit."""
  devices: int = 1
  """Devices the run is data-parallel over (envs and replay split across them, one set of
  parameters, gradients averaged by XLA's collectives; see mjx_capture/parallel.py). train.py
  uses every visible device unless --devices says otherwise."""

  def __post_init__(self):
    _check(self.num_envs >= 1, f"num_envs must be >= 1, got {self.num_envs}")
    _check(self.total_steps >= 1, f"total_steps must be >= 1, got {self.total_steps}")
    _check(self.iters_per_chunk >= 1, "iters_per_chunk must be >= 1")
    _check(self.eval_every >= 0, "eval_every must be >= 0")
    _check(self.eval_episodes >= 1, "eval_episodes must be >= 1")
    _check(self.checkpoint_every >= 0, "checkpoint_every must be >= 0")
    _check(self.keep_checkpoints >= 1, "keep_checkpoints must be >= 1")
    _check(self.time_limit_s >= 0, "time_limit_s must be >= 0")
    _check(self.devices >= 1, f"devices must be >= 1, got {self.devices}")
    _check(self.num_envs % self.devices == 0,
           f"num_envs ({self.num_envs}) must be a multiple of devices ({self.devices})")

  @property
  def steps_per_chunk(self) -> int:
    return self.num_envs * self.iters_per_chunk


@dataclasses.dataclass(frozen=True)
class RunConfig:
  """Everything a training run needs; saved as config.json in the run folder."""

  env: EnvConfig = EnvConfig()
  sac: SACConfig = SACConfig()
  train: TrainConfig = TrainConfig()

  def __post_init__(self):
    g, n, d = self.sac.replay_groups, self.train.num_envs, self.train.devices
    _check(g % d == 0, f"replay_groups ({g}) must be a multiple of devices ({d}): each device "
           "holds whole groups of the replay buffer")
    _check(n % g == 0, f"num_envs ({n}) must be a multiple of replay_groups ({g})")
    _check(self.sac.buffer_size // g >= n // g,
           f"buffer_size ({self.sac.buffer_size}) must hold at least one iteration ({n} transitions)")

  def to_dict(self) -> dict:
    return dataclasses.asdict(self)

  @classmethod
  def from_dict(cls, d: Mapping[str, Any]) -> "RunConfig":
    return _from_dict(cls, d)


# Named presets. Each documents where its numbers come from.
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    # Paper Table I, SB3 defaults for what the table omits.
    "paper": {"sac": {}, "train": {}},
    # Wall-clock on one GPU (FastSAC / FastTD3 recipe: large batch, LayerNorm critics, observation
    # normalisation, many parallel envs, a higher UTD per wall-second). Tuned in bench/RESULTS.md.
    # Few, very large updates per iteration: 8 updates of 8192 per 2048 transitions.
    "fast": {"sac": {"batch_size": 8192, "critic_layer_norm": True, "obs_norm": True,
                     "utd": 1 / 256, "learning_starts": 100_000, "buffer_size": 2_000_000},
             "train": {"num_envs": 2048, "total_steps": 50_000_000, "iters_per_chunk": 50,
                       "eval_every": 2_000_000, "eval_episodes": 1000,
                       "checkpoint_every": 10_000_000}},
    # One H100, wall-clock to a high success rate (bench/RESULTS.md, "Learning on the GPU"): the
    # `cpu` preset's recipe, which learned fastest per update on the CPU, at the paper's batch and
    # 8x the envs; UTD 1/16 keeps updates, not physics, the bottleneck (16 updates per env step).
    # Measured (session 3, H100, 3 seeds vmapped): 0.91-0.94 held-out success within 2-5 minutes.
    "gpu": {"sac": {"batch_size": 1024, "obs_norm": True, "critic_layer_norm": True,
                    "utd": 1 / 16, "learning_starts": 10_000},
            "train": {"num_envs": 256, "total_steps": 50_000_000, "iters_per_chunk": 50,
                      "eval_every": 500_000, "eval_episodes": 256, "checkpoint_every": 5_000_000}},
    # A run that fits about ten minutes of this project's 2-core CPU (README's first command).
    "cpu": {"sac": {"batch_size": 256, "buffer_size": 200_000, "obs_norm": True,
                    "critic_layer_norm": True, "utd": 1 / 16, "learning_starts": 5_000},
            "train": {"num_envs": 32, "total_steps": 600_000, "iters_per_chunk": 100,
                      "eval_every": 200_000, "eval_episodes": 256, "checkpoint_every": 200_000}},
}


def preset(name: str, **overrides: dict[str, Any]) -> RunConfig:
  """A RunConfig from a named preset, with per-section overrides ({'sac': {...}, ...})."""
  if name not in PRESETS:
    raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
  sections = {}
  for section, cls in (("env", EnvConfig), ("sac", SACConfig), ("train", TrainConfig)):
    values = dict(PRESETS[name].get(section, {}))
    values.update(overrides.get(section, {}))
    sections[section] = cls(**values)
  return RunConfig(**sections)
