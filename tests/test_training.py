"""train.py / eval.py end to end on the soft-capture env: logs, checkpoints, export, resume,
kill-and-resume, refusals with clear messages, no re-tracing."""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import tarfile
import threading
import time

import jax
import numpy as np
import pytest

from mjx_capture import policy as policy_lib
from mjx_capture import program_store
from mjx_capture.config import preset
from mjx_capture.task.env import CaptureEnv
from mjx_capture.training import checkpoint
from mjx_capture.training import loop as runner
from mjx_capture.training.trainer import COMPILE_THREAD, INIT_THREAD, Trainer

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# tiny_config() as flags, with the program store on (train.py's default): the first train.py run
# here exports the chunk and the evaluation to the store beside the persistent cache, and the later
# ones load them instead of tracing (their compile served by the cache; tests/test_program_store.py
# exports the same programs). The in-process runs of the same config trace with plain jit.
TINY_FLAGS = ["--preset=cpu", "--tactile=true", "--num_envs=4", "--iters_per_chunk=25", "--total_steps=300",
              "--learning_starts=100", "--batch_size=32", "--buffer_size=1000", "--hidden=32,32",
              "--eval_episodes=4", "--eval_every=200", "--checkpoint_every=100", "--progress=false"]


def tiny_config(tactile=True, **train):
  """TINY_FLAGS' run as a RunConfig; `train` replaces TrainConfig fields. Tactile, as the runs of
  tests/test_program_store.py and test_seeds.py must be (a blind arm needs touch), so that all of
  them share this one program (compiled once per suite, then served by the persistent cache)."""
  return preset("cpu", env={"tactile": tactile},
                agent={"learning_starts": 100, "batch_size": 32, "buffer_size": 1000,
                     "actor_hidden": (32, 32), "critic_hidden": (32, 32)},
                train={"num_envs": 4, "iters_per_chunk": 25, "total_steps": 300,
                       "eval_episodes": 4, "eval_every": 200, "checkpoint_every": 100, **train})


def run_cli(script, *args, timeout=600, env=None):
  env = dict(os.environ if env is None else env, PYTHONPATH=ROOT)
  return subprocess.run([sys.executable, os.path.join(ROOT, script), *args], capture_output=True,
                        text=True, timeout=timeout, env=env, cwd=ROOT)


@pytest.fixture(scope="module")
def full_run_and_trainer(tmp_path_factory):
  """The tiny run, and the Trainer the loop built for it (to count what it traced: its
  `traced_in` lists the thread that traced each evaluation program, `compiled_in` the thread of
  each ahead-of-time compile)."""
  d = str(tmp_path_factory.mktemp("full"))
  built = []

  class Recorded(Trainer):
    def __init__(self, *args, **kw):
      super().__init__(*args, **kw)
      self.traced_in, self.compiled_in = [], []
      built.append(self)

    def evaluate_one(self, *args, **kw):  # runs only while jit traces it
      self.traced_in.append(threading.current_thread().name)
      return super().evaluate_one(*args, **kw)

  compile_ahead = jax.stages.Lowered.compile

  def compile_recorded(lowered, *args, **kw):
    built[0].compiled_in.append(threading.current_thread().name)
    return compile_ahead(lowered, *args, **kw)

  with pytest.MonkeyPatch.context() as mp:
    mp.setattr(runner, "Trainer", Recorded)
    mp.setattr(jax.stages.Lowered, "compile", compile_recorded)
    [summary] = runner.train(tiny_config(), d, progress=False)
  [trainer] = built
  return d, summary, trainer


@pytest.fixture(scope="module")
def full_run(full_run_and_trainer):
  return full_run_and_trainer[:2]


@pytest.mark.slow
def test_the_evaluation_compiled_ahead_is_the_one_the_run_uses(full_run_and_trainer):
  """The loop traces the evaluation program at the start, in its own thread (Trainer.prepare),
  and compiles it in the background; the periodic evaluations and the final one then run it:
  traced once, compiled once, nothing left pending."""
  d, _, trainer = full_run_and_trainer
  with open(os.path.join(d, "eval.csv")) as f:
    assert len(list(csv.DictReader(f))) == 2  # at 200 steps and the final one
  assert trainer.traced_in == [threading.main_thread().name] and not trainer._eval_ready
  assert trainer.trace_count == 1  # the chunk, lowered from the start state's shapes, never again
  # Compiled ahead, once each: the start state (init_ahead) and the evaluation, in their threads.
  assert sorted(trainer.compiled_in) == sorted([INIT_THREAD, COMPILE_THREAD])


