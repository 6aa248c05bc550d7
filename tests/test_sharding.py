"""Data-parallel training (mjx_capture/training/mesh.py) on 4 CPU devices, checked against the
one-device path: same seed and global batch -> same parameters; a 4-device checkpoint restores on
1 device. The work runs in a fresh process (tests/sharded_worker.py) because the device count is
fixed when JAX starts."""

import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow  # every test runs train.py or a worker as a subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def four_devices():
  return dict(os.environ, PYTHONPATH=ROOT,
              XLA_FLAGS=(os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip())


@pytest.fixture(scope="module")
def result():
  p = subprocess.run([sys.executable, os.path.join(ROOT, "tests", "sharded_worker.py")], env=four_devices(),
                     capture_output=True, text=True, timeout=1500, cwd=ROOT)
  lines = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
  assert p.returncode == 0 and lines, p.stdout[-3000:] + p.stderr[-3000:]
  return json.loads(lines[-1][len("RESULT "):])


def test_state_is_split_over_the_devices(result):
  assert result["env_shards"] == 4 and result["buffer_shards"] == 4
  assert result["shapes_lower_as_state"]  # Trainer.init_ahead's shapes carry the mesh's shardings
  assert result["buffer_local_rows"] == [256] * 4  # 1024 transitions, one replay group per device
  assert result["params_replicated"]


def test_four_devices_train_like_one(result):
  assert result["updates"] > 0
  assert result["init_diff"] == 0.0
  tol = 1e-4 * max(1.0, result["param_scale"])
  assert result["param_diff"] < tol, result
  assert result["obs_diff"] < 1e-4 and result["buffer_diff"] < 1e-4, result
  assert result["loss_diff"] < 1e-3, result
  # The comparison can fail: another key from the same start ends far apart.
  assert result["other_key_diff"] > 100 * max(result["param_diff"], 1e-7), result
  assert result["trace_counts"] == [1, 1]


def test_evaluation_splits_episodes_and_matches(result):
  assert result["eval_shards"] == 4
  # The same episodes, rounded differently: with contact they part a little (jax 0.11.2: 0.0027;
  # jax 0.10.2, Python 3.11's: 0.048, one episode's mean alignment), every success the same. A
  # wrong split (other episodes, or another policy) is off by far more.
  assert result["eval_diff"] < 0.1 and result["eval_success_equal"], result


def test_four_device_checkpoint_restores_on_one(result):
  assert result["restore_diff"] == 0.0 and result["restored_shards"] == 1
  assert result["after_restore_diff"] < 1e-4 * max(1.0, result["param_scale"]), result


def test_train_cli_on_four_devices_resumes_on_one(result, tmp_path):
  """train.py uses every visible device by default; its run resumes with --devices=1 and keeps
  the run's replay groups. Its flags are the worker's config (sharded_worker.config), so the
  worker's programs, stored in the persistent cache, serve it."""
  logdir = str(tmp_path / "run")
  common = ["--preset=cpu", "--tactile=true", "--num_envs=8", "--batch_size=32", "--buffer_size=1024",
            "--iters_per_chunk=12", "--learning_starts=32", "--utd=0.25", "--n_step=1", "--hidden=32,32",
            "--eval_every=0", "--eval_episodes=8", "--checkpoint_every=288", f"--logdir={logdir}",
            "--progress=false"]

  def run(*extra):
    p = subprocess.run([sys.executable, os.path.join(ROOT, "train.py"), *common, *extra], env=four_devices(),
                       capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    with open(os.path.join(logdir, "config.json")) as f:
      return json.load(f)

  cfg = run("--total_steps=288")
  assert cfg["train"]["devices"] == 4 and cfg["agent"]["replay_groups"] == 4
  # On one device train.py would take its programs from the program store, whose exported programs
  # are other programs than the worker's plain jit ones: compiled again (74 s against 20 s).
  cfg = run("--total_steps=480", "--resume", "--devices=1", "--store_programs=false")
  assert cfg["train"]["devices"] == 1 and cfg["agent"]["replay_groups"] == 4
  with open(os.path.join(logdir, "train.csv")) as f:
    steps = [int(float(line.split(",")[0])) for line in f.readlines()[1:]]
  assert steps == [96, 192, 288, 384, 480]


_LAYER_NORM_WORKER = """
import json, jax, jax.numpy as jnp, numpy as np
from mjx_capture.agents.sac import networks
from mjx_capture.training import mesh as meshes
mesh = meshes.make_mesh(jax.device_count())
critic = networks.TwinCritic((64, 64), True)
out = {}
for rows in (512, 384, 1280):
  obs, act = jax.random.normal(jax.random.PRNGKey(0), (rows, 40)), jax.random.uniform(jax.random.PRNGKey(1), (rows, 6))
  params = networks.init_twins(critic, jax.random.PRNGKey(2), obs[:1], act[:1])
  grad = jax.jit(jax.grad(lambda p, o, a: jnp.sum(critic.apply(p, o, a) ** 2)))
  rows_split = meshes.batch_sharding(mesh)
  o, a = jax.device_put(obs, rows_split), jax.device_put(act, rows_split)
  lowered = grad.lower(params, o, a)
  hlo = lowered.compile().as_text()
  ref = grad(params, obs, act)  # on one device
  got = grad(params, o, a)
  err = max(float(jnp.max(jnp.abs(x - y)) / (jnp.max(jnp.abs(y)) + 1e-12)) for x, y in
            zip(jax.tree.leaves(got), jax.tree.leaves(ref)))
  out[rows] = {"all_gathers": hlo.count("all-gather"), "all_reduces": hlo.count("all-reduce("),
               "two_stage": "optimization_barrier" in lowered.as_text(), "rel_err": err}
print("RESULT " + json.dumps(out))
"""


def test_layer_norm_gradient_sums_stay_within_each_devices_rows():
  """Minibatch rows split over 2 devices: the LayerNorm critics' two-stage gradient sums
  (networks.sum_rows) are taken where each device's rows are whole blocks (512, 1280 rows) and
  the one-stage sum elsewhere (384), so no gradient is gathered across devices, and the
  gradients equal the one-device ones to float rounding."""
  env = dict(os.environ, PYTHONPATH=ROOT,
             XLA_FLAGS=(os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2").strip())
  p = subprocess.run([sys.executable, "-c", _LAYER_NORM_WORKER], env=env, capture_output=True, text=True,
                     timeout=600, cwd=ROOT)
  lines = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
  assert p.returncode == 0 and lines, p.stdout[-3000:] + p.stderr[-3000:]
  out = json.loads(lines[-1][len("RESULT "):])
  assert {k: v["two_stage"] for k, v in out.items()} == {"512": True, "384": False, "1280": True}
  assert all(v["all_gathers"] == 0 for v in out.values()), out
  assert all(v["rel_err"] < 1e-5 for v in out.values()), out
