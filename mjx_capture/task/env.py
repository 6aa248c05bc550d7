"""The soft-capture environment: pure single-instance `reset`/`step` over MJX, brax-compatible.

`CaptureEnv` follows `brax.envs.base.Env` (reset(rng) -> State, step(state, action) -> State) so
brax wrappers and trainers can drive it. Batch it with `jax.vmap` (or brax's VmapWrapper) and use
`AutoReset` for continuing rollouts; it keeps the true final observation for bootstrapping.

Episodes end only by truncation at `episode_length`; `info['truncation']` and
`info['terminated']` are kept apart (`terminated` is always 0 in this task, there is no true
terminal state). A step whose physics produced NaN/inf is discarded (the state before it is kept),
its episode is truncated and counted in `metrics['nan_reset']`, so one bad env never poisons a
batch.
"""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State, Wrapper
from mujoco import mjx

from mjx_capture.config import EnvConfig
from mjx_capture.task import contacts, geometry, observation, randomize, rewards
from mjx_capture.task.scene import Scene, approach_weights, load_scene

ACTION_SIZE = 6  # translation (3) and rotation vector (3) of the gripper, body frame

# Per-step quantities copied to `metrics` (floats), so that wrappers and loggers see them all.
# Per-episode running sums (info['sums']): divide by the step count for episode means.
SUM_KEYS = rewards.TERMS + ("total", "in_contact", "enclosed", "touch")
METRIC_KEYS = rewards.TERMS + ("total", "distance_m", "angle_rad", "touch", "peak_touch", "touch_impulse",
                               "target_dv", "in_contact",
                               "enclosed", "success", "streak", "longest_streak",
                               "first_success_step", "nan_reset")
# What a finished episode reports (AutoReset's info['episode']), and over which episodes each is
# averaged: None = all, a key = only those where that key is 1 (the step of first success means
# something only in successful episodes). Loggers and evaluation take their keys from here.
EPISODE_METRICS: dict[str, str | None] = {
    "success": None, "first_success_step": "success", "longest_streak": None, "mean_total": None,
    **{f"mean_{t}": None for t in rewards.TERMS}, "mean_in_contact": None, "mean_touch": None,
    "peak_touch": None, "touch_impulse": None, "target_dv": None,
}


def _maybe_array(x):
  return None if x is None else jnp.asarray(x, jnp.float32)