def _params(policy_dir):
  return jax.tree.leaves(policy_lib.load_policy(policy_dir).params)


@pytest.mark.slow
def test_short_run_writes_logs_checkpoint_and_policies(full_run):
  d, summary = full_run
  for f in ("config.json", "train.csv", "eval.csv", "policy_best/policy.json",
            "policy_best/actor.msgpack", "policy_final/policy.json"):
    assert os.path.exists(os.path.join(d, f)), f
  assert any(f.startswith("events.") for f in os.listdir(d))
  with open(os.path.join(d, "train.csv")) as f:
    rows = list(csv.DictReader(f))
  assert [int(r["env_steps"]) for r in rows] == [100, 200, 300]
  assert float(rows[-1]["updates"]) > 0 and np.isfinite(float(rows[-1]["critic_loss"]))
  assert checkpoint.latest_step(os.path.join(d, "checkpoints")) == 300
  kept = sorted(int(x) for x in os.listdir(os.path.join(d, "checkpoints")) if x.isdigit())
  assert kept == [100, 200, 300]  # checkpoint_every=100, keep_checkpoints=3 (cpu preset)
  assert summary["episodes"] == 4 and 0 <= summary["success_rate"] <= 1
  meta = policy_lib.load_policy(os.path.join(d, "policy_final")).meta
  assert meta["obs_size"] == 40 and meta["tactile"] and meta["trained_env_steps"] == 300
  assert os.path.getsize(os.path.join(d, "policy_final", "actor.msgpack")) < 100_000


@pytest.mark.slow
def test_eval_cli_loads_the_exported_policy(full_run):
  d, _ = full_run
  r = run_cli("eval.py", f"--policy={d}/policy_final", "--episodes=8", "--seed=3", "--json")
  assert r.returncode == 0, r.stderr
  out = json.loads(r.stdout.strip().splitlines()[-1])
  assert out["episodes"] == 8 and 0 <= out["success_rate"] <= 1 and "contact_rate" in out
  assert "Failed to import" not in r.stdout + r.stderr  # MJX's optional-backend notice is held back
  # A run folder stands for its best policy.
  r = run_cli("eval.py", f"--policy={d}", "--episodes=8", "--json")  # the program of the first call
  assert r.returncode == 0, r.stderr
  assert json.loads(r.stdout.strip().splitlines()[-1])["policy"] == os.path.join(d, "policy_best")
  r = run_cli("eval.py", f"--policy={d}/policy_final", "--episodes=8", "--target_speed_scale=2",
              "--target_spin_deg=5", "--target_mass_range=1,10", "--obs_noise_scale=2")
  assert r.returncode == 0, r.stderr
  assert "success rate" in r.stdout and "95% CI" in r.stdout
  r = run_cli("eval.py", f"--policy={d}/policy_final", "--tactile=false")
  assert r.returncode == 2 and "is a tactile policy" in r.stderr and len(r.stderr.strip().splitlines()) == 1
  r = run_cli("eval.py", "--policy=/nonexistent/policy")
  assert r.returncode == 2 and "not an exported policy" in r.stderr


@pytest.mark.slow
def test_resume_matches_uninterrupted_run(full_run, tmp_path):
  d_full, _ = full_run
  d = str(tmp_path / "resumed")
  runner.train(tiny_config(), d, progress=False, max_chunks=1)
  assert checkpoint.latest_step(os.path.join(d, "checkpoints")) == 100
  runner.train(tiny_config(), d, resume=True, progress=False)
  for a, b in zip(_params(f"{d_full}/policy_final"), _params(f"{d}/policy_final")):
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
  with open(os.path.join(d, "train.csv")) as f:
    assert [int(r["env_steps"]) for r in csv.DictReader(f)] == [100, 200, 300]


