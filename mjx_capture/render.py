"""Off-screen rendering of recorded episodes with C MuJoCo's renderer, and video files.

`render_frames` replays one episode of `evaluation.run_episodes(record=True)` in the C model (the
MJX state is all there: gripper mocap pose and target qpos); `write_video` writes MP4 or GIF.
"""

from __future__ import annotations

import os

import numpy as np

from mjx_capture.task.env import CaptureEnv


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
