"""The peer, side by side: brax's own SAC trainer on our environment, paper hyperparameters.

  python bench/brax_peer.py --num_envs=512 --total_steps=2000000 [--tactile=true] [--obs_norm=true]
      [--critic_layer_norm=true] [--out=runs/brax]

brax 0.14.2 calls `jax.device_put_replicated`, removed in jax 0.10; a one-line stand-in that
stacks the value per device is installed below (pmap accepts a stacked leading device axis).
brax wraps the env in its own EpisodeWrapper / AutoResetWrapper: its auto-reset restarts every
env from the *same* first state (no re-randomisation per episode) and our own step counter is
not reset by it, so our env's internal truncation is disabled here (episode_length is brax's).
The policy of every brax evaluation point is kept in memory (brax's checkpoint hook, patched
below to copy the parameters to the host instead of writing orbax files, so that brax's clock
carries no disk I/O) and evaluated after training with our evaluator (fresh randomised
episodes, same success rule), so that both trainers are compared on the same metric and
brax's wall-clock to a success rate reads off its own clock. `bench/peer_compare.py` then sets
the two side by side.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from absl import app, flags  # noqa: E402

from bench import common  # noqa: E402
from mjx_capture.config import EnvConfig  # noqa: E402
from mjx_capture.task.env import CaptureEnv  # noqa: E402
from mjx_capture.training import evaluation as evaluate  # noqa: E402
from mjx_capture.training.evaluation import selection_seed  # noqa: E402

FLAGS = flags.FLAGS
flags.DEFINE_bool("tactile", True, "Tactile observation.")
flags.DEFINE_integer("num_envs", 512, "Parallel environments.")
flags.DEFINE_integer("total_steps", 2_000_000, "Environment steps.")
flags.DEFINE_integer("batch_size", 1024, "Minibatch (paper: 1024).")
flags.DEFINE_float("utd", 0.25, "Gradient updates per transition (paper 'train freq 4').")
flags.DEFINE_integer("buffer_size", 1_000_000, "Replay capacity (paper: 1M).")
flags.DEFINE_integer("learning_starts", 10_000, "Replay prefill before learning.")
flags.DEFINE_integer("num_evals", 2, "brax evaluation points (brax's metric, logged); the "
                     "policy of each is also scored with ours afterwards.")
flags.DEFINE_integer("eval_episodes", 1000, "Our evaluation of each kept policy.")
flags.DEFINE_float("learning_rate", 3e-4, "Adam's learning rate of every network (paper: 3e-4; MuJoCo "
                   "Playground's brax SAC examples: 1e-3).")
flags.DEFINE_integer("seed", 0, "Seed.")
flags.DEFINE_bool("obs_norm", False, "brax's running observation normalisation (ours: --obs_norm).")
flags.DEFINE_bool("critic_layer_norm", False, "LayerNorm in brax's critics (q_network_layer_norm; "
                  "brax puts it after the ReLU, ours before: ours --critic_layer_norm).")
flags.DEFINE_string("out", "", "Folder for result.json ('' = print only).")


def _patch_jax_for_brax():
  if not hasattr(jax, "device_put_replicated"):
    def device_put_replicated(x, devices):
      return jax.tree.map(lambda a: jax.device_put(jnp.stack([a] * len(devices))), x)
    jax.device_put_replicated = device_put_replicated


def main(_):
  _patch_jax_for_brax()
  from brax.training.agents.sac import networks as sac_networks
  from brax.training.agents.sac import train as brax_sac

  cfg = EnvConfig(tactile=FLAGS.tactile)
  episode = cfg.episode_length
  train_env = CaptureEnv(cfg.replace(episode_length=10**9))
  updates_per_step = max(1, round(FLAGS.num_envs * FLAGS.utd))
  log = []
  t0 = time.perf_counter()

  def progress(step, metrics):
    log.append({"env_steps": int(step), "wall_s": time.perf_counter() - t0,
                **{k: float(v) for k, v in metrics.items() if jnp.ndim(v) == 0}})
    print(f"brax: {int(step):,} steps  {time.perf_counter() - t0:.0f} s  "
          f"eval/episode_reward {float(metrics.get('eval/episode_reward', float('nan'))):.1f}", flush=True)

  kept = []  # (env_steps, wall_s, host params) at each of brax's evaluation points

  def keep(path, step, params, config):
    del path, config
    kept.append((int(step), time.perf_counter() - t0, jax.device_get(params)))

  brax_sac.checkpoint.save = keep  # brax calls it at each evaluation when checkpoint_logdir is set
  network_factory = functools.partial(sac_networks.make_sac_networks, hidden_layer_sizes=(256, 256),
                                      q_network_layer_norm=FLAGS.critic_layer_norm)
  make_policy, _, _ = brax_sac.train(
      environment=train_env, num_timesteps=FLAGS.total_steps, episode_length=episode,
      num_envs=FLAGS.num_envs, num_eval_envs=128, learning_rate=FLAGS.learning_rate, discounting=0.99,
      seed=FLAGS.seed, batch_size=FLAGS.batch_size, num_evals=FLAGS.num_evals,
      normalize_observations=FLAGS.obs_norm, tau=0.005, min_replay_size=FLAGS.learning_starts,
      max_replay_size=FLAGS.buffer_size, grad_updates_per_step=updates_per_step,
      deterministic_eval=True, network_factory=network_factory, progress_fn=progress,
      checkpoint_logdir="(kept in memory)")
  wall = time.perf_counter() - t0
  env = CaptureEnv(cfg)
  key0 = jax.random.PRNGKey(0)

  @jax.jit
  def score(p, key):  # params are an argument: one compile for every kept policy
    policy = make_policy(p, deterministic=True)
    return evaluate.run_episodes(env, jax.vmap(lambda o: policy(o, key0)[0]), key,
                                 FLAGS.eval_episodes)

  eval_key = jax.random.PRNGKey(selection_seed(FLAGS.seed))
  curve, summary = [], None
  for steps, wall_s, p in kept:
    summary = evaluate.summarize(jax.device_get(score(p, eval_key)))
    curve.append({"env_steps": steps, "wall_s": wall_s, "success_rate": summary["success_rate"],
                  "success_ci_low": summary["success_ci95"][0],
                  "success_ci_high": summary["success_ci95"][1],
                  "contact_rate": summary["contact_rate"], "total": summary["total"]})
    print(f"brax policy at {steps:,} steps ({wall_s:.0f} s): our success "
          f"{summary['success_rate']:.3f}", flush=True)
  # brax returns the parameters of its last evaluation point, so the last score is the final one.
  train_sps = [r["training/sps"] for r in log if "training/sps" in r]
  result = {"trainer": "brax.training.agents.sac", "num_envs": FLAGS.num_envs, "wall_s": wall,
            "env_steps": FLAGS.total_steps,
            "env_steps_per_s": FLAGS.total_steps / wall,
            "train_steps_per_s_median": float(np.median(train_sps)) if train_sps else None,
            # brax compiles its training epoch inside the first one's clock: the steady state is
            # the epochs after it.
            "train_steps_per_s_steady": float(np.median(train_sps[1:])) if len(train_sps) > 1 else None,
            "updates_per_step": updates_per_step, "eval": summary, "curve": curve, "log": log,
            "device": common.device_name(), "command": common.command_line()}
  print(f"brax SAC: {FLAGS.total_steps:,} steps in {wall:.0f} s ({FLAGS.total_steps / wall:,.0f} steps/s incl. "
        f"compile and its evals); our evaluation: success {summary['success_rate']:.3f} "
        f"[{summary['success_ci95'][0]:.3f}, {summary['success_ci95'][1]:.3f}]; training epochs after the first "
        f"(steady state): {result['train_steps_per_s_steady'] or float('nan'):,.0f} steps/s", flush=True)
  if FLAGS.out:
    os.makedirs(FLAGS.out, exist_ok=True)
    with open(os.path.join(FLAGS.out, "result.json"), "w") as f:
      json.dump(result, f, indent=2)


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    app.run(main)