@pytest.mark.slow
def test_a_bufferless_checkpoint_resumes_with_a_refilled_replay_and_says_so(tmp_path, capsys):
  """TrainConfig.checkpoint_buffer=False: the checkpoint leaves the replay and the envs' state out
  (the form that can travel between machines: no 1M-transition buffer), and a resume from it, in
  another folder as on another machine, restarts the envs and refills the replay with the
  restored policy before it learns again (Trainer.refill): no update, the step counters put
  back; the run then trains on to its end and says what it did."""
  cfg = tiny_config(checkpoint_buffer=False)
  d0 = str(tmp_path / "nobuf")
  runner.train(cfg, d0, progress=False, max_chunks=1)
  r = subprocess.run(["bash", os.path.join(ROOT, "bench", "pack_run.sh"), d0, str(tmp_path / "packed")],
                     capture_output=True, text=True)  # as bench/gpu_paper20m.sh ships it (PORTABLE=1)
  assert r.returncode == 0, r.stderr
  shutil.rmtree(d0)  # nothing of the checkpoint may point back to where it was written
  with tarfile.open(tmp_path / "packed" / "run.tar.gz") as tar:
    tar.extractall(tmp_path / "elsewhere", filter="data")
  d = str(tmp_path / "elsewhere" / "nobuf")
  ckpt = os.path.join(d, "checkpoints")
  tr = Trainer(cfg, CaptureEnv(cfg.env))
  fresh = tr.init()
  n_left_out = len(jax.tree.leaves(fresh.buffer)) + len(jax.tree.leaves(fresh.env_state))
  ts, meta = checkpoint.restore(ckpt, fresh)
  assert meta["exclude"] == ["buffer", "env_state"]
  assert len(meta["manifest"]) == len(jax.tree.leaves(fresh)) - n_left_out
  assert int(ts.env_steps) == 100 and int(np.max(ts.buffer.size)) == 0  # the fresh state's empty replay
  for a, b in zip(jax.tree.leaves(ts.env_state), jax.tree.leaves(fresh.env_state)):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))  # the template's: the run's first episodes
  # ... which the resume draws anew, each resume point its own (not the run's first episodes again)
  restarted, again = tr.restart_envs(ts, 100), tr.restart_envs(ts, 100)
  assert jax.tree.map(np.shape, restarted.env_state) == jax.tree.map(np.shape, fresh.env_state)
  assert not np.allclose(np.asarray(restarted.env_state.obs), np.asarray(fresh.env_state.obs))
  assert not np.allclose(np.asarray(tr.restart_envs(ts, 200).env_state.obs), np.asarray(restarted.env_state.obs))
  for a, b in zip(jax.tree.leaves(restarted.env_state), jax.tree.leaves(again.env_state)):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
  for a, b in zip(jax.tree.leaves(restarted.agent), jax.tree.leaves(ts.agent)):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))  # only the envs
  before = jax.device_get((tr.policy_params(ts), ts.env_steps, ts.iteration, ts.agent.updates))
  assert tr.refill_chunks(100) == 1 and tr.refill_chunks(101) == 2 and tr.refill_chunks(10**6) == 10  # 1000 fill
  filled, collected = tr.refill(ts)
  assert collected == 100 and int(np.sum(filled.buffer.size)) == 100  # as many as the run had collected
  after = jax.device_get((tr.policy_params(filled), filled.env_steps, filled.iteration, filled.agent.updates))
  for a, b in zip(jax.tree.leaves(before), jax.tree.leaves(after)):
    np.testing.assert_array_equal(a, b)  # no update, counters as restored
  assert not np.allclose(np.asarray(filled.buffer.data.obs[:100]), 0.0)  # the policy's transitions
  capsys.readouterr()
  runner.train(cfg, d, resume=True, progress=True)
  out = capsys.readouterr().out
  assert "resumed from checkpoint at 100 env steps" in out
  assert ("resumed without its replay and env state (a checkpoint written without them: --checkpoint_buffer=false "
          "or bench/strip_run.py): the envs restart "
          "with new episodes; refilling the replay with 100 transitions") in out
  with open(os.path.join(d, "train.csv")) as f:
    assert [int(r["env_steps"]) for r in csv.DictReader(f)] == [100, 200, 300]


def test_the_several_seed_refill_keeps_one_state_per_seed_and_no_update():
  """Trainer.refill's program for several seeds (traced only): the state keeps its seed axis, the
  step counters one per seed, and no update is traced (the collect chunk has one cond, the
  warm-up's, where the training chunk has two or more)."""
  from tests.test_levers import _all_eqns

  tr = Trainer(tiny_config(seeds=2), CaptureEnv(tiny_config().env))
  ts = jax.eval_shape(tr.init)
  out = jax.eval_shape(tr.collect_chunk, ts)
  assert jax.tree.map(lambda x: x.shape, out) == jax.tree.map(lambda x: x.shape, ts)
  conds = lambda fn: sum(e.primitive.name == "cond" for e in _all_eqns(jax.make_jaxpr(fn)(ts).jaxpr))
  assert conds(tr._collect_seeds) == 1 and conds(tr.chunk_seeds) >= 2


