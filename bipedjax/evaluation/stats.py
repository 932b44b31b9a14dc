"""Evaluation statistics of recorded rollouts: per-episode numbers and torque analysis.

Everything here works on plain numpy arrays of recorded rollouts (`bipedjax.evaluation.rollout.Rollout`),
whichever engine produced them (MJX or MuJoCo C), so `evaluate.py` treats both backends alike.
The gait classes are `bipedjax.evaluation.gait`, the figures `bipedjax.evaluation.plots`.

Torque analysis, from the joint torques tau (N m, the actuators' generalized forces) and joint
velocities omega (rad/s), with dt the control period:
  RMS torque sqrt(mean tau^2) and peak |tau| per joint and per leg (over the leg's 3 joints);
  torque energy per leg  E_tau = sum_j int tau_j^2 dt             (N^2 m^2 s; Fig. 8's quantity);
  mechanical work per leg W = sum_j int |tau_j omega_j| dt         (J; no regeneration between
                                                                     joints or over time);
  cost of transport       CoT = (W_right + W_left) / (m g d)       (dimensionless; m the robot's
                                                                     mass, d the forward distance).
omega inside a control step is the mean of its value before and after the step (trapezoid).
"""

from __future__ import annotations

from typing import Any, Dict, List, Sequence

import numpy as np

from bipedjax.envs.robot import euler_zyx as euler_one
from bipedjax.evaluation.rollout import Rollout
from bipedjax.envs.task import termination_conditions

GRAVITY = 9.80665
SIDES = ("right", "left")  # the order of the feet and legs in every (..., 2) array
JOINTS = ("ankle", "knee", "hip")  # per leg, in action order (right leg first)


def euler_zyx(quat: np.ndarray) -> np.ndarray:
    """(..., 3) yaw, pitch, roll of (..., 4) unit quaternions: `bipedjax.envs.robot.euler_zyx`, vectorized."""
    q = np.moveaxis(np.asarray(quat, np.float64), -1, 0)
    return np.moveaxis(np.asarray(euler_one(q)), 0, -1)


# ----------------------------------------------------------------------------------------------
# Episode statistics
# ----------------------------------------------------------------------------------------------
def summary(values: Sequence[float]) -> Dict[str, float]:
    """mean, median, std (population), min, max of a sequence (as the paper reports rewards)."""
    v = np.asarray(values, np.float64)
    return {"mean": float(v.mean()), "median": float(np.median(v)), "std": float(v.std()),
            "min": float(v.min()), "max": float(v.max())}


def episode_stats(r: Rollout) -> Dict[str, np.ndarray]:
    """Per-episode numbers, each an (E,) array."""
    length = r.length
    mask = r.mask
    last = np.clip(length, 0, r.qpos.shape[1] - 1)  # index of the last state in qpos
    e = np.arange(r.num_episodes)
    start, end = r.qpos[:, 0, :3], r.qpos[e, last, :3]
    seconds = length * r.dt
    euler = euler_zyx(r.qpos[:, 1:, 3:7])  # (E, T, 3) after each step
    abs_mean = lambda x: np.where(mask, np.abs(x), 0.0).sum(1) / np.maximum(length, 1)  # noqa: E731
    y = r.qpos[:, 1:, 1]
    return {
        "reward": np.where(mask, r.reward, 0.0).sum(1),
        "length": length,
        "seconds": seconds,
        "fell": r.fell,
        "nonfinite": (r.nonfinite & mask).any(1),
        "forward_distance": end[:, 0] - start[:, 0],
        "forward_speed": (end[:, 0] - start[:, 0]) / np.maximum(seconds, r.dt),
        "lateral_drift": np.abs(end[:, 1] - start[:, 1]),
        "lateral_deviation_max": np.where(mask, np.abs(y - start[:, 1:2]), 0.0).max(1),
        "final_yaw": euler[e, np.maximum(length - 1, 0), 0],
        "abs_yaw_mean": abs_mean(euler[..., 0]),
        "abs_pitch_mean": abs_mean(euler[..., 1]),
        "abs_roll_mean": abs_mean(euler[..., 2]),
        "height_mean": np.where(mask, r.qpos[:, 1:, 2], 0.0).sum(1) / np.maximum(length, 1),
    }


FALL_CAUSES = ("height", "lateral", "roll", "pitch", "yaw", "blow_up")
"""The env's termination conditions (`bipedjax.envs.task.termination_conditions`) and a blow-up, in
the order `fall_causes` reports them."""


def fall_causes(r: Rollout, env_cfg) -> List[List[str]]:
    """For each episode, which termination conditions hold at its last state ([] for an episode
    that ran to Tf, ["unknown"] for a fall where none holds): `bipedjax.envs.task`'s conditions, or a
    blow-up (non-finite physics). Tells a tip-over from a heading that ran away, which the fall
    count alone does not."""
    e = np.arange(r.num_episodes)
    last = r.qpos[e, np.clip(r.length, 0, r.qpos.shape[1] - 1)]  # (E, nq) the state that ended it
    held = {name: np.asarray(v) for name, v in termination_conditions(last.T, env_cfg).items()}
    held["blow_up"] = (r.nonfinite & r.mask).any(1)
    causes = []
    for i in range(r.num_episodes):
        ended_by = [c for c in FALL_CAUSES if held[c][i]] if r.fell[i] else []
        causes.append(ended_by or (["unknown"] if r.fell[i] else []))
    return causes


