"""XLA's autotuning results shipped with the package, so that a cold start on a card we measured
does not time its kernels again.

The first time XLA compiles a program for an NVIDIA GPU it times candidate kernels: for each
matrix product (GEMM autotuning) and for many fusions (which emitter, which tiling). JAX's
persistent cache (compile_cache.py) then keeps the compiled program, so only a start whose cache
is empty pays for it: a fresh machine, a cleared cache, a new version. XLA can write the results
it found (`--xla_gpu_dump_autotune_results_to`) and read them back
(`--xla_gpu_load_autotune_results_from`): what the file holds is not timed again, what it lacks
(another card, program or shape) is autotuned as usual. An entry is keyed by a hash of the card,
the fusion's HLO fingerprint and the code generator's version, so one file can hold the entries
of every card measured, and a card it does not hold finds none. The format and the keys belong to
one XLA release, so the file is named for the jaxlib it was written with
(`autotune_results/jaxlib-<version>.textproto`) and another jaxlib loads none. A cold start of
`train.py --preset=gpu` reached its first chunk in 48.0 s with the file against 73.3 and 73.8 s
without it on an H200 (session 39), and in 42.5 and 29.0 s against 45.5 and 48.4 s on an H100
(session 40; bench/RESULTS.md).

What ships: the entries of `--preset=gpu`'s programs on two cards, under
`XLA_FLAGS=--xla_gpu_triton_gemm_any=true` (README's GPU setting; other flags fuse differently):
an NVIDIA H200's 448 (bench/gpu_session39.sh) and an NVIDIA H100 80GB HBM3's 449
(bench/gpu_session40.sh), each about 420 choices of a fusion's emitter and 26 of a matrix
product's kernel. An edit of the learner or the env changes some fusions, whose entries then
miss and are autotuned as before; a card the file lacks finds none of its own and starts as
without it (an H100 given the H200's entries alone started as one given none, one start each,
session 40). To add a card, run bench/gpu_session40.sh on it and merge its dump into the file
for the jaxlib: `python -m mjx_capture.autotune SHIPPED DUMP --out=SHIPPED` (merge, below, also
says how to refresh a card).

On with JAX's persistent cache (compile_cache.enable), off with `--compile_cache=` or where
$XLA_FLAGS already sets an autotuning option itself: `--xla_gpu_autotune_level=4`, XLA's default
level, keeps the file out and the cache on (XLA refuses a file it cannot read at the first
compile, so that is also the way past a broken one). The flag and its path are part of
$XLA_FLAGS, which JAX's cache and the program store key on: a CUDA install's entries from before
the file shipped miss once, and two checkouts (two paths) no longer share entries.
"""

from __future__ import annotations

import collections
import os
import sys
from typing import Optional

FOLDER = os.path.join(os.path.dirname(os.path.abspath(__file__)), "autotune_results")
LOAD_FLAG = "--xla_gpu_load_autotune_results_from"
# $XLA_FLAGS options that mean the user runs autotuning their own way: the shipped file stays out.
USER_FLAGS = (LOAD_FLAG, "--xla_gpu_dump_autotune_results_to", "--xla_gpu_autotune_level")


def shipped_file(folder: Optional[str] = None) -> Optional[str]:
  """The shipped results for the installed jaxlib (in `folder`, by default the package's), or None."""
  from mjx_capture import program_store  # its one scan of the installed distributions

  version = program_store.versions().get("jaxlib")
  if version is None:
    return None
  path = os.path.join(folder or FOLDER, f"jaxlib-{version}.textproto")
  return path if os.path.isfile(path) else None


def cuda_plugin_installed() -> bool:
  """Whether JAX can run on an NVIDIA GPU here (its CUDA plugin is installed): without it the
  flag would do nothing but change $XLA_FLAGS, which JAX's cache keys on."""
  from mjx_capture import program_store  # its distribution scan names the plugins (PEP 503 names)

  return any(name.startswith("jax-cuda") for name in program_store.versions())


def enable(folder: Optional[str] = None) -> Optional[str]:
  """Before JAX starts its backends (XLA reads $XLA_FLAGS then): points XLA at the shipped
  results for this jaxlib, where there are some and JAX has a CUDA plugin; returns the file, or
  None where nothing was added (also where its path holds a space, which would split the flag)."""
  flags = os.environ.get("XLA_FLAGS", "")
  if any(f in flags for f in USER_FLAGS) or not cuda_plugin_installed():
    return None
  path = shipped_file(folder)
  if path is None or any(c.isspace() for c in path):
    return None
  os.environ["XLA_FLAGS"] = f"{flags} {LOAD_FLAG}={path}".strip()
  return path


