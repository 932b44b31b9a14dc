"""The task, composed once for both engines: episode draws, the reset pose, and what one control
step means (observations, reward, termination) as pure functions of the physics arrays.

`Task(config)` reads the robot (`robot`), the parameter noise (`randomize`) and the reward
table (`rewards`); the MJX env (`env`) and the MuJoCo C Gymnasium env (`gym`) each own only
their physics and call the same `draw_episode` and `step`. They use `jax.numpy` and run under jit in both.

Observation (29 values, the MathWorks example's set, in this order):
  0      y        torso lateral position (m)
  1      zhat     normalized torso height z / z0 - 1 (z0: the env's initial torso height)
  2..4   vx vy vz torso linear velocity, world frame (m/s)
  5..7   yaw pitch roll of the torso (rad, Z-Y-X Euler angles)
  8..10  their rates: body-frame angular velocity about z, y, x (rad/s)
  11..16 joint angles: right ankle, knee, hip, left ankle, knee, hip (rad)
  17..22 joint velocities, same order (rad/s)
  23..28 the previous action (the 6 normalized torques), same order
"""

from __future__ import annotations

from typing import Dict, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from bipedjax.config import Config
from bipedjax.envs import rewards
from bipedjax.envs.randomize import PhysicsParams, initial_torso_height, model_fields, sample_params, write_model_fields
from bipedjax.envs.robot import (ACTION_SIZE, JOINT_NAMES, Layout, euler_zyx, leg_geometry, load_model, make_layout,
                            nominal_from_model, sole_heights)

OBS_NAMES = (
    ("y", "zhat", "vx", "vy", "vz", "yaw", "pitch", "roll", "yaw_rate", "pitch_rate", "roll_rate")
    + tuple(f"{j}_angle" for j in JOINT_NAMES)
    + tuple(f"{j}_velocity" for j in JOINT_NAMES)
    + tuple(f"prev_action_{j}" for j in JOINT_NAMES)
)
OBS_SIZE = len(OBS_NAMES)

_MIRROR_NEGATED = ("y", "vy", "yaw", "roll", "yaw_rate", "roll_rate")
"""What the left-right mirror (y -> -y) flips: lateral position and velocity, and the angles
and rates about the x and z axes (angular velocity is a pseudovector: under the reflection its
x and z parts change sign, its y part does not). The hinges all turn about y."""


def _mirror_names(name: str) -> str:
    return name.replace("right", "\0").replace("left", "right").replace("\0", "left")


_OBS_MIRROR_INDEX = np.asarray([OBS_NAMES.index(_mirror_names(n)) for n in OBS_NAMES])
_OBS_MIRROR_SIGN = np.asarray([-1.0 if n in _MIRROR_NEGATED else 1.0 for n in OBS_NAMES], np.float32)
_ACTION_MIRROR_INDEX = np.asarray([JOINT_NAMES.index(_mirror_names(n)) for n in JOINT_NAMES])


def mirror_obs(obs: jnp.ndarray) -> jnp.ndarray:
    """The observation of the robot's left-right mirror image, (..., 29): the robot and its model
    are mirror-symmetric, so mirrored states and actions make mirrored trajectories."""
    return obs[..., _OBS_MIRROR_INDEX] * _OBS_MIRROR_SIGN


def mirror_action(action: jnp.ndarray) -> jnp.ndarray:
    """The action of the mirror image, (..., 6): the legs swap."""
    return action[..., _ACTION_MIRROR_INDEX]


def observe(qpos, qvel, prev_action, z0, layout: Layout) -> jnp.ndarray:
    """The 29 observations (see the module docstring) from the physics state."""
    euler = euler_zyx(qpos[3:7])
    rates = qvel[5:2:-1]  # body-frame (wz, wy, wx): yaw, pitch, roll rates
    return jnp.concatenate([
        qpos[1:2],
        (qpos[2:3] / z0 - 1.0),
        qvel[0:3],
        euler,
        rates,
        qpos[layout.joint_qpos],
        qvel[layout.joint_qvel],
        prev_action,
    ])


