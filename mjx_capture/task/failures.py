"""Why episodes fail: one primary cause per failed episode of a recorded evaluation.

Input: the per-step trajectory that `training.evaluation.run_episodes(record=True)` returns
(time-major arrays (T, N): the reward terms, `total`, `distance_m`, `angle_rad`, `success`,
`qpos` and `mocap_pos`) and the episodes' start states (`start_states`: the same `env.reset` draws as
run_episodes, from the same key). `classify` gives every episode a cause, `summarize` counts the
causes and relates each to the start state, `format_table` prints that. Everything but
`start_states` is host-side NumPy, so any recording (any policy, any config) goes through it.

A step is *good* when its total reward exceeds `success_threshold` (the streak rule of
rewards.streak_update); success is a run of `success_steps` good steps. With the default scales a
good step needs all of: a key point inside the finger hull (surrounding = 1), no contact
(contact = 0), and distance + alignment terms above threshold - 1, i.e.
tanh(distance) + tanh(angle) < 1.

The rules, applied in this order to each failed episode (the first that matches is its cause):

1. `never_reached`: the target's centre never came within `reach_distance_m` of the capture
   point, the largest distance at which any key point can be inside the finger hull.
2. If some streak started early enough to reach `success_steps` before the episode ends (start
   step <= T - success_steps + 1: a *viable* streak), the last such streak is the episode's last
   chance (any later streak starts too late), and the reason it broke is the cause. At the first
   bad step after it:
   - contact, and the contact changed the target's velocity by more than `push_dv`:
     `pushed_away`;
   - contact, smaller change: `streak_broken_by_contact`;
   - no contact, no key point inside the hull: `surrounding_lost` (a "streak broken by
     drift": the key points left the hull without a touch);
   - still enclosed and contact-free, but distance + alignment fell below the threshold:
     `alignment_lost`.
3. No viable streak. A contact that changed the target's velocity by more than `push_dv`
   before the first good step (anywhere, if there is none): `pushed_away`.
4. Good steps, but the first one came after step T - success_steps + 1: `late_streak` (the hold
   began too late to last `success_steps`, even unbroken).
5. No good step at all:
   - no step within `reach_distance_m` whose distance and alignment terms could make a good step
     (`pose_ok`): `reached_never_aligned`;
   - no step both enclosed and `pose_ok`: `never_enclosed`;
   - otherwise every step that was enclosed and `pose_ok` was in contact:
     `streak_broken_by_contact` (contact kept the streak from starting).

The target's velocity is not recorded; in zero gravity it is constant between contacts, so the
finite difference of the recorded target position is exact to float32 rounding (about 3e-5 m/s
per step at 240 Hz). Contact flagged at step t acted during step t (MJX detects contacts at the
start of the step and integrates their force in it), so a contact run over steps [s, e) changes
the velocity between step s - 1 (before) and step e (the first free step after).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from mjx_capture.task import reward_terms


class Cause(NamedTuple):
  name: str
  meaning: str


# Table order: from the approach to the hold.
CAUSES: tuple[Cause, ...] = (
    Cause("never_reached", "the target's centre never came within reach of the capture point"),
    Cause("reached_never_aligned", "reached, but never a pose (distance + alignment) good enough to count"),
    Cause("never_enclosed", "reached and aligned, but never enclosed in a good pose"),
    Cause("pushed_away", "a contact changed the target's velocity by more than push_dv"),
    Cause("late_streak", "the first good step came too late for a streak of success_steps"),
    Cause("streak_broken_by_contact", "the last viable streak ended in a contact that hardly moved the target"),
    Cause("surrounding_lost", "the last viable streak ended with the enclosure lost, without contact (drift)"),
    Cause("alignment_lost", "the last viable streak ended enclosed and contact-free, the pose too poor"),
)
CAUSE_NAMES: tuple[str, ...] = tuple(c.name for c in CAUSES)
SUCCESS = "success"

# A contact counts as a push when it changes the target's velocity by more than this, m/s: the
# default start drift bound per axis (RandomizationConfig.target_lin_vel_max). A push that large
# leaves the target moving as fast as the fastest start draws, relative to where the gripper was
# holding it. Fixed, not read from the evaluated config, so that runs with other start speeds
# (eval.py --target_speed_scale) are classified alike. On the shipped policies (seed 0), contacts
# below 0.03 m/s are followed by a good step again within 10 steps in 94% of cases, those above
# 0.2 m/s in 12%.
PUSH_DV = 0.083
# Diagnostic, not a cause: a failed episode is a *near miss* when merging runs of good steps that
# are separated by at most this many bad steps gives a span of success_steps. One control step
# (1/240 s) is shorter than any correction the policy can make; it measures how much of the
# failure is the streak rule's all-or-nothing count rather than a lost hold.
NEAR_MISS_GAP = 1
# The start quantities a summary relates the causes to (start_states' keys; the box's sizes only
# under a size regime).
START_KEYS = ("start_distance_m", "start_angle_rad", "target_speed", "target_recede_speed", "target_mass",
              "target_side_m", "target_thickness_m")
START_UNITS = {"start_distance_m": "m", "start_angle_rad": "rad", "target_speed": "m/s",
               "target_recede_speed": "m/s", "target_mass": "kg", "target_side_m": "m", "target_thickness_m": "m"}
# How an episode held the target, medians over its good steps (classify's output): a hold far from
# the capture pose sits near the hull's edge, where a small motion loses the enclosure.
HOLD_KEYS = ("hold_distance_m", "hold_angle_rad", "hold_rel_speed")
# Fine enough to show a trend, coarse enough that each bin of 2000 episodes holds ~33 failures.
START_BINS = 3


@dataclasses.dataclass(frozen=True)
class Rules:
  """The thresholds of the classification (module docstring); `for_env` derives them."""

  episode_length: int
  success_steps: int
  success_threshold: float
  term_scales: tuple[float, ...]
  control_dt: float
  reach_distance_m: float
  push_dv: float = PUSH_DV
  target_qpos: int = 0  # first of the target's 7 qpos entries

  @classmethod
  def for_env(cls, env, push_dv: float = PUSH_DV) -> "Rules":
    """From a CaptureEnv: its success rule, control step and scene geometry."""
    cfg, sc = env.cfg, env.scene
    reach = reach_distance(sc.hull_vertices, sc.capture_pos, sc.key_points)
    if cfg.randomization.randomizes_target_size:
      import jax.numpy as jnp  # the env is built, so JAX is; this module stays NumPy otherwise

      from mjx_capture.task import randomize
      # A bound for every box the ranges draw: the largest box's key points, and the capture
      # point at both ends of its range (the farthest hull vertex is convex in it).
      small, large = randomize.half_size_bounds(cfg.randomization, sc.target_half_size)
      points = np.asarray(env.reward_geometry_for(jnp.asarray(large, jnp.float32)).key_points)
      reach = max(reach_distance(sc.hull_vertices, np.asarray(env.reward_geometry_for(
          jnp.asarray(h, jnp.float32)).capture_pos), points) for h in (small, large))
    return cls(episode_length=cfg.episode_length, success_steps=cfg.reward.success_steps,
               success_threshold=cfg.reward.success_threshold, term_scales=tuple(cfg.reward.term_scales),
               control_dt=cfg.control_dt,
               reach_distance_m=reach,
               push_dv=push_dv, target_qpos=int(sc.ids.target_qpos))

  @property
  def latest_viable_start(self) -> int:
    """The last 1-based step at which a streak can still reach success_steps."""
    return self.episode_length - self.success_steps + 1


def reach_distance(hull_vertices: np.ndarray, capture_pos: np.ndarray, key_points: np.ndarray) -> float:
  """The largest target-centre-to-capture-point distance at which a key point can be inside the
  finger hull (gripper frame; key points in the target frame): a point inside a convex hull is no
  farther from the capture point than the farthest vertex, and a key point is no farther from
  the target's centre than the farthest key point. 0.292 m for the default scene."""
  v = np.asarray(hull_vertices, np.float64) - np.asarray(capture_pos, np.float64)
  return float(np.linalg.norm(v, axis=1).max() + np.linalg.norm(np.asarray(key_points, np.float64), axis=1).max())


