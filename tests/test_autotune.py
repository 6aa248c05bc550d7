"""The shipped XLA autotuning results (mjx_capture/autotune.py): which file a start loads, when
it loads none, that what ships is XLA's results format for the pinned jaxlib, and how another
card's results are merged in. (Whether loading them shortens a cold start on the card is a
benchmark: bench/gpu_session39.sh and gpu_session40.sh, bench/RESULTS.md.)"""

import os
import re
import subprocess
import sys
from importlib import metadata
from types import SimpleNamespace

import pytest

from mjx_capture import autotune, compile_cache

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BASE = "--xla_gpu_triton_gemm_any=true"


@pytest.fixture
def shipped(tmp_path, monkeypatch):
  """A folder holding a results file for the installed jaxlib, on a machine with a CUDA plugin."""
  path = tmp_path / f"jaxlib-{metadata.version('jaxlib')}.textproto"
  path.write_text("")
  monkeypatch.setattr(autotune, "cuda_plugin_installed", lambda: True)
  monkeypatch.setenv("XLA_FLAGS", BASE)
  return str(tmp_path), str(path)


def test_a_start_loads_the_file_for_its_jaxlib(shipped):
  folder, path = shipped
  assert autotune.enable(folder) == path
  assert os.environ["XLA_FLAGS"] == f"{BASE} {autotune.LOAD_FLAG}={path}"


@pytest.mark.parametrize("flag", autotune.USER_FLAGS)
def test_autotuning_options_of_the_users_own_keep_the_file_out(shipped, monkeypatch, flag):
  folder, _ = shipped
  monkeypatch.setenv("XLA_FLAGS", f"{BASE} {flag}=4")
  assert autotune.enable(folder) is None and os.environ["XLA_FLAGS"] == f"{BASE} {flag}=4"


def test_no_file_for_this_jaxlib_or_no_cuda_plugin_loads_nothing(shipped, monkeypatch, tmp_path):
  folder, path = shipped
  other = tmp_path / "other"
  other.mkdir()
  (other / "jaxlib-0.0.1.textproto").write_text("")  # another release's keys
  assert autotune.enable(str(other)) is None and os.environ["XLA_FLAGS"] == BASE
  monkeypatch.setattr(autotune, "cuda_plugin_installed", lambda: False)  # a CPU-only install
  assert autotune.enable(folder) is None and os.environ["XLA_FLAGS"] == BASE


def test_the_cuda_plugin_is_found_by_its_distribution(monkeypatch):
  from mjx_capture import program_store

  for names, found in ((("jax", "jaxlib", "jax_cuda12_plugin"), True), (("jax", "jaxlib", "numpy"), False)):
    monkeypatch.setattr(metadata, "distributions",
                        lambda names=names: [SimpleNamespace(metadata={"Name": n}, version="1") for n in names])
    program_store._versions.cache_clear()  # a scan cached per process
    assert autotune.cuda_plugin_installed() == found, names
  program_store._versions.cache_clear()


def test_a_path_with_a_space_is_left_out(tmp_path, monkeypatch):
  """XLA splits $XLA_FLAGS at whitespace: such a path would abort the start."""
  folder = tmp_path / "a b"
  folder.mkdir()
  (folder / f"jaxlib-{metadata.version('jaxlib')}.textproto").write_text("")
  monkeypatch.setattr(autotune, "cuda_plugin_installed", lambda: True)
  monkeypatch.setenv("XLA_FLAGS", BASE)
  assert autotune.enable(str(folder)) is None and os.environ["XLA_FLAGS"] == BASE


def test_the_compilation_cache_brings_the_file_and_turning_it_off_does_not(shipped, monkeypatch, tmp_path):
  import jax

  folder, path = shipped
  monkeypatch.setattr(autotune, "FOLDER", folder)
  was = (jax.config.jax_enable_compilation_cache, jax.config.jax_compilation_cache_dir)
  try:
    compile_cache.enable("")
    assert os.environ["XLA_FLAGS"] == BASE
    compile_cache.enable(str(tmp_path / "cache"))
    assert os.environ["XLA_FLAGS"] == f"{BASE} {autotune.LOAD_FLAG}={path}"
    compile_cache.enable(str(tmp_path / "cache"))  # a second call (another command in the process)
    assert os.environ["XLA_FLAGS"] == f"{BASE} {autotune.LOAD_FLAG}={path}"  # adds it once
  finally:
    jax.config.update("jax_enable_compilation_cache", was[0])
    jax.config.update("jax_compilation_cache_dir", was[1])