def _entries(text: str) -> list[str]:
  """The top-level `entries { ... }` blocks of an AutotuneResults textproto, in order (XLA writes
  each one opening and closing at column 0, its fields indented)."""
  blocks, current = [], None
  for line in text.splitlines():
    if current is None:
      if line.startswith("entries {"):
        current = [line]
      elif line.strip():
        raise ValueError(f"not an autotuning results file: unexpected line {line.strip()[:60]!r}")
    elif line.startswith("entries {"):
      raise ValueError("not an autotuning results file: an entry is not closed")
    else:
      current.append(line)
      if line.rstrip() == "}":
        blocks.append("\n".join(current))
        current = None
  if current is not None:
    raise ValueError("not an autotuning results file: an entry is not closed")
  return blocks


def _key(block: str) -> tuple[str, str]:
  """(the card's hash, the entry's whole `key { ... }` as one line): XLA looks an entry up by
  all of its key (the card, the HLO fingerprint, the code generator's version, and whatever a
  later release adds), so two entries are one where the whole key is the same."""
  lines = block.splitlines()
  start = next((i for i, ln in enumerate(lines) if ln.strip() == "key {"), None)
  if start is None:
    raise ValueError("not an autotuning results file: an entry has no key")
  depth, key = 0, []
  for ln in lines[start:]:
    key.append(ln.strip())
    depth += ln.count("{") - ln.count("}")
    if depth == 0:
      break
  fields = dict(ln.partition(": ")[::2] for ln in key if ": " in ln)
  if "device" not in fields or "hlo_fingerprint" not in fields:
    raise ValueError("not an autotuning results file: an entry's key has no device or hlo_fingerprint")
  return fields["device"].strip('"'), " ".join(key)


def _parsed(text: str) -> list[tuple[tuple[str, str], str]]:
  """(key, block) of each entry of a results file, in order: one parse, for merging and counting."""
  return [(_key(block), block) for block in _entries(text)]


def _joined(files: list[list[tuple[tuple[str, str], str]]]) -> str:
  """The entries of parsed files, each key once, the first file's where two share it."""
  kept: dict[tuple[str, str], str] = {}
  for entries in files:
    for key, block in entries:
      kept.setdefault(key, block)
  return "".join(block + "\n" for block in kept.values())


def merge(*texts: str) -> str:
  """One results file from several: every entry once, in the order met, the first text's where
  two share a key. To add a card: `python -m mjx_capture.autotune SHIPPED DUMP --out=SHIPPED`.
  To refresh a card already in the file, put its new dump first (DUMP SHIPPED): its new choices
  win, and the entries of fusions it no longer compiles stay (never looked up; the file grows)."""
  return _joined([_parsed(text) for text in texts])


def devices(text: str) -> dict[str, int]:
  """Entries per card hash in a results file."""
  return dict(collections.Counter(device for (device, _), _ in _parsed(text)))


USAGE = ("usage: python -m mjx_capture.autotune FILE... [--out=PATH] (merges XLA autotuning results files; "
         "a FILE named -x is ./-x)")
PROG = "mjx_capture.autotune"


def main(argv: list[str]) -> int:
  """`python -m mjx_capture.autotune FILE... [--out=PATH]`: the files merged, to PATH (written
  whole, then renamed over it, so PATH may be one of the FILEs) or to stdout. Exit 2 with one
  line on stderr (cli.fail) for bad input: a file that is missing, not text, not XLA's results or
  holds no entry (what `SHIPPED DUMP > SHIPPED` would read, the shell having emptied SHIPPED)."""
  from mjx_capture import cli  # imports no jax

  outs = [a[len("--out="):] for a in argv if a.startswith("--out=")]
  paths = [a for a in argv if not a.startswith("--out=")]
  if not paths or any(a.startswith("-") for a in paths) or len(outs) > 1 or "" in outs:
    cli.fail(USAGE, PROG)
  files = []
  for path in paths:
    try:
      with open(path, encoding="utf-8") as f:
        files.append(_parsed(f.read()))
    except (OSError, UnicodeDecodeError, ValueError) as err:
      cli.fail(f"{path}: {err}", PROG)
    if not files[-1]:
      cli.fail(f"{path}: no autotuning entries in it", PROG)
  merged = _joined(files)
  if not outs:
    try:
      sys.stdout.write(merged)
      sys.stdout.flush()
    except BrokenPipeError:
      raise  # a reader that stopped early: cli.reader_may_stop_early's case
    except OSError as err:
      cli.fail(f"cannot write the merged file to stdout: {err}", PROG)
    return 0
  out = outs[0]
  tmp = f"{out}.tmp{os.getpid()}"
  try:
    with open(tmp, "w", encoding="utf-8") as f:
      f.write(merged)
    os.replace(tmp, out)
  except OSError as err:
    try:
      os.remove(tmp)
    except OSError:
      pass  # never created
    cli.fail(f"cannot write {out}: {err}", PROG)
  return 0


if __name__ == "__main__":
  from mjx_capture import cli

  with cli.reader_may_stop_early():
    raise SystemExit(main(sys.argv[1:]))
