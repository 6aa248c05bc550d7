"""Evaluate an exported policy on freshly randomised episodes.

  python eval.py --policy runs/cpu_tactile_s0/policy_best --episodes 1000 --seed 0 [--json] [--video out.mp4]
  python eval.py --policy runs/cpu_tactile_s0          # a run folder: its best policy
  python eval.py --policy policies/tactile --episodes 2000 --seed 0 --failures   # why episodes fail

Also installed as `mjx-capture-eval`.

Out-of-distribution flags change the episodes (not the policy): --target_speed_scale,
--target_spin_deg, --target_mass_range, --obs_noise_scale.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

from absl import flags

from mjx_capture import cli

FLAGS = flags.FLAGS
PROG = "eval.py"


def define_flags() -> None:
  """eval.py's flags (idempotent: tests import this module)."""
  cli.define_compile_cache_flag()
  if "policy" in FLAGS:
    return
  flags.DEFINE_string("policy", None, "Exported policy folder (policy.json + actor.msgpack), or a run folder "
                      "(its policy_best/; for several seeds the best seed's).")
  flags.DEFINE_integer("episodes", 1000, "Randomised episodes, all run in parallel.")
  flags.DEFINE_integer("seed", 0, "Seed of the episodes' randomisation.")
  flags.DEFINE_bool("json", False, "Print one JSON object instead of the table.")
  flags.DEFINE_bool("failures", False, "Record the episodes and give every failed one its cause (never reached, "
                    "pushed away, streak broken by contact, ...; mjx_capture/task/failures.py); print the table "
                    "(with --json: under 'failures').")
  flags.DEFINE_string("video", None, "Render episodes off-screen to this .mp4 (or .gif).")
  flags.DEFINE_integer("video_episodes", 1, "How many episodes the video shows (one after another).")
  flags.DEFINE_enum("camera", "track", ["track", "side", "behind"],
                    "Camera of the video: track (follows the pair), side or behind.")
  flags.DEFINE_enum("tactile", None, ["true", "false"], "Expected observation layout; refused if the policy differs.")
  flags.DEFINE_float("target_speed_scale", 1.0, "Scale the target's start linear speed range (OOD: 2).")
  flags.DEFINE_float("target_spin_deg", None, "Target start spin up to this rate, deg/s (OOD: 5).")
  flags.DEFINE_list("target_mass_range", None, "Target mass range lo,hi in kg (OOD: 1,10 or 100,1000).")
  flags.DEFINE_float("touch_scale", 1.0, "Multiply the touch reading a tactile policy sees (0: blind to touch, "
                     "10: ten times as sensitive); the physics is unchanged. Does the policy use touch?")
  flags.DEFINE_float("obs_noise_scale", 1.0, "Scale the observation noise on target position/velocity.")


def eval_env_config(base):
  r = base.randomization
  changes = {"target_lin_vel_max": r.target_lin_vel_max * FLAGS.target_speed_scale,
             "obs_target_pos_noise": r.obs_target_pos_noise * FLAGS.obs_noise_scale,
             "obs_target_vel_noise": r.obs_target_vel_noise * FLAGS.obs_noise_scale}
  if FLAGS.target_spin_deg is not None:
    changes["target_ang_vel_max"] = math.radians(FLAGS.target_spin_deg)
  if FLAGS.target_mass_range is not None:
    try:
      lo, hi = (float(x) for x in FLAGS.target_mass_range)
    except ValueError:
      got = ",".join(FLAGS.target_mass_range)
      raise ValueError(f"--target_mass_range must be two numbers lo,hi, got {got}") from None
    changes["target_mass_range"] = (lo, hi)
  return base.replace(randomization=dataclasses.replace(r, **changes))