def termination_conditions(qpos, env_cfg) -> Dict[str, jnp.ndarray]:
    """The example's termination conditions by name: fallen (height), strayed sideways (lateral),
    or tipped (roll, pitch, yaw). qpos has its coordinates along axis 0, so (nq,) gives bools and
    (nq, E) one bool per episode (the evaluation's fall causes)."""
    yaw, pitch, roll = euler_zyx(qpos[3:7])
    return {"height": qpos[2] < env_cfg.fall_height, "lateral": jnp.abs(qpos[1]) > env_cfg.max_lateral,
            "roll": jnp.abs(roll) > env_cfg.max_tilt, "pitch": jnp.abs(pitch) > env_cfg.max_tilt,
            "yaw": jnp.abs(yaw) > env_cfg.max_tilt}


def is_terminated(qpos, env_cfg) -> jnp.ndarray:
    """Any of the termination conditions (bool scalar)."""
    held = termination_conditions(qpos, env_cfg)
    return held["height"] | held["lateral"] | held["roll"] | held["pitch"] | held["yaw"]


def is_blown_up(qpos, qvel, max_qvel: float) -> jnp.ndarray:
    """True when the physics went non-finite or a velocity left the bound (bool scalar)."""
    finite = jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.isfinite(qvel))
    return ~finite | (jnp.max(jnp.abs(jnp.where(jnp.isfinite(qvel), qvel, 0.0))) > max_qvel)


class Episode(NamedTuple):
    """What a new episode draws from its key."""

    params: PhysicsParams  # the env's physics factors
    qpos: jax.Array  # (nq,) the reset pose
    qvel: jax.Array  # (nv,) the reset velocity (zero but for MathWorks' moving starts)
    z0: jax.Array  # () its torso height
    obs: jax.Array  # (29,) the first observation
    key: jax.Array  # the key the episode carries on with


class Feet(NamedTuple):
    """Each foot's ground contact, carried from step to step (right, left)."""

    contact: jax.Array  # (2,) float32, 1.0 while the sole is on the ground
    air_time: jax.Array  # (2,) float32, s in the air so far (0 while on the ground)

    @classmethod
    def standing(cls) -> "Feet":
        """Both feet on the floor (every reset pose)."""
        return cls(jnp.ones(2, jnp.float32), jnp.zeros(2, jnp.float32))


class MathWorksReset(NamedTuple):
    """walkerResetFcn's draw of a randomized stance (the MathWorks example; `env.reset_randomize`
    says how often it is used)."""

    foot_offset: float = 0.05  # m, half-width of the left foot's fore-aft offset (the right's is opposite)
    velocity_prob: float = 0.5  # probability that a randomized stance starts moving
    forward_speed: float = 0.05  # m/s, half-width of that initial forward velocity
    lateral_speed: float = 0.025  # m/s, half-width of the initial lateral velocity


MATHWORKS_RESET = MathWorksReset()


class TaskStep(NamedTuple):
    """The task's view of one control step, after the physics ran."""

    obs: jax.Array  # (29,)
    reward: jax.Array  # () float32
    terms: Dict[str, jax.Array]  # every reward term, unscaled
    terminated: jax.Array  # () bool: fall, stray, tip or blow-up
    blown_up: jax.Array  # () bool
    feet: Feet  # the feet's contact after the step