def pose_ok(distance: np.ndarray, alignment: np.ndarray, rules: Rules) -> np.ndarray:
  """Steps whose distance and alignment terms would make the step good if the other terms took
  their best values (enclosed, no contact): the reward's own notion of "aligned enough"."""
  scales = dict(zip(reward_terms.NAMES, rules.term_scales))
  best_rest = sum(max(scales[t.name] * t.low, scales[t.name] * t.high) for t in reward_terms.TERMS
                  if t.name not in ("distance", "alignment"))
  pose = scales["distance"] * np.asarray(distance, np.float64) + scales["alignment"] * np.asarray(alignment, np.float64)
  return pose + best_rest > rules.success_threshold


def _runs(flags: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
  """(starts, ends) 0-based, ends exclusive, of the runs of True in a 1-D bool array."""
  f = np.concatenate([[False], np.asarray(flags, bool), [False]])
  d = np.diff(f.astype(np.int8))
  return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def _near_miss_span(good: np.ndarray, gap: int) -> int:
  """The longest span from a good step to a good step with no more than `gap` bad steps in a row."""
  starts, ends = _runs(good)
  best, span_start = 0, None
  for i, (s, e) in enumerate(zip(starts, ends)):
    if span_start is None or s - ends[i - 1] > gap:
      span_start = s
    best = max(best, e - span_start)
  return int(best)


def velocity(pos: np.ndarray, start_pos: np.ndarray, dt: float) -> np.ndarray:
  """(T, N, 3) velocity during each step from the positions after each step (T, N, 3) and at the
  start (N, 3) (module docstring)."""
  pos = np.concatenate([np.asarray(start_pos, np.float64)[None], np.asarray(pos, np.float64)], axis=0)
  return np.diff(pos, axis=0) / dt


def _contact_pushes(contact: np.ndarray, vel: np.ndarray) -> list[tuple[int, float]]:
  """(start index, |velocity change|) of every contact run of one episode."""
  out = []
  t_len = len(contact)
  for s, e in zip(*_runs(contact)):
    before = vel[max(s - 1, 0)]  # contact at the first step cannot happen: the target starts clear
    after = vel[e] if e < t_len else vel[t_len - 1]  # a run to the end: the change so far
    out.append((int(s), float(np.linalg.norm(after - before))))
  return out


def classify(traj: dict, start: dict, rules: Rules) -> dict:
  """Per-episode causes and the quantities the rules looked at.

  traj: run_episodes' recording, (T, N) arrays (qpos (T, N, nq), mocap_pos (T, N, 3)); start:
  start_states' output (only `target_pos` and `gripper_pos`, (N, 3), are needed). Returns (N,)
  arrays: `cause` ("success" or a CAUSE_NAMES entry), `longest_streak`, `first_good_step` and
  `break_step` (1-based step of the bad step that ended the last viable streak; 0 = none),
  `max_push_dv` (largest velocity change of any contact, m/s), `breaks_by_contact` and
  `breaks_by_enclosure` (streak ends of each kind), `near_miss`, `min_distance_m`; the hold's
  pose, medians over the good steps: `hold_distance_m`, `hold_angle_rad`; and the gripper's speed
  relative to the target, m/s: `hold_rel_speed` (median over the good steps) and
  `break_rel_speed` (at the break step). NaN where an episode has no good step or no break."""
  total = np.asarray(traj["total"], np.float64)
  t_len, n = total.shape
  if t_len != rules.episode_length:
    raise ValueError(f"the recording has {t_len} steps per episode, the rules expect {rules.episode_length}")
  good = total > rules.success_threshold
  contact = np.asarray(traj["contact"]) < -0.5  # the unscaled term: -1 on contact
  enclosed = np.asarray(traj["surrounding"]) > 0.5
  distance_m = np.asarray(traj["distance_m"], np.float64)
  angle_rad = np.asarray(traj["angle_rad"], np.float64)
  posed = pose_ok(traj["distance"], traj["alignment"], rules)
  near = distance_m < rules.reach_distance_m
  i = rules.target_qpos
  vel = velocity(np.asarray(traj["qpos"])[:, :, i:i + 3], start["target_pos"], rules.control_dt)
  # Relative, not the target's own speed: a hold ends when the pair moves apart, and the gripper
  # (up to 1.44 m/s) moves far faster than the drifting target (<= 0.14 m/s at the start).
  rel_speed = np.linalg.norm(vel - velocity(traj["mocap_pos"], start["gripper_pos"], rules.control_dt), axis=-1)
  latest = rules.latest_viable_start - 1  # 0-based

  out = {"cause": np.empty(n, object), "longest_streak": np.zeros(n, np.int64),
         "first_good_step": np.zeros(n, np.int64), "break_step": np.zeros(n, np.int64),
         "max_push_dv": np.zeros(n), "breaks_by_contact": np.zeros(n, np.int64),
         "breaks_by_enclosure": np.zeros(n, np.int64), "near_miss": np.zeros(n, bool),
         "min_distance_m": distance_m.min(axis=0), **{k: np.full(n, np.nan) for k in HOLD_KEYS},
         "break_rel_speed": np.full(n, np.nan)}
  for e in range(n):
    g, c = good[:, e], contact[:, e]
    starts, ends = _runs(g)
    lengths = ends - starts
    longest = int(lengths.max()) if len(lengths) else 0
    out["longest_streak"][e] = longest
    out["first_good_step"][e] = starts[0] + 1 if len(starts) else 0
    if len(starts):
      for k, x in zip(HOLD_KEYS, (distance_m, angle_rad, rel_speed)):
        out[k][e] = np.median(x[g, e])
    breaks = ends[ends < t_len]
    out["breaks_by_contact"][e] = int(c[breaks].sum())
    out["breaks_by_enclosure"][e] = int((~c[breaks] & ~enclosed[breaks, e]).sum())
    pushes = _contact_pushes(c, vel[:, e])
    out["max_push_dv"][e] = max((dv for _, dv in pushes), default=0.0)
    if longest >= rules.success_steps:
      out["cause"][e] = SUCCESS
      continue
    out["near_miss"][e] = _near_miss_span(g, NEAR_MISS_GAP) >= rules.success_steps
    out["cause"][e], b = _cause(starts, ends, latest, c, enclosed[:, e], posed[:, e], near[:, e], pushes, rules)
    if b >= 0:
      out["break_step"][e] = b + 1
      out["break_rel_speed"][e] = rel_speed[b, e]
  if "success" in traj:  # the env's own streak bookkeeping must agree with the rules used here
    recorded = np.asarray(traj["success"])[-1] > 0.5
    mismatch = np.flatnonzero(recorded != (out["cause"] == SUCCESS))
    if len(mismatch):
      raise ValueError(f"{len(mismatch)} episode(s) (first: {mismatch[0]}) disagree with the recorded success "
                       "flag: the rules do not match the env that recorded them")
  return out


def _cause(starts, ends, latest, contact, enclosed, posed, near, pushes, rules) -> tuple[str, int]:
  """The decision list of the module docstring for one failed episode: (cause, 0-based index of
  the step that broke the last viable streak, -1 if none)."""
  if not near.any():
    return "never_reached", -1
  viable = np.flatnonzero(starts <= latest)
  if len(viable):
    b = int(ends[viable[-1]])  # a viable streak of a failed episode always breaks before the end
    if contact[b]:
      dv = next(dv for s, dv in pushes if s == b)  # b - 1 was good, so contact-free: a run starts at b
      return ("pushed_away" if dv > rules.push_dv else "streak_broken_by_contact"), b
    return ("surrounding_lost" if not enclosed[b] else "alignment_lost"), b
  first_good = int(starts[0]) if len(starts) else len(contact)
  if any(s < first_good and dv > rules.push_dv for s, dv in pushes):
    return "pushed_away", -1
  if len(starts):
    return "late_streak", -1
  if not (near & posed).any():
    return "reached_never_aligned", -1
  if not (enclosed & posed).any():
    return "never_enclosed", -1
  return "streak_broken_by_contact", -1


def start_states(env, key, num_episodes: int) -> dict:
  """The start state of each episode that run_episodes(env, act, key, num_episodes) plays: the
  same key split and vmapped reset (the only JAX here). (N,) arrays: start_distance_m and
  start_angle_rad (capture point to target centre, gripper to capture orientation),
  target_speed, target_recede_speed (target velocity along the gripper-to-target direction:
  > 0 = moving away from the gripper), target_mass; and target_pos, target_linvel, gripper_pos
  (N, 3)."""
  import jax

  s = jax.device_get(jax.jit(lambda k: jax.vmap(env.reset)(jax.random.split(k, num_episodes)))(key))
  ids = env.scene.ids
  pos = np.asarray(s.pipeline_state.qpos[:, ids.target_qpos:ids.target_qpos + 3], np.float64)
  vel = np.asarray(s.pipeline_state.qvel[:, ids.target_qvel:ids.target_qvel + 3], np.float64)
  gripper = np.asarray(s.pipeline_state.mocap_pos[:, ids.mocap], np.float64)
  away = (pos - gripper) / np.linalg.norm(pos - gripper, axis=1, keepdims=True)
  out = {"target_pos": pos, "target_linvel": vel, "gripper_pos": gripper,
         "start_distance_m": np.asarray(s.metrics["distance_m"], np.float64),
         "start_angle_rad": np.asarray(s.metrics["angle_rad"], np.float64),
         "target_speed": np.linalg.norm(vel, axis=1), "target_recede_speed": (vel * away).sum(axis=1),
         "target_mass": np.asarray(s.info["target_mass"], np.float64)}
  if "target_half_size" in s.info:  # a size regime: the drawn box (mean long side, thickness)
    half = np.asarray(s.info["target_half_size"], np.float64)
    out.update(target_side_m=half[:, :2].sum(axis=1), target_thickness_m=2 * half[:, 2])
  return out


def _median(x: np.ndarray) -> float:
  return float(np.median(x)) if len(x) else math.nan


def summarize(result: dict, start: dict, rules: Rules | None = None) -> dict:
  """Counts and shares per cause, each cause's median start state and streak figures against the
  successful episodes', and the failure rate by thirds of each start quantity. JSON-ready (NaN
  where a group is empty)."""
  cause = result["cause"]
  n = len(cause)
  failed = cause != SUCCESS
  nf = int(failed.sum())

  def group(sel, name, meaning):
    row = {"cause": name, "meaning": meaning, "episodes": int(sel.sum()),
           "share_of_failures": float(sel.sum() / nf) if nf and name != SUCCESS else math.nan,
           "rate": float(sel.sum() / n)}
    row.update({k: _median(np.asarray(start[k])[sel]) for k in START_KEYS if k in start})
    for k in ("longest_streak", "break_step", "max_push_dv") + HOLD_KEYS + ("break_rel_speed",):
      x = np.asarray(result[k], np.float64)[sel]
      row[k] = _median(x[np.isfinite(x) & ((x > 0) if k == "break_step" else True)])
    row["near_misses"] = int(result["near_miss"][sel].sum())
    row["episode_ids"] = np.flatnonzero(sel).tolist() if name != SUCCESS else []
    return row

  rows = [group(cause == c.name, c.name, c.meaning) for c in CAUSES]
  ok = group(~failed, SUCCESS, "success")
  bins = {}
  for k in START_KEYS:
    if k not in start:
      continue
    x = np.asarray(start[k], np.float64)
    edges = np.quantile(x, np.arange(1, START_BINS) / START_BINS)
    idx = np.digitize(x, edges)
    bins[k] = {"edges": edges.tolist(), "episodes": [int((idx == i).sum()) for i in range(START_BINS)],
               "failures": [int((failed & (idx == i)).sum()) for i in range(START_BINS)],
               "failure_rate": [float(failed[idx == i].mean()) if (idx == i).any() else math.nan
                                for i in range(START_BINS)],
               "causes": {c: [int(((idx == i) & (cause == c)).sum()) for i in range(START_BINS)]
                          for c in CAUSE_NAMES}}
  out = {"episodes": n, "failed": nf, "causes": rows, "success": ok, "start_bins": bins,
         "near_miss_gap": NEAR_MISS_GAP}
  if rules is not None:
    out["rules"] = dataclasses.asdict(rules) | {"latest_viable_start": rules.latest_viable_start}
  return _json_safe(out)


def _json_safe(x):
  if isinstance(x, dict):
    return {k: _json_safe(v) for k, v in x.items()}
  if isinstance(x, (list, tuple)):
    return [_json_safe(v) for v in x]
  if isinstance(x, float) and not math.isfinite(x):
    return None
  return x


def _fmt(v, spec: str) -> str:
  return "-" if v is None else format(v, spec)


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
  return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(r) + " |" for r in rows]