@pytest.mark.slow
def test_killed_process_resumes(full_run, tmp_path):
  """SIGKILL a real train.py process after its first checkpoint, then resume to the same end."""
  d_full, _ = full_run
  d = str(tmp_path / "killed")
  env = dict(os.environ, PYTHONPATH=ROOT)
  log = open(tmp_path / "stdout.txt", "w")
  p = subprocess.Popen([sys.executable, os.path.join(ROOT, "train.py"), *TINY_FLAGS,
                        "--total_steps=100000", f"--logdir={d}", "--progress=true"], env=env,
                       cwd=ROOT, stdout=log, stderr=subprocess.DEVNULL)
  deadline = time.time() + 300
  while time.time() < deadline and checkpoint.latest_step(os.path.join(d, "checkpoints")) is None:
    time.sleep(0.5)
  time.sleep(1.0)
  p.send_signal(signal.SIGKILL)
  p.wait()
  log.close()
  shown = (tmp_path / "stdout.txt").read_text()
  assert "Failed to import" not in shown  # MJX's optional-backend notice is held back
  assert "steps/s" in shown and "ETA" in shown and "train success" in shown  # the progress line
  step = checkpoint.latest_step(os.path.join(d, "checkpoints"))
  assert step is not None and step < 100000
  # Resume with the uninterrupted run's budget; total_steps may change on resume.
  if step < 300:
    r = run_cli("train.py", *TINY_FLAGS, "--resume", f"--logdir={d}")
    assert r.returncode == 0, r.stderr
    for a, b in zip(_params(f"{d_full}/policy_final"), _params(f"{d}/policy_final")):
      np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_refusals_are_one_line_messages(full_run, tmp_path):
  d, _ = full_run
  r = run_cli("train.py", *TINY_FLAGS, f"--logdir={d}")
  assert r.returncode == 2 and "--resume" in r.stderr and len(r.stderr.strip().splitlines()) == 1
  r = run_cli("train.py", "--num_envs=abc")
  assert r.returncode == 2 and "num_envs" in r.stderr and len(r.stderr.strip().splitlines()) == 1
  r = run_cli("train.py", "--help")
  assert r.returncode == 0 and "--tactile" in r.stdout and "--num_envs" in r.stdout
  # Generated from the config dataclasses: a nested env field, with its docstring and presets.
  assert "--action_noise" in r.stdout and "the paper's" in r.stdout and "gpu: 256" in r.stdout
  r = run_cli("eval.py", "--help")
  assert r.returncode == 0 and "--policy" in r.stdout and "--target_speed_scale" in r.stdout
  r = run_cli("eval.py", f"--policy={d}/policy_final", "--camera=top")
  assert r.returncode == 2 and "--camera=top" in r.stderr and len(r.stderr.strip().splitlines()) == 1
  r = run_cli("train.py", "--warp_speed=9")
  assert r.returncode == 2 and "warp_speed" in r.stderr
  r = run_cli("train.py", "--preset=turbo")
  assert r.returncode == 2 and "--preset=turbo" in r.stderr and "paper" in r.stderr
  r = run_cli("train.py", "--term_scales=1,1")
  assert r.returncode == 2 and "term_scales must have 4 values" in r.stderr and len(r.stderr.strip().splitlines()) == 1
  r = run_cli("train.py", "--actor_hidden=a,b")
  assert r.returncode == 2 and "--actor_hidden must be comma-separated ints" in r.stderr
  r = run_cli("train.py", "--gamma=1.5")
  assert r.returncode == 2 and "gamma" in r.stderr
  r = run_cli("train.py", *TINY_FLAGS, "--tactile=false", "--resume", f"--logdir={d}")
  assert r.returncode == 2 and "different configuration" in r.stderr and "tactile" in r.stderr


