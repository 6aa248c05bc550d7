"""The failure classification (mjx_capture/task/failures.py): each rule on a hand-built recording,
the summary, and one short real evaluation of the shipped tactile policy through eval.py."""

import dataclasses
import json
import math
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

from mjx_capture.task import failures

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# Short episodes: a streak of 8 succeeds, so the last step a viable streak can start at is 13.
T, S = 20, 8
RULES = failures.Rules(episode_length=T, success_steps=S, success_threshold=2.0, term_scales=(1.0,) * 4,
                       control_dt=0.1, reach_distance_m=0.3)
NEAR, FAR, ALIGNED, MISALIGNED = 0.05, 0.5, 0.1, 2.0  # m, m, rad, rad (tanh(0.05) + tanh(2.0) > 1)
DRIFT = np.array([0.01, 0.0, 0.0])  # m/s, the target's start velocity


def episode(good=(), dist=NEAR, angle=ALIGNED, enclosed=None, contact=(), kicks=None):
  """One episode as per-step arrays: `good` steps (0-based indices) are enclosed, contact-free,
  near and aligned; `dist`/`angle` apply elsewhere (scalars or {index: value}); `enclosed` adds
  enclosed steps; `kicks` {index: velocity change} act during those steps (contact steps)."""
  def per_step(v, default):
    out = np.full(T, default, np.float64)
    for i, x in (v.items() if isinstance(v, dict) else ()):
      out[i] = x
    return out

  d = per_step(dist, dist if not isinstance(dist, dict) else NEAR)
  a = per_step(angle, angle if not isinstance(angle, dict) else ALIGNED)
  enc = np.zeros(T, bool)
  enc[list(good) + list(enclosed or ())] = True
  con = np.zeros(T, bool)
  con[list(contact)] = True
  for i in good:
    d[i], a[i] = min(d[i], NEAR), min(a[i], ALIGNED)
  vel = np.tile(DRIFT, (T, 1))
  for i, dv in (kicks or {}).items():
    vel[i:] += np.asarray(dv)
  target = np.array([0.0, 0.7, 1.0]) + np.cumsum(vel * RULES.control_dt, axis=0)
  terms = {"distance": 1 - np.tanh(d), "alignment": 1 - np.tanh(a), "surrounding": enc.astype(float),
           "contact": -con.astype(float)}
  total = sum(terms.values())
  streak, success = 0, np.zeros(T)
  for t in range(T):  # the env's streak rule (rewards.streak_update), written out independently
    streak = streak + 1 if total[t] > RULES.success_threshold else 0
    success[t] = success[t - 1] if t else 0
    success[t] = max(success[t], float(streak >= S))
  # The gripper holds station relative to the target: relative speed 0 except where stated.
  return dict(terms, total=total, distance_m=d, angle_rad=a, success=success,
              qpos=np.concatenate([target, np.tile([1.0, 0, 0, 0], (T, 1))], axis=1),
              mocap_pos=target - np.array([0.0, 0.18, 0.0]))


def stack(*episodes):
  """Episodes side by side as a recording (T, N, ...) and their start states."""
  traj = {k: np.stack([e[k] for e in episodes], axis=1) for k in episodes[0]}
  target0 = traj["qpos"][0, :, :3] - DRIFT * RULES.control_dt
  start = {"target_pos": target0, "gripper_pos": target0 - np.array([0.0, 0.18, 0.0]),
           "start_distance_m": np.linspace(0.5, 0.9, len(episodes)),
           "start_angle_rad": np.linspace(0.5, 3.0, len(episodes)),
           "target_speed": np.full(len(episodes), 0.01), "target_recede_speed": np.zeros(len(episodes)),
           "target_mass": np.full(len(episodes), 50.0)}
  return traj, start