def format_table(summary: dict) -> str:
  """The summary as Markdown tables: the causes with what the rules measured, the causes'
  median start state against the successful episodes', and the failure rate by thirds of each
  start quantity."""
  groups = summary["causes"] + [summary["success"]]
  head = ["cause", "episodes", "of failures", "of all", "longest streak", "break step",
          f"near misses (gap {summary['near_miss_gap']})", "max push dv (m/s)", "hold distance (m)",
          "hold angle (rad)", "hold rel. speed (m/s)", "break rel. speed (m/s)"]
  rows = [[r["cause"], str(r["episodes"]), _fmt(r["share_of_failures"], ".3f"), _fmt(r["rate"], ".4f"),
           _fmt(r["longest_streak"], ".0f"), _fmt(r["break_step"], ".0f"), str(r["near_misses"]),
           _fmt(r["max_push_dv"], ".3f"), _fmt(r["hold_distance_m"], ".3f"), _fmt(r["hold_angle_rad"], ".3f"),
           _fmt(r["hold_rel_speed"], ".2f"), _fmt(r["break_rel_speed"], ".2f")] for r in groups]
  lines = _table(head, rows)
  lines.append(f"\n{summary['failed']} of {summary['episodes']} episodes failed; medians over each group's episodes.")
  keys = [k for k in START_KEYS if k in summary["success"]]
  rows = [[r["cause"], str(r["episodes"])] + [_fmt(r[k], ".3f") for k in keys] for r in groups if r["episodes"]]
  lines += [""] + _table(["start state (median)", "episodes"] + [f"{k} ({START_UNITS[k]})" for k in keys], rows)
  if summary["start_bins"]:
    rows = [[f"{k} ({START_UNITS[k]})", " / ".join(_fmt(x, ".3f") for x in b["edges"]),
             " / ".join(_fmt(x, ".3f") for x in b["failure_rate"]), " / ".join(str(x) for x in b["failures"])]
            for k, b in summary["start_bins"].items()]
    lines += [""] + _table(["start quantity", "thirds split at", "failure rate per third", "failures per third"],
                           rows)
  return "\n".join(lines)


def analyze(env, traj: dict, key, num_episodes: int, rules: Rules | None = None) -> tuple[dict, dict]:
  """classify + summarize a recording of run_episodes(env, act, key, num_episodes, record=True):
  (per-episode result, summary)."""
  rules = rules or Rules.for_env(env)
  start = start_states(env, key, num_episodes)
  result = classify(traj, start, rules)
  return result, summarize(result, start, rules)