@pytest.mark.slow
def test_corrupt_checkpoint_and_policy_are_refused(full_run, tmp_path):
  import shutil
  d_src, _ = full_run
  d = str(tmp_path / "corrupt")
  shutil.copytree(d_src, d)
  latest = os.path.join(d, "checkpoints", "300")
  for root, _, files in os.walk(latest):
    for f in files:
      path = os.path.join(root, f)
      if os.path.getsize(path) > 1000:
        with open(path, "r+b") as fh:
          fh.seek(0)
          fh.write(b"\x00garbage" * 64)
  with pytest.raises(checkpoint.CheckpointError, match="corrupt|unreadable|does not match"):
    runner.train(tiny_config(), d, resume=True, progress=False)
  with open(os.path.join(d, "policy_final", "actor.msgpack"), "r+b") as fh:
    fh.truncate(100)
  with pytest.raises(checkpoint.CheckpointError, match="corrupt"):
    policy_lib.load_policy(os.path.join(d, "policy_final"))
  # A policy.json edited to an unknown network precision is refused, not traced.
  meta_path = os.path.join(d, "policy_best", "policy.json")
  with open(meta_path) as fh:
    meta = json.load(fh)
  assert meta["network_precision"] == ""
  with open(meta_path, "w") as fh:
    json.dump({**meta, "network_precision": "fp8"}, fh)
  with pytest.raises(checkpoint.CheckpointError, match="unknown network_precision 'fp8'"):
    policy_lib.load_policy(os.path.join(d, "policy_best"))
  # A checkpoint restored into another run's state shape is refused by the manifest check.
  other = Trainer(tiny_config(tactile=False), CaptureEnv(tiny_config(tactile=False).env))
  with pytest.raises(checkpoint.CheckpointError, match="another config"):
    checkpoint.restore(os.path.join(d_src, "checkpoints"), other.init(jax.random.PRNGKey(0)))


def test_exact_cli_spelling_parses():
  from mjx_capture.commands import train
  train.define_flags()
  train.FLAGS(["train.py", "--tactile=true", "--num_envs=512"])
  try:
    cfg = train.build_config("/nonexistent")
  finally:
    train.FLAGS.unparse_flags()
  assert cfg.env.tactile is True and cfg.train.num_envs == 512
  assert cfg.train.devices == jax.device_count() and cfg.agent.replay_groups == cfg.train.devices
  assert cfg.agent.batch_size == 1024 and cfg.agent.gamma == 0.99 and cfg.agent.buffer_size == 1_000_000


def test_train_chunk_traces_once_on_capture_env():
  cfg = tiny_config()
  tr = Trainer(cfg, CaptureEnv(cfg.env))
  ts = tr.init(jax.random.PRNGKey(0))
  for _ in range(3):
    ts, _ = tr.train_chunk(ts)
  assert tr.trace_count == 1


def test_a_restored_state_runs_the_programs_a_fresh_one_compiled(tmp_path):
  """A resumed run pays no compile a fresh run of its config has paid: the restored state is
  placed as the fresh one is, so the chunk lowers to the same program (the persistent cache's
  key), and a policy loaded from disk evaluates in the program the run's own policy used."""
  cfg = tiny_config()
  tr = Trainer(cfg, CaptureEnv(cfg.env))
  ts = tr.init()
  checkpoint.save(str(tmp_path), 0, ts, {})
  restored, _ = checkpoint.restore(str(tmp_path), tr.init())
  assert tr.train_chunk.lower(ts).as_text() == tr.train_chunk.lower(restored).as_text()
  key, n = jax.random.PRNGKey(3), cfg.train.eval_episodes
  own = tr.evaluate(tr.policy_params(restored), restored.obs_stats, key, n)
  host = jax.tree.map(np.asarray, (tr.policy_params(restored), restored.obs_stats))  # as load_policy gives
  loaded = tr.evaluate(*host, key, n)
  assert tr._evaluate._cache_size() == 1
  np.testing.assert_array_equal(np.asarray(own["success"]), np.asarray(loaded["success"]))


def test_the_start_state_ahead_is_inits_and_lowers_the_same_chunk():
  """A run's start (init_ahead) traces the chunk from the start state's shapes while the state
  compiles in the background: those shapes lower the chunk to the very program the state does
  (the persistent cache's key) under the program store's signature of it, and the state they
  come with is init's."""
  cfg = tiny_config()
  tr = Trainer(cfg, CaptureEnv(cfg.env))
  shapes, ready = tr.init_ahead()
  state = ready.result()
  assert all(isinstance(x, jax.ShapeDtypeStruct) for x in jax.tree.leaves(shapes))
  assert tr.train_chunk.lower(shapes).as_text() == tr.train_chunk.lower(state).as_text()
  assert tr.trace_count == 1  # jit's own key: the state reused the trace of its shapes
  assert program_store.signature((shapes,)) == program_store.signature((state,))
  for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(tr.init()), strict=True):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert a.sharding == b.sharding


