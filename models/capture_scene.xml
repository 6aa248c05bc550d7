<!--
  Soft-capture scene: a free-floating three-finger gripper (Robotiq-3F-like, fingers fixed open)
  and a free-floating box target, in zero gravity.

  Gripper frame: +y is the approach direction, the palm's front face is at y = +0.051, two fingers
  sit side by side at x = -/+0.036 on the -z side and one at x = 0 on the +z side (dimensions from
  ../shared/seed/reference-notes.md). Each finger is three capsules (proximal, middle, distal)
  through the joint points (y, |z|) = (0.062, 0.050) (0.090, 0.0657) (0.118, 0.0815) (0.165, 0.098),
  radius 0.0155 (the finger's 0.031 width), which gives open gaps of about 0.069 at the base,
  0.132 mid-finger and 0.165 at the tips, as the real hand.

  Why a mocap gripper: the reference drives its gripper with a 500 N fixed constraint that tracks
  the commanded pose within one step, i.e. it is in effect kinematic. A mocap body is exactly that,
  needs no degrees of freedom or weld rows in the MJX solver (the scene has nv = 6: only the
  target), and its geoms still make real contacts that push the free target, whose normal forces
  the touch sensors read. The fingers are rigid (no joints): the soft-capture phase never moves
  them, and joint-free fingers more than double MJX throughput.

  Values that config overrides at load time (scene.py): timestep, solver iterations, condim,
  target size and mass, and the capture site position (it depends on the target size).
-->
<mujoco model="soft_capture">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.004166666666666667" gravity="0 0 0" iterations="4" ls_iterations="8"
          density="0" viscosity="0"/>
  <size memory="1M"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6"/>
  </visual>
  <default>
    <default class="gripper">
      <geom contype="1" conaffinity="0" condim="3" friction="0.5 0.005 0.0001" rgba="0.3 0.3 0.35 1"/>
      <default class="finger">
        <geom type="capsule" size="0.0155" rgba="0.75 0.75 0.8 1"/>
      </default>
      <default class="touch">
        <site type="box" group="4" rgba="1 0.4 0.1 0.15"/>
      </default>
    </default>
  </default>
  <asset>
    <texture name="stars" type="skybox" builtin="gradient" rgb1="0.02 0.02 0.06" rgb2="0 0 0" width="64" height="64"/>
    <material name="panel" rgba="0.85 0.65 0.2 1" specular="0.6"/>
  </asset>

  <worldbody>
    <light pos="0.5 -1 2.5" dir="-0.2 0.4 -1" diffuse="0.8 0.8 0.8"/>
    <camera name="side" pos="1.35 0.35 1.45" xyaxes="-0.26 0.97 0 -0.3 -0.08 0.95" fovy="45"/>
    <camera name="behind" pos="0 -0.45 1.25" xyaxes="1 0 0 0 0.35 0.94" fovy="50"/>

    <body name="gripper" mocap="true" pos="0 0 1" childclass="gripper">
      <geom name="palm" type="box" size="0.065 0.0525 0.0665" pos="0 -0.0015 0"/>
      <!-- finger 0: +z side, x = 0 -->
      <geom name="f0_prox" class="finger" fromto="0 0.062 0.050  0 0.090 0.0657"/>
      <geom name="f0_mid"  class="finger" fromto="0 0.090 0.0657 0 0.118 0.0815"/>
      <geom name="f0_dist" class="finger" fromto="0 0.118 0.0815 0 0.165 0.098"/>
      <!-- finger 1: -z side, x = -0.036 -->
      <geom name="f1_prox" class="finger" fromto="-0.036 0.062 -0.050  -0.036 0.090 -0.0657"/>
      <geom name="f1_mid"  class="finger" fromto="-0.036 0.090 -0.0657 -0.036 0.118 -0.0815"/>
      <geom name="f1_dist" class="finger" fromto="-0.036 0.118 -0.0815 -0.036 0.165 -0.098"/>
      <!-- finger 2: -z side, x = +0.036 -->
      <geom name="f2_prox" class="finger" fromto="0.036 0.062 -0.050  0.036 0.090 -0.0657"/>
      <geom name="f2_mid"  class="finger" fromto="0.036 0.090 -0.0657 0.036 0.118 -0.0815"/>
      <geom name="f2_dist" class="finger" fromto="0.036 0.118 -0.0815 0.036 0.165 -0.098"/>

      <!-- One touch site around the whole gripper: its reading is the total normal contact force
           on the gripper, each contact counted once (the tactile observation). -->
      <site name="touch_gripper" class="touch" size="0.075 0.13 0.13" pos="0 0.065 0"/>
      <!-- Per-link touch sites (boxes along each link; diagnostics and per-link plots). The
           proximal boxes start 1 mm in front of the palm site so the two never overlap. -->
      <site name="touch_palm" class="touch" size="0.066 0.0535 0.0675" pos="0 -0.0015 0"/>
      <site name="touch_f0_prox" class="touch" size="0.0175 0.0175" fromto="0 0.0545 0.0458  0 0.090 0.0657"/>
      <site name="touch_f0_mid"  class="touch" size="0.0175 0.0175" fromto="0 0.090 0.0657 0 0.118 0.0815"/>
      <site name="touch_f0_dist" class="touch" size="0.0175 0.0175" fromto="0 0.118 0.0815 0 0.180 0.1033"/>
      <site name="touch_f1_prox" class="touch" size="0.0175 0.0175" fromto="-0.036 0.0545 -0.0458  -0.036 0.090 -0.0657"/>
      <site name="touch_f1_mid"  class="touch" size="0.0175 0.0175" fromto="-0.036 0.090 -0.0657 -0.036 0.118 -0.0815"/>
      <site name="touch_f1_dist" class="touch" size="0.0175 0.0175" fromto="-0.036 0.118 -0.0815 -0.036 0.180 -0.1033"/>
      <site name="touch_f2_prox" class="touch" size="0.0175 0.0175" fromto="0.036 0.0545 -0.0458  0.036 0.090 -0.0657"/>
      <site name="touch_f2_mid"  class="touch" size="0.0175 0.0175" fromto="0.036 0.090 -0.0657 0.036 0.118 -0.0815"/>
      <site name="touch_f2_dist" class="touch" size="0.0175 0.0175" fromto="0.036 0.118 -0.0815 0.036 0.180 -0.1033"/>
      <!-- Where the target's centre should sit when captured; y is set from the target size. -->
      <site name="capture" type="sphere" size="0.006" pos="0 0.181 0" rgba="0.1 1 0.2 0.8" group="2"/>
      <!-- Centre of the palm's front face: origin of the closest-point observation. -->
      <site name="palm_front" type="sphere" size="0.004" pos="0 0.051 0" rgba="0.2 0.4 1 0.8" group="2"/>
    </body>

    <body name="target" pos="0 0.7 1">
      <freejoint name="target"/>
      <geom name="target" type="box" size="0.1 0.1 0.02" mass="50" material="panel"
            contype="0" conaffinity="1" condim="3" friction="0.5 0.005 0.0001"/>
    </body>
  </worldbody>

  <sensor>
    <touch name="touch_gripper" site="touch_gripper"/>
    <touch name="touch_palm" site="touch_palm"/>
    <touch name="touch_f0_prox" site="touch_f0_prox"/>
    <touch name="touch_f0_mid" site="touch_f0_mid"/>
    <touch name="touch_f0_dist" site="touch_f0_dist"/>
    <touch name="touch_f1_prox" site="touch_f1_prox"/>
    <touch name="touch_f1_mid" site="touch_f1_mid"/>
    <touch name="touch_f1_dist" site="touch_f1_dist"/>
    <touch name="touch_f2_prox" site="touch_f2_prox"/>
    <touch name="touch_f2_mid" site="touch_f2_mid"/>
    <touch name="touch_f2_dist" site="touch_f2_dist"/>
  </sensor>
</mujoco>