def main() -> int:
  import numpy as np

  if FLAGS.video:
    cli.gl_defaults()  # before mujoco is imported
  cli.quiet_mjx_import()
  from mjx_capture import compile_cache, render
  from mjx_capture import policy as policy_lib
  from mjx_capture.task import failures, reward_terms
  from mjx_capture.training import evaluation

  compile_cache.enable(FLAGS.compile_cache)
  if not FLAGS.policy:
    raise ValueError("--policy is required (a folder written by train.py, e.g. runs/<run>/policy_best)")
  if FLAGS.episodes < 1:
    raise ValueError(f"--episodes must be >= 1, got {FLAGS.episodes}")
  if FLAGS.video:
    render.video_format(FLAGS.video)  # a bad extension is refused before any episode runs
    folder = os.path.dirname(os.path.abspath(FLAGS.video))
    if not os.path.isdir(folder):
      raise ValueError(f"--video={FLAGS.video}: the folder {folder} does not exist")
  path = policy_lib.best_policy_dir(FLAGS.policy)
  policy = policy_lib.load_policy(path)
  if FLAGS.tactile is not None and (FLAGS.tactile == "true") != policy.meta["tactile"]:
    want = "tactile" if FLAGS.tactile == "true" else "non-tactile"
    have = "tactile" if policy.meta["tactile"] else "non-tactile"
    raise ValueError(f"{FLAGS.policy} is a {have} policy ({policy.meta['obs_size']}-D observations); "
                     f"--tactile={FLAGS.tactile} asks for a {want} one")
  env_cfg = eval_env_config(policy.env_cfg)
  record = bool(FLAGS.video) or FLAGS.failures
  per_ep, env = evaluation.evaluate_policy(policy, env_cfg, FLAGS.episodes, FLAGS.seed, record=record,
                                           touch_scale=FLAGS.touch_scale)
  traj = None
  if record:
    per_ep, traj = per_ep
  s = evaluation.summarize(per_ep)
  s.update(policy=path, tactile=policy.meta["tactile"], seed=FLAGS.seed,
           target_speed_scale=FLAGS.target_speed_scale, obs_noise_scale=FLAGS.obs_noise_scale,
           touch_scale=FLAGS.touch_scale, target_spin_deg=math.degrees(env_cfg.randomization.target_ang_vel_max),
           target_mass_range=list(env_cfg.randomization.target_mass_range))
  if FLAGS.failures:
    import jax

    # evaluate_policy plays the episodes of PRNGKey(seed): the same key gives their start states.
    _, s["failures"] = failures.analyze(env, traj, jax.random.PRNGKey(FLAGS.seed), FLAGS.episodes)
  if FLAGS.video:
    frames = []
    for e in range(min(FLAGS.video_episodes, FLAGS.episodes)):
      frames += render.render_frames(env, traj, episode=e, camera=FLAGS.camera)
    render.write_video(frames, FLAGS.video)
    s["video"] = FLAGS.video
  if FLAGS.json:
    print(json.dumps({k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                      for k, v in s.items()}))
  else:
    print(f"policy            {path} ({'tactile' if s['tactile'] else 'no tactile'})")
    print(f"episodes          {s['episodes']} (seed {FLAGS.seed})")
    print(f"success rate      {s['success_rate']:.3f}  ({evaluation.ci_text(s)})")
    print(f"contact rate      {s['contact_rate']:.4f} of steps; {s['episodes_with_contact']:.3f} of episodes touch")
    print(f"clean captures    {s['clean_success_rate']:.3f} succeed with peak touch < "
          f"{evaluation.CLEAN_PEAK_TOUCH_N:g} N; {s['no_contact_success_rate']:.3f} without any contact")
    print(f"peak touch        {s['peak_touch']:.2f} N (mean over episodes of each one's largest summed force); "
          f"largest {s['peak_touch_max']:.2f} N")
    print(f"contact impulse   {s['touch_impulse']:.3f} N s per episode (mean); contact changed the target's "
          f"drift by {s['target_dv'] * 1000:.1f} mm/s (mean), by {s['target_dv_max'] * 1000:.1f} mm/s at most")
    if FLAGS.touch_scale != 1.0:
      print(f"touch scale       the policy saw touch x{FLAGS.touch_scale:g}")
    print(f"first success     step {s['first_success_step']:.1f} (mean over successful episodes)")
    print(f"longest streak    {s['longest_streak']:.1f} steps (mean)")
    terms = reward_terms.NAMES + ("total",)
    print("reward terms      " + "  ".join(f"{k} {s[k]:+.3f}" for k in terms))
    if FLAGS.video:
      print(f"video             {FLAGS.video}")
    if FLAGS.failures:
      print("\nwhy episodes fail (mjx_capture/task/failures.py)\n")
      print(failures.format_table(s["failures"]))
  return 0


def run(argv=None) -> None:
  """The command: `python eval.py ...` and the `mjx-capture-eval` console script."""
  from mjx_capture.training.checkpoint import CheckpointError

  cli.run_command(argv, PROG, __doc__, define_flags, main, (CheckpointError, ValueError, RuntimeError, OSError))


if __name__ == "__main__":
  run()