@pytest.mark.slow
def test_eval_cli_renders_video(full_run, tmp_path):
  d, _ = full_run
  out = str(tmp_path / "episode.mp4")
  r = run_cli("eval.py", f"--policy={d}/policy_final", "--episodes=2", f"--video={out}")
  if r.returncode == 2 and "off-screen rendering is unavailable" in r.stderr:
    pytest.skip(r.stderr.strip())  # no OSMesa/EGL here: the message is the tested behaviour
  assert r.returncode == 0, r.stderr
  assert os.path.getsize(out) > 10_000


def test_a_run_that_cannot_fit_is_refused_before_allocation():
  from mjx_capture.training import memory

  class Device:
    device_kind = "Fake GPU"

    def memory_stats(self):
      return {"bytes_limit": 2**30, "bytes_in_use": 0}

  big = preset("cpu", agent={"buffer_size": 10_000_000})
  tr = Trainer(big, CaptureEnv(big.env))
  with pytest.raises(MemoryError, match=r"needs about .* GiB .* but 1.00 GiB of Fake GPU memory is free; "
                                        r"lower --buffer_size"):
    memory.check(tr, device=Device())
  # The estimate is the trainer state's own size (eval_shape), not a formula: the buffer part
  # is exactly its arrays.
  est = memory.estimate(tr)
  obs, act = tr.env.observation_size, tr.env.action_size
  # obs, action, next obs, reward, discount, mask; n-step returns also keep each episode's end.
  per_row = 2 * obs + act + 3 + (1 if big.agent.n_step > 1 else 0)
  assert est["buffer"] == 10_000_000 * 4 * per_row + 8
  small = tiny_config()
  assert memory.check(Trainer(small, CaptureEnv(small.env)), device=Device()) == ""

  class Tight(Device):  # room for the estimate, with less than 10% to spare
    def memory_stats(self):
      return {"bytes_limit": int(est["need"] / 0.95), "bytes_in_use": 0}
  assert memory.check(tr, device=Tight()).startswith("warning: this run needs about")


