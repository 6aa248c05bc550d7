"""The observation layout, in one table, and its builder.

`layout(obs_mode, tactile, touch_per_link)` lists (name, slice, meaning) for every index: the one
place where the 39/40-D paper layout (and the continuous `rot6d` variant, and the per-link touch
variant) is defined. Touch, when observed, is always the last entry. All vectors are in the world
(inertial) frame, as in the paper; angles in radians; no normalisation (the trainer may add it).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_capture.task import geometry
from mjx_capture.task.scene import LINK_TOUCH_SENSORS

# (name, meaning). Orientation entries have 3 values (Euler) in 'paper' mode and 6 in 'rot6d'.
_ENTRIES = (
    ("gripper_pos", "gripper position"),
    ("gripper_rot", "gripper orientation"),
    ("gripper_linvel", "gripper linear velocity"),
    ("gripper_angvel", "gripper angular velocity"),
    ("target_pos", "observed target position (with observation noise)"),
    ("target_rot", "target orientation"),
    ("rel_pos", "observed target position - gripper position"),
    ("rel_rot", "relative orientation"),
    ("target_linvel", "observed target linear velocity (with observation noise)"),
    ("target_angvel", "observed target angular velocity (with observation noise)"),
    ("rel_linvel", "observed target linear velocity - gripper linear velocity"),
    ("rel_angvel", "observed target angular velocity - gripper angular velocity"),
    ("closest_vec", "closest point of the (observed) target box minus the palm's front-face centre"),
)
_ROT = {"gripper_rot", "target_rot", "rel_rot"}
_ROT_MEANING = {
    "paper": "Euler roll, pitch, yaw (R = Rz Ry Rx, PyBullet's convention); rel_rot = target - gripper",
    "rot6d": "first two columns of the rotation matrix; rel_rot = columns of R_gripper^T R_target",
}


class Entry(NamedTuple):
  name: str
  start: int
  stop: int
  meaning: str


def layout(obs_mode: str, tactile: bool, touch_per_link: bool = False) -> tuple[Entry, ...]:
  """Every observation entry with its index range; the last is touch if tactile: the summed
  normal force (1 value), or with `touch_per_link` each link's (EnvConfig.touch_per_link)."""
  out, i = [], 0
  for name, meaning in _ENTRIES:
    n = (6 if obs_mode == "rot6d" else 3) if name in _ROT else 3
    if name in _ROT:
      meaning = f"{meaning}: {_ROT_MEANING[obs_mode]}"
    out.append(Entry(name, i, i + n, meaning))
    i += n
  if tactile and touch_per_link:
    out.append(Entry("touch", i, i + len(LINK_TOUCH_SENSORS),
                     f"normal contact force on each link, N (touch sensors {', '.join(LINK_TOUCH_SENSORS)})"))
  elif tactile:
    out.append(Entry("touch", i, i + 1,
                     "summed normal contact force on the gripper, N (touch sensor)"))
  return tuple(out)


def size(obs_mode: str, tactile: bool, touch_per_link: bool = False) -> int:
  return layout(obs_mode, tactile, touch_per_link)[-1].stop


def scale_touch(obs, scale, obs_mode: str):
  """A tactile observation (batch) with its touch values multiplied by `scale` (0: blind to
  touch). Touch is the last entry, whatever its width: everything after the non-tactile part."""
  start = size(obs_mode, False)
  return jnp.asarray(obs).at[..., start:].multiply(scale)


def describe(obs_mode: str = "paper", tactile: bool = True, touch_per_link: bool = False) -> str:
  """A printable index table (used in docs and `python -m mjx_capture.task.observation`)."""
  rows = [f"{'index':>7}  {'name':<15} meaning"]
  for e in layout(obs_mode, tactile, touch_per_link):
    idx = f"{e.start}" if e.stop - e.start == 1 else f"{e.start}-{e.stop - 1}"
    rows.append(f"{idx:>7}  {e.name:<15} {e.meaning}")
  return "\n".join(rows)


def build(obs_mode: str, tactile: bool, touch_per_link: bool = False, *, gripper_pos, gripper_quat, gripper_linvel,
          gripper_angvel, target_pos, target_quat, target_linvel, target_angvel, closest_vec,
          touch) -> jax.Array:
  """The named parts, concatenated in `layout`'s order (single instance): the table above is the
  only place the order lives, and a part of the wrong size fails here at trace time."""
  if obs_mode == "paper":
    g_rot = geometry.quat_to_euler(gripper_quat)
    t_rot = geometry.quat_to_euler(target_quat)
    r_rot = t_rot - g_rot
  else:
    rg = geometry.quat_to_mat(gripper_quat)
    rt = geometry.quat_to_mat(target_quat)
    g_rot, t_rot = geometry.mat_to_rot6d(rg), geometry.mat_to_rot6d(rt)
    r_rot = geometry.mat_to_rot6d(rg.T @ rt)
  parts = {
      "gripper_pos": gripper_pos, "gripper_rot": g_rot, "gripper_linvel": gripper_linvel,
      "gripper_angvel": gripper_angvel, "target_pos": target_pos, "target_rot": t_rot,
      "rel_pos": target_pos - gripper_pos, "rel_rot": r_rot, "target_linvel": target_linvel,
      "target_angvel": target_angvel, "rel_linvel": target_linvel - gripper_linvel,
      "rel_angvel": target_angvel - gripper_angvel, "closest_vec": closest_vec,
      "touch": jnp.reshape(touch, (-1,)),
  }
  entries = layout(obs_mode, tactile, touch_per_link)
  for e in entries:
    if parts[e.name].shape != (e.stop - e.start,):
      raise ValueError(f"observation part {e.name!r} has shape {parts[e.name].shape}, "
                       f"the layout gives {e.stop - e.start} values")
  return jnp.concatenate([parts[e.name] for e in entries])


if __name__ == "__main__":
  from mjx_capture import cli

  with cli.reader_may_stop_early():
    for mode in ("paper", "rot6d"):
      print(f"obs_mode={mode!r}, tactile=True ({size(mode, True)} values; {size(mode, False)} without touch)")
      print(describe(mode, True), end="\n\n")
    print(f"touch_per_link=true: touch is {size('paper', True, True) - size('paper', False)} values")
