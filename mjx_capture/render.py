"""Off-screen rendering of recorded episodes with C MuJoCo's renderer, and video files.

`render_frames` replays one episode of `evaluation.run_episodes(record=True)` in the C model (the
MJX state is all there: gripper mocap pose and target qpos); `write_video` writes the frames as an
MP4 (H.264, imageio's ffmpeg writer) or an animated GIF (imageio's Pillow writer, looping), chosen
by the file's extension. Importing this module loads neither JAX nor MuJoCo.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
  from mjx_capture.task.env import CaptureEnv

VIDEO_FORMATS = (".mp4", ".gif")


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


def episode_model(env: CaptureEnv, traj: dict, episode: int = 0):
  """The C model to replay `episode` of a recorded trajectory in: the scene's own, or, where a
  size regime drew the episode's box (traj["target_half_size"]), a copy with that box's extents
  and bounds. Mass and inertia stay compiled: a replay sets poses, it does not simulate."""
  import copy

  from mjx_capture.task import geometry

  m = env.scene.mj_model
  if "target_half_size" not in traj:
    return m
  half = np.asarray(traj["target_half_size"][0, episode], np.float64)
  m = copy.deepcopy(m)
  g = env.scene.ids.target_geom
  m.geom_size[g], m.geom_rbound[g], m.geom_aabb[g, 3:] = geometry.box_geom_bounds(half, np)
  return m


def render_frames(env: CaptureEnv, traj: dict, episode: int = 0, every: int = 4,
                  camera: str = "track", height: int = 360, width: int = 480) -> list[np.ndarray]:
  """Frames of one recorded episode (see run_episodes(record=True)), every `every` steps.
  camera: a named camera of the scene ('side', 'behind'), or 'track', which follows the midpoint
  of gripper and target from the side."""
  import mujoco

  m = episode_model(env, traj, episode)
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


def video_format(path: str) -> str:
  """The format `write_video` uses for `path`: '.mp4' or '.gif' (by extension, any case); any
  other extension is refused with a ValueError naming the supported ones. Cheap: call it before
  rendering to fail early."""
  ext = os.path.splitext(path)[1].lower()
  if ext not in VIDEO_FORMATS:
    raise ValueError(f"cannot write video {path!r}: unsupported extension {ext or '(none)'!r}; "
                     f"supported: {', '.join(VIDEO_FORMATS)}")
  return ext


def write_video(frames: list[np.ndarray], path: str, fps: int = 30) -> None:
  """Writes `frames` (H x W x 3 uint8 arrays, all one size) to `path`: an MP4 (H.264) for .mp4, an
  animated GIF that loops forever, each frame shown 1/fps s (GIF keeps whole hundredths), for .gif."""
  ext = video_format(path)
  if len(frames) == 0:
    raise ValueError(f"cannot write video {path!r}: no frames")
  try:
    import imageio.v2 as imageio
  except ImportError:
    raise RuntimeError("writing video needs imageio (and imageio-ffmpeg for .mp4): "
                       "pip install 'mjx-capture[video]'") from None
  if ext == ".gif":
    imageio.mimsave(path, [np.asarray(f, np.uint8) for f in frames], format="GIF", duration=1000 / fps, loop=0)
    return
  try:
    import imageio_ffmpeg  # noqa: F401  (imageio's ffmpeg writer needs it)
  except ImportError:
    raise RuntimeError("writing .mp4 needs imageio-ffmpeg: pip install 'mjx-capture[video]' "
                       "(or write a .gif, which needs only imageio)") from None
  with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as w:
    for f in frames:
      w.append_data(f)