@pytest.mark.slow
def test_a_run_with_full_checkpoints_moves_as_a_stripped_copy_and_refills_once(full_run, tmp_path, capsys):
  """A portable run (bench/gpu_paper20m.sh PORTABLE=1) keeps full checkpoints where it trains and
  ships a stripped copy: bench/pack_run.sh with STRIP=1 packs the newest checkpoint written again
  without the replay and the envs' state (bench/strip_run.py, training/portable.py), the agent's
  arrays unchanged, and leaves the run folder as it was. Unpacked elsewhere, the copy resumes with
  the run's own flags (checkpoint_buffer=True): it refills once, and its next checkpoint is full
  again, for exact resumes on its new machine."""
  from mjx_capture.training import portable
  from mjx_capture.training.loop import PORTABLE_EXCLUDE

  d_full, _ = full_run
  src = str(tmp_path / "runs" / "kept")
  shutil.copytree(d_full, src)
  cfg = tiny_config()
  fresh = Trainer(cfg, CaptureEnv(cfg.env)).init()
  before, meta = checkpoint.restore(os.path.join(src, "checkpoints"), fresh)
  assert meta["exclude"] == [] and int(np.sum(before.buffer.size)) > 0
  files = lambda d: sorted(os.path.relpath(os.path.join(r, f), d) for r, _, fs in os.walk(d) for f in fs)
  listing = files(src)
  stage_root = tmp_path / "tmp"  # where the strip's copy is staged: removed when packed
  stage_root.mkdir()
  r = subprocess.run(["bash", os.path.join(ROOT, "bench", "pack_run.sh"), src, str(tmp_path / "packed")],
                     capture_output=True, text=True,
                     env={**os.environ, "STRIP": "1", "PYTHON": sys.executable, "TMPDIR": str(stage_root)})
  assert r.returncode == 0, r.stderr
  assert "checkpoint 300 of" in r.stdout and "written without its replay and envs' state" in r.stdout
  assert "(checkpoint 300, stripped)" in r.stdout
  assert os.listdir(stage_root) == []
  assert files(src) == listing
  assert checkpoint.restore(os.path.join(src, "checkpoints"), fresh)[1]["exclude"] == []  # the run's own: full
  with tarfile.open(tmp_path / "packed" / "run.tar.gz") as tar:
    tar.extractall(tmp_path / "elsewhere", filter="data")
  d = str(tmp_path / "elsewhere" / "kept")
  assert checkpoint.complete_steps(os.path.join(d, "checkpoints")) == [300]
  after, meta = checkpoint.restore(os.path.join(d, "checkpoints"), fresh)
  assert meta["exclude"] == list(PORTABLE_EXCLUDE) and int(np.sum(after.buffer.size)) == 0
  for a, b in zip(jax.tree.leaves((before.agent, before.obs_stats, before.key, before.env_steps)),
                  jax.tree.leaves((after.agent, after.obs_stats, after.key, after.env_steps))):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
  with open(os.path.join(d, "config.json")) as f:
    assert json.load(f)["train"]["checkpoint_buffer"] is True  # the run's own flags resume it
  assert portable.strip_newest(d) == (300, False)  # already portable: kept as it is
  capsys.readouterr()
  runner.train(tiny_config(total_steps=400), d, resume=True, progress=True)
  out = capsys.readouterr().out
  assert "resumed without its replay and env state" in out and "refilling the replay with 300 transitions" in out
  ckpt = os.path.join(d, "checkpoints")
  assert checkpoint.complete_steps(ckpt)[-1] == 400
  assert checkpoint.restore(ckpt, fresh)[1]["exclude"] == []  # full again: exact resumes from here
  # In place, on a folder with more checkpoints than orbax keeps by default: only the newest is
  # rewritten, the older ones stay, and nothing is left set aside.
  inplace = os.path.join(str(tmp_path), "inplace")
  shutil.copytree(d_full, inplace)
  ck = os.path.join(inplace, "checkpoints")
  shutil.copytree(os.path.join(ck, "100"), os.path.join(ck, "50"))
  assert checkpoint.complete_steps(ck) == [50, 100, 200, 300]
  assert portable.strip_newest(inplace) == (300, True)
  assert sorted(os.listdir(ck)) == ["100", "200", "300", "50", "best.json"]
  assert checkpoint.restore(ck, fresh)[1]["exclude"] == list(PORTABLE_EXCLUDE)
  assert checkpoint.restore(ck, fresh, step=200)[1]["exclude"] == []


@pytest.mark.slow
def test_a_bufferless_checkpoint_that_kept_the_envs_state_resumes_from_it(full_run, tmp_path, capsys):
  """A checkpoint that left out the replay alone (as bufferless checkpoints were written before
  the envs' state was left out too) restores the envs where they were, refills, and says so
  without claiming a restart: the checkpoint's own list of what it left out decides."""
  d_full, _ = full_run
  d = str(tmp_path / "older")
  shutil.copytree(d_full, d)
  ckpt = os.path.join(d, "checkpoints")
  cfg = tiny_config()
  fresh = Trainer(cfg, CaptureEnv(cfg.env)).init()
  saved, _ = checkpoint.restore(ckpt, fresh)
  for step in checkpoint.complete_steps(ckpt):
    shutil.rmtree(os.path.join(ckpt, str(step)))
  checkpoint.save(ckpt, 300, saved, cfg.to_dict(), exclude=("buffer",))
  restored, meta = checkpoint.restore(ckpt, fresh)
  assert meta["exclude"] == ["buffer"] and int(np.sum(restored.buffer.size)) == 0
  from mjx_capture.training import portable
  assert portable.strip_newest(d) == (300, False)  # bufferless already: its envs' state is kept
  assert checkpoint.restore(ckpt, fresh)[1]["exclude"] == ["buffer"]
  for a, b in zip(jax.tree.leaves(restored.env_state), jax.tree.leaves(saved.env_state)):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
  capsys.readouterr()
  runner.train(tiny_config(total_steps=400), d, resume=True, progress=True)
  out = capsys.readouterr().out
  assert ("resumed without its replay (a checkpoint written without them: --checkpoint_buffer=false or "
          "bench/strip_run.py): refilling the replay with "
          "300 transitions") in out and "restart" not in out
  with open(os.path.join(d, "train.csv")) as f:
    assert [int(r["env_steps"]) for r in csv.DictReader(f)] == [100, 200, 300, 400]
