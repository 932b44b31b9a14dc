"""The task, written once as pure functions of the physics arrays.

Observations, termination and the blow-up check take plain (qpos, qvel, ...) arrays, so the MJX
env (`bipedjax.env`) and the MuJoCo C-engine Gymnasium env (`bipedjax.gym`) share one definition
of the task. They use `jax.numpy` and run under jit in both.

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

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

OBS_SIZE = 29
ACTION_SIZE = 6
JOINT_NAMES = ("right_ankle", "right_knee", "right_hip", "left_ankle", "left_knee", "left_hip")
"""Joint order of actions and of the joint parts of the observation."""

OBS_NAMES = (
    ("y", "zhat", "vx", "vy", "vz", "yaw", "pitch", "roll", "yaw_rate", "pitch_rate", "roll_rate")
    + tuple(f"{j}_angle" for j in JOINT_NAMES)
    + tuple(f"{j}_velocity" for j in JOINT_NAMES)
    + tuple(f"prev_action_{j}" for j in JOINT_NAMES)
)


class Layout(NamedTuple):
    """Where the actuated joints sit in qpos / qvel, in action order (static, from the model)."""

    joint_qpos: np.ndarray  # (6,) int
    joint_qvel: np.ndarray  # (6,) int


def make_layout(mj_model) -> Layout:
    """Index arrays of the 6 actuated hinges, ordered as the actuators (= actions)."""
    import mujoco

    joint_ids = [mj_model.actuator_trnid[i, 0] for i in range(mj_model.nu)]
    names = tuple(mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joint_ids)
    if names != JOINT_NAMES:
        raise ValueError(f"model actuators drive joints {names}, expected {JOINT_NAMES}")
    return Layout(
        joint_qpos=np.asarray([mj_model.jnt_qposadr[j] for j in joint_ids]),
        joint_qvel=np.asarray([mj_model.jnt_dofadr[j] for j in joint_ids]),
    )


def euler_zyx(quat: jnp.ndarray) -> jnp.ndarray:
    """(yaw, pitch, roll) of a unit quaternion (w, x, y, z), Z-Y-X convention."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - z * x), -1.0, 1.0))
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    return jnp.stack([yaw, pitch, roll])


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


def is_terminated(qpos, env_cfg) -> jnp.ndarray:
    """The example's termination: fallen, strayed sideways, or tipped (bool scalar)."""
    yaw, pitch, roll = euler_zyx(qpos[3:7])
    return (
        (qpos[2] < env_cfg.fall_height)
        | (jnp.abs(qpos[1]) > env_cfg.max_lateral)
        | (jnp.abs(roll) > env_cfg.max_roll)
        | (jnp.abs(pitch) > env_cfg.max_pitch)
        | (jnp.abs(yaw) > env_cfg.max_yaw)
    )


def is_blown_up(qpos, qvel, max_qvel: float) -> jnp.ndarray:
    """True when the physics went non-finite or a velocity left the bound (bool scalar)."""
    finite = jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.isfinite(qvel))
    return ~finite | (jnp.max(jnp.abs(jnp.where(jnp.isfinite(qvel), qvel, 0.0))) > max_qvel)
