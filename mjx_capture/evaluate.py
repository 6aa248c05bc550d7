"""Deterministic batched evaluation and off-screen rendering of soft-capture episodes.

`run_episodes` plays one full episode in each of N freshly randomised envs (vmapped, one
lax.scan) and returns per-episode metrics; `summarize` turns them into rates with
95% confidence intervals. `render_episode` replays one episode in C MuJoCo's renderer.
"""

from __future__ import annotations

import math
import os
from typing import Callable, Optional

import jax
import numpy as np

from mjx_capture.env import AutoReset, CaptureEnv

PER_EPISODE_KEYS = ("success", "longest_streak", "first_success_step", "mean_total",
                    "mean_distance", "mean_alignment", "mean_surrounding", "mean_contact",
                    "mean_in_contact", "mean_touch")


def run_episodes(env: CaptureEnv, act: Callable, key: jax.Array, num_episodes: int,
                 record: bool = False, place: Callable = lambda x: x):
  """act(obs_batch) -> action_batch. Returns per-episode metrics (and, with `record`, the
  per-step trajectory of every env: gripper pose, target qpos, reward terms, touch). `place`
  pins the batched state to a sharding (the trainer splits episodes over its device mesh)."""
  state = place(jax.vmap(env.reset)(place(jax.random.split(key, num_episodes))))

  def f(s, _):
    s = place(jax.vmap(env.step)(s, act(s.obs)))
    out = None
    if record:
      ids = env.scene.ids
      ps = s.pipeline_state
      out = {"mocap_pos": ps.mocap_pos[:, ids.mocap], "mocap_quat": ps.mocap_quat[:, ids.mocap],
             "qpos": ps.qpos, **{k: s.metrics[k] for k in ("total", "distance", "alignment",
                                                          "surrounding", "contact", "touch",
                                                          "streak", "success")}}
    return s, out

  state, traj = jax.lax.scan(f, state, None, env.cfg.episode_length)
  ep = AutoReset._episode_summary(state)
  per_episode = {k: ep[k] for k in PER_EPISODE_KEYS if k in ep}
  return (per_episode, traj) if record else per_episode


def renderer(model, height: int = 360, width: int = 480):
  """MuJoCo's off-screen renderer. Its GL backend is fixed when mujoco is first imported
  (MUJOCO_GL; see cli.gl_defaults); if none works, say what is missing instead of crashing."""
  import mujoco
  try:
    return mujoco.Renderer(model, height=height, width=width)
  except Exception as e:  # missing libOSMesa / EGL raises from deep inside PyOpenGL
    raise RuntimeError(
        f"off-screen rendering is unavailable (MUJOCO_GL={os.environ.get('MUJOCO_GL')}: "
        f"{type(e).__name__}: {e}). On Debian/Ubuntu: apt-get install libosmesa6 and set "
        "MUJOCO_GL=osmesa (CPU), or MUJOCO_GL=egl on a machine with a GPU driver.") from None


def render_frames(env: CaptureEnv, traj: dict, episode: int = 0, every: int = 4,
                  camera: str = "track", height: int = 360, width: int = 480) -> list[np.ndarray]:
  """Frames of one recorded episode (see run_episodes(record=True)), every `every` steps.
  camera: a named camera of the scene ('side', 'behind'), or 'track', which follows the midpoint
  of gripper and target from the side."""
  import mujoco

  m = env.scene.mj_model
  d = mujoco.MjData(m)
  r = renderer(m, height, width)
  frames = []
  mocap = env.scene.ids.mocap
  for t in range(0, traj["qpos"].shape[0], every):
    d.qpos[:] = np.asarray(traj["qpos"][t, episode])
    d.mocap_pos[mocap] = np.asarray(traj["mocap_pos"][t, episode])
    d.mocap_quat[mocap] = np.asarray(traj["mocap_quat"][t, episode])
    mujoco.mj_forward(m, d)
    if camera == "track":
      cam = mujoco.MjvCamera()
      g, t_ = d.mocap_pos[mocap], d.qpos[:3]
      cam.lookat[:] = 0.5 * (g + t_)
      cam.distance = max(0.45, 1.3 * float(np.linalg.norm(g - t_)))
      cam.azimuth, cam.elevation = 150.0, -25.0
      r.update_scene(d, camera=cam)
    else:
      r.update_scene(d, camera=camera)
    frames.append(r.render().copy())
  r.close()
  return frames


def write_video(frames: list[np.ndarray], path: str, fps: int = 30) -> None:
  try:
    import imageio.v2 as imageio
  except ImportError:
    raise RuntimeError("writing video needs imageio and imageio-ffmpeg: "
                       "pip install 'mjx-capture[video]'") from None
  with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as w:
    for f in frames:
      w.append_data(f)


def evaluate_policy(policy, env_cfg, episodes: int, seed: int, record: bool = False,
                    env: Optional[CaptureEnv] = None):
  """Plays `episodes` randomised episodes of an exported policy; returns per-episode metrics
  (and trajectories with `record`)."""
  env = env or CaptureEnv(env_cfg)
  if env.observation_size != policy.meta["obs_size"]:
    raise ValueError(f"policy expects {policy.meta['obs_size']}-D observations, env gives "
                     f"{env.observation_size}-D")
  run = jax.jit(lambda k: run_episodes(env, policy.act, k, episodes, record))
  return jax.device_get(run(jax.random.PRNGKey(seed))), env



def wilson_interval(successes: float, n: int, z: float = 1.959964) -> tuple[float, float]:
  """95% Wilson score interval of a binomial proportion (good at 0 and 1, unlike Wald)."""
  if n == 0:
    return (math.nan, math.nan)
  p = successes / n
  denom = 1 + z * z / n
  centre = (p + z * z / (2 * n)) / denom
  half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
  return (max(0.0, centre - half), min(1.0, centre + half))


def summarize(per_episode: dict) -> dict:
  """Host-side summary of run_episodes output: success rate with 95% CI, contact, terms."""
  ep = {k: np.asarray(v, np.float64) for k, v in per_episode.items()}
  n = len(ep["success"])
  s = float(ep["success"].sum())
  lo, hi = wilson_interval(s, n)
  ok = ep["success"] > 0
  out = {
      "episodes": n,
      "success_rate": s / n,
      "success_ci95": [lo, hi],
      "contact_rate": float(ep["mean_in_contact"].mean()),
      "episodes_with_contact": float((ep["mean_in_contact"] > 0).mean()),
      "first_success_step": float(ep["first_success_step"][ok].mean()) if ok.any() else math.nan,
      "longest_streak": float(ep["longest_streak"].mean()),
  }
  for k in PER_EPISODE_KEYS:
    if k.startswith("mean_"):
      out[k[5:]] = float(ep[k].mean())
  return out
