"""What a run shows and writes as it goes: CSV logs, TensorBoard scalars, the progress line."""

from __future__ import annotations

import csv
import math
import os
import sys
import time
from typing import Optional

from mjx_capture.task import reward_terms


class CsvLog:
  """Rows appended to a CSV file whose header is the first row's keys (kept on resume)."""

  def __init__(self, path: str):
    self.path = path
    self.fields: Optional[list] = None
    if os.path.exists(path):
      with open(path) as f:
        header = f.readline()
      # A header cut short by a killed process is no header.
      self.fields = header.strip().split(",") if header.endswith("\n") and header.strip() else None

  def write(self, row: dict):
    new = self.fields is None
    if new:
      self.fields = list(row)
    with open(self.path, "w" if new else "a", newline="") as f:
      w = csv.DictWriter(f, fieldnames=self.fields, extrasaction="ignore")
      if new:
        w.writeheader()
      w.writerow(row)

  def truncate_after(self, env_steps: int):
    """On resume: drop rows logged after the checkpoint (they will be produced again), and a last
    row that a killed process left half-written."""
    if not os.path.exists(self.path) or self.fields is None:
      return
    with open(self.path, newline="") as f:
      text = f.read()
    complete = text if text.endswith("\n") else text[:text.rfind("\n") + 1]
    rows = list(csv.DictReader(complete.splitlines()))
    keep = [r for r in rows if None not in r and None not in r.values() and _steps(r) <= env_steps]
    if len(keep) != len(rows) or complete != text:
      tmp = self.path + ".tmp"
      with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=self.fields)
        w.writeheader()
        w.writerows(keep)
      os.replace(tmp, self.path)


def _steps(row: dict) -> float:
  try:
    return float(row["env_steps"])
  except (KeyError, TypeError, ValueError):
    return math.inf


class TensorBoard:
  """Scalars to TensorBoard event files, through the tensorboard package alone (no TF)."""

  def __init__(self, logdir: str):
    try:
      from tensorboard.compat.proto import event_pb2, summary_pb2
      from tensorboard.summary.writer.event_file_writer import EventFileWriter
    except ImportError:
      self.writer = None
      return
    self._event, self._summary = event_pb2, summary_pb2
    self.writer = EventFileWriter(logdir)

  def write(self, prefix: str, step: int, row: dict):
    if self.writer is None:
      return
    values = [self._summary.Summary.Value(tag=f"{prefix}/{k}", simple_value=float(v))
              for k, v in row.items() if isinstance(v, (int, float)) and math.isfinite(v)]
    self.writer.add_event(self._event.Event(wall_time=time.time(), step=step,
                                            summary=self._summary.Summary(value=values)))
    self.writer.flush()


def fmt_time(s: float) -> str:
  if not math.isfinite(s):
    return "?"
  s = int(s)
  return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def _num(v) -> str:
  return "-" if not math.isfinite(v) else f"{v:.2f}"


class Progress:
  """One status line per chunk (rewritten in place on a terminal)."""

  def __init__(self, total: int, enabled: bool = True):
    self.total, self.enabled = total, enabled
    self.tty = sys.stdout.isatty()

  def show(self, steps: int, sps: float, rows: list[dict], last_eval: Optional[list[float]]):
    """`rows`: this chunk's metrics, one dict per seed; `last_eval`: the latest evaluation's
    success rate per seed. Several seeds show each seed's success and the seeds' mean terms."""
    if not self.enabled:
      return
    frac = min(1.0, steps / self.total)
    bar = "#" * int(24 * frac) + "-" * (24 - int(24 * frac))
    # sps counts all seeds; the last chunk may overshoot the total (whole chunks only).
    eta = max(0, self.total - steps) * len(rows) / sps if sps > 0 else math.inf
    succ = " ".join(_num(r.get("success", math.nan)) for r in rows)
    ev = "" if last_eval is None else " eval " + " ".join(f"{e:.2f}" for e in last_eval)
    terms = []
    for t in reward_terms.TERMS:
      vals = [r[f"mean_{t.name}"] for r in rows if math.isfinite(r.get(f"mean_{t.name}", math.nan))]
      if vals:
        terms.append(f"{t.short} {sum(vals) / len(vals):+.2f}")
    line = (f"[{bar}] {steps:,}/{self.total:,} steps  {sps:,.0f} steps/s  "
            f"train success {succ}{ev}  {' '.join(terms)}  ETA {fmt_time(eta)}")
    print(("\r" + line + "\033[K") if self.tty else line, end="" if self.tty else "\n", flush=True)

  def note(self, msg: str):
    if self.enabled:
      print(("\n" if self.tty else "") + msg, flush=True)