class Task:
    """The task of a config (static: the model, its layout and nominal values, the reward table)."""

    def __init__(self, config: Config):
        self.config = config
        self.mj_model = load_model(config.env)
        self.layout = make_layout(self.mj_model)
        self.nominal = nominal_from_model(self.mj_model)
        self.reward_scales = config.reward.table()
        self.hip_angle = initial_hip_angle(self.nominal, config.env.init_hip_height)

    def draw_episode(self, rng: jax.Array) -> Episode:
        """A new episode's draws for a key; one key gives one episode in both engines."""
        key_params, key_pose, key_next = jax.random.split(rng, 3)
        params = sample_params(key_params, self.config.randomize)
        qpos, qvel, z0 = self.initial_state(params, key_pose)
        obs = observe(qpos, qvel, jnp.zeros(ACTION_SIZE, jnp.float32), z0, self.layout)
        return Episode(params, qpos, qvel, z0, obs, key_next)

    def initial_state(self, params: PhysicsParams, key: jax.Array):
        """The reset state: upright torso, feet flat on the floor, the nominal stance (knees bent,
        ankles under the hips) or, with probability `env.reset_randomize`, MathWorks' randomized
        one (see `EnvConfig.reset_randomize`). Returns (qpos, qvel, z0)."""
        cfg = self.config.env
        a = self.hip_angle
        z0 = initial_torso_height(self.nominal, params, a).astype(jnp.float32)
        qpos = jnp.asarray(self.mj_model.qpos0, jnp.float32).at[2].set(z0)
        qvel = jnp.zeros(self.mj_model.nv, jnp.float32)
        if cfg.reset_randomize > 0:
            key, key_stance = jax.random.split(key)
            right, left, velocity = self._random_stance(params, key_stance)
            qpos = qpos.at[7:13].set(jnp.concatenate([right, left]))
            qvel = qvel.at[0:2].set(velocity)
        else:
            joints = jnp.asarray([a, -2 * a, a], jnp.float32)  # hip, knee, ankle per leg (model order)
            qpos = qpos.at[7:13].set(jnp.concatenate([joints, joints]))
        noise = cfg.init_joint_noise
        if noise > 0:
            qpos = qpos.at[7:13].add(jax.random.uniform(key, (6,), jnp.float32, -noise, noise))
        return qpos, qvel, z0

    def _random_stance(self, params: PhysicsParams, key: jax.Array):
        """walkerResetFcn's draw: (right leg angles, left leg angles, torso (vx, vy))."""
        cfg = self.config.env
        m = MATHWORKS_RESET
        k_random, k_offset, k_moving, k_speed = jax.random.split(key, 4)
        g = leg_geometry(self.nominal, params)
        legs = g.thigh + g.shank
        height = legs * jnp.cos(self.hip_angle)  # hips above the ankles, as in the nominal stance
        randomized = jax.random.uniform(k_random) < cfg.reset_randomize
        nominal_legs = sum(leg_geometry(self.nominal)[:2])
        offset = jax.random.uniform(k_offset, (), jnp.float32, -1.0, 1.0) * m.foot_offset * legs / nominal_legs
        offset = jnp.where(randomized, offset, 0.0)  # the left ankle's lead over the hips, m
        moving = randomized & (jax.random.uniform(k_moving) < m.velocity_prob)
        half_widths = jnp.asarray([m.forward_speed, m.lateral_speed], jnp.float32)
        velocity = jnp.where(moving, jax.random.uniform(k_speed, (2,), jnp.float32, -1.0, 1.0) * half_widths, 0.0)
        return (leg_angles(-offset, height, g.thigh, g.shank), leg_angles(offset, height, g.thigh, g.shank),
                velocity)

    def step(self, qpos, qvel, prev_qvel, action, prev_action, z0, prev_obs, feet: Feet, sole_height,
             engine_blown_up=False) -> TaskStep:
        """Observation, reward and termination after one control step; `feet` is the feet's
        contact before it, `sole_height` (2,) how high the soles are after it (`sole_heights`).

        A blown-up step (non-finite or exceeding max_qvel, or flagged by the engine) reports
        nothing from the bad physics: reward and terms 0, the last good observation `prev_obs`,
        and terminates.
        """
        cfg = self.config.env
        qpos, qvel = qpos.astype(jnp.float32), qvel.astype(jnp.float32)
        blown_up = is_blown_up(qpos, qvel, cfg.max_qvel) | engine_blown_up
        feet, touchdown, air_time = self._feet_step(feet, jnp.asarray(sole_height, jnp.float32))
        inputs = rewards.RewardInputs(
            qpos=qpos, qvel=qvel, prev_qvel=prev_qvel.astype(jnp.float32), action=action,
            prev_action=prev_action, z0=z0, control_dt=cfg.control_dt, episode_seconds=cfg.episode_seconds,
            touchdown=touchdown, air_time=air_time, air_time_target=self.config.reward.air_time_target,
            forward_speed_cap=self.config.reward.forward_speed_cap)
        terms = rewards.compute_terms(inputs)
        reward = rewards.total_reward(terms, self.reward_scales)
        obs = observe(qpos, qvel, action, z0, self.layout)
        reward = jnp.where(blown_up, 0.0, reward).astype(jnp.float32)
        terms = {k: jnp.where(blown_up, 0.0, v) for k, v in terms.items()}
        obs = jnp.where(blown_up, prev_obs, obs)
        terminated = is_terminated(qpos, cfg) | blown_up
        return TaskStep(obs, reward, terms, terminated, blown_up, feet)

    def _feet_step(self, feet: Feet, sole_height: jax.Array):
        """(the feet after a step, touchdown (2,), each foot's time in the air up to it)."""
        contact = sole_height < rewards.TOUCHDOWN_HEIGHT
        air_time = feet.air_time + self.config.env.control_dt
        touchdown = contact & (feet.contact == 0) & (air_time >= rewards.MIN_AIR_TIME)
        after = Feet(contact.astype(jnp.float32), jnp.where(contact, 0.0, air_time).astype(jnp.float32))
        return after, touchdown.astype(jnp.float32), air_time

    def sole_heights(self, geom_xpos, geom_xmat, geom_size) -> jax.Array:
        """Each foot's sole height above the floor (2,), from an engine's geom positions, rotations
        (ngeom, 9 or 3 x 3) and the env's own geom sizes."""
        feet = self.nominal.foot_geoms
        return sole_heights(geom_xpos[feet], geom_xmat[feet].reshape(len(feet), 9), geom_size[feet])

    def physics_fields(self, params: PhysicsParams) -> Dict[str, jax.Array]:
        """The model fields, by MjModel name, that carry an episode's physics parameters."""
        return model_fields(self.nominal, params)

    def write_physics(self, mj_model: mujoco.MjModel, params: PhysicsParams, fields_fn=None) -> None:
        """Give a C-engine MjModel an episode's physics parameters, as the MJX env's model has them
        (`fields_fn`: a jitted `physics_fields`, where it is called often)."""
        write_model_fields(mj_model, (fields_fn or self.physics_fields)(params))