def test_what_ships_is_xla_results_for_the_pinned_jaxlib():
  """Each shipped file is named for a jaxlib pyproject.toml pins (a version bump must dump a
  new one, since another release would load none) and holds XLA's autotuning results as text:
  entries keyed by a card (its description's hash), a fusion's HLO fingerprint and the code
  generator's version, each with the kernel configuration chosen."""
  pins = set(re.findall(r'"jax==([0-9.]+)', open(os.path.join(ROOT, "pyproject.toml")).read()))  # jaxlib follows jax
  files = sorted(os.listdir(autotune.FOLDER)) if os.path.isdir(autotune.FOLDER) else []
  assert pins and files, "no autotuning results ship with the package"
  for name in files:
    assert name in {f"jaxlib-{v}.textproto" for v in pins}, (name, pins)
    text = open(os.path.join(autotune.FOLDER, name)).read()
    blocks = re.split(r"^entries \{$", text, flags=re.M)
    assert blocks[0].strip() == "" and len(blocks) > 100, name  # nothing but entries, hundreds of them
    for b in blocks[1:]:
      assert re.search(r'device: "[0-9a-f]+"', b) and re.search(r'hlo_fingerprint: "[0-9a-f]+"', b), b[:300]
      assert "codegen_version: " in b and "optimal_config {" in b and re.search(r"backend: [A-Z_]+", b), b[:300]


def test_xla_on_the_cpu_starts_with_the_flag():
  """The flag is XLA's own (an unknown one aborts a process): a CPU start given it runs."""
  path = autotune.shipped_file() or os.path.join(autotune.FOLDER, "absent.textproto")
  code = "import jax.numpy as jnp; print(float(jnp.ones(3).sum()))"
  r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                     env={**os.environ, "XLA_FLAGS": f"{autotune.LOAD_FLAG}={path}", "JAX_PLATFORMS": "cpu"})
  assert r.returncode == 0 and r.stdout.strip() == "3.0", r.stderr[-2000:]


def _entry(device: str, fingerprint: str, backend: str = "NATIVE_EMITTER") -> str:
  return (f'entries {{\n  key {{\n    target {{\n      device: "{device}"\n      hlo_fingerprint: "{fingerprint}"\n'
          f'    }}\n    environment {{\n      codegen_version: "fe9062d0fff82a66"\n    }}\n  }}\n'
          f'  value {{\n    optimal_config {{\n      backend: {backend}\n    }}\n  }}\n}}\n')


def test_merging_keeps_every_entry_once_and_the_first_files_choice():
  """A new card's dump merged into the shipped file (bench/gpu_session40.sh): the other card's
  entries are added, an entry both hold (same card, fusion and code generator) stays the first's."""
  shipped = _entry("aa", "01") + _entry("aa", "02")
  dump = _entry("bb", "01") + _entry("aa", "02", backend="CUBLAS") + _entry("bb", "03")
  merged = autotune.merge(shipped, dump)
  assert merged == shipped + _entry("bb", "01") + _entry("bb", "03")
  assert autotune.devices(merged) == {"aa": 2, "bb": 2}
  assert autotune.merge(merged, shipped, dump) == merged  # merging again adds nothing
  # A refresh puts the new dump first: its choice wins.
  assert autotune.merge(dump, shipped) == dump + _entry("aa", "01")
  # The whole key decides: a key field beyond card, fusion and code generator (a later release's)
  # makes an entry of its own.
  other = _entry("aa", "01").replace('hlo_fingerprint: "01"\n', 'hlo_fingerprint: "01"\n      version: 2\n')
  assert other != _entry("aa", "01") and autotune.merge(shipped, other) == shipped + other


def _shipped_files():
  return sorted(os.path.join(autotune.FOLDER, n) for n in os.listdir(autotune.FOLDER) if n.endswith(".textproto"))


def test_the_shipped_file_holds_both_cards_and_merges_with_itself_unchanged():
  """Each shipped file is its own merge (no entry twice), counted as a regex counts it; the
  jaxlib's holds the H200's and the H100's entries (sessions 39 and 40)."""
  for path in _shipped_files():
    with open(path) as f:
      text = f.read()
    assert autotune.merge(text, text) == text, path
    counts = autotune.devices(text)
    assert sum(counts.values()) == len(re.findall(r"^entries \{$", text, flags=re.M))
    assert set(counts) == set(re.findall(r'device: "([0-9a-f]+)"', text))
  with open(os.path.join(autotune.FOLDER, "jaxlib-0.11.2.textproto")) as f:
    counts = autotune.devices(f.read())
  assert counts == {"ed0e56ab8b2a0ecb": 448, "699b92c0fb30cb16": 449}  # H200, H100 80GB HBM3