class CaptureEnv(Env):
  """Free-floating gripper approaching a drifting box target (paper Sec. III)."""

  def __init__(self, cfg: EnvConfig = EnvConfig(), scene: Optional[Scene] = None):
    self.cfg = cfg
    self.scene = scene if scene is not None else load_scene(cfg)
    sc, ids = self.scene, self.scene.ids
    self._model = sc.mjx_model
    self._template = mjx.make_data(self._model)
    self.reward_geometry = rewards.RewardGeometry(
        capture_pos=jnp.asarray(sc.capture_pos, jnp.float32),
        capture_quat=jnp.asarray(cfg.reward.capture_quat, jnp.float32),
        hull_a=jnp.asarray(sc.hull_a, jnp.float32),
        hull_b=jnp.asarray(sc.hull_b, jnp.float32),
        key_points=jnp.asarray(sc.key_points, jnp.float32),
        palm_pos=_maybe_array(sc.palm_pos),
        palm_rot=_maybe_array(sc.palm_rot),
        palm_half=_maybe_array(sc.palm_half_size),
        target_half=jnp.asarray(sc.target_half_size, jnp.float32),
    )
    m = sc.mj_model
    pair = (m.geom_contype[ids.gripper_geoms] & m.geom_conaffinity[ids.target_geom]) | (
        m.geom_conaffinity[ids.gripper_geoms] & m.geom_contype[ids.target_geom])
    if not pair.any():
      raise ValueError("the scene has no gripper-target collision pairs (check contype/conaffinity)")
    self._obs_size = observation.size(cfg.obs_mode, cfg.tactile, cfg.touch_per_link)
    # For a size regime (RandomizationConfig.target_side_range / target_thickness_range): the key
    # point lattice of a unit half-size box, and the capture point's dependence on the box. The
    # scene puts the captured box's centre clearance + its approach-axis half extent in front of
    # the palm (scene._patched_spec), an extent linear in the half sizes (scene.approach_weights).
    self._unit_key_points = jnp.asarray(
        geometry.np_key_point_lattice(cfg.reward.key_point_lattice, np.ones(3)), jnp.float32)
    weights = approach_weights(cfg)
    self._approach_weights = jnp.asarray(weights, jnp.float32)
    self._capture_base = jnp.asarray(
        sc.capture_pos - np.array([0.0, weights @ sc.target_half_size, 0.0]), jnp.float32)

  # ------------------------------------------------------------------ brax Env interface
  @property
  def observation_size(self) -> int:
    return self._obs_size

  @property
  def action_size(self) -> int:
    return ACTION_SIZE

  @property
  def backend(self) -> str:
    return "mjx"

  @property
  def dt(self) -> float:
    return self.cfg.control_dt

  # ------------------------------------------------------------------ helpers
  def model_for_episode(self, mass: jax.Array, half_size: Optional[jax.Array] = None):
    """The MJX model with this episode's target: its mass, inertia and the constants
    mj_setConst would give, and with `half_size` (a size regime) the box's extents and bounds.
    Without a size, inverse weights scale as 1/mass for the fixed shape. With one, the free
    body's are set whole: 1/mass for translation and the mean of 1/I over the principal axes
    for rotation (the box's centre of mass is its body origin). body_subtreemass and dof_M0
    keep the compiled mass: MJX 3.17 reads them only for subtree velocity sensors, which this
    scene does not have (tests/test_references.py checks the rest against C MuJoCo)."""
    m, sc, ids = self._model, self.scene, self.scene.ids
    b, dof = ids.target_body, slice(ids.target_qvel, ids.target_qvel + 6)
    if half_size is None:
      scale = sc.target_mass0 / mass
      return m.replace(
          body_mass=m.body_mass.at[b].set(mass),
          body_inertia=m.body_inertia.at[b].set(mass * jnp.asarray(sc.target_unit_inertia)),
          body_invweight0=m.body_invweight0.at[b].multiply(scale),
          dof_invweight0=m.dof_invweight0.at[dof].multiply(scale),
      )
    g = ids.target_geom
    a, bb, c = 2 * half_size
    inertia = mass * jnp.stack([bb * bb + c * c, a * a + c * c, a * a + bb * bb]) / 12.0
    trans, rot = 1.0 / mass, jnp.mean(1.0 / inertia)
    size, rbound, aabb = geometry.box_geom_bounds(half_size)
    return m.replace(
        body_mass=m.body_mass.at[b].set(mass),
        body_inertia=m.body_inertia.at[b].set(inertia),
        body_invweight0=m.body_invweight0.at[b].set(jnp.stack([trans, rot])),
        dof_invweight0=m.dof_invweight0.at[dof].set(jnp.concatenate([jnp.full(3, trans), jnp.full(3, rot)])),
        geom_size=m.geom_size.at[g].set(size),
        geom_rbound=m.geom_rbound.at[g].set(rbound),
        geom_aabb=m.geom_aabb.at[g, 3:].set(aabb),
    )

  def reward_geometry_for(self, half_size: Optional[jax.Array]) -> rewards.RewardGeometry:
    """The reward's geometry for a box of these half extents (None: the nominal box): the key
    point lattice over it, and the capture point that leaves the clearance in front of it."""
    if half_size is None:
      return self.reward_geometry
    extent = self._approach_weights @ half_size
    return self.reward_geometry._replace(key_points=self._unit_key_points * half_size,
                                         capture_pos=self._capture_base.at[1].add(extent), target_half=half_size)

  def reward_terms(self, half_size, gripper_pos, gripper_quat, target_pos, target_quat, contact) -> dict:
    """rewards.terms for this episode's box, with the config's distance term."""
    rc = self.cfg.reward
    return rewards.terms(self.reward_geometry_for(half_size), gripper_pos, gripper_quat, target_pos, target_quat,
                         contact, rc.distance_from, rc.palm_distance_offset)

  @staticmethod
  def episode_half_size(info: dict) -> Optional[jax.Array]:
    """This episode's box half extents when a size regime drew them (info), else None."""
    return info.get("target_half_size")

  def target_state(self, data):
    i, v = self.scene.ids.target_qpos, self.scene.ids.target_qvel
    pos, quat = data.qpos[i:i + 3], data.qpos[i + 3:i + 7]
    linvel = data.qvel[v:v + 3]
    angvel = geometry.quat_to_mat(quat) @ data.qvel[v + 3:v + 6]  # free joint: body frame
    return pos, quat, linvel, angvel

  def in_contact(self, data) -> jax.Array:
    """Any gripper-target contact with signed distance below the configured threshold."""
    ids = self.scene.ids
    return contacts.between(data, ids.gripper_geoms, ids.target_geom, self.cfg.reward.contact_penetration)

  def _target_estimate(self, key, data, bias) -> jax.Array:
    """The target's state as the sensor reports it now, (13,) = pos, quat, linvel, angvel."""
    rc = self.cfg.randomization
    t_pos, t_quat, t_lin, t_ang = self.target_state(data)
    k1, k2, k3 = jax.random.split(key, 3)
    t_pos = t_pos + jax.random.uniform(k1, (3,), minval=-1) * rc.obs_target_pos_noise + bias
    t_lin = t_lin + jax.random.uniform(k2, (3,), minval=-1) * rc.obs_target_vel_noise
    t_ang = t_ang + jax.random.uniform(k3, (3,), minval=-1) * rc.obs_target_vel_noise
    if rc.obs_target_rot_noise > 0:  # static: the default draws exactly what it always drew
      turn = jax.random.uniform(jax.random.fold_in(key, 3), (3,), minval=-1) * rc.obs_target_rot_noise
      t_quat = geometry.quat_mul(t_quat, geometry.quat_from_rotvec(turn))
    if not rc.observe_target_velocity:
      t_lin, t_ang = jnp.zeros(3), jnp.zeros(3)
    return jnp.concatenate([t_pos, t_quat, t_lin, t_ang])

  def _sensing_memory(self, estimate, drift=None) -> dict:
    """What the drift, delay, sample-and-hold and touch trace keep at reset (info['sensing']);
    empty when all are off, so the default state is the paper's."""
    rc, out = self.cfg.randomization, {}
    if drift is not None:
      out["drift"] = drift
    if rc.obs_target_delay_steps > 0:
      out["history"] = jnp.tile(estimate, (rc.obs_target_delay_steps + 1, 1))  # oldest first
    if rc.obs_target_hold_steps > 1:
      out["held"] = estimate
    if self.cfg.touch_trace_decay > 0:
      out["touch_trace"] = self._no_touch()  # no contact at reset (see reset)
    return out

  def _no_touch(self) -> jax.Array:
    """The touch reading without contact: the summed force, or one per link (touch_per_link)."""
    return jnp.zeros(len(self.scene.ids.link_touch_adr) if self.cfg.touch_per_link else ())

  def _touch_seen(self, touch, memory: dict) -> tuple[jax.Array, dict]:
    """(the touch reading the policy sees, the updated memory): the force itself, or its leaky
    peak-hold (EnvConfig.touch_trace_decay)."""
    decay = self.cfg.touch_trace_decay
    if decay == 0:
      return touch, memory
    seen = jnp.maximum(touch, decay * memory["touch_trace"])
    return seen, dict(memory, touch_trace=seen)

  def _sensed(self, estimate, memory: dict, step) -> tuple[jax.Array, dict]:
    """(the target state the policy sees at `step`, the updated memory): delayed, then held."""
    rc, memory = self.cfg.randomization, dict(memory)
    seen = estimate
    if rc.obs_target_delay_steps > 0:
      memory["history"] = jnp.concatenate([memory["history"][1:], estimate[None]])
      seen = memory["history"][0]
    if rc.obs_target_hold_steps > 1:
      memory["held"] = jnp.where(step % rc.obs_target_hold_steps == 0, seen, memory["held"])
      seen = memory["held"]
    return seen, memory

  def _observe(self, gripper_pos, gripper_quat, gripper_linvel, gripper_angvel, target, touch) -> jax.Array:
    t_pos, t_quat, t_lin, t_ang = target[:3], target[3:7], target[7:10], target[10:13]
    palm = gripper_pos + geometry.quat_to_mat(gripper_quat) @ jnp.asarray(self.scene.palm_front_pos)
    # From the (estimated) target pose: the policy never sees the true box.
    closest = geometry.closest_point_on_box(palm, t_pos, geometry.quat_to_mat(t_quat),
                                            jnp.asarray(self.scene.target_half_size)) - palm
    return observation.build(
        self.cfg.obs_mode, self.cfg.tactile, self.cfg.touch_per_link, gripper_pos=gripper_pos,
        gripper_quat=gripper_quat, gripper_linvel=gripper_linvel, gripper_angvel=gripper_angvel, target_pos=t_pos,
        target_quat=t_quat, target_linvel=t_lin, target_angvel=t_ang, closest_vec=closest,
        touch=touch)

  # ------------------------------------------------------------------ reset / step
  def reset(self, rng: jax.Array) -> State:
    k_params, k_obs, k_next = jax.random.split(rng, 3)
    p = randomize.draw(k_params, self.cfg.randomization, self.reward_geometry.capture_quat,
                       self.scene.target_half_size)
    half = p.target_half_size if self.cfg.randomization.randomizes_target_size else None
    ids = self.scene.ids
    qpos = jnp.zeros(self._model.nq).at[ids.target_qpos:ids.target_qpos + 3].set(p.target_pos)
    qpos = qpos.at[ids.target_qpos + 3:ids.target_qpos + 7].set(p.target_quat)
    ang_body = geometry.quat_to_mat(p.target_quat).T @ p.target_angvel
    qvel = jnp.zeros(self._model.nv).at[ids.target_qvel:ids.target_qvel + 3].set(p.target_linvel)
    qvel = qvel.at[ids.target_qvel + 3:ids.target_qvel + 6].set(ang_body)
    g_pos = jnp.asarray(self.cfg.randomization.gripper_start_pos, jnp.float32)
    # No physics at reset: the next mjx.step recomputes everything from qpos/qvel/mocap. The
    # target starts well clear of the gripper, so the touch reading is 0.
    data = self._template.replace(
        qpos=qpos, qvel=qvel,
        mocap_pos=self._template.mocap_pos.at[ids.mocap].set(g_pos),
        mocap_quat=self._template.mocap_quat.at[ids.mocap].set(p.gripper_quat))
    zero3 = jnp.zeros(3)
    rc = self.cfg.randomization
    bias = (jax.random.uniform(jax.random.fold_in(k_params, randomize.STREAM_BIAS), (3,), minval=-1)
            * rc.obs_target_pos_bias
            if rc.obs_target_pos_bias > 0 else zero3)
    drift = (rc.obs_target_pos_drift * jax.random.normal(jax.random.fold_in(k_params, randomize.STREAM_DRIFT), (3,))
             if rc.obs_target_pos_drift > 0 else None)  # from its stationary law
    estimate = self._target_estimate(k_obs, data, bias if drift is None else bias + drift)
    sensing = self._sensing_memory(estimate, drift)
    obs = self._observe(g_pos, p.gripper_quat, zero3, zero3, estimate, self._no_touch())
    named = self.reward_terms(half, g_pos, p.gripper_quat, p.target_pos, p.target_quat, jnp.zeros((), bool))
    streak = rewards.streak_init()
    metrics = {k: jnp.zeros(()) for k in METRIC_KEYS}
    metrics.update({k: named[k] for k in ("distance_m", "angle_rad")})
    metrics["first_success_step"] = jnp.full((), -1.0, jnp.float32)
    info = {
        "rng": k_next,
        "step": jnp.zeros((), jnp.int32),
        "target_mass": p.target_mass,
        "gripper_linvel": zero3,
        "gripper_angvel": zero3,
        "streak": streak,
        "target_linvel0": p.target_linvel,  # the drift that only contact can change (zero g)
        "obs_bias": bias,  # this episode's target-position bias (sensing regime)
        "sensing": sensing,  # delayed / held target observations (sensing regimes)
        "sums": {k: jnp.zeros(()) for k in SUM_KEYS},
        "truncation": jnp.zeros(()),
        "terminated": jnp.zeros(()),
    }
    if half is not None:  # only with a size regime, so the default state keeps its structure
      info["target_half_size"] = half
    return State(pipeline_state=data, obs=obs, reward=jnp.zeros(()), done=jnp.zeros(()),
                 metrics=metrics, info=info)

  def step(self, state: State, action: jax.Array) -> State:
    cfg, ids = self.cfg, self.scene.ids
    rng, k_act, k_obs = jax.random.split(state.info["rng"], 3)
    a = jnp.clip(action, -1.0, 1.0)
    a = a * (1.0 + jax.random.uniform(k_act, (ACTION_SIZE,), minval=-1) * cfg.randomization.action_noise)

    data0 = state.pipeline_state
    g_pos0, g_quat0 = data0.mocap_pos[ids.mocap], data0.mocap_quat[ids.mocap]
    # Displacement in the gripper's own body frame (paper Sec. III-B).
    g_pos = g_pos0 + geometry.quat_to_mat(g_quat0) @ (cfg.max_translation * a[:3])
    g_quat = geometry.quat_normalize(
        geometry.quat_mul(g_quat0, geometry.quat_from_rotvec(cfg.max_rotation * a[3:])))
    data = data0.replace(mocap_pos=data0.mocap_pos.at[ids.mocap].set(g_pos),
                         mocap_quat=data0.mocap_quat.at[ids.mocap].set(g_quat))
    half = self.episode_half_size(state.info)
    model = self.model_for_episode(state.info["target_mass"], half)
    for _ in range(cfg.substeps):  # static, small: unrolled
      data = mjx.step(model, data)

    bad = ~(jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel)))
    data = jax.tree.map(lambda new, old: jnp.where(bad, old, new), data, data0)
    g_pos = jnp.where(bad, g_pos0, g_pos)
    g_quat = jnp.where(bad, g_quat0, g_quat)

    g_lin = (g_pos - g_pos0) / cfg.control_dt
    g_ang = geometry.quat_angvel(g_quat0, g_quat, cfg.control_dt)
    touch = data.sensordata[ids.total_touch_adr]
    contact = self.in_contact(data)
    t_pos, t_quat, t_vel, _ = self.target_state(data)
    named = self.reward_terms(half, g_pos, g_quat, t_pos, t_quat, contact)
    reward = jnp.where(bad, 0.0, rewards.total(named, cfg.reward.term_scales))

    step = state.info["step"] + 1
    streak = rewards.streak_update(state.info["streak"], reward, step,
                                   cfg.reward.success_threshold, cfg.reward.success_steps)
    truncated = (step >= cfg.episode_length) | bad
    sensing, offset = state.info["sensing"], state.info["obs_bias"]
    if cfg.randomization.obs_target_pos_drift > 0:
      sensing = dict(sensing, drift=randomize.drift_step(jax.random.fold_in(k_obs, randomize.STREAM_DRIFT),
                                                         cfg.randomization, sensing["drift"]))
      offset = offset + sensing["drift"]
    estimate = self._target_estimate(k_obs, data, offset)
    seen, sensing = self._sensed(estimate, sensing, step)
    felt = data.sensordata[ids.link_touch_adr] if cfg.touch_per_link else touch
    touch_seen, sensing = self._touch_seen(felt, sensing)
    obs = self._observe(g_pos, g_quat, g_lin, g_ang, seen, touch_seen)

    # Start from the incoming metrics so keys added by wrappers (brax's EpisodeWrapper) persist.
    metrics = dict(state.metrics)
    # Per-episode running values: AutoReset hands a fresh episode (step 0) the finished one's
    # metrics, so they restart here rather than from those.
    running = lambda k: jnp.where(state.info["step"] == 0, 0.0, state.metrics[k])
    metrics.update({t: named[t] for t in rewards.TERMS + ("distance_m", "angle_rad")})
    metrics.update(
        total=reward, touch=touch, peak_touch=jnp.maximum(running("peak_touch"), touch),
        # Gentleness: the impulse of the summed normal force so far (N s), and how far contact
        # has changed the target's drift (m/s; nothing else acts on it in zero g).
        touch_impulse=running("touch_impulse") + touch * cfg.control_dt,
        target_dv=jnp.linalg.norm(t_vel - state.info["target_linvel0"]),
        in_contact=contact.astype(jnp.float32),
        enclosed=named["surrounding"], success=streak.success.astype(jnp.float32),
        streak=streak.current.astype(jnp.float32),
        longest_streak=streak.longest.astype(jnp.float32),
        first_success_step=streak.first_success_step.astype(jnp.float32),
        nan_reset=bad.astype(jnp.float32))
    sums = {k: state.info["sums"][k] + metrics[k] for k in SUM_KEYS}
    info = dict(state.info, rng=rng, step=step, sums=sums, sensing=sensing, gripper_linvel=g_lin, gripper_angvel=g_ang,
                streak=streak, truncation=truncated.astype(jnp.float32),
                terminated=jnp.zeros(()))
    return state.replace(pipeline_state=data, obs=obs, reward=reward,
                         done=truncated.astype(jnp.float32), metrics=metrics, info=info)


