"""The robot itself: its MJCF model with the run's physics settings, its actuated joints, its
nominal dimensions and leg geometry, and the orientation of its torso. Pure facts of the model,
below everything that defines the task.

Everything above this module (rewards, parameter noise, the task, both engines) reads the robot
through these functions, so the model file is parsed and interpreted in one place.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp
import mujoco
import numpy as np

from bipedjax.config.env import model_file

JOINT_NAMES = ("right_ankle", "right_knee", "right_hip", "left_ankle", "left_knee", "left_hip")
"""The actuated hinges in action order (the model declares its motors in this order)."""
ACTION_SIZE = len(JOINT_NAMES)


def load_model(env_cfg) -> mujoco.MjModel:
    """The MuJoCo model of `env_cfg.model_path` (an `EnvConfig`) at the run's physics time step;
    the solver's settings are the model file's own."""
    path = model_file(env_cfg.model_path)
    try:
        mj_model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as err:  # mujoco's parse errors name the file and line
        raise ValueError(f"cannot load the biped model {path}: {err}") from err
    mj_model.opt.timestep = env_cfg.physics_dt
    return mj_model


class Layout(NamedTuple):
    """Where the actuated joints sit in qpos / qvel, in action order (static, from the model)."""

    joint_qpos: np.ndarray  # (6,) int
    joint_qvel: np.ndarray  # (6,) int


def make_layout(mj_model: mujoco.MjModel) -> Layout:
    """Index arrays of the 6 actuated hinges, ordered as the actuators (= actions)."""
    joint_ids = [mj_model.actuator_trnid[i, 0] for i in range(mj_model.nu)]
    names = tuple(mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joint_ids)
    if names != JOINT_NAMES:
        raise ValueError(f"model actuators drive joints {names}, expected {JOINT_NAMES}")
    return Layout(
        joint_qpos=np.asarray([mj_model.jnt_qposadr[j] for j in joint_ids]),
        joint_qvel=np.asarray([mj_model.jnt_dofadr[j] for j in joint_ids]),
    )


def sole_heights(foot_pos, foot_mat, half_sizes):
    """Lowest point above the floor of box feet: z - sum_j |R[2, j]| size_j.

    foot_pos (..., 3) box centres, foot_mat (..., 9) row-major rotations (MuJoCo's geom_xmat),
    half_sizes (3,) or broadcastable (..., 3) box half-sizes. Written with array methods only, so
    numpy arrays (recorded rollouts, float64) and jax arrays (inside the env step) both work.
    """
    rot_z = foot_mat.reshape(*foot_mat.shape[:-1], 3, 3)[..., 2, :]  # world z of the box axes
    return foot_pos[..., 2] - (abs(rot_z) * half_sizes).sum(-1)


def euler_zyx(quat: jnp.ndarray) -> jnp.ndarray:
    """(yaw, pitch, roll) of a unit quaternion (w, x, y, z) along axis 0, Z-Y-X convention."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - z * x), -1.0, 1.0))
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    return jnp.stack([yaw, pitch, roll])


class Nominal(NamedTuple):
    """The nominal model's values that the noise scales, and where they live (static numpy)."""

    torso_body: int
    thigh_bodies: np.ndarray  # (2,) right, left
    shank_bodies: np.ndarray
    foot_bodies: np.ndarray
    torso_geom: int
    thigh_geoms: np.ndarray
    shank_geoms: np.ndarray
    foot_geoms: np.ndarray
    body_pos: np.ndarray  # (nbody, 3)
    body_ipos: np.ndarray
    body_mass: np.ndarray
    body_inertia: np.ndarray
    geom_pos: np.ndarray  # (ngeom, 3)
    geom_size: np.ndarray
    pair_solref: np.ndarray  # (npair, 2)
    pair_friction: np.ndarray  # (npair, 5)


def nominal_from_model(m: mujoco.MjModel) -> Nominal:
    def body(name):
        return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)

    def geom(name):
        return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)

    sides = ("right", "left")
    return Nominal(
        torso_body=body("torso"),
        thigh_bodies=np.array([body(f"{s}_thigh") for s in sides]),
        shank_bodies=np.array([body(f"{s}_shank") for s in sides]),
        foot_bodies=np.array([body(f"{s}_foot") for s in sides]),
        torso_geom=geom("torso"),
        thigh_geoms=np.array([geom(f"{s}_thigh") for s in sides]),
        shank_geoms=np.array([geom(f"{s}_shank") for s in sides]),
        foot_geoms=np.array([geom(f"{s}_foot") for s in sides]),
        body_pos=m.body_pos.copy(),
        body_ipos=m.body_ipos.copy(),
        body_mass=m.body_mass.copy(),
        body_inertia=m.body_inertia.copy(),
        geom_pos=m.geom_pos.copy(),
        geom_size=m.geom_size.copy(),
        pair_solref=m.pair_solref.copy(),
        pair_friction=m.pair_friction.copy(),
    )


class LegGeometry(NamedTuple):
    """The lengths that place the feet (m): each a scalar, numpy for the nominal robot."""

    thigh: Any  # hip to knee
    shank: Any  # knee to ankle
    foot: Any  # ankle to sole
    hip_drop: Any  # torso centre down to the hip joints


def leg_geometry(nominal: Nominal, p=None) -> LegGeometry:
    """The leg's lengths of the nominal model, or under the dimension factors of `p` (a
    `bipedjax.envs.randomize.PhysicsParams`: thigh_length, shank_length, foot_size, torso_size)."""
    n = nominal
    thigh = -n.body_pos[n.shank_bodies[0], 2]
    shank = -n.body_pos[n.foot_bodies[0], 2]
    foot = -(n.geom_pos[n.foot_geoms[0], 2] - n.geom_size[n.foot_geoms[0], 2])
    hip_drop = -n.body_pos[n.thigh_bodies[0], 2]
    if p is None:
        return LegGeometry(thigh, shank, foot, hip_drop)
    return LegGeometry(thigh * p.thigh_length, shank * p.shank_length, foot * p.foot_size, hip_drop * p.torso_size)
