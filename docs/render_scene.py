"""Renders docs/scene.png: the scene at the start of an episode and at capture (scripted approach).

  MUJOCO_GL=osmesa python docs/render_scene.py [--out docs/scene.png]
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main():
  ap = argparse.ArgumentParser()
  ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "scene.png"))
  args = ap.parse_args()
  import jax
  import numpy as np
  from PIL import Image

  from mjx_capture import render
  from mjx_capture.config import EnvConfig
  from mjx_capture.task import scripted
  from mjx_capture.task.env import CaptureEnv

  env = CaptureEnv(EnvConfig(tactile=True))
  act = jax.vmap(lambda s: scripted.action(env, s))
  # run_episodes wants act(obs); the scripted expert needs the state, so roll out directly.
  def rollout(key):
    s = jax.vmap(env.reset)(jax.random.split(key, 1))
    def f(s, _):
      s = jax.vmap(env.step)(s, act(s))
      ps = s.pipeline_state
      return s, {"qpos": ps.qpos, "mocap_pos": ps.mocap_pos[:, 0], "mocap_quat": ps.mocap_quat[:, 0]}
    return jax.lax.scan(f, s, None, env.cfg.episode_length)[1]
  traj = jax.device_get(jax.jit(rollout)(jax.random.PRNGKey(2)))
  panels = []
  for t, cam in ((0, "track"), (60, "track"), (150, "track"), (499, "track")):
    one = {k: v[t:t + 1] for k, v in traj.items()}
    panels.append(render.render_frames(env, one, camera=cam, height=300, width=400)[0])
  Image.fromarray(np.concatenate(panels, axis=1)).save(args.out)
  print(f"wrote {args.out}")


if __name__ == "__main__":
  from mjx_capture import cli
  with cli.reader_may_stop_early():
    main()
