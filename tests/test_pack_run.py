"""bench/pack_run.sh: a run folder packed to move to another machine (the device's calls bring
back files of 16 MiB at most): the newest complete checkpoint and what a resume reads, nothing
else, split where larger than a part, and whole again when the parts are joined; and
bench/gpu_paper20m.sh's run folder and command for such a run (DRY_RUN). (That a packed bufferless
run resumes: tests/test_training.py.)"""

import io
import os
import subprocess
import sys
import tarfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACK = os.path.join(ROOT, "bench", "pack_run.sh")


def _write(path, data=b"x"):
  os.makedirs(os.path.dirname(path), exist_ok=True)
  with open(path, "wb") as f:
    f.write(data)


def _pack(run, out, *part):
  return subprocess.run(["bash", PACK, str(run), str(out), *part], capture_output=True, text=True)


def _members(out):
  parts = sorted(n for n in os.listdir(out) if n.startswith("run.tar.gz"))
  joined = b"".join(open(os.path.join(out, n), "rb").read() for n in parts)
  with tarfile.open(fileobj=io.BytesIO(joined), mode="r:gz") as tar:
    return parts, {m.name: (tar.extractfile(m).read() if m.isfile() else None) for m in tar.getmembers()}


def test_only_the_newest_complete_checkpoint_and_what_a_resume_reads_are_packed(tmp_path):
  run = tmp_path / "runs" / "r"
  for step in ("100", "2000", "300"):  # newest by number, not by name
    _write(run / "checkpoints" / step / "state" / "leaves", step.encode())
  os.makedirs(run / "checkpoints" / "2000" / "empty")  # orbax's folders come along even if empty
  _write(run / "checkpoints" / "3000.orbax-checkpoint-tmp-12" / "state" / "leaves")  # an unfinished write
  _write(run / "checkpoints" / "best.json", b"{}")
  for name in ("config.json", "train.csv", "eval.csv", "policy_best/params.msgpack",
               "seed1/policy_final/params.msgpack", ".lock"):
    _write(run / name)
  r = _pack(run, tmp_path / "out")
  assert r.returncode == 0, r.stderr
  assert "checkpoint 2000" in r.stdout
  parts, members = _members(tmp_path / "out")
  assert parts == ["run.tar.gz"]
  files = {n for n, data in members.items() if data is not None}
  assert files == {"r/checkpoints/2000/state/leaves", "r/checkpoints/best.json", "r/config.json",
                   "r/train.csv", "r/eval.csv", "r/policy_best/params.msgpack",
                   "r/seed1/policy_final/params.msgpack"}
  assert members["r/checkpoints/2000/state/leaves"] == b"2000"
  assert "r/checkpoints/2000/empty" in members


def test_a_large_run_comes_in_parts_that_join_to_the_whole(tmp_path):
  run = tmp_path / "r"
  payload = os.urandom(5000)  # incompressible: the archive is larger than a 2 KiB part
  _write(run / "checkpoints" / "7" / "state" / "leaves", payload)
  out = tmp_path / "out"
  _write(out / "run.tar.gz.part-09", b"stale")  # a previous pack's parts are replaced
  r = _pack(run, out, "2K")
  assert r.returncode == 0, r.stderr
  parts, members = _members(out)
  assert len(parts) == 3 and all(p.startswith("run.tar.gz.part-0") for p in parts), parts
  assert all(os.path.getsize(out / p) <= 2048 for p in parts)
  assert members["r/checkpoints/7/state/leaves"] == payload


def test_a_bad_part_size_or_a_pack_past_the_calls_limit_is_refused_in_one_line(tmp_path):
  run = tmp_path / "r"
  _write(run / "checkpoints" / "7" / "state" / "leaves", os.urandom(5000))
  for part in ("15MB", "2KiB", "0", "lots"):  # sizes numfmt does not read as bytes, or none
    r = _pack(run, tmp_path / "out", part)
    assert r.returncode == 2 and r.stderr.strip() == f"pack_run.sh: PART={part}: a size such as 15M", r.stderr
  r = subprocess.run(["bash", PACK, str(run), str(tmp_path / "out")], capture_output=True, text=True,
                     env={**os.environ, "MAX_BYTES": "4K"})
  assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "more than MAX_BYTES=4K" in r.stderr
  assert os.listdir(tmp_path / "out") == []  # nothing half-made comes back
  r = _pack(str(run) + "/", tmp_path / "out2")  # a trailing slash names the same folder
  assert r.returncode == 0, r.stderr
  assert "r/checkpoints/7/state/leaves" in _members(tmp_path / "out2")[1]