def fall_cause_counts(causes: Sequence[Sequence[str]]) -> Dict[str, int]:
    """How many episodes ended with each condition holding: an episode may count under several,
    and "unknown" counts a fall where none holds at the recorded state."""
    return {c: sum(c in ep for ep in causes) for c in FALL_CAUSES + ("unknown",)}


def running_average(x: np.ndarray, window: int) -> np.ndarray:
    """Mean of the last `window` values at each index (fewer at the start), as MATLAB's monitor."""
    x = np.asarray(x, np.float64)
    c = np.concatenate([[0.0], np.cumsum(x)])
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


# ----------------------------------------------------------------------------------------------
# Torque analysis
# ----------------------------------------------------------------------------------------------
def joint_names() -> List[str]:
    return [f"{side}_{joint}" for side in SIDES for joint in JOINTS]


def mid_step_velocity(joint_vel: np.ndarray) -> np.ndarray:
    """(..., T, 6) joint velocity during each step: the mean of its values before and after."""
    return 0.5 * (joint_vel[..., :-1, :] + joint_vel[..., 1:, :])


def torque_energy(torque: np.ndarray, dt: float) -> np.ndarray:
    """(..., T, 2) per-step torque energy per leg, sum_j tau_j^2 dt (N^2 m^2 s)."""
    sq = np.asarray(torque) ** 2 * dt
    return np.stack([sq[..., 0:3].sum(-1), sq[..., 3:6].sum(-1)], -1)


def mechanical_work(torque: np.ndarray, joint_vel: np.ndarray, dt: float) -> np.ndarray:
    """(..., T, 2) per-step mechanical work per leg, sum_j |tau_j omega_j| dt (J)."""
    p = np.abs(np.asarray(torque) * mid_step_velocity(np.asarray(joint_vel))) * dt
    return np.stack([p[..., 0:3].sum(-1), p[..., 3:6].sum(-1)], -1)


def cost_of_transport(work: float, mass: float, distance: float) -> float:
    """W / (m g d); nan when the robot did not move forward (d <= 0)."""
    return work / (mass * GRAVITY * distance) if distance > 0 else float("nan")


def torque_report(r: Rollout, min_cot_distance: float = 0.05) -> Dict[str, Any]:
    """Per joint and per leg RMS and peak torque, energies, work and cost of transport.

    Statistics pool all steps of all episodes; energies and work are per episode (mean over
    episodes) and per second of motion. The cost of transport is the mean over the episodes that
    moved forward at least `min_cot_distance` metres (None when none did).
    """
    mask = r.mask
    tau = r.torque
    steps = max(int(mask.sum()), 1)
    joints = {}
    for j, name in enumerate(joint_names()):
        t = tau[..., j][mask]
        joints[name] = {"rms": float(np.sqrt(np.mean(t**2))) if t.size else 0.0,
                        "peak": float(np.max(np.abs(t))) if t.size else 0.0}
    energy = np.where(mask[..., None], torque_energy(tau, r.dt), 0.0).sum(1)  # (E, 2)
    work = np.where(mask[..., None], mechanical_work(tau, r.joint_vel, r.dt), 0.0).sum(1)  # (E, 2)
    seconds = float(mask.sum() * r.dt)
    legs = {}
    for i, side in enumerate(SIDES):
        t = tau[..., 3 * i:3 * i + 3][mask]
        legs[side] = {
            "rms": float(np.sqrt(np.mean(t**2))) if t.size else 0.0,
            "peak": float(np.max(np.abs(t))) if t.size else 0.0,
            "torque_energy": float(energy[:, i].mean()),
            "torque_energy_per_second": float(energy[:, i].sum() / max(seconds, r.dt)),
            "mechanical_work": float(work[:, i].mean()),
            "mechanical_power_mean": float(work[:, i].sum() / max(seconds, r.dt)),
        }
    distance = episode_stats(r)["forward_distance"]
    cots = [cost_of_transport(float(work[e].sum()), float(r.mass[e]), float(distance[e]))
            for e in range(r.num_episodes) if distance[e] >= min_cot_distance]
    return {
        "joints": joints,
        "legs": legs,
        "cost_of_transport": float(np.mean(cots)) if cots else None,
        "cost_of_transport_episodes": len(cots),
        "steps": steps,
        "units": {"rms": "N m", "peak": "N m", "torque_energy": "N^2 m^2 s per episode",
                  "torque_energy_per_second": "N^2 m^2", "mechanical_work": "J per episode",
                  "mechanical_power_mean": "W", "cost_of_transport": "dimensionless"},
        "definitions": {
            "rms": "sqrt(mean tau^2) over all steps of all episodes (per leg: over its 3 joints)",
            "peak": "max |tau| over all steps of all episodes",
            "torque_energy": "sum over the leg's joints of int tau^2 dt, mean over episodes",
            "mechanical_work": "sum over the leg's joints of int |tau * omega| dt, mean over episodes",
            "cost_of_transport": f"(W_right + W_left) / (m g d), mean over episodes with d >= {min_cot_distance} m",
        },
    }