CASES = {
    "success": episode(good=range(2, 12)),
    "never_reached": episode(dist=FAR),
    "reached_never_aligned": episode(angle=MISALIGNED, enclosed=range(5, 9)),
    "never_enclosed": episode(),
    # A viable streak ended by a contact that kicks the target at 0.5 m/s.
    "pushed_away": episode(good=range(2, 7), contact=[7, 8], kicks={7: [0.0, 0.5, 0.0]}, dist={9: 0.4}),
    # The same with a 0.01 m/s touch, then a re-capture that starts too late (step 15 > 13).
    "streak_broken_by_contact": episode(good=list(range(2, 7)) + list(range(14, 20)), contact=[7],
                                        kicks={7: [0.0, 0.01, 0.0]}),
    "surrounding_lost": episode(good=range(2, 9)),
    "alignment_lost": episode(good=range(2, 9), enclosed=range(9, 20), angle={i: MISALIGNED for i in range(9, 20)}),
    "late_streak": episode(good=range(14, 20), dist={i: FAR for i in range(12)}),
}


def test_each_rule_on_a_hand_built_episode():
  traj, start = stack(*CASES.values())
  r = failures.classify(traj, start, RULES)
  assert list(r["cause"]) == list(CASES)
  names = list(CASES)
  pushed, touched = names.index("pushed_away"), names.index("streak_broken_by_contact")
  # The kick is measured from the target's positions alone, to float rounding.
  assert r["max_push_dv"][pushed] == pytest.approx(0.5, abs=1e-9)
  assert r["max_push_dv"][touched] == pytest.approx(0.01, abs=1e-9)
  assert r["break_step"][pushed] == 8 and r["break_step"][touched] == 8  # 1-based: index 7
  assert r["break_step"][names.index("late_streak")] == 0
  assert r["first_good_step"][names.index("late_streak")] == 15
  assert list(r["longest_streak"][:3]) == [10, 0, 0]
  assert r["breaks_by_contact"][touched] == 1 and r["breaks_by_enclosure"][names.index("surrounding_lost")] == 1
  assert r["hold_rel_speed"][0] == pytest.approx(0.0, abs=1e-9) and math.isnan(r["hold_rel_speed"][1])
  assert r["hold_distance_m"][0] == NEAR and r["hold_angle_rad"][0] == ALIGNED


def test_pushes_before_any_capture_and_contact_that_blocks_every_good_step():
  pushed = episode(enclosed=range(3, 6), angle=MISALIGNED, contact=[4], kicks={4: [0.3, 0.0, 0.0]})
  blocked = episode(enclosed=range(5, 12), contact=range(5, 12))  # every would-be good step touches
  # A kick below push_dv before a late capture does not make it a push.
  late = episode(good=range(14, 20), contact=[4], kicks={4: [0.05, 0.0, 0.0]})
  r = failures.classify(*stack(pushed, blocked, late), RULES)
  assert list(r["cause"]) == ["pushed_away", "streak_broken_by_contact", "late_streak"]


def test_the_last_viable_streak_decides_and_near_misses_are_counted():
  # Two viable streaks: the first ends in a touch, the last one (from index 7) loses the enclosure.
  # The one bad step between 4 + 4 good steps makes it a near miss (span 9 >= 8), not a success.
  one = episode(good=list(range(2, 6)) + list(range(7, 11)), contact=[6])
  two = episode(good=list(range(2, 6)) + list(range(8, 12)))  # two bad steps: no near miss
  r = failures.classify(*stack(one, two), RULES)
  assert list(r["cause"]) == ["surrounding_lost", "surrounding_lost"]
  assert list(r["break_step"]) == [12, 13]
  assert list(r["near_miss"]) == [True, False]
  assert failures._near_miss_span(np.array([1, 1, 0, 1, 1], bool), 1) == 5
  assert failures._near_miss_span(np.array([1, 1, 0, 0, 1, 1], bool), 1) == 2


def test_a_recording_that_disagrees_with_the_rules_is_refused():
  traj, start = stack(CASES["success"], CASES["never_enclosed"])
  traj["success"][-1, 1] = 1.0
  with pytest.raises(ValueError, match="disagree with the recorded success"):
    failures.classify(traj, start, RULES)
  with pytest.raises(ValueError, match="steps per episode"):
    failures.classify(*stack(CASES["success"]), dataclasses.replace(RULES, episode_length=30))


