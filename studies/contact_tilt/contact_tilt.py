"""The feet's contacts when a sole tilts: MJX against MuJoCo's C engine, box feet and corner spheres.

    python studies/contact_tilt/contact_tilt.py             # prints the table
    python studies/contact_tilt/contact_tilt.py --json studies/contact_tilt/contact_tilt.json

Why: policies trained on MJX fall more in the C engine, and the falls come from the torso's yaw
running away (walking.md). MJX collides a box with a plane by `plane_convex`,
which keeps only the corners within a 1 mm skin of the deepest one; the C engine's box-plane
keeps every corner below the plane. So once a 5 cm sole tilts by more than about 1 mm over its
length (about 0.02 rad) the two engines hold the foot by different corners. This measures it on
the robot itself: the standing pose, settled in C, tilted about the torso's x (roll) and y
(pitch) axes and lowered until its deepest sole point is `DEPTHS` in the floor. For each tilt and
engine it reports the contacts below the plane, and the yaw acceleration of the free robot under
a yaw torque (`YAW_TORQUE` on the root, velocities zero: how much the contacts resist a twist).
The same for the feet as 4 corner spheres each (`feet.corner_sphere_feet_xml`, the former
`env.foot_contacts=spheres`), whose sphere-plane contacts are exact in both engines. Physics
only: no timing, no training.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import jax
import mujoco
import numpy as np
from mujoco import mjx

from feet import corner_sphere_feet_xml  # this folder's (a script's folder is on sys.path)

from bipedjax import BipedEnv
from bipedjax.config import Config, EnvConfig, RandomizeConfig
from bipedjax.config.env import model_file
from bipedjax.envs.robot import load_model

TILTS = (0.0, 0.01, 0.02, 0.03, 0.05, 0.08)
"""Tilt angles, rad."""
DEPTHS = (0.0003, 0.0015, 0.003)
"""How deep the deepest sole point is pushed into the floor, m: the settled stance's order (0.16 mm
standing), and a touchdown's."""
YAW_TORQUE = 0.2
"""Yaw torque on the root, N m (the torso's weight times a few cm of lever arm)."""


def _standing(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """The pose after 0.2 s of falling onto the floor with zero torque (both soles flat)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    for _ in range(int(0.2 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    return data.qpos.copy()


def _tilted(model: mujoco.MjModel, qpos: np.ndarray, axis: int, angle: float, depth: float) -> mujoco.MjData:
    """The pose rotated by `angle` about the torso's `axis` (0 x, 1 y) and lowered so that the
    deepest contact is `depth` below the plane (C engine's distances)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    euler = np.zeros(3)
    euler[axis] = angle
    turn = np.zeros(4)
    mujoco.mju_euler2Quat(turn, euler, "xyz")
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, qpos[3:7], turn)
    data.qpos[3:7] = quat
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    for _ in range(200):  # lower (or raise) the robot until the deepest point is at -depth
        deepest = min(data.contact.dist[:data.ncon]) if data.ncon else 0.01
        if abs(deepest + depth) < 1e-6:
            break
        data.qpos[2] -= deepest + depth if data.ncon else 0.005
        mujoco.mj_forward(model, data)
    return data


def measure(model: mujoco.MjModel, qpos: np.ndarray, depth: float,
            tilts: Sequence[float] = TILTS) -> List[Dict[str, float]]:
    """One row per tilt axis and angle: contacts below the plane and the yaw acceleration, C and MJX."""
    mx = mjx.put_model(model)
    forward = jax.jit(mjx.forward)
    rows = []
    for axis, name in ((0, "roll"), (1, "pitch")):
        for angle in tilts:
            data = _tilted(model, qpos, axis, angle, depth)
            data.qfrc_applied[5] = YAW_TORQUE
            mujoco.mj_forward(model, data)
            c_contacts = int(np.sum(data.contact.dist[:data.ncon] < 0))
            dx = forward(mx, mjx.put_data(model, data))
            dist = np.asarray(dx._impl.contact.dist)  # MJX's contacts live in the JAX implementation's data
            rows.append({"depth_mm": depth * 1e3, "axis": name, "angle": angle, "contacts_c": c_contacts,
                         "contacts_mjx": int(np.sum(dist < 0)), "yaw_acc_c": float(data.qacc[5]),
                         "yaw_acc_mjx": float(np.asarray(dx.qacc)[5])})
    return rows


def standing_models() -> Tuple[np.ndarray, Dict[str, mujoco.MjModel]]:
    """The env's nominal reset pose and its model with box feet and with corner spheres (the env's
    timestep; the solver's settings are the model file's)."""
    config = Config(env=EnvConfig(init_joint_noise=0.0), randomize=RandomizeConfig(stds={}))
    qpos = np.asarray(BipedEnv(config).reset(jax.random.PRNGKey(0)).pipeline_state.qpos, dtype=np.float64)
    spheres = mujoco.MjModel.from_xml_string(corner_sphere_feet_xml(model_file(config.env.model_path).read_text()))
    spheres.opt.timestep = config.env.physics_dt
    return qpos, {"box": load_model(config.env), "4 corner spheres": spheres}


def main(argv: Optional[Sequence[str]] = None) -> Dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="also write the rows here")
    args = parser.parse_args(argv)
    qpos, models = standing_models()
    result = {"yaw_torque_nm": YAW_TORQUE, "feet": {}}
    print(f"yaw torque {YAW_TORQUE:g} N m on the root, velocities zero; rows where the engines differ in bold\n")
    print("| feet | deepest point mm | tilt | rad | contacts below the plane C / MJX | yaw acceleration C / MJX (rad/s^2) |")
    print("|---|---:|---|---:|---:|---:|")
    for feet, model in models.items():
        standing = _standing(model, qpos)
        rows = [r for depth in DEPTHS for r in measure(model, standing, depth)]
        result["feet"][feet] = rows
        for r in rows:
            differ = r["contacts_c"] != r["contacts_mjx"] or abs(r["yaw_acc_c"] - r["yaw_acc_mjx"]) > 0.01 * abs(r["yaw_acc_c"])
            mark = "**" if differ else ""
            print(f"| {feet} | {r['depth_mm']:g} | {r['axis']} | {r['angle']:g} | {mark}{r['contacts_c']} / "
                  f"{r['contacts_mjx']}{mark} | {mark}{r['yaw_acc_c']:.3g} / {r['yaw_acc_mjx']:.3g}{mark} |")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
