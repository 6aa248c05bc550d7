"""mjx_capture.blind_policy: a blind-arm policy (touch input held at 0) rewritten as a
non-tactile policy computes the same actions, for every observation layout and normalisation;
what is not a blind arm, and a destination the export would wrongly replace, are refused in one
line."""

import dataclasses
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

from mjx_capture import agents, blind_policy
from mjx_capture import policy as policy_lib
from mjx_capture.agents import normalization
from mjx_capture.config import EnvConfig
from mjx_capture.task import observation
from mjx_capture.training.checkpoint import CheckpointError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# A blind-arm seed of session 29's gpu_demo run (tactile network, touch_input_gain 0).
BLIND = os.path.join(ROOT, "results", "gpu_session29", "gpu_demo10m", "seed4", "policy_best")
META = {"agent": "sac", "action_size": 6, "actor_hidden": [32, 32], "network_precision": "highest"}


def _obs(n_tactile, n_blind, rows=128, seed=0):
  """Observations whose touch entries (the trailing ones) carry readings the blind policy ignores."""
  rng = np.random.default_rng(seed)
  x = rng.normal(size=(rows, n_tactile)).astype(np.float32) * 2
  x[:, n_blind:] = rng.uniform(0, 500, (rows, n_tactile - n_blind))
  return x, n_blind


def _same_actions(src, out, x, n_blind, atol):
  np.testing.assert_allclose(np.asarray(out.act(x[:, :n_blind])), np.asarray(src.act(x)), rtol=0, atol=atol)


def test_the_non_tactile_observation_is_the_tactile_one_without_its_touch():
  for mode in ("paper", "rot6d"):
    for per_link in (False, True):
      tactile, blind = observation.layout(mode, True, per_link), observation.layout(mode, False)
      assert tactile[:len(blind)] == blind and all(e.name.startswith("touch") for e in tactile[len(blind):])


def test_the_converted_policy_acts_as_the_blind_one(tmp_path):
  src = policy_lib.load_policy(BLIND)
  assert src.meta["tactile"] and src.touch_input_gain == 0.0
  meta = blind_policy.convert(BLIND, str(tmp_path / "nt"), command="the test")
  out = policy_lib.load_policy(str(tmp_path / "nt"))
  assert meta["obs_size"] == 39 and not meta["tactile"] and "touch_input_gain" not in meta and "eval" not in meta
  assert meta["trained_env_steps"] == src.meta["trained_env_steps"] and meta["source_eval"] == src.meta["eval"]
  assert out.env_cfg.tactile is False and meta["converted_from"] == {**meta["converted_from"], "policy": BLIND,
                                                                     "command": "the test"}
  x, n = _obs(40, 39)
  _same_actions(src, out, x, n, atol=1e-6)  # a zero product left out of each sum: the same floats


def _synthetic_blind(tmp_path, env_cfg, obs_norm, seed):
  """A random 32x32 actor exported as a blind-arm policy of `env_cfg`, with random statistics
  that put a zero touch reading off 0 after normalisation."""
  n = observation.size(env_cfg.obs_mode, True, env_cfg.touch_per_link)
  init, _ = agents.inference(META)
  rng = np.random.default_rng(seed)
  stats = normalization.RunningStats(rng.normal(size=n).astype(np.float32) * 3,
                                     rng.uniform(0.5, 4.0, n).astype(np.float32), np.zeros((), np.float32))
  path = str(tmp_path / f"blind{seed}")
  policy_lib.export_policy(path, init(jax.random.PRNGKey(seed), n), stats, env_cfg, META, obs_norm,
                           {"touch_input_gain": 0.0, "command": "synthetic"})
  return path


@pytest.mark.parametrize("obs_mode, per_link, trace, obs_norm", [
    ("paper", False, 0.0, True), ("paper", False, 0.0, False), ("paper", True, 0.0, True),
    ("rot6d", False, 0.98, True), ("rot6d", True, 0.9, False)])