@pytest.mark.parametrize("text, problem", [
    ("# a comment\n", "unexpected line"),
    (_entry("aa", "01")[:-2], "not closed"),
    (_entry("aa", "01")[:-2] + _entry("aa", "02"), "not closed"),  # an entry opened inside one
    ("entries {\n  value {\n  }\n}\n", "no key"),
    ("entries {\n  key {\n    target {\n    }\n  }\n}\n", "no device or hlo_fingerprint"),
])
def test_a_file_that_is_not_autotuning_results_is_refused(text, problem):
  with pytest.raises(ValueError, match=problem):
    autotune.merge(text)


def test_a_closing_brace_with_trailing_space_still_ends_its_entry():
  spaced = _entry("aa", "01").replace("\n}\n", "\n} \n") + _entry("aa", "02")
  assert autotune.devices(spaced) == {"aa": 2}


def test_the_merge_command_writes_the_merged_file_or_one_line(tmp_path):
  a, b = tmp_path / "a.textproto", tmp_path / "b.textproto"
  a.write_text(_entry("aa", "01"))
  b.write_text(_entry("bb", "01"))
  cmd = [sys.executable, "-m", "mjx_capture.autotune"]
  run = lambda *args: subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=60, cwd=ROOT)
  r = run(str(a), str(b))
  assert r.returncode == 0 and r.stdout == _entry("aa", "01") + _entry("bb", "01"), r.stderr
  # --out may name an input: it is read before the merged file replaces it.
  r = run(str(a), str(b), f"--out={a}")
  assert r.returncode == 0 and r.stdout == "" and a.read_text() == _entry("aa", "01") + _entry("bb", "01"), r.stderr
  assert sorted(os.listdir(tmp_path)) == ["a.textproto", "b.textproto"]  # no temporary file left
  binary = tmp_path / "results.pb"  # the binary form XLA also writes (a .pb name): not this text
  binary.write_bytes(b"\n\x8f\xd0\xff" * 8)
  empty = tmp_path / "empty.textproto"  # what `SHIPPED DUMP > SHIPPED` reads: the shell emptied it
  empty.write_text("")
  folder = tmp_path / "folder"
  folder.mkdir()
  readme = os.path.join(ROOT, "README.md")
  for args, problem in (([str(a), str(tmp_path / "none")], "none: [Errno 2] No such file"),
                        ([str(a), readme, f"--out={a}"], "README.md: not an autotuning results file"),
                        ([str(binary)], "results.pb: 'utf-8' codec can't decode"),
                        ([str(b), str(empty), f"--out={a}"], "empty.textproto: no autotuning entries"),
                        ([], "usage"), (["--help"], "usage"), ([str(a), "--out="], "usage"),
                        ([str(a), f"--out={b}", f"--out={a}"], "usage"),
                        ([str(a), f"--out={tmp_path / 'no' / 'such' / 'x'}"], "cannot write"),
                        ([str(a), f"--out={folder}"], "cannot write")):
    r = run(*args)
    assert r.returncode == 2 and problem in r.stderr and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)
  # A refused merge leaves its files alone and no temporary file behind (also where the rename failed).
  assert a.read_text() == _entry("aa", "01") + _entry("bb", "01") and b.read_text() == _entry("bb", "01")
  assert sorted(os.listdir(tmp_path)) == ["a.textproto", "b.textproto", "empty.textproto", "folder", "results.pb"]
  assert os.listdir(folder) == []


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_the_merge_command_reports_a_full_stdout_in_one_line(tmp_path):
  a = tmp_path / "a.textproto"
  a.write_text(_entry("aa", "01") + _entry("aa", "02"))
  with open("/dev/full", "w") as full:
    r = subprocess.run([sys.executable, "-m", "mjx_capture.autotune", str(a)], stdout=full, stderr=subprocess.PIPE,
                       text=True, timeout=60, cwd=ROOT)
  assert r.returncode == 2 and "cannot write the merged file to stdout" in r.stderr, r.stderr
  assert len(r.stderr.strip().splitlines()) == 1, r.stderr
