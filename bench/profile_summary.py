"""Where a profiled program's device time goes: a jax.profiler trace summed by kernel name.

  python bench/profile_summary.py TRACE_DIR [--per 256] [--top 15]

TRACE_DIR is what `jax.profiler.trace(TRACE_DIR)` wrote (its newest `*.trace.json.gz` below
`plugins/profile/` is read). Only device timelines count (processes named `/device:...`: on a GPU
`/device:GPU:N`, one line per stream, `Stream #N(...)`). Where the device events carry CUPTI's
activity records (args `kernel_details`, `memcpy_details`, `memset_details`) only those count, so
that CUPTI's own overhead events do not; a line called "CUPTI overhead" may hold kernels too.
Where a trace has an "XLA Ops" line (TPU-style) that line alone is read, so that no kernel counts
twice. `--per` divides by the calls the trace spans (updates for bench/update_rate.py), so two
programs of different lengths compare per update. Kernel time sums over streams; `busy_us` is
the union of the kernels' intervals (the time the device had work), never more than the span. A
CPU trace has no device timeline: it summarises to nothing, and says so.

On a GPU, XLA runs a CUDA graph's kernels one by one while a profiler is active unless
`--xla_enable_command_buffers_during_profiling=true` is in XLA_FLAGS: without it the traced call
is not the timed one.
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import os
from typing import NamedTuple

# Timelines of a device process that restate the kernels (or hold none) rather than being them.
_NOT_KERNELS = frozenset({"XLA Modules", "Steps", "XLA TraceMe", "Framework Ops", "Framework Name Scope",
                          "TensorFlow Ops", "TensorFlow Name Scope", "Source code"})
# The args by which CUPTI's activity records (kernels, copies, sets) differ from its overhead events.
_ACTIVITY = frozenset({"kernel_details", "memcpy_details", "memset_details"})


class OpTime(NamedTuple):
  name: str
  calls: float  # per `per`
  us: float  # microseconds per `per`


def find_trace(trace_dir: str) -> str:
  """The newest *.trace.json.gz that jax.profiler wrote under `trace_dir`."""
  paths = glob.glob(os.path.join(trace_dir, "plugins", "profile", "*", "*.trace.json.gz"))
  if not paths:
    raise FileNotFoundError(f"no *.trace.json.gz under {trace_dir}/plugins/profile/")
  return max(paths, key=os.path.getmtime)


def device_ops(events: list[dict]) -> list[dict]:
  """The complete ("X") events of the device timelines that are kernels."""
  procs = {e["pid"]: e.get("args", {}).get("name", "") for e in events
           if e.get("ph") == "M" and e.get("name") == "process_name"}
  device = {pid for pid, name in procs.items() if name.startswith("/device:")}
  threads = {(e["pid"], e.get("tid")): e.get("args", {}).get("name", "") for e in events
             if e.get("ph") == "M" and e.get("name") == "thread_name" and e["pid"] in device}
  xla_ops = {k for k, name in threads.items() if name == "XLA Ops"}
  keep = xla_ops or {k for k, name in threads.items() if name not in _NOT_KERNELS}
  named = set(threads)  # a stream without a thread_name record is still a kernel timeline
  timed = [e for e in events if e.get("ph") == "X" and e.get("pid") in device]
  if not xla_ops and any(_ACTIVITY & set(e.get("args", {})) for e in timed):
    return [e for e in timed if _ACTIVITY & set(e.get("args", {}))]  # CUPTI's records, wherever their line
  return [e for e in timed
          if (e["pid"], e.get("tid")) in keep or (not xla_ops and (e["pid"], e.get("tid")) not in named)]


def busy_us(events: list[dict], per: int = 1, kernels: list[dict] | None = None) -> float:
  """The union of the device kernels' intervals, per `per`: time the device had work, overlapping
  streams counted once. `kernels`: device_ops(events) where the caller has it already."""
  spans = sorted((float(e.get("ts", 0.0)), float(e.get("ts", 0.0)) + float(e.get("dur", 0.0)))
                 for e in (device_ops(events) if kernels is None else kernels))
  total, end = 0.0, float("-inf")
  for a, b in spans:
    if b > end:
      total += b - max(a, end)
      end = b
  return total / per


def summarize(events: list[dict], per: int = 1, kernels: list[dict] | None = None) -> list[OpTime]:
  """Device time and calls by kernel name, per `per`, longest first. `kernels`: device_ops(events)
  where the caller has it already."""
  if per < 1:
    raise ValueError(f"per must be >= 1, got {per}")
  us, calls = collections.defaultdict(float), collections.Counter()
  for e in (device_ops(events) if kernels is None else kernels):
    us[e["name"]] += float(e.get("dur", 0.0))
    calls[e["name"]] += 1
  return sorted((OpTime(n, calls[n] / per, us[n] / per) for n in us), key=lambda o: (-o.us, o.name))


def rows(events: list[dict], name: str, batch: int, updates: int, ups: float) -> tuple[list[OpTime], list[tuple]]:
  """A trace of `updates` updates timed at `ups` updates/s: its kernels per update, and results.csv
  rows (benchmark, num_envs, metric, value) of device_us_per_update_b<batch> (kernel time summed
  over streams) and device_busy_share_b<batch> (the kernels' union over the timed wall time of an
  update); no rows where the trace has no kernels."""
  kernels = device_ops(events)  # once: a trace holds hundreds of thousands of events
  ops = summarize(events, updates, kernels)
  if not ops:
    return ops, []
  return ops, [(name, "", f"device_us_per_update_b{batch}", sum(o.us for o in ops)),
               (name, "", f"device_busy_share_b{batch}", busy_us(events, updates, kernels) * ups / 1e6)]


def load(path: str) -> list[dict]:
  with gzip.open(path, "rt") as f:
    return json.load(f)["traceEvents"]


def report(ops: list[OpTime], top: int = 15, unit: str = "update") -> str:
  """A table of the `top` longest kernels, then the total."""
  if not ops:
    return "no device kernels in the trace (a CPU trace has none)"
  total_us, total_calls = sum(o.us for o in ops), sum(o.calls for o in ops)
  lines = [f"{'us/' + unit:>10} {'share':>6} {'calls/' + unit:>12}  kernel"]
  for o in ops[:top]:
    lines.append(f"{o.us:>10.2f} {o.us / total_us:>6.1%} {o.calls:>12.2f}  {o.name[:90]}")
  lines.append(f"{total_us:>10.2f} {1:>6.0%} {total_calls:>12.2f}  all {len(ops)} kernels")
  return "\n".join(lines)


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("trace_dir")
  p.add_argument("--per", type=int, default=1, help="Calls the trace spans (updates), to divide by.")
  p.add_argument("--top", type=int, default=15, help="Kernels listed.")
  a = p.parse_args(argv)
  try:
    print(report(summarize(load(find_trace(a.trace_dir)), a.per), a.top))
  except (FileNotFoundError, ValueError) as err:
    p.exit(2, f"profile_summary: {err}\n")
  return 0


if __name__ == "__main__":
  from mjx_capture import cli

  with cli.reader_may_stop_early():  # `profile_summary.py DIR | head` prints no traceback
    raise SystemExit(main())
