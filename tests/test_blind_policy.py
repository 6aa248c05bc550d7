"""mjx_capture.blind_policy: a blind-arm policy (touch input held at 0) rewritten as a
non-tactile policy computes the same actions, whatever its normalisation statistics; policies
that read touch are refused in one line."""

import os
import subprocess
import sys

import numpy as np
import pytest

from mjx_capture import blind_policy
from mjx_capture import policy as policy_lib
from mjx_capture.task import observation
from mjx_capture.training.checkpoint import CheckpointError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# A blind-arm seed of session 29's gpu_demo run (tactile network, touch_input_gain 0).
BLIND = os.path.join(ROOT, "results", "gpu_session29", "gpu_demo10m", "seed4", "policy_best")


def _obs(n=128, seed=0):
  rng = np.random.default_rng(seed)
  x = rng.normal(size=(n, 40)).astype(np.float32) * 2
  x[:, 39] = rng.uniform(0, 500, n)  # touch readings the blind policy must ignore
  return x


def test_the_non_tactile_observation_is_the_tactile_one_without_its_touch():
  tactile, blind = observation.layout("paper", True), observation.layout("paper", False)
  assert tactile[:-1] == blind and tactile[-1].name == "touch" and observation.size("paper", False) == 39


def _same_actions(src, out, x, atol):
  a, b = np.asarray(src.act(x)), np.asarray(out.act(x[:, :39]))
  np.testing.assert_allclose(b, a, rtol=0, atol=atol)


def test_the_converted_policy_acts_as_the_blind_one(tmp_path):
  src = policy_lib.load_policy(BLIND)
  assert src.meta["tactile"] and src.touch_input_gain == 0.0
  meta = blind_policy.convert(BLIND, str(tmp_path / "nt"))
  out = policy_lib.load_policy(str(tmp_path / "nt"))
  assert meta["obs_size"] == 39 and not meta["tactile"] and "touch_input_gain" not in meta
  assert meta["trained_env_steps"] == src.meta["trained_env_steps"] and meta["source_eval"] == src.meta["eval"]
  assert out.env_cfg.tactile is False and meta["converted_from"]["policy"] == BLIND
  _same_actions(src, out, _obs(), atol=1e-6)  # a zero added to each sum: the same floats


def test_a_nonzero_normalised_touch_is_folded_into_the_bias(tmp_path):
  """Where the statistics put a zero reading off 0 (here (0 - 5) / 2 = -2.5), the constant it
  feeds the first layer moves into that layer's bias."""
  src = policy_lib.load_policy(BLIND)
  mean, var = np.array(src.obs_stats.mean), np.array(src.obs_stats.var)
  mean[39], var[39] = 5.0, 4.0
  src.obs_stats = type(src.obs_stats)(mean, var, src.obs_stats.count)
  params, stats, env_cfg, extra = blind_policy.strip_touch(src)
  k0 = np.asarray(src.params["params"]["MLP_0"]["Dense_0"]["kernel"])
  b0, b1 = (np.asarray(p["params"]["MLP_0"]["Dense_0"]["bias"]) for p in (src.params, params))
  np.testing.assert_allclose(b1 - b0, -2.5 * k0[39], rtol=1e-5, atol=1e-6)  # the fold, analytically
  policy_lib.export_policy(str(tmp_path / "nt"), params, stats, env_cfg, {}, src.obs_norm, extra)
  # The bias now adds the constant before the other inputs' products: float32 rounding, a few
  # 1e-6 after three layers and tanh.
  _same_actions(src, policy_lib.load_policy(str(tmp_path / "nt")), _obs(seed=1), atol=3e-5)


@pytest.mark.parametrize("name, message", [("tactile", "reads its touch input"),
                                           ("no_tactile", "already non-tactile")])
def test_policies_that_are_not_blind_arms_are_refused(name, message):
  with pytest.raises(CheckpointError, match=message):
    blind_policy.strip_touch(policy_lib.load_policy(os.path.join(ROOT, "policies", name)))


def test_the_command_refuses_in_one_line(tmp_path):
  r = subprocess.run([sys.executable, "-m", "mjx_capture.blind_policy", os.path.join(ROOT, "policies", "tactile"),
                      str(tmp_path / "x")], capture_output=True, text=True, timeout=300, cwd=ROOT,
                     env=dict(os.environ, PYTHONPATH=ROOT))
  assert r.returncode == 2 and r.stderr.strip().splitlines()[-1].startswith("blind_policy: error: the policy reads")
  assert "Traceback" not in r.stderr and not os.path.exists(tmp_path / "x")
