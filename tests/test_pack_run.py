"""bench/pack_run.sh: a run folder packed to move to another machine (the device's calls bring
back files of 16 MiB at most): the newest complete checkpoint and what a resume reads, nothing
else, split where larger than a part, and whole again when the parts are joined. (That a packed
bufferless run resumes: tests/test_training.py.)"""

import io
import os
import subprocess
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


def test_a_folder_without_a_complete_checkpoint_is_refused_in_one_line(tmp_path):
  run = tmp_path / "r"
  _write(run / "checkpoints" / "5.orbax-checkpoint-tmp-1" / "x")
  r = _pack(run, tmp_path / "out")
  assert r.returncode == 2 and r.stderr.strip() == f"pack_run.sh: {run} holds no complete checkpoint"
  assert not (tmp_path / "out").exists()
