"""The program store (mjx_capture/program_store.py): a program exported once and loaded by a
later start computes bitwise what the plain jit computes, without tracing; its key moves with
what the program is built from; a damaged entry is refused and traced again."""

import importlib.util
import os
import sys

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_capture import program_store
from mjx_capture.program_store import ProgramKey, ProgramStore
from mjx_capture.task.env import CaptureEnv
from mjx_capture.training.trainer import Trainer


@flax.struct.dataclass
class Pair:
  a: jax.Array
  b: jax.Array


def f(pair, x):
  return Pair(pair.a * x, pair.b + jnp.sum(x)), {"dot": pair.a @ x, "n": jnp.int32(x.shape[0])}


def args(n=5):
  return Pair(jnp.arange(n, dtype=jnp.float32), jnp.float32(2.0)), jnp.linspace(-1.0, 1.0, n)


def key(name="f", n=5, **over):
  kw = {"config": {"lr": 1e-3}, "model_bytes": b"model", "static": None, **over}
  return ProgramKey.of(name, args(n), **kw)


def same(a, b):
  la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
  return jax.tree.structure(a) == jax.tree.structure(b) and all(
      np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True) for x, y in zip(la, lb))


def test_an_exported_program_stored_and_loaded_computes_what_jit_does(tmp_path):
  ProgramStore(tmp_path).save(key(), program_store.export(f, args()))
  store = ProgramStore(tmp_path)  # as a later start sees the folder
  program = store.load(key())
  assert program is not None and store.loaded == ["f"]
  run = program.compile(args())
  assert same(run(*args()), jax.jit(f)(*args()))
  with pytest.raises(TypeError):  # another argument tree than the one stored
    run(args()[0], {"x": args()[1]})


def test_the_key_moves_with_what_the_program_is_built_from():
  base = key().digest
  assert key().digest == base  # deterministic
  assert key("g").digest != base
  assert key(n=6).digest != base  # shapes
  assert key(static=4).digest != base
  assert key(config={"lr": 2e-3}).digest != base
  assert key(model_bytes=b"other model").digest != base
  f64 = ProgramKey.of("f", (args()[0], args()[1].astype(jnp.int32)), config={"lr": 1e-3}, model_bytes=b"model")
  assert f64.digest != base  # dtypes


def test_the_key_covers_the_source_of_classes_from_outside_the_package(tmp_path, monkeypatch):
  path = tmp_path / "my_agent.py"

  def digest_of(text):  # a learner registered from the user's own module, imported as any is
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("my_agent", path)
    mod = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "my_agent", mod)
    spec.loader.exec_module(mod)
    return program_store.source_digest([mod.Agent()])

  one = digest_of("class Agent:\n  lr = 1\n")
  assert one != program_store.source_digest()
  assert digest_of("class Agent:\n  lr = 2\n") != one


@pytest.mark.parametrize("damage", ["flip", "truncate", "foreign"])
def test_a_damaged_entry_is_refused_deleted_and_traced_again(tmp_path, capsys, damage):
  store = ProgramStore(tmp_path)
  assert store.save(key(), program_store.export(f, args()))
  path = store.path(key())
  blob = open(path, "rb").read()
  blob = {"flip": blob[:-10] + bytes([blob[-10] ^ 1]) + blob[-9:], "truncate": blob[: len(blob) // 2],
          "foreign": b"PK\x03\x04 not ours\n" + blob}[damage]
  open(path, "wb").write(blob)
  assert ProgramStore(tmp_path).load(key()) is None
  err = capsys.readouterr().err.strip().splitlines()
  assert len(err) == 1 and path in err[0] and "deleted, tracing it again" in err[0]
  assert not os.path.exists(path)


def test_an_unwritable_folder_warns_once_and_the_run_goes_on(tmp_path, capsys):
  blocker = tmp_path / "file"
  blocker.write_text("not a folder")
  store = ProgramStore(str(blocker / "programs"))
  program = program_store.export(f, args())
  assert not store.save(key(), program) and not store.save(key("g"), program)
  err = capsys.readouterr().err.strip().splitlines()
  assert len(err) == 1 and "cannot write to" in err[0]
  assert store.load(key()) is None


def test_prune_keeps_the_most_recently_used(tmp_path):
  store = ProgramStore(tmp_path, max_entries=2)
  program = program_store.export(f, args())
  for i, name in enumerate(["a", "b", "c"]):
    store.save(key(name), program)
    os.utime(store.path(key(name)), (1000 + i, 1000 + i))
  store.prune()
  assert [store.has(key(n)) for n in "abc"] == [False, True, True]


def test_a_trainer_from_the_store_does_not_trace_and_computes_what_jit_does(tmp_path):
  """The chunk and an evaluation, taken from the store by a second trainer: the chunk is never
  traced, and both give bitwise what a trainer without a store computes."""
  from test_training import tiny_config

  cfg = tiny_config(tactile=True)
  env = CaptureEnv(cfg.env)
  eval_key = jax.random.PRNGKey(3)

  def outputs(trainer, store):
    ts = trainer.init()
    trainer.prepare(ts, [4], store)
    ts, metrics = trainer.run_chunk(ts)
    scores = trainer.evaluate(trainer.policy_params(ts), ts.obs_stats, eval_key, 4)
    return jax.device_get((ts, metrics, scores))

  plain = outputs(Trainer(cfg, env), None)
  first_store = ProgramStore(tmp_path)
  first = outputs(Trainer(cfg, env), first_store)
  assert sorted(first_store.saved) == ["evaluate", "train_chunk"]
  store = ProgramStore(tmp_path)
  trainer = Trainer(cfg, env)
  again = outputs(trainer, store)
  assert sorted(store.loaded) == ["evaluate", "train_chunk"] and store.saved == []
  assert trainer.trace_count == 0  # the chunk came from the store, untraced
  assert same(first, plain) and same(again, plain)
