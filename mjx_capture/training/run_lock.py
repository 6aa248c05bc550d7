"""One process owns a run folder: an advisory file lock taken when a run starts.

`fcntl.flock` on `<logdir>/.lock`: the kernel releases it when the process ends, however it
ends (a SIGKILLed run leaves no stale lock), and a second process is refused at once with the
owner's process id, which the owner writes into the file. Readers (eval.py on a run's exported
policies) take no lock.
"""

from __future__ import annotations

import fcntl
import os

LOCK_FILE = ".lock"


class FolderInUse(RuntimeError):
  """Another live process owns the run folder."""


class RunLock:
  def __init__(self, logdir: str, process: int = 0):
    # One lock per process of a multi-host run: each host's process writes the folder it shares.
    self.path = os.path.join(logdir, LOCK_FILE if process == 0 else f"{LOCK_FILE}.{process}")
    self._fd = None

  def acquire(self) -> "RunLock":
    os.makedirs(os.path.dirname(self.path), exist_ok=True)
    fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
      fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
      owner = os.read(fd, 32).decode(errors="replace").strip() or "?"
      os.close(fd)
      raise FolderInUse(f"{os.path.dirname(self.path)} is in use by another run (process {owner}); "
                        "wait for it to end, or choose another --logdir") from None
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    self._fd = fd
    return self

  def release(self) -> None:
    if self._fd is not None:
      fcntl.flock(self._fd, fcntl.LOCK_UN)
      os.close(self._fd)
      self._fd = None

  def __enter__(self):
    return self.acquire()

  def __exit__(self, *exc):
    self.release()
