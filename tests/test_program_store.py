"""The program store (mjx_capture/program_store.py): a program exported once and loaded by a
later start computes bitwise what the plain jit computes, without tracing; its key moves with
what the program is built from; a damaged entry is refused and traced again."""

import dataclasses
import hashlib
import importlib.util
import json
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
  run = program.lower(args()).compile()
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
  as_int = ProgramKey.of("f", (args()[0], args()[1].astype(jnp.int32)), config={"lr": 1e-3}, model_bytes=b"model")
  assert as_int.digest != base  # dtypes
  weak = Pair(jnp.arange(5, dtype=jnp.float32), jnp.array(2.0))
  assert jax.typeof(weak.b).weak_type and not jax.typeof(args()[0].b).weak_type
  assert ProgramKey.of("f", (weak, args()[1]), config={"lr": 1e-3}, model_bytes=b"model").digest != base
  before = jax.config.jax_default_matmul_precision
  try:  # a JAX setting that changes the program
    jax.config.update("jax_default_matmul_precision", "bfloat16" if before != "bfloat16" else "highest")
    assert key().digest != base
  finally:
    jax.config.update("jax_default_matmul_precision", before)
  assert key().digest == base
  parts = json.loads(key().parts)  # versions and devices are in it
  assert parts["versions"]["jax"] == jax.__version__ and parts["devices"][0] == jax.devices()[0].client.platform


def test_the_key_covers_the_users_own_modules(tmp_path, monkeypatch):
  """A learner (or its helper) imported from the user's own module is hashed whole, and an
  edit of it changes the key."""
  path = tmp_path / "my_agent.py"
  before = program_store.source_digest()

  def digest_of(text):
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("my_agent", path)
    mod = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "my_agent", mod)
    spec.loader.exec_module(mod)
    return program_store.source_digest([mod.Agent()])

  one = digest_of("class Agent:\n  lr = 1\n")
  assert one != before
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
  """Saving beyond max_entries deletes the least recently used; a load counts as a use."""
  store = ProgramStore(tmp_path, max_entries=2)
  program = program_store.export(f, args())
  for i, name in enumerate(["a", "b"]):
    store.save(key(name), program)
    os.utime(store.path(key(name)), (1000 + i, 1000 + i))
  assert store.load(key("a")) is not None  # now the most recent of the two
  store.save(key("c"), program)
  assert [store.has(key(n)) for n in "abc"] == [True, False, True]


def test_a_checksummed_entry_that_does_not_unpickle_is_refused(tmp_path, capsys):
  store = ProgramStore(tmp_path)
  payload = b"\x80\x05not a pickle"
  os.makedirs(tmp_path, exist_ok=True)
  with open(store.path(key()), "wb") as fh:
    fh.write(program_store.MAGIC + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload)
  assert store.load(key()) is None and not store.has(key())
  assert "it does not load" in capsys.readouterr().err


def test_what_cannot_be_keyed_or_exported_is_traced_as_without_a_store(tmp_path, capsys):
  """A host callback (which jax.export cannot serialize) and a class without a source file
  (defined by exec, as in `python -c`): None, one warning each, nothing stored."""
  store = ProgramStore(tmp_path)

  def with_callback(x):
    return jax.pure_callback(lambda v: np.asarray(v) * 2, jax.ShapeDtypeStruct(x.shape, x.dtype), x)
  got = program_store.find_or_export(store, lambda: key("cb"), with_callback, (jnp.ones(3),))
  assert got is None and not store.has(key("cb"))
  assert "cb cannot be exported" in capsys.readouterr().err
  scope = {"__name__": "typed_in_a_cell"}  # a module with no file, as `python -c` or a notebook makes
  exec("class Agent:\n  pass\n", scope)
  got = program_store.find_or_export(
      store, lambda: ProgramKey.of("g", args(), config={}, model_bytes=b"", code_objects=[scope["Agent"]()]), f, args())
  err = capsys.readouterr().err.strip().splitlines()
  assert got is None and len(err) == 1 and "has no source file" in err[0]


def test_a_trainer_from_the_store_does_not_trace_and_computes_what_jit_does(tmp_path, capsys):
  """The chunk and an evaluation, taken from the store by a second trainer: the chunk is never
  traced, and both give bitwise what a trainer without a store computes."""
  from test_training import tiny_config

  cfg = tiny_config()  # the tiny run's config (tactile): test_training.py's run has its programs compiled
  env = CaptureEnv(cfg.env)
  eval_key = jax.random.PRNGKey(3)

  def outputs(trainer, store):
    ts = trainer.init()
    trainer.prepare(ts, [4], store)
    ts, first = trainer.run_chunk(ts)
    ts, metrics = trainer.run_chunk(ts)  # the stored chunk takes its own output
    scores = trainer.evaluate(trainer.policy_params(ts), ts.obs_stats, eval_key, 4)
    return jax.device_get((ts, first, metrics, scores))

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
  assert "program store" not in capsys.readouterr().err  # no fallback to plain jit on the way


def test_the_fields_left_out_of_the_key_do_not_change_the_chunk():
  """config.UNTRACED_TRAIN_FIELDS: the lowered chunk is the same text when every one of them
  changes (the store leaves them out of its keys)."""
  from test_training import tiny_config

  from mjx_capture.config import UNTRACED_TRAIN_FIELDS, preset

  cfg = tiny_config()
  changed = {"seed": 7, "total_steps": 12_345, "eval_every": 999, "eval_episodes": 9, "heldout_episodes": 33,
             "checkpoint_every": 77, "keep_checkpoints": 5, "checkpoint_buffer": False, "time_limit_s": 11.0,
             "select_on": "clean_success_rate"}
  assert set(changed) == set(UNTRACED_TRAIN_FIELDS)
  other = preset("cpu", env=cfg.env.to_dict(), agent=cfg.agent.to_dict() if hasattr(cfg.agent, "to_dict") else
                 dataclasses.asdict(cfg.agent), train={**dataclasses.asdict(cfg.train), **changed})

  def chunk_text(c):
    trainer = Trainer(c, CaptureEnv(c.env))
    jax.clear_caches()
    return trainer.train_chunk.lower(trainer.init()).as_text()
  assert chunk_text(cfg) == chunk_text(other)
