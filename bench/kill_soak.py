"""Kill soak: a short CPU training run killed with SIGKILL at random moments, resumed each time.

  python bench/kill_soak.py --kills 20 [--seed 0] [--out bench/results.csv]

Each round starts train.py (with --resume once a checkpoint exists), lets it run to a random
moment and kills it with SIGKILL; about a third of the kills are aimed at a checkpoint write (the
moment orbax's temporary folder appears). After the last kill the run is resumed to its end. It
checks that the run ends at its full step count, that train.csv has one header and strictly
increasing steps with no gap larger than a checkpoint interval, and that no kill lost more than
one checkpoint interval (plus the chunk in flight) of training.
"""

from __future__ import annotations

import csv
import os
import random
import signal
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from absl import app, flags  # noqa: E402

from bench import common  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FLAGS = flags.FLAGS
NUM_ENVS, ITERS_PER_CHUNK = 4, 25
CHUNK = NUM_ENVS * ITERS_PER_CHUNK  # env steps per chunk, one train.csv row each


def _define_flags():
  flags.DEFINE_integer("kills", 20, "SIGKILLs before the final resume.")
  flags.DEFINE_integer("seed", 0, "Seed of the kill moments.")
  flags.DEFINE_integer("total_steps", 20000, "Env steps of the run (enough for every kill to land before its end).")
  flags.DEFINE_integer("checkpoint_every", 300, "Env steps between checkpoints.")
  flags.DEFINE_string("logdir", "", "Run folder ('' = a fresh temporary folder).")
  flags.DEFINE_string("out", common.RESULTS, "CSV to append the figures to ('' = none).")


def run_flags(logdir: str) -> list[str]:
  return ["--preset=cpu", f"--num_envs={NUM_ENVS}", f"--iters_per_chunk={ITERS_PER_CHUNK}", "--learning_starts=100",
          "--batch_size=32",
          "--buffer_size=2000", "--hidden=32,32", "--eval_episodes=4", "--eval_every=1000",
          f"--checkpoint_every={FLAGS.checkpoint_every}", f"--total_steps={FLAGS.total_steps}",
          f"--logdir={logdir}", "--progress=false"]


def rows(logdir: str) -> list[dict]:
  path = os.path.join(logdir, "train.csv")
  if not os.path.exists(path):
    return []
  with open(path, newline="") as f:
    return list(csv.DictReader(f))


def last_step(logdir: str) -> int:
  complete = [r for r in rows(logdir) if None not in r.values()]
  return int(float(complete[-1]["env_steps"])) if complete else 0


def checkpoints(logdir: str) -> tuple[list[int], bool]:
  """(complete checkpoint steps, whether a write is in progress)."""
  d = os.path.join(logdir, "checkpoints")
  names = os.listdir(d) if os.path.isdir(d) else []
  return sorted(int(n) for n in names if n.isdigit()), any("tmp" in n for n in names)


def start(logdir: str) -> subprocess.Popen:
  resume = ["--resume"] if checkpoints(logdir)[0] else []
  env = dict(os.environ, PYTHONPATH=ROOT)
  env.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.join(ROOT, ".jax_cache"))
  return subprocess.Popen([sys.executable, os.path.join(ROOT, "train.py"), *run_flags(logdir), *resume],
                          cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def main(_):
  rng = random.Random(FLAGS.seed)
  logdir = FLAGS.logdir or tempfile.mkdtemp(prefix="kill_soak_")
  t0 = time.time()
  lost, during_write, failures = [], 0, []
  for k in range(FLAGS.kills):
    ckpts, _ = checkpoints(logdir)
    resumed_from = ckpts[-1] if ckpts else 0
    p = start(logdir)
    aim_at_write = rng.random() < 1 / 3
    target = last_step(logdir) + CHUNK * rng.randint(0, 4)
    hit_write = False
    while p.poll() is None:
      steps = last_step(logdir)
      if aim_at_write:
        if checkpoints(logdir)[1] or steps >= resumed_from + 3 * FLAGS.checkpoint_every:
          hit_write = checkpoints(logdir)[1]
          break
        time.sleep(0.002)
      else:
        if steps >= target:
          time.sleep(rng.uniform(0, 1.5))
          break
        time.sleep(0.05)
    if p.poll() is not None:  # it finished (or failed) before its kill
      if p.returncode != 0:
        failures.append(f"round {k}: exit {p.returncode}: {p.stderr.read().strip()[-300:]}")
      break
    reached = last_step(logdir)
    p.send_signal(signal.SIGKILL)
    p.wait()
    during_write += hit_write
    ckpts, _ = checkpoints(logdir)
    kept = ckpts[-1] if ckpts else 0
    lost.append(max(0, reached - kept))
    print(f"kill {k + 1:>2}: at {reached:>5} logged steps, {'during a checkpoint write, ' if hit_write else ''}"
          f"last complete checkpoint {kept}", flush=True)
  p = start(logdir)
  _, err = p.communicate(timeout=900)
  if p.returncode != 0:
    failures.append(f"final resume: exit {p.returncode}: {err.strip()[-300:]}")
  with open(os.path.join(logdir, "train.csv"), newline="") as f:
    text = f.read()
  steps = [int(float(r["env_steps"])) for r in csv.DictReader(text.splitlines())]
  gaps = [b - a for a, b in zip(steps, steps[1:])]
  from mjx_capture import policy as policy_lib

  try:
    policy_lib.load_policy(os.path.join(logdir, "policy_best"))
    best_loads = True
  except Exception as e:  # any failure to load is what this check reports
    best_loads, _ = False, failures.append(f"policy_best: {e}")
  checks = {
      "the best policy loads": best_loads,
      "ends at its full step count": steps[-1] == FLAGS.total_steps,
      "one header": text.count("env_steps") == 1,
      "strictly increasing steps": all(g > 0 for g in gaps),
      f"all {FLAGS.kills} kills landed before the run's end": len(lost) == FLAGS.kills,
      "no gap larger than a checkpoint interval (rows one chunk apart)": set(gaps) == {CHUNK},
      "no kill lost more than a checkpoint interval and a chunk":
          max(lost, default=0) <= FLAGS.checkpoint_every + CHUNK,
      "every round exited as expected": not failures,
  }
  wall = time.time() - t0
  for name, ok in checks.items():
    print(f"{'ok  ' if ok else 'FAIL'} {name}")
  for f in failures:
    print("  ", f)
  print(f"{len(lost)} kills ({during_write} during a checkpoint write), most lost {max(lost, default=0)} env steps "
        f"(checkpoint every {FLAGS.checkpoint_every}), {len(steps)} rows, {wall:.0f} s")
  if FLAGS.out:
    name = "kill_soak/cpu_tiny"
    common.append_rows([(name, 4, "kills", len(lost)), (name, 4, "kills_during_checkpoint_write", during_write),
                        (name, 4, "max_lost_env_steps", max(lost, default=0)),
                        (name, 4, "checkpoint_every", FLAGS.checkpoint_every),
                        (name, 4, "checks_passed", sum(checks.values())), (name, 4, "checks", len(checks)),
                        (name, 4, "wall_s", round(wall, 1))], FLAGS.out)
  return 0 if all(checks.values()) else 1


if __name__ == "__main__":
  _define_flags()
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