def leg_angles(ahead, height, thigh, shank) -> jax.Array:
    """(hip, knee, ankle) that put a leg's ankle `ahead` in front of and `height` below its hip
    with the torso upright and the foot level (inverse kinematics of the sagittal two-link leg).

    With phi the hip-to-ankle line's angle from vertical and alpha, gamma the angles that line
    makes with the thigh and the shank (law of cosines): hip = phi + alpha, knee = -(alpha +
    gamma), ankle = gamma - phi. Straight below (ahead = 0, equal links): a, -2a, a.
    """
    reach = jnp.sqrt(ahead**2 + height**2)
    phi = jnp.arctan2(ahead, height)
    alpha = jnp.arccos(jnp.clip((thigh**2 + reach**2 - shank**2) / (2 * thigh * reach), -1.0, 1.0))
    gamma = jnp.arccos(jnp.clip((shank**2 + reach**2 - thigh**2) / (2 * shank * reach), -1.0, 1.0))
    return jnp.stack([phi + alpha, -(alpha + gamma), gamma - phi]).astype(jnp.float32)


def initial_hip_angle(nominal, hip_height: float) -> float:
    """Hip flexion a (knee -2a, ankle a) that puts the nominal hips `hip_height` above the floor."""
    g = leg_geometry(nominal)
    cos_a = (hip_height - g.foot) / (g.thigh + g.shank)
    if not 0.0 < cos_a <= 1.0:
        raise ValueError(f"env.init_hip_height {hip_height} m is out of reach of legs {g.thigh + g.shank:.3f} m long")
    return float(np.arccos(cos_a))
