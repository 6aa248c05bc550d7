"""Time to a policy's evaluation through eval.py: the first policy of an architecture, then others.

  python bench/eval_start.py --policies=results/gpu/tactile/seed0,results/gpu/tactile/seed1,\
results/gpu/tactile/seed2 [--episodes=8] [--code_root=DIR --tag old_code] [--out=bench/results.csv]

Runs `eval.py --policy=P --episodes=N --json` once per policy, one after another, each as its own
process, all through one compilation cache folder that starts empty: the first compiles its
evaluation program; the later ones (other policies of the same architecture and env, say the
seeds of a run) find that program in the cache only where it does not hold one policy's weights
as constants (training/evaluation.py: policy_program). Each is timed from launch to exit, the
import of JAX and the episodes included: what a user waits for. `--code_root` runs another
checkout's eval.py (an old tree, for a side-by-side figure). The cache folder is temporary.
Rows: eval_start[/tag] first_policy_s, next_policy_s_median (and each next_policy_s_<i>).
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from absl import app, flags  # noqa: E402

FLAGS = flags.FLAGS
flags.DEFINE_list("policies", [], "Policy folders, the first compiled cold; two or more of one architecture.")
flags.DEFINE_integer("episodes", 8, "Episodes per evaluation (eval.py --episodes).")
flags.DEFINE_string("code_root", "", "Run this checkout's eval.py instead of ours ('' = this one).")
flags.DEFINE_string("tag", "", "Benchmark name suffix (eval_start/TAG).")
flags.DEFINE_float("timeout_s", 600, "Give up on an evaluation after this long.")
flags.DEFINE_string("out", "", "Also append rows to this results.csv ('' = print only).")


def eval_s(root: str, policy: str, cache: str) -> float:
  """Launch to exit of one eval.py run through the cache folder `cache`."""
  env = dict(os.environ, PYTHONPATH=root)
  env.pop("JAX_COMPILATION_CACHE_DIR", None)  # the flag names the folder
  cmd = [sys.executable, os.path.join(root, "eval.py"), f"--policy={os.path.abspath(policy)}",
         f"--episodes={FLAGS.episodes}", "--json", f"--compile_cache={cache}"]
  t = time.perf_counter()
  try:
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=FLAGS.timeout_s, cwd=root, env=env)
  except subprocess.TimeoutExpired:
    raise SystemExit(f"eval_start.py: eval.py on {policy} ran past --timeout_s={FLAGS.timeout_s:g}") from None
  s = time.perf_counter() - t
  if r.returncode != 0:
    last = (r.stderr.strip().splitlines() or [f"exit status {r.returncode}"])[-1]
    raise SystemExit(f"eval_start.py: eval.py failed on {policy}: {last}")
  return s


def main(_):
  if len(FLAGS.policies) < 2:
    raise SystemExit("eval_start.py: --policies needs two or more policy folders (the first is compiled cold)")
  missing = [p for p in FLAGS.policies if not os.path.isfile(os.path.join(p, "policy.json"))]
  if missing:
    raise SystemExit(f"eval_start.py: not a policy folder: {', '.join(missing)}")
  root = os.path.abspath(FLAGS.code_root or ROOT)
  if not os.path.isfile(os.path.join(root, "eval.py")):
    raise SystemExit(f"eval_start.py: --code_root={FLAGS.code_root}: no eval.py there")
  work = tempfile.mkdtemp(prefix="eval_start_")
  try:
    times = []
    for i, p in enumerate(FLAGS.policies):
      times.append(eval_s(root, p, os.path.join(work, "cache")))
      print(f"{'first' if i == 0 else 'next '} policy {p}: {times[-1]:6.1f} s launch to exit", flush=True)
  finally:
    shutil.rmtree(work, ignore_errors=True)
  bench = "eval_start" + (f"/{FLAGS.tag}" if FLAGS.tag else "")
  later = statistics.median(times[1:])
  rows = [(bench, "", "first_policy_s", times[0]), (bench, "", "next_policy_s_median", later)]
  rows += [(bench, "", f"next_policy_s_{i}", s) for i, s in enumerate(times[1:], 1)]
  # JAX starts in this process only now: it must not hold the device while the children run.
  import jax

  from bench import common

  common.report(rows, FLAGS.out, f"  jax {jax.__version__}  {FLAGS.episodes} episodes: first {times[0]:.1f} s, "
                f"next {later:.1f} s (median of {len(times) - 1})")


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
