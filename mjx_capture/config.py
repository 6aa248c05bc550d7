"""Typed, frozen, validated configuration of the soft-capture task.

Every number the environment uses lives here, one documented field each. Objects are frozen
(never mutated at run time) and validated on construction, so a bad value fails at once with a
message naming the field. Units: metres, seconds, radians, kilograms, newtons.

Defaults follow the paper (../shared/seed/paper.md) and the notes on its reference code; where we
deviate, the field's comment says why.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

from mjx_capture import agents
from mjx_capture.agents.config import AgentConfig
from mjx_capture.agents.sac.config import SACConfig
from mjx_capture.task import reward_terms
from mjx_capture.validation import ConfigError, check, check_choices, check_nonneg, check_range

__all__ = ["ConfigError", "EnvConfig", "PRESETS", "RandomizationConfig", "RewardConfig", "RunConfig",
           "SACConfig", "AgentConfig", "SCHEDULING_FIELDS", "TrainConfig", "UNTRACED_TRAIN_FIELDS", "preset"]

OBS_MODES = ("paper", "rot6d")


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
  obs_target_pos_bias: float = 0.0
  """Sensing regime (issue 16): a per-episode offset, uniform in [-b, b] per axis, m, added to the
  observed target position for the whole episode (a biased pose estimate). 0 = off."""
  obs_target_pos_drift: float = 0.0
  """Sensing regime: a slowly drifting error of the observed target position, m: per axis a
  Gauss-Markov (discrete Ornstein-Uhlenbeck) process of this stationary standard deviation,
  started from its stationary law at reset, correlated over obs_target_drift_steps control
  steps (a pose estimate that wanders, like a tracker's). 0 = off."""
  obs_target_drift_steps: int = 240
  """Correlation time of obs_target_pos_drift, in control steps (240 = 1 s at 240 Hz; an
  episode is 500): the error's autocorrelation at this lag is 1/e."""
  obs_target_rot_noise: float = 0.0
  """Sensing regime: the observed target orientation is turned by a rotation vector uniform in
  [-n, n] per axis, rad, drawn every step (0.035-0.087 = 2-5 deg). 0 = off (exact, the paper)."""
  obs_target_delay_steps: int = 0
  """Sensing regime: the target's observed state (pose, velocity, and the closest-point vector
  computed from them) is this many control steps old (12-48 = 50-200 ms at 240 Hz); the
  gripper's own state and touch are not delayed. 0 = off."""
  obs_target_hold_steps: int = 1
  """Sensing regime: sample-and-hold, the target's observed state is refreshed every this many
  control steps (24 = 10 Hz at 240 Hz) and held between. 1 = every step."""
  observe_target_velocity: bool = True
  """False: the target's linear and angular velocity entries (and the relative ones' target part)
  are observed as 0, the layout unchanged (a sensor without velocity). True = the paper."""
  target_side_range: tuple[float, float] = (0.0, 0.0)
  """Target regime (issue 16): each of the box's two long sides (its x and y, the panel's face)
  is drawn uniform in this range per episode, m (0.15-0.25); the physics, the key points and
  the capture point follow the drawn box, while the observation's closest-point vector keeps
  the nominal `EnvConfig.target_size` (the policy is not told the size). (0, 0) = off."""
  target_thickness_range: tuple[float, float] = (0.0, 0.0)
  """Target regime: the box's thickness (its z, across the finger opening) drawn uniform in this
  range per episode, m (0.02-0.08), as `target_side_range`. (0, 0) = off. The mass keeps its
  own draw (target_mass_range: an unknown density); the inertia follows the drawn box."""

  def __post_init__(self):
    check_choices(self)
    check(len(self.target_pos_center) == 3, "target_pos_center must have 3 values")
    check(len(self.target_pos_half_range) == 3, "target_pos_half_range must have 3 values")
    check(len(self.gripper_start_pos) == 3, "gripper_start_pos must have 3 values")
    check_nonneg("target_pos_half_range", tuple(self.target_pos_half_range))
    check_nonneg("target_lin_vel_max", self.target_lin_vel_max)
    check_nonneg("target_ang_vel_max", self.target_ang_vel_max)
    check_range("target_mass_range", self.target_mass_range)
    check(self.target_mass_range[0] > 0, f"target_mass_range must be > 0, got {self.target_mass_range}")
    check_range("target_yaw_range", self.target_yaw_range)
    check(0 <= self.gripper_max_angle <= math.pi,
           f"gripper_max_angle must be in [0, pi], got {self.gripper_max_angle}")
    check_nonneg("obs_target_pos_noise", self.obs_target_pos_noise)
    check_nonneg("obs_target_vel_noise", self.obs_target_vel_noise)
    check(0 <= self.action_noise < 1, f"action_noise must be in [0, 1), got {self.action_noise}")
    check_nonneg("obs_target_pos_bias", self.obs_target_pos_bias)
    check_nonneg("obs_target_rot_noise", self.obs_target_rot_noise)
    check_nonneg("obs_target_pos_drift", self.obs_target_pos_drift)
    check(isinstance(self.obs_target_drift_steps, int) and self.obs_target_drift_steps >= 1,
          f"obs_target_drift_steps must be an integer >= 1, got {self.obs_target_drift_steps!r}")
    check(isinstance(self.obs_target_delay_steps, int) and 0 <= self.obs_target_delay_steps <= 1000,
          f"obs_target_delay_steps must be an integer in [0, 1000], got {self.obs_target_delay_steps!r}")
    check(isinstance(self.obs_target_hold_steps, int) and self.obs_target_hold_steps >= 1,
          f"obs_target_hold_steps must be an integer >= 1, got {self.obs_target_hold_steps!r}")
    for name in ("target_side_range", "target_thickness_range"):
      lo_hi = tuple(getattr(self, name))
      if self.size_range_on(lo_hi):
        check_range(name, lo_hi)
        check(lo_hi[0] > 0, f"{name} must be (0, 0) (off) or positive sizes, got {lo_hi!r}")

  @staticmethod
  def size_range_on(lo_hi) -> bool:
    """Whether a target-size range (target_side_range, target_thickness_range) turns its regime
    on: (0, 0) is off. The one place that rule is written."""
    return tuple(lo_hi) != (0.0, 0.0)

  @property
  def randomizes_target_size(self) -> bool:
    """True when either target-size regime is on (static: the default path is untouched)."""
    return self.size_range_on(self.target_side_range) or self.size_range_on(self.target_thickness_range)


DISTANCE_FROM = ("capture_point", "palm")
"""RewardConfig.distance_from's values."""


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
  distance_from: str = dataclasses.field(default="capture_point", metadata={"choices": DISTANCE_FROM})
  """What the distance term measures. "capture_point": 1 - tanh(|target centre - capture point|)
  (the paper's "distance to the target", at the pose that encloses it). "palm": the reference
  code's 1 - tanh(|d - palm_distance_offset|), d the signed distance between the palm box and
  the target box (fingers excluded; negative when they overlap), part of its reference regime
  (docs/science.md). The success rule and the logged distance_m (to the capture point) stay."""
  palm_distance_offset: float = 0.04
  """The palm-target gap the "palm" distance term rewards most, m (the reference code's 0.04)."""
  term_scales: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
  """Weight of each reward term in the total, in the registry's order (distance, alignment,
  surrounding, contact; task/reward_terms.py). 1.0 each is the paper's plain sum."""

  def __post_init__(self):
    check_choices(self)
    check(isinstance(self.key_point_lattice, int) and self.key_point_lattice >= 1,
           f"key_point_lattice must be an integer >= 1 (the key point count is its cube), "
           f"got {self.key_point_lattice!r}")
    check_nonneg("capture_clearance", self.capture_clearance)
    check(len(self.capture_quat) == 4, "capture_quat must have 4 values (w, x, y, z)")
    norm = math.sqrt(sum(q * q for q in self.capture_quat))
    check(abs(norm - 1) < 1e-6, f"capture_quat must be a unit quaternion, got norm {norm}")
    # MJX reports no separation distance for box-box pairs (a separated palm reads 1.0), so a
    # positive "near contact" threshold would count close fingers but never the palm.
    check(math.isfinite(self.contact_penetration) and self.contact_penetration <= 0,
          f"contact_penetration must be finite and <= 0 (MJX gives no separation distance for "
          f"box-box pairs), got {self.contact_penetration}")
    check(len(self.term_scales) == len(reward_terms.TERMS),
          f"term_scales must have {len(reward_terms.TERMS)} values ({', '.join(reward_terms.NAMES)}), "
          f"got {self.term_scales!r}")
    check(all(math.isfinite(s) for s in self.term_scales), f"term_scales must be finite, got {self.term_scales!r}")
    lo, hi = reward_terms.bounds(self.term_scales)
    check(lo <= self.success_threshold <= hi,
          f"success_threshold must be in [{lo:g}, {hi:g}] (the total reward's range), got {self.success_threshold}")
    check(self.success_steps >= 1, f"success_steps must be >= 1, got {self.success_steps}")
    check_nonneg("palm_distance_offset", self.palm_distance_offset)


@dataclasses.dataclass(frozen=True)
class EnvConfig:
  """The soft-capture environment: scene, control, observation and episode."""

  tactile: bool = False
  """Append the summed normal contact force on the gripper to the observation (40-D)."""
  touch_trace_decay: float = 0.0
  """Touch regime (issue 16): the observed touch is a leaky peak-hold of the summed normal force,
  m_k = max(touch_k, decay * m_(k-1)), so a contact stays visible after it ends (0.98 per control
  step: half-life 34 steps, 0.14 s). 0 = the instantaneous force (the paper). Needs tactile."""
  touch_per_link: bool = False
  """Touch regime (issue 16): touch observed as the normal force on each of the 10 links (palm,
  then each finger's proximal, middle and distal link; scene.LINK_TOUCH_SENSORS) instead of
  their sum: 49 values instead of 40 in the 'paper' layout. Where the touch falls tells the
  policy which way it pushes the target. The reward and the gentleness metrics keep the summed
  force. Combines with touch_trace_decay (per link). Needs tactile."""
  obs_mode: str = dataclasses.field(default="paper", metadata={"choices": OBS_MODES})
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
  """Per-episode domain randomisation."""
  reward: RewardConfig = RewardConfig()
  """Reward terms and the success rule."""
  model_path: str = ""
  """MJCF scene; empty = the packaged models/capture_scene.xml."""

  def __post_init__(self):
    check_choices(self)
    check(isinstance(self.tactile, bool), f"tactile must be a bool, got {self.tactile!r}")
    check(0 <= self.touch_trace_decay < 1, f"touch_trace_decay must be in [0, 1), got {self.touch_trace_decay}")
    check(self.tactile or self.touch_trace_decay == 0,
          "touch_trace_decay needs tactile=true: a non-tactile agent observes no touch")
    check(self.tactile or not self.touch_per_link,
          "touch_per_link needs tactile=true: a non-tactile agent observes no touch")
    check(self.timestep > 0 and math.isfinite(self.timestep),
           f"timestep must be > 0, got {self.timestep}")
    check(isinstance(self.substeps, int) and self.substeps >= 1,
           f"substeps must be an integer >= 1, got {self.substeps!r}")
    check(isinstance(self.episode_length, int) and self.episode_length >= 1,
           f"episode_length must be an integer >= 1, got {self.episode_length!r}")
    check(self.max_translation > 0, f"max_translation must be > 0, got {self.max_translation}")
    check(self.max_rotation > 0, f"max_rotation must be > 0, got {self.max_rotation}")
    check(len(self.target_size) == 3 and all(s > 0 for s in self.target_size),
           f"target_size must be 3 positive extents, got {self.target_size!r}")
    check(self.condim in (1, 3), f"condim must be 1 or 3, got {self.condim}")
    check_nonneg("friction", self.friction)
    check(self.solver_iterations >= 1, "solver_iterations must be >= 1")
    check(self.solver_ls_iterations >= 1, "solver_ls_iterations must be >= 1")
    check(self.reward.success_steps <= self.episode_length,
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


def _check_fields(cls, names) -> None:
  """Refuses names that are not fields of the config dataclass `cls` (a typo in a flag, an
  override or a saved file), naming the ones it has."""
  fields = [f.name for f in dataclasses.fields(cls)]
  unknown = sorted(set(names) - set(fields))
  if unknown:
    raise ConfigError(f"{cls.__name__} has no field {', '.join(map(repr, unknown))}; "
                      f"its fields are {', '.join(fields)}")


def _from_dict(cls, d: Mapping[str, Any]):
  """Rebuilds a (nested) config dataclass from `dataclasses.asdict` output, e.g. read from JSON."""
  if not isinstance(d, Mapping):
    raise ConfigError(f"{cls.__name__} expects a mapping, got {type(d).__name__}")
  _check_fields(cls, d)
  fields = {f.name: f for f in dataclasses.fields(cls)}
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


# TrainConfig fields that only schedule a run (when it saves and stops, on how many devices, how
# its update loop is compiled): what a seed learns stays the same in distribution, though not bit
# for bit where the compiled program changes (devices, update_unroll). A resumed run may change
# them (training/loop.py), and programs of one science cell may differ in them
# (docs/science_table.py). tests/test_config.py checks that they name fields.
SCHEDULING_FIELDS = frozenset({"checkpoint_every", "keep_checkpoints", "time_limit_s", "devices", "update_unroll"})
# Train fields that no traced program reads (they steer the Python loop, or only the start
# state: `seed`), which the program store therefore leaves out of its keys, so that a resume with
# a larger budget, another seed or a portable checkpoint finds its programs
# (tests/test_program_store.py checks the lowered chunk does not change with them).
UNTRACED_TRAIN_FIELDS = frozenset({"seed", "total_steps", "eval_every", "eval_episodes", "heldout_episodes",
                                   "checkpoint_every", "keep_checkpoints", "checkpoint_buffer", "time_limit_s",
                                   "select_on"})
# The periodic evaluation's scores that TrainConfig.select_on may pick the exported policy by
# (keys of training/evaluation.py's summary).
SELECTION_METRICS = ("success_rate", "clean_success_rate")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
  """The training run: budget, batching, evaluation, checkpoints."""

  num_envs: int = 512
  """Environments stepped in parallel (one transition each per iteration)."""
  total_steps: int = 20_000_000
  """Environment transitions to collect (paper: 40,000 episodes x 500 steps = 20M). A run trains
  whole chunks (num_envs x iters_per_chunk transitions each), so it stops at the first chunk's end
  at or past this."""
  seed: int = 0
  """Random seed of training (evaluation draws its episodes from a disjoint key stream)."""
  iters_per_chunk: int = 200
  """Iterations (collect + insert + updates) fused into one jitted lax.scan between logs."""
  eval_every: int = 500_000
  """Env steps between deterministic evaluations (0 = only at the end)."""
  eval_episodes: int = 256
  """Randomised episodes per evaluation (a separate key stream from training)."""
  select_on: str = dataclasses.field(default="success_rate", metadata={"choices": SELECTION_METRICS})
  """The periodic evaluations' score that picks the exported policy_best/ (full ties: the later one):
  `success_rate`, the paper's success; or `clean_success_rate`, episodes that succeed with a
  peak touch force below training/evaluation.py's CLEAN_PEAK_TOUCH_N (issue 15's clean
  captures), so that a policy that captures as often but pushes the target harder is not the
  one shipped. Equal scores go to the higher success rate. What is learned is the same."""
  checkpoint_every: int = 1_000_000
  """Env steps between checkpoints (also written at the end and on Ctrl-C)."""
  keep_checkpoints: int = 3
  """Checkpoints kept on disk (the oldest are deleted)."""
  checkpoint_buffer: bool = True
  """Include the replay buffer and the envs' state in checkpoints (needed for an exact resume).
  Without them a checkpoint holds the agent, the observation statistics and the counters: about
  3.3 MiB per seed for the paper preset (the replay alone is 360 MB per 1M transitions of the
  40-D observation), small enough to move between machines. A resume then restarts the envs
  with new episodes (Trainer.restart_envs) and refills the replay with the restored policy before
  it learns again (Trainer.refill; not counted in env steps, and it says so)."""
  time_limit_s: float = 0.0
  """Wall-clock budget of the run, compile included; when reached the run ends as if its step
  budget were spent (final evaluation, export, checkpoint). 0 = no limit."""
  seeds: int = 1
  """Independent seeds trained side by side in one program (a leading seed axis, vmapped, as
  purejaxrl does). Seed i of a multi-seed run starts from fold_in(PRNGKey(seed), i); one seed
  starts from PRNGKey(seed)."""
  heldout_episodes: int = 0
  """At the end, score every seed's best and last policy on this many episodes drawn with a key
  that neither training nor the periodic (selecting) evaluations use, into final.json; 0 = off."""
  blind_touch_seeds: int = 0
  """The last this-many seeds of the program see their touch input as 0, in training, in every
  evaluation and in their exported policies (issue 16's blind arm: the tactile agent's network
  without the one input, in the same program as the tactile arm). Needs a tactile env."""
  update_unroll: int = 1
  """Gradient updates of one iteration unrolled in the compiled loop over them (lax.scan's
  `unroll`): fewer loop trips, each a device-side branch, for a longer compile; same numbers."""
  devices: int = 1
  """Devices the run is data-parallel over (envs and replay split across them, one set of
  parameters, gradients averaged by XLA's collectives; see mjx_capture/training/mesh.py). train.py
  uses every visible device unless --devices says otherwise."""

  def is_blind(self, seed: int) -> bool:
    """Whether seed `seed` of the program is of the blind arm (the last blind_touch_seeds)."""
    return self.blind_touch_seeds > 0 and seed >= self.seeds - self.blind_touch_seeds

  def __post_init__(self):
    check_choices(self)
    check(self.num_envs >= 1, f"num_envs must be >= 1, got {self.num_envs}")
    check(self.total_steps >= 1, f"total_steps must be >= 1, got {self.total_steps}")
    check(self.iters_per_chunk >= 1, "iters_per_chunk must be >= 1")
    check(self.eval_every >= 0, "eval_every must be >= 0")
    check(self.eval_episodes >= 1, "eval_episodes must be >= 1")
    check(self.checkpoint_every >= 0, "checkpoint_every must be >= 0")
    check(self.keep_checkpoints >= 1, "keep_checkpoints must be >= 1")
    check(self.time_limit_s >= 0, "time_limit_s must be >= 0")
    check(self.devices >= 1, f"devices must be >= 1, got {self.devices}")
    check(self.update_unroll >= 1, f"update_unroll must be >= 1, got {self.update_unroll}")
    check(0 <= self.blind_touch_seeds <= self.seeds,
          f"blind_touch_seeds must be in [0, seeds={self.seeds}], got {self.blind_touch_seeds}")
    check(self.seeds >= 1, f"seeds must be >= 1, got {self.seeds}")
    check(self.heldout_episodes >= 0, "heldout_episodes must be >= 0")
    check(self.seeds == 1 or self.devices == 1,
          f"seeds ({self.seeds}) > 1 runs on one device; got devices={self.devices}")
    check(self.num_envs % self.devices == 0,
           f"num_envs ({self.num_envs}) must be a multiple of devices ({self.devices})")

  @property
  def steps_per_chunk(self) -> int:
    return self.num_envs * self.iters_per_chunk


@dataclasses.dataclass(frozen=True)
class RunConfig:
  """Everything a training run needs; saved as config.json in the run folder."""

  env: EnvConfig = EnvConfig()
  """The task."""
  agent: AgentConfig = SACConfig()
  """The learner: the config of a registered agent (agents/__init__.py), which it names."""
  train: TrainConfig = TrainConfig()
  """The run."""

  def __post_init__(self):
    check_choices(self)
    check(isinstance(self.agent, AgentConfig),
          f"agent must be an agent's config (AgentConfig), got {type(self.agent).__name__}")
    g, n, d = self.agent.replay_groups, self.train.num_envs, self.train.devices
    check(g % d == 0, f"replay_groups ({g}) must be a multiple of devices ({d}): each device "
           "holds whole groups of the replay buffer")
    check(n % g == 0, f"num_envs ({n}) must be a multiple of replay_groups ({g})")
    check(self.agent.buffer_size // g >= n // g,
           f"buffer_size ({self.agent.buffer_size}) must hold at least one iteration ({n} transitions)")
    ring = self.agent.buffer_size - self.agent.replay_pinned
    check(self.agent.replay_pinned == 0 or ring // g >= n // g,
          f"buffer_size - replay_pinned ({ring}) must hold at least one iteration ({n} transitions)")
    check(self.train.blind_touch_seeds == 0 or self.env.tactile,
          "blind_touch_seeds needs a tactile env (--tactile=true): a blind arm hides the touch input")
    k = self.agent.n_step
    check(k == 1 or self.agent.learning_starts >= k * n,
          f"n_step ({k}) needs learning_starts >= n_step x num_envs ({k * n}): a window must be filled")
    check(k == 1 or self.agent.buffer_size // g > k * (n // g),
          f"buffer_size ({self.agent.buffer_size}) must hold more than n_step ({k}) iterations")
    check(k == 1 or self.agent.replay_pinned == 0 or ring // g > k * (n // g),
          f"buffer_size - replay_pinned ({ring}) must hold more than n_step ({k}) iterations")

  def notes(self) -> tuple[str, ...]:
    """One-line notes a run prints at its start: settings that are valid but known to go badly.
    The raw touch force (in N, thousands in contact) into networks whose other inputs are O(1):
    on one H100 the `paper` preset's tactile critic exploded five times in 20M steps without
    observation normalisation and never with it (docs/results.md, sessions 45-46); three more seeds
    without it all diverged at 0.3M steps and none had learned by 4.9M (session 48)."""
    touch_seen = self.env.tactile and self.train.blind_touch_seeds < self.train.seeds
    if touch_seen and not self.agent.obs_norm:
      return ("note: the touch force reaches the networks raw, in N (--obs_norm=false); so fed, the "
              "paper preset's tactile critic diverged in 4 of 4 seeds (3 of them never learned in 4.9M "
              "steps), and not once in one seed with --obs_norm=true (docs/results.md)",)
    return ()

  def to_dict(self) -> dict:
    """JSON-able; the agent section carries its agent's `name` first."""
    d = dataclasses.asdict(self)
    d["agent"] = {"name": self.agent.name, **d["agent"]}
    return d

  @classmethod
  def from_saved(cls, d: Mapping[str, Any]) -> "RunConfig":
    """A run folder's config.json: the RunConfig itself (training/loop.py), or, in the first seed
    studies (results/gpu/), {"run": RunConfig, "command": ..., "device": ...}."""
    return cls.from_dict(d.get("run", d) if isinstance(d, Mapping) else d)

  @classmethod
  def from_dict(cls, d: Mapping[str, Any]) -> "RunConfig":
    if not isinstance(d, Mapping):
      raise ConfigError(f"RunConfig expects a mapping, got {type(d).__name__}")
    d = dict(d)
    if "sac" in d:  # config.json files written before agents were named hold SAC as `sac`
      if "agent" in d:
        raise ConfigError("config has both an `agent` and a legacy `sac` section")
      d["agent"] = {"name": "sac", **d.pop("sac")}
    unknown = set(d) - {"env", "agent", "train"}
    if unknown:
      raise ConfigError(f"unknown RunConfig field(s): {', '.join(sorted(unknown))}")
    agent = dict(d.get("agent", {}))
    agent_cls = agents.config_class(agent.pop("name", agents.DEFAULT))
    return cls(env=_from_dict(EnvConfig, d.get("env", {})), agent=_from_dict(agent_cls, agent),
               train=_from_dict(TrainConfig, d.get("train", {})))


# One H100, wall-clock to a high success rate (bench/RESULTS.md, "Learning on the GPU"): the
# `cpu` preset's recipe, which learned fastest per update on the CPU, at the paper's batch and
# 8x the envs; UTD 1/16 keeps updates, not physics, the bottleneck (16 updates per env step).
_GPU: dict[str, dict[str, Any]] = {
    "agent": {"name": "sac", "batch_size": 1024, "obs_norm": True, "critic_layer_norm": True,
              "utd": 1 / 16, "learning_starts": 10_000},
    "train": {"num_envs": 256, "total_steps": 50_000_000, "iters_per_chunk": 50,
              "eval_every": 500_000, "eval_episodes": 256, "checkpoint_every": 5_000_000}}
# `gpu` looking further ahead (the `gpu_horizon` preset, documented there); `gpu_demo` builds on it.
_GPU_HORIZON_AGENT: dict[str, Any] = {**_GPU["agent"], "gamma": 0.995, "n_step": 3, "network_precision": "default"}

# Named presets. Each documents where its numbers come from.
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    # Paper Table I, SB3 defaults for what the table omits. Its observation is the paper's, raw
    # (the paper's code normalises nothing), so the tactile arm feeds its networks the summed force
    # in N, thousands in contact: on one H100 at 20M steps (docs/results.md, sessions 45-46) the
    # tactile critic's loss exploded five times to 7e4-3e7 and the last policy captured nothing;
    # with `--obs_norm=true` the same run's loss stayed at most 7.21 (last policy 0.87, best 0.966).
    "paper": {"agent": {"name": "sac"}, "train": {}},
    # Wall-clock on one GPU (FastSAC / FastTD3 recipe: large batch, LayerNorm critics, observation
    # normalisation, many parallel envs, a higher UTD per wall-second). Tuned in bench/RESULTS.md.
    # Few, very large updates per iteration: 8 updates of 8192 per 2048 transitions.
    "fast": {"agent": {"name": "sac", "batch_size": 8192, "critic_layer_norm": True, "obs_norm": True,
                     "utd": 1 / 256, "learning_starts": 100_000, "buffer_size": 2_000_000},
             "train": {"num_envs": 2048, "total_steps": 50_000_000, "iters_per_chunk": 50,
                       "eval_every": 2_000_000, "eval_episodes": 1000,
                       "checkpoint_every": 10_000_000}},
    "gpu": _GPU,
    # The `gpu` preset looking further ahead, with TF32 networks (issue 15; bench/RESULTS.md,
    # "Past the plateau"): gamma 0.995 (a ~200-step horizon, the success rule's hold) and 3-step
    # returns carry a lost hold's cost back; on one H100, 6 seeds of 400 s reach 0.950-0.978 on
    # 2000 held-out episodes against the `gpu` preset's 0.89-0.95. TF32 only in the networks
    # (the physics keeps the process's precision): 3 seeds at 90k env steps/s on an H100,
    # learning as the fp32 networks did at the same steps.
    "gpu_horizon": {"agent": _GPU_HORIZON_AGENT, "train": _GPU["train"]},
    # `gpu_horizon` keeping demonstrations (issue 15, session 28; docs/results.md "The whole-run
    # replay and the scripted warm-up on the GPU"): what the `cpu` preset learned in sessions 13-14.
    # The scripted controller (noise 0.5) acts for the first 256k transitions (two episodes per
    # env), and a replay of 10M per seed holds the whole run (10M steps; `gpu` trains 50M), so
    # nothing it learned from is overwritten. On one H100, 6 seeds of 330 s (6.1M steps): 0.958-0.988 on 2000
    # held-out episodes (tactile mean 0.9795) and a periodic 0.95 at 70-165 s, against 0.950-0.978
    # and 263-309 s for `gpu_horizon`. On one H200 (session 29), 6 seeds of 480 s (9.4M steps):
    # best-selected policies 0.988 / 0.982 / 0.993 tactile (mean 0.988), 0.985 / 0.986 / 0.970
    # blind (0.980), issue 15's success targets; the two of its policies tried score 0.99 on targets
    # spinning up to 5 deg/s, where `gpu_horizon`'s fell to 0.23-0.37. But clean captures 0.91-0.96 (contact in
    # 4-10% of episodes) against 0.95-0.97. 10M transitions per seed need about 4 GB of device memory each.
    "gpu_demo": {"agent": {**_GPU_HORIZON_AGENT, "buffer_size": 10_000_000, "warmup": "scripted",
                           "warmup_noise": 0.5, "learning_starts": 256_000},
                 "train": {**_GPU["train"], "total_steps": 10_000_000}},
    # `gpu_horizon` without its gamma (0.99 again: 3-step returns and TF32 networks only; issue 15,
    # session 9, bench/RESULTS.md "Which part breaks spin"): on one H200, 3 seeds reach a periodic
    # 0.95 at 161-179 s (2.0-2.6M steps) and 0.945-0.962 held-out in 235 s, and its policies keep
    # 0.86-0.90 on targets spinning up to 5 deg/s, where every `gpu_horizon` policy falls to
    # 0.23-0.37 (gamma 0.995 with 3-step returns; either alone keeps spin).
    "gpu_nstep": {"agent": {**_GPU["agent"], "n_step": 3, "network_precision": "default"},
                  "train": _GPU["train"]},
    # A run that fits about ten minutes of this project's 2-core CPU (README's first command).
    # 3-step returns (issue 15, session 9): 0.813 and 0.819 on 1000 episodes (seeds 0 and 1,
    # bench/RESULTS.md "Learning on the CPU") against 0.763 with 1-step returns, at no cost in time.
    # The actor's EMA for evaluation and export (session 11): higher in each of 4 paired seeds
    # (0.823 / 0.837 / 0.786 / 0.825 against 0.813 / 0.819 / 0.764 / 0.763; mean +0.028, paired
    # 95% CI -0.009 to +0.065), at no cost in time: exploration still uses the current actor.
    # Demonstrations in the warm-up (session 13): the privileged scripted controller, with noise
    # 0.5, acts for the first 32k transitions (two episodes per env), which lifts 1000-episode
    # success at 400k steps from 0.206 (the same warm-up with random actions) to 0.93-0.95
    # (bench/RESULTS.md, "Session 13: demonstrations").
    # A replay that holds the whole run (session 14): with 200k the ring overwrites the
    # demonstrations at 232k steps and success slips after 400k (0.90-0.91 at 600k); with the
    # buffer as long as the run it keeps rising, 0.94 at 400k to 0.98-0.99 at 500-600k steps on
    # seed 0 (bench/RESULTS.md, "Session 14"). 500k steps keep README's first command inside ten
    # minutes on 2 cores.
    "cpu": {"agent": {"name": "sac", "batch_size": 256, "buffer_size": 500_000, "obs_norm": True,
                    "critic_layer_norm": True, "utd": 1 / 16, "learning_starts": 32_000, "n_step": 3,
                    "actor_ema": 0.999, "warmup": "scripted", "warmup_noise": 0.5},
            "train": {"num_envs": 32, "total_steps": 500_000, "iters_per_chunk": 100,
                      "eval_every": 200_000, "eval_episodes": 256, "checkpoint_every": 200_000}},
}


def _with(base, values: Mapping[str, Any]):
  """`base` (a config dataclass) with `values` replaced; a nested section may be a mapping."""
  _check_fields(type(base), values)
  changes = {}
  for k, v in values.items():
    current = getattr(base, k)
    changes[k] = _with(current, v) if dataclasses.is_dataclass(current) and isinstance(v, Mapping) else v
  return dataclasses.replace(base, **changes)


def preset(name: str, **overrides: dict[str, Any]) -> RunConfig:
  """A RunConfig from a named preset, with per-section overrides ({'agent': {...}, ...}; the env
  section may nest {'randomization': {...}, 'reward': {...}}; the agent section's `name` picks
  another registered agent, which keeps the preset's AgentConfig fields and its own defaults for
  the rest)."""
  if name not in PRESETS:
    raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
  unknown = set(overrides) - {"env", "agent", "train"}
  if unknown:
    raise ConfigError(f"unknown config section(s): {', '.join(sorted(unknown))}; "
                      "sections are env, agent, train")
  sections = {}
  for section, cls in (("env", EnvConfig), ("agent", None), ("train", TrainConfig)):
    values = dict(PRESETS[name].get(section, {}))
    if section == "agent":
      chosen = overrides.get("agent", {}).get("name", values.get("name", agents.DEFAULT))
      if chosen != values.get("name", agents.DEFAULT):  # keep the preset's replay and schedule only
        shared = {f.name for f in dataclasses.fields(AgentConfig)}
        values = {k: v for k, v in values.items() if k in shared}
      values.pop("name", None)
      cls = agents.config_class(chosen)
    values.update({k: v for k, v in overrides.get(section, {}).items() if k != "name"})
    sections[section] = _with(cls(), values)
  return RunConfig(**sections)