def test_rules_geometry():
  cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
  assert failures.reach_distance(cube, np.zeros(3), np.array([[0.0, 0.5, 0.0], [0.1, 0, 0]])) == \
      pytest.approx(math.sqrt(3) + 0.5)
  # Good needs tanh(distance) + tanh(angle) < 1 with the default scales.
  d = np.array([0.0, 0.3, 0.3])
  a = np.array([0.0, math.atanh(1 - math.tanh(0.3)) - 1e-6, math.atanh(1 - math.tanh(0.3)) + 1e-6])
  assert list(failures.pose_ok(1 - np.tanh(d), 1 - np.tanh(a), RULES)) == [True, True, False]


def test_summary_counts_shares_and_start_bins():
  traj, start = stack(*CASES.values(), CASES["success"], CASES["surrounding_lost"])
  r = failures.classify(traj, start, RULES)
  s = failures.summarize(r, start, RULES)
  json.dumps(s, allow_nan=False)  # JSON-ready: empty groups give None, not NaN
  rows = {row["cause"]: row for row in s["causes"]}
  assert list(rows) == list(failures.CAUSE_NAMES)
  assert s["episodes"] == 11 and s["failed"] == 9 and s["success"]["episodes"] == 2
  assert sum(row["episodes"] for row in rows.values()) == 9
  assert sum(row["share_of_failures"] for row in rows.values()) == pytest.approx(1.0)
  assert rows["surrounding_lost"]["episodes"] == 2 and rows["surrounding_lost"]["episode_ids"] == [6, 10]
  assert rows["surrounding_lost"]["rate"] == pytest.approx(2 / 11)
  # Medians of the start state per group (the start angles are a linspace over the 11 episodes).
  assert rows["surrounding_lost"]["start_angle_rad"] == pytest.approx(np.median(start["start_angle_rad"][[6, 10]]))
  assert s["success"]["start_angle_rad"] == pytest.approx(np.median(start["start_angle_rad"][[0, 9]]))
  b = s["start_bins"]["start_angle_rad"]
  assert sum(b["episodes"]) == 11 and sum(b["failures"]) == 9 and len(b["edges"]) == failures.START_BINS - 1
  assert s["rules"]["latest_viable_start"] == T - S + 1
  table = failures.format_table(s)
  for name in failures.CAUSE_NAMES + ("success", "start_angle_rad"):
    assert name in table


def test_real_episodes_of_the_shipped_policy_through_eval_py():
  """8 episodes: start states line up with the recording, and eval.py --failures gives the same."""
  from mjx_capture import policy as policy_lib
  from mjx_capture.training import evaluation

  n, seed = 8, 0
  policy = policy_lib.load_policy(os.path.join(ROOT, "policies", "tactile"))
  (per_ep, traj), env = evaluation.evaluate_policy(policy, policy.env_cfg, n, seed, record=True)
  result, summary = failures.analyze(env, traj, jax.random.PRNGKey(seed), n)
  start = failures.start_states(env, jax.random.PRNGKey(seed), n)
  # The same episodes: one free-flight step from the start state gives the first recorded position.
  step1 = start["target_pos"] + start["target_linvel"] * env.dt
  assert np.abs(step1 - traj["qpos"][0, :, :3]).max() < 1e-5
  assert np.allclose(start["gripper_pos"], policy.env_cfg.randomization.gripper_start_pos)
  assert result["cause"].shape == (n,) and set(result["cause"]) <= set(failures.CAUSE_NAMES) | {"success"}
  assert np.array_equal(result["cause"] == "success", np.asarray(per_ep["success"]) > 0.5)
  assert summary["episodes"] == n and summary["success"]["episodes"] == int(np.sum(per_ep["success"]))

  env_vars = dict(os.environ, PYTHONPATH=ROOT)
  r = subprocess.run([sys.executable, os.path.join(ROOT, "eval.py"), "--policy=policies/tactile", f"--episodes={n}",
                      f"--seed={seed}", "--failures", "--json"], capture_output=True, text=True, timeout=300,
                     env=env_vars, cwd=ROOT)
  assert r.returncode == 0, r.stderr[-2000:]
  out = json.loads(r.stdout.strip().splitlines()[-1])
  assert out["failures"] == json.loads(json.dumps(summary))
  assert out["success_rate"] == pytest.approx(summary["success"]["episodes"] / n)
