"""Clean captures (issue 15): every episode's peak touch force, and the shares of episodes that
succeed gently (peak below CLEAN_PEAK_TOUCH_N) or without any contact."""

import os

import numpy as np
import pytest

from mjx_capture.training import evaluation


def test_clean_and_no_contact_success_rates_count_the_right_episodes():
  ep = {"success": np.array([1, 1, 1, 1, 0, 0], np.float32),
        "mean_in_contact": np.array([0, 0.01, 0.02, 0, 0.5, 0], np.float32),
        "peak_touch": np.array([0, 3.0, 25.0, 0, 80.0, 0], np.float32)}
  for k in evaluation.PER_EPISODE_KEYS:
    ep.setdefault(k, np.zeros(6, np.float32))
  s = evaluation.summarize(ep)
  assert s["success_rate"] == pytest.approx(4 / 6)
  assert s["no_contact_success_rate"] == pytest.approx(2 / 6)  # episodes 0 and 3
  assert s["clean_success_rate"] == pytest.approx(3 / 6)  # and episode 1 (3 N < 10 N)
  assert s["peak_touch"] == pytest.approx(108 / 6)
  assert s["peak_touch_max"] == pytest.approx(80.0)  # the most violent episode, not hidden by the mean
  assert s["target_dv_max"] == 0.0


def test_the_largest_target_kick_is_reported_beside_the_mean():
  n = 1000
  ep = {k: np.zeros(n, np.float32) for k in evaluation.PER_EPISODE_KEYS}
  ep["target_dv"][:] = 0.01
  ep["target_dv"][417] = 3000.0  # one episode's target leaves at 3 km/s
  s = evaluation.summarize(ep)
  assert s["target_dv"] == pytest.approx((999 * 0.01 + 3000.0) / n, rel=1e-5)
  assert s["target_dv_max"] == pytest.approx(3000.0)


@pytest.mark.slow
def test_peak_touch_is_the_largest_touch_reading_of_each_episode():
  from mjx_capture import policy as policy_lib

  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  # Session 3's tactile policy, which touches in about 13% of episodes (the shipped one of
  # session 8 in 2%: too few to find both kinds among 24).
  pol = policy_lib.load_policy(os.path.join(root, "results", "gpu", "tactile", "seed1"))
  cfg = pol.env_cfg.replace(episode_length=300)
  per_ep, traj = evaluation.evaluate_policy(pol, cfg, 24, seed=5, record=True)[0]
  peak = np.asarray(per_ep["peak_touch"])
  np.testing.assert_allclose(peak, np.asarray(traj["touch"]).max(axis=0), rtol=1e-6)
  assert (peak > 0).any() and (peak == 0).any(), "this seed's episodes must both touch and not"
  touch = np.asarray(traj["touch"])
  np.testing.assert_allclose(np.asarray(per_ep["touch_impulse"]), touch.sum(axis=0) * cfg.control_dt, rtol=1e-4)
  dv = np.asarray(per_ep["target_dv"])
  # In zero g only contact changes the target's drift: untouched targets keep it (to float error).
  assert np.all(dv[peak == 0] < 1e-5), dv[peak == 0].max()
  assert np.all(dv[peak > 1.0] > 1e-4)


def test_scale_touch_changes_only_the_touch_entry():
  import jax.numpy as jnp

  from mjx_capture.task import observation

  for mode in ("paper", "rot6d"):
    n = observation.size(mode, True)
    obs = jnp.arange(2 * n, dtype=jnp.float32).reshape(2, n) + 1.0
    got = np.asarray(observation.scale_touch(obs, 10.0, mode))
    want = np.asarray(obs).copy()
    want[:, n - 1] *= 10.0  # the layout's last entry is the touch force
    np.testing.assert_array_equal(got, want)
    assert np.all(np.asarray(observation.scale_touch(obs, 0.0, mode))[:, -1] == 0)


@pytest.mark.slow
def test_eval_touch_scale_flag_reports_it_and_refuses_a_blind_policy():
  import json
  import subprocess
  import sys

  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  run = lambda *a: subprocess.run([sys.executable, os.path.join(root, "eval.py"), *a], capture_output=True,
                                  text=True, timeout=600, cwd=root)
  r = run("--policy=policies/tactile", "--episodes=8", "--touch_scale=0", "--json")
  assert r.returncode == 0, r.stderr[-2000:]
  s = json.loads(r.stdout.strip().splitlines()[-1])
  assert s["touch_scale"] == 0 and {"clean_success_rate", "no_contact_success_rate", "peak_touch",
                                    "touch_impulse", "target_dv"} <= set(s)
  r = run("--policy=policies/no_tactile", "--episodes=8", "--touch_scale=0")
  assert r.returncode == 2 and "touch_scale needs a tactile policy" in r.stderr and "Traceback" not in r.stderr


def test_running_gentleness_metrics_restart_with_each_episode(clean_env):
  """AutoReset gives a fresh episode (step 0) the finished episode's metrics: the running peak and
  impulse must restart from 0, not from those (train.csv would climb for ever)."""
  import jax
  import jax.numpy as jnp

  s = clean_env.reset(jax.random.PRNGKey(0))
  s = s.replace(metrics={**s.metrics, "peak_touch": jnp.float32(999.0), "touch_impulse": jnp.float32(999.0)})
  s1 = clean_env.step(s, jnp.zeros(6))
  assert float(s1.metrics["peak_touch"]) == float(s1.metrics["touch"])
  assert float(s1.metrics["touch_impulse"]) == pytest.approx(float(s1.metrics["touch"]) * clean_env.env.cfg.control_dt)
  later = s1.replace(metrics={**s1.metrics, "peak_touch": jnp.float32(7.0)})  # mid-episode: kept
  assert float(clean_env.step(later, jnp.zeros(6)).metrics["peak_touch"]) == 7.0