def test_every_layout_and_normalisation_converts_exactly(tmp_path, obs_mode, per_link, trace, obs_norm):
  env_cfg = EnvConfig(tactile=True, obs_mode=obs_mode, touch_per_link=per_link, touch_trace_decay=trace)
  path = _synthetic_blind(tmp_path, env_cfg, obs_norm, seed=len(obs_mode) + per_link)
  meta = blind_policy.convert(path, str(tmp_path / "nt"))
  out, src = policy_lib.load_policy(str(tmp_path / "nt")), policy_lib.load_policy(path)
  assert meta["obs_size"] == observation.size(obs_mode, False)
  assert out.env_cfg == dataclasses.replace(env_cfg, tactile=False, touch_per_link=False, touch_trace_decay=0.0)
  x, n = _obs(src.meta["obs_size"], observation.size(obs_mode, False), seed=3)
  # With normalisation the constant now enters through the bias, before the other products:
  # float32 rounding, a few 1e-6 after three layers and tanh.
  _same_actions(src, out, x, n, atol=3e-5)


def test_a_nonzero_normalised_touch_is_folded_into_the_bias(tmp_path):
  """Where the statistics put a zero reading off 0 ((0 - 5) / 2 = -2.5 here), the constant it
  feeds the first layer moves into that layer's bias, analytically."""
  src = policy_lib.load_policy(BLIND)
  mean, var = np.array(src.obs_stats.mean), np.array(src.obs_stats.var)
  mean[39], var[39] = 5.0, 4.0
  src.obs_stats = type(src.obs_stats)(mean, var, src.obs_stats.count)
  params, _, _, _ = blind_policy.strip_touch(src)
  k0 = np.asarray(src.params["params"]["MLP_0"]["Dense_0"]["kernel"])
  b0, b1 = (np.asarray(p["params"]["MLP_0"]["Dense_0"]["bias"]) for p in (src.params, params))
  np.testing.assert_allclose(b1 - b0, -2.5 * k0[39], rtol=1e-5, atol=1e-6)
  np.testing.assert_array_equal(np.asarray(params["params"]["MLP_0"]["Dense_0"]["kernel"]), k0[:39])


@pytest.mark.parametrize("name, message", [("tactile", "reads its touch input"),
                                           ("no_tactile", "already non-tactile")])
def test_policies_that_are_not_blind_arms_are_refused(name, message):
  with pytest.raises(CheckpointError, match=message):
    blind_policy.strip_touch(policy_lib.load_policy(os.path.join(ROOT, "policies", name)))


def test_a_destination_the_export_would_wrongly_replace_is_refused(tmp_path):
  keep = tmp_path / "results"
  keep.mkdir()
  (keep / "precious.txt").write_text("x")
  with pytest.raises(CheckpointError, match="is not a policy folder"):
    blind_policy.convert(BLIND, str(keep))
  assert (keep / "precious.txt").exists()
  with pytest.raises(CheckpointError, match="is the source policy"):
    blind_policy.convert(BLIND, BLIND + "/")
  blind_policy.convert(BLIND, str(tmp_path / "nt"))
  blind_policy.convert(BLIND, str(tmp_path / "nt"))  # a policy folder may be replaced


def _command(*args):
  return subprocess.run([sys.executable, "-m", "mjx_capture.commands.blind_policy", *args], capture_output=True,
                        text=True, timeout=300, cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT))


def test_the_command_refuses_in_one_line(tmp_path):
  for args, message in (([f"--policy={ROOT}/policies/tactile", f"--out={tmp_path}/x"], "the policy reads"),
                        ([f"--policy={BLIND}", f"--out={tmp_path}/x", "--episodes=-1"], "episodes must be >= 0"),
                        ([f"--policy={tmp_path}/none", f"--out={tmp_path}/x"], "not an exported policy"),
                        ([f"--out={tmp_path}/x"], "--policy and --out are required")):
    r = _command(*args)
    assert r.returncode == 2 and r.stderr.strip().splitlines()[-1].startswith(f"blind_policy: error: {message}"), \
        (args, r.stderr)
    assert "Traceback" not in r.stderr and not os.path.exists(tmp_path / "x")