def episode_summary(state: State) -> dict:
  """Last-step metrics plus per-episode means of the summed quantities (`mean_*`)."""
  out = dict(state.metrics)
  if "sums" in state.info:
    steps = jnp.maximum(state.info["step"], 1).astype(jnp.float32)
    out.update({f"mean_{k}": v / steps for k, v in state.info["sums"].items()})
  return out


class AutoReset(Wrapper):
  """Resets finished episodes in place with a fresh randomised start (reset is physics-free and
  cheap, so it is computed every step and selected). Before overwriting, the finished episode's
  true last observation is kept in `info['final_obs']` and its metrics in `info['episode']`, so a
  learner can bootstrap on truncation and loggers see complete episodes."""

  def reset(self, rng: jax.Array) -> State:
    state = self.env.reset(rng)
    state.info["final_obs"] = state.obs
    state.info["episode"] = episode_summary(state)
    return state

  def step(self, state: State, action: jax.Array) -> State:
    state = self.env.step(state, action)
    # fold_in: a key stream independent of the one the env's next step splits.
    fresh = self.env.reset(jax.random.fold_in(state.info["rng"], 1))
    done = state.done > 0

    def pick(f, s):
      return jnp.where(done, f, s)

    # Episode bookkeeping restarts with the fresh episode; the end-of-episode fields describe the
    # episode that just finished.
    own = ("truncation", "terminated", "final_obs", "episode")
    carried = {k: v for k, v in state.info.items() if k not in own}
    new_info = jax.tree.map(pick, {k: fresh.info[k] for k in carried}, carried)
    new_info.update(truncation=state.info["truncation"], terminated=state.info["terminated"],
                    final_obs=state.obs, episode=episode_summary(state))
    return state.replace(
        pipeline_state=jax.tree.map(pick, fresh.pipeline_state, state.pipeline_state),
        obs=pick(fresh.obs, state.obs), info=new_info)