def test_a_bad_strip_value_or_a_checkpoint_that_cannot_be_stripped_is_refused_in_one_line(tmp_path):
  """STRIP=1 stages a copy and rewrites its checkpoint (bench/strip_run.py: a real one in
  tests/test_training.py); a folder that is no run (no config.json) is refused, the strip's own
  line above pack_run.sh's, and nothing comes back."""
  run = tmp_path / "r"
  _write(run / "checkpoints" / "7" / "state" / "leaves")
  r = subprocess.run(["bash", PACK, str(run), str(tmp_path / "out")], capture_output=True, text=True,
                     env={**os.environ, "STRIP": "yes"})
  assert r.returncode == 2 and r.stderr.strip() == "pack_run.sh: STRIP=yes: 0 or 1", r.stderr
  r = subprocess.run(["bash", PACK, str(run), str(tmp_path / "out")], capture_output=True, text=True,
                     env={**os.environ, "STRIP": "1", "PYTHON": sys.executable})
  lines = r.stderr.strip().splitlines()[-2:]  # the strip's, then pack_run.sh's (an import may say more above)
  assert r.returncode == 2 and len(lines) == 2, r.stderr
  assert lines[0].startswith("strip_run.py: error: ") and "config.json cannot be read as a run config" in lines[0]
  assert lines[1] == f"pack_run.sh: the checkpoint of {run} could not be stripped (above)"
  assert os.listdir(tmp_path / "out") == []
  assert os.listdir(run / "checkpoints" / "7" / "state") == ["leaves"]  # the run folder as it was


def test_a_folder_without_a_complete_checkpoint_is_refused_in_one_line(tmp_path):
  run = tmp_path / "r"
  _write(run / "checkpoints" / "5.orbax-checkpoint-tmp-1" / "x")
  r = _pack(run, tmp_path / "out")
  assert r.returncode == 2 and r.stderr.strip() == f"pack_run.sh: {run} holds no complete checkpoint"
  assert not (tmp_path / "out").exists()


def _paper20m(**env):
  settings = ("TACTILE", "PRECISION", "ENDING_S", "EXTRA", "TAG", "SEEDS", "PORTABLE", "DRY_RUN")
  clean = {k: v for k, v in os.environ.items() if k not in settings}  # none inherited from the caller
  return subprocess.run(["bash", os.path.join(ROOT, "bench", "gpu_paper20m.sh")], capture_output=True, text=True,
                        env={**clean, "DRY_RUN": "1", **env})


def test_gpu_paper20m_names_a_portable_several_seed_run_apart_and_keeps_full_checkpoints_on_the_machine():
  """A portable run trains with full checkpoints (exact resumes on the warm machine); only the copy
  each call packs is stripped (STRIP=1, below)."""
  r = _paper20m(TACTILE="false", SEEDS="3", PORTABLE="1")
  assert r.returncode == 0, r.stderr
  folder, command = r.stdout.strip().splitlines()
  assert folder == "runs/paper20m_tactile_false_seeds3_portable"
  assert command.split() == ["train.py", "--preset=paper", "--tactile=false", "--num_envs=512",
                             "--total_steps=20000000", "--heldout_episodes=1000", "--network_precision=default",
                             f"--logdir={folder}", "--seeds=3"]
  r = _paper20m(EXTRA="--obs_norm=true", TAG="obsnorm")  # the plain form keeps its folder
  assert r.stdout.splitlines()[0] == "runs/paper20m_tactile_true_obsnorm" and "--seeds" not in r.stdout


def test_gpu_paper20m_refuses_a_bad_seed_count_or_portable_value_in_one_line():
  for env, says in (({"SEEDS": "0"}, "SEEDS=0: a whole number of seeds, 1 or more"),
                    ({"SEEDS": "two"}, "SEEDS=two: a whole number of seeds, 1 or more"),
                    ({"PORTABLE": "yes"}, "PORTABLE=yes: 0 or 1"),
                    ({"EXTRA": "--obs_norm=true"}, "needs a TAG")):
    r = _paper20m(**env)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and says in r.stderr, (env, r.stderr)
