"""Evaluation analysis: episode statistics, the paper's gait classes, torque analysis and plots.

Everything here works on plain numpy arrays of recorded rollouts (`Rollout`), whichever engine
produced them (MJX or MuJoCo C), so `evaluate.py` treats both backends alike.

Gait classes (the paper, Section 5): res1 hops on the left leg (the left leg well ahead), res2
hops on the right leg, res3 uses both legs but far too fast, res4 walks well on both legs in a
straight line without falling. Episodes that fit none of them (a fall without a one-legged gait,
standing still, drifting off the line) are "other", with the reason. The rule, in order, over the
features of `gait_features` and the thresholds of `bipedjax.config.GaitConfig`:

  1. one-legged (res1 / res2): the feet made at least `min_touchdowns` touchdowns in all, and
     one foot made at least `hop_step_share` of them, or fewer than `min_alternation` of the
     consecutive touchdowns switch feet, or one foot stays ahead of the other by more than
     `lead_threshold` leg lengths on average. The side is the leading foot when the lead is
     significant, else the foot with more touchdowns, else the foot with more stance time;
     left -> res1, right -> res2.
  2. too fast (res3): both feet made at least `min_steps_per_foot` touchdowns and the forward
     speed's Froude number v^2 / (g L) exceeds `max_froude`, or both feet were off the ground
     for more than `max_flight_fraction` of the episode (running or bounding).
  3. good walking (res4): both feet made at least `min_steps_per_foot` touchdowns, no fall
     (terminated before Tf), forward speed at least `min_speed` leg lengths per second, lateral
     drift at most `max_lateral_drift` metres and final |yaw| at most `max_heading` radians.
  4. otherwise "other", with every res4 condition that failed as the reason (fell, too few
     steps, too slow, not straight).

A foot is in contact while the lowest point of its box is below `contact_height` (MuJoCo's soft
contacts press the standing feet about 0.2 mm into the floor); a touchdown is the start of a
contact that follows at least `min_swing_steps` control steps in the air.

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

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, Dict, List, Sequence

import numpy as np

from bipedjax.config import GaitConfig

GRAVITY = 9.80665
GAIT_CLASSES = ("res1", "res2", "res3", "res4")
OTHER = "other"
GAIT_DESCRIPTIONS = {
    "res1": "hopping on the left leg (left leg well ahead)",
    "res2": "hopping on the right leg (right leg well ahead)",
    "res3": "both legs, excessively fast",
    "res4": "good walking on both legs, straight, no fall",
    OTHER: "none of the paper's classes (no steps, fell, too slow or not straight)",
}
SIDES = ("right", "left")  # the order of the feet and legs in every (..., 2) array
JOINTS = ("ankle", "knee", "hip")  # per leg, in action order (right leg first)


# ----------------------------------------------------------------------------------------------
# Recorded rollouts
# ----------------------------------------------------------------------------------------------
@dataclasses.dataclass
class Rollout:
    """Recorded episodes, numpy, episode-major. Index 0 of the (T+1)-long arrays is the reset.

    Steps at and after an episode's end (its first termination or truncation) are recorded
    but not counted: `length[e]` is the number of steps of episode e.
    """

    qpos: np.ndarray  # (E, T+1, nq) torso position (0:3), quaternion (3:7), joints
    qvel: np.ndarray  # (E, T+1, nv)
    torque: np.ndarray  # (E, T, 6) joint torques during step t, N m, action order
    joint_vel: np.ndarray  # (E, T+1, 6) joint velocities, rad/s, action order
    reward: np.ndarray  # (E, T)
    terminated: np.ndarray  # (E, T) bool
    truncated: np.ndarray  # (E, T) bool
    nonfinite: np.ndarray  # (E, T) bool, the physics blew up
    foot_pos: np.ndarray  # (E, T, 2, 3) foot box centres after step t (right, left)
    sole_height: np.ndarray  # (E, T, 2) lowest point of each foot box above the floor, m
    mass: np.ndarray  # (E,) the robot's total mass, kg
    leg_length: np.ndarray  # (E,) thigh + shank, m
    params: List[Dict[str, float]]  # per episode: the physics factors
    dt: float  # control period Ts, s
    episode_steps: int  # steps of a full episode (Tf / Ts)

    @property
    def num_episodes(self) -> int:
        return int(self.reward.shape[0])

    @property
    def length(self) -> np.ndarray:
        """(E,) steps in each episode: up to and including its first termination or truncation."""
        ended = self.terminated | self.truncated
        first = np.where(ended.any(1), ended.argmax(1) + 1, ended.shape[1])
        return first.astype(int)

    @property
    def mask(self) -> np.ndarray:
        """(E, T) True on the steps that belong to the episode."""
        return np.arange(self.reward.shape[1])[None, :] < self.length[:, None]

    @property
    def fell(self) -> np.ndarray:
        """(E,) terminated before the time limit (a fall, stray, tip or blow-up)."""
        return (self.terminated & self.mask).any(1)


def euler_zyx(quat: np.ndarray) -> np.ndarray:
    """(..., 3) yaw, pitch, roll of (..., 4) unit quaternions: `bipedjax.task.euler_zyx`, vectorized."""
    from bipedjax.task import euler_zyx as euler_one

    q = np.moveaxis(np.asarray(quat, np.float64), -1, 0)
    return np.moveaxis(np.asarray(euler_one(q)), 0, -1)


def sole_heights(foot_pos: np.ndarray, foot_mat: np.ndarray, half_sizes: np.ndarray) -> np.ndarray:
    """Lowest point above the floor of box feet: z - sum_j |R[2, j]| size_j.

    foot_pos (..., 3) box centres, foot_mat (..., 9) row-major rotations (MuJoCo's geom_xmat),
    half_sizes (3,) or broadcastable (..., 3) box half-sizes.
    """
    rot_z = np.asarray(foot_mat).reshape(*np.shape(foot_mat)[:-1], 3, 3)[..., 2, :]  # world z of the axes
    return np.asarray(foot_pos)[..., 2] - np.sum(np.abs(rot_z) * half_sizes, axis=-1)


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


# ----------------------------------------------------------------------------------------------
# Gait classification
# ----------------------------------------------------------------------------------------------
def foot_contacts(sole_height: np.ndarray, cfg: GaitConfig) -> np.ndarray:
    """(..., 2) bool: each foot's lowest point is below cfg.contact_height."""
    return np.asarray(sole_height) < cfg.contact_height


def touchdowns(contact: np.ndarray, min_swing_steps: int) -> np.ndarray:
    """Steps at which a foot touches down after at least `min_swing_steps` steps in the air.

    contact: (T,) bool of one foot. A contact at step 0 (the feet start on the floor) and
    contacts after shorter flights (chatter) are not touchdowns.
    """
    c = np.asarray(contact, bool)
    onsets = []
    air = 0
    for t, on in enumerate(c):
        if on:
            if 0 < t and air >= min_swing_steps:
                onsets.append(t)
            air = 0
        else:
            air += 1
    return np.asarray(onsets, int)


def alternation_index(td_right: np.ndarray, td_left: np.ndarray) -> float:
    """Fraction of consecutive touchdowns (in time order) made by the other foot.

    1 for a perfect right-left-right walk, 0 for hopping on one foot; nan with fewer than two.
    Simultaneous touchdowns count as not alternating (a two-footed hop).
    """
    events = sorted([(t, 0) for t in td_right] + [(t, 1) for t in td_left])
    if len(events) < 2:
        return float("nan")
    switches = [(f1 != f0) and (t1 != t0) for (t0, f0), (t1, f1) in zip(events, events[1:])]
    return float(np.mean(switches))


def gait_features(contact: np.ndarray, foot_x: np.ndarray, torso_xy: np.ndarray, yaw: np.ndarray,
                  dt: float, leg_length: float, fell: bool, cfg: GaitConfig) -> Dict[str, float]:
    """The numbers the gait rule looks at, for one episode's steps (all arrays cut to its length).

    contact (T, 2) bool per foot (right, left); foot_x (T, 2) fore-aft foot positions, m;
    torso_xy (T+1, 2) torso x, y including the reset; yaw (T,) rad; leg_length in m.
    """
    contact = np.asarray(contact, bool)
    steps = contact.shape[0]
    seconds = max(steps * dt, dt)
    td = [touchdowns(contact[:, i], cfg.min_swing_steps) for i in range(2)]
    n_right, n_left = len(td[0]), len(td[1])
    total = n_right + n_left
    stance = contact.mean(0) if steps else np.zeros(2)
    distance = float(torso_xy[-1, 0] - torso_xy[0, 0])
    speed = distance / seconds
    return {
        "touchdowns_right": n_right,
        "touchdowns_left": n_left,
        "step_share_left": n_left / total if total else float("nan"),
        "alternation": alternation_index(td[0], td[1]),
        "stance_right": float(stance[0]),
        "stance_left": float(stance[1]),
        "double_support": float((contact[:, 0] & contact[:, 1]).mean()) if steps else 0.0,
        "flight": float((~contact[:, 0] & ~contact[:, 1]).mean()) if steps else 0.0,
        "lead_left": float(np.mean(foot_x[:, 1] - foot_x[:, 0]) / leg_length) if steps else 0.0,
        "forward_distance": distance,
        "forward_speed": speed,
        "speed_leg_lengths": speed / leg_length,
        "froude": (max(speed, 0.0) ** 2) / (GRAVITY * leg_length),
        "lateral_drift": float(abs(torso_xy[-1, 1] - torso_xy[0, 1])),
        "final_yaw": float(yaw[-1]) if steps else 0.0,
        "fell": bool(fell),
        "seconds": float(seconds),
    }


def classify_gait(f: Dict[str, float], cfg: GaitConfig) -> tuple:
    """(class, reason) of one episode's `gait_features` by the rule of the module docstring."""
    n_r, n_l = f["touchdowns_right"], f["touchdowns_left"]
    total = n_r + n_l
    lead = f["lead_left"]
    alternation = f["alternation"]
    share = max(n_r, n_l) / total if total else 0.0
    reasons = []
    if total >= cfg.min_touchdowns:
        if abs(lead) > cfg.lead_threshold:
            reasons.append(f"the {'left' if lead > 0 else 'right'} foot leads by {abs(lead):.2f} leg lengths")
        if share >= cfg.hop_step_share:
            reasons.append(f"{'left' if n_l > n_r else 'right'} foot makes {share:.0%} of {total} touchdowns")
        if not math.isnan(alternation) and alternation < cfg.min_alternation:
            reasons.append(f"alternation {alternation:.2f}")
    if reasons:
        if abs(lead) > cfg.lead_threshold:
            left = lead > 0
        elif n_l != n_r:
            left = n_l > n_r
        else:
            left = f["stance_left"] >= f["stance_right"]
        return ("res1" if left else "res2"), "one-legged: " + "; ".join(reasons)

    both_legs = min(n_r, n_l) >= cfg.min_steps_per_foot
    if both_legs and f["froude"] > cfg.max_froude:
        return "res3", f"both legs, Froude number {f['froude']:.3f} > {cfg.max_froude}"
    if both_legs and f["flight"] > cfg.max_flight_fraction:
        return "res3", f"both legs, both feet in the air {f['flight']:.0%} of the time"
    failed = []  # every res4 condition that fails
    if f["fell"]:
        failed.append(f"fell after {f['seconds']:.2f} s")
    if not both_legs:
        failed.append(f"too few steps ({n_r} right, {n_l} left touchdowns)")
    if f["speed_leg_lengths"] < cfg.min_speed:
        failed.append(f"too slow ({f['forward_speed']:.3f} m/s)")
    if f["lateral_drift"] > cfg.max_lateral_drift or abs(f["final_yaw"]) > cfg.max_heading:
        failed.append(f"not straight (drift {f['lateral_drift']:.2f} m, yaw {f['final_yaw']:.2f} rad)")
    if failed:
        return OTHER, "; ".join(failed)
    return "res4", f"walks: {n_r}+{n_l} alternating steps at {f['forward_speed']:.3f} m/s"


def classify_rollout(r: Rollout, cfg: GaitConfig) -> List[Dict[str, Any]]:
    """Per episode: {"class", "reason", "features"}."""
    contacts = foot_contacts(r.sole_height, cfg)
    length, fell = r.length, r.fell
    out = []
    for e in range(r.num_episodes):
        n = int(length[e])
        yaw = euler_zyx(r.qpos[e, 1:n + 1, 3:7])[:, 0]
        f = gait_features(contacts[e, :n], r.foot_pos[e, :n, :, 0], r.qpos[e, :n + 1, :2], yaw, r.dt,
                          float(r.leg_length[e]), bool(fell[e]), cfg)
        label, reason = classify_gait(f, cfg)
        out.append({"class": label, "reason": reason, "features": f})
    return out


def gait_counts(labels: Sequence[str]) -> Dict[str, int]:
    """Episodes per class: res1..res4 and other."""
    return {c: int(sum(1 for x in labels if x == c)) for c in GAIT_CLASSES + (OTHER,)}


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


# ----------------------------------------------------------------------------------------------
# Training log
# ----------------------------------------------------------------------------------------------
def read_training_log(path: Path) -> Dict[str, np.ndarray]:
    """Episode records of a run's metrics.jsonl (format: `bipedjax/trainer.py`'s docstring).

    Uses the {"kind": "episode", "episode", "reward", "average_reward", "q0", ...} lines, in
    file order. Lines that are not JSON objects (a run killed mid-write) are skipped. Returns
    empty arrays when the log has no episode records.
    """
    episodes, rewards, averages, q0s = [], [], [], []
    with open(path) as fh:
        for line in fh:
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if not isinstance(rec, dict) or rec.get("kind") != "episode" or rec.get("reward") is None:
                continue
            episodes.append(rec.get("episode", len(episodes) + 1))
            rewards.append(rec["reward"])
            averages.append(_number(rec.get("average_reward")))
            q0s.append(_number(rec.get("q0")))
    as_array = lambda x: np.asarray(x, np.float64)  # noqa: E731
    return {"episode": as_array(episodes), "episode_reward": as_array(rewards),
            "average_reward": as_array(averages), "q0": as_array(q0s)}


def _number(x) -> float:
    return float("nan") if x is None else float(x)


def running_average(x: np.ndarray, window: int) -> np.ndarray:
    """Mean of the last `window` values at each index (fewer at the start), as MATLAB's monitor."""
    x = np.asarray(x, np.float64)
    c = np.concatenate([[0.0], np.cumsum(x)])
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


# ----------------------------------------------------------------------------------------------
# Plots (matplotlib, Agg)
# ----------------------------------------------------------------------------------------------
CLASS_COLORS = {"res1": "tab:red", "res2": "tab:blue", "res3": "tab:orange", "res4": "tab:green",
                OTHER: "tab:gray"}
SIDE_COLORS = {"right": "tab:blue", "left": "tab:red"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def _legend_right(ax) -> None:
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)


def plot_training_reward(log: Dict[str, np.ndarray], path: Path, window: int = 250) -> Path:
    """Fig. 5: episode reward and average reward over training episodes."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ep, rew = log["episode"], log["episode_reward"]
    avg = log["average_reward"]
    if np.all(np.isnan(avg)):
        avg = running_average(rew, window)
    ax.plot(ep, rew, lw=0.6, alpha=0.6, color="tab:blue", label="episode reward")
    ax.plot(ep, avg, lw=2.0, color="tab:orange", label=f"average reward (last {window} episodes)")
    ax.set_xlabel("training episode")
    ax.set_ylabel("episode reward")
    ax.set_title("Training: episode reward and average reward (cf. paper Fig. 5)")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def plot_reward_vs_q0(log: Dict[str, np.ndarray], path: Path) -> Path:
    """Fig. 6: episode reward and the critic's Q0 (its value of the episode's first state)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(log["episode"], log["episode_reward"], lw=0.6, alpha=0.7, color="tab:blue", label="episode reward")
    ax.plot(log["episode"], log["q0"], lw=1.2, color="tab:green", label="Q0 (critic at the episode's first step)")
    ax.set_xlabel("training episode")
    ax.set_ylabel("return")
    ax.set_title("Training: episode reward vs Q0 (cf. paper Fig. 6)")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def plot_joint_torques(r: Rollout, e: int, path: Path, note: str = "") -> Path:
    """Fig. 7: joint torques of the right and left leg over one episode."""
    plt = _plt()
    n = int(r.length[e])
    t = np.arange(1, n + 1) * r.dt
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for i, (side, ax) in enumerate(zip(SIDES, axes)):
        for j, joint in enumerate(JOINTS):
            ax.plot(t, r.torque[e, :n, 3 * i + j], lw=1.0, label=joint)
        ax.set_ylabel(r"torque $\tau$ (N m)")
        ax.set_title(f"{side} leg")
        ax.grid(alpha=0.3)
        _legend_right(ax)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Joint torques, episode {e}{note} (cf. paper Fig. 7)")
    return _save(fig, path)


def plot_torque_energy(r: Rollout, e: int, path: Path, note: str = "") -> Path:
    """Fig. 8: torque energy per leg over one episode (instantaneous and cumulative), with work."""
    plt = _plt()
    n = int(r.length[e])
    t = np.arange(1, n + 1) * r.dt
    energy = torque_energy(r.torque[e, :n], r.dt)  # (n, 2)
    work = mechanical_work(r.torque[e, :n], r.joint_vel[e, :n + 1], r.dt)
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for i, side in enumerate(SIDES):
        c = SIDE_COLORS[side]
        axes[0].plot(t, energy[:, i] / r.dt, lw=1.0, color=c, label=f"{side} leg")
        axes[1].plot(t, np.cumsum(energy[:, i]), lw=1.5, color=c, label=f"{side} leg")
        axes[2].plot(t, np.cumsum(work[:, i]), lw=1.5, color=c, label=f"{side} leg")
    axes[0].set_ylabel(r"$\sum_j \tau_j^2$ (N$^2$ m$^2$)")
    axes[0].set_title("torque energy rate: sum of squared joint torques of the leg")
    axes[1].set_ylabel(r"$\sum_j \int \tau_j^2\,dt$ (N$^2$ m$^2$ s)")
    axes[1].set_title("cumulative torque energy")
    axes[2].set_ylabel(r"$\sum_j \int |\tau_j \omega_j|\,dt$ (J)")
    axes[2].set_title("cumulative mechanical work")
    for ax in axes:
        ax.grid(alpha=0.3)
        _legend_right(ax)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Torque energy per leg, episode {e}{note} (cf. paper Fig. 8)")
    return _save(fig, path)


def plot_translations(r: Rollout, e: int, path: Path, note: str = "") -> Path:
    """Fig. 9 / 12: torso X (forward), Y (lateral) and Z (height) over one episode."""
    plt = _plt()
    n = int(r.length[e])
    t = np.arange(0, n + 1) * r.dt
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    labels = ("X, forward (m)", "Y, lateral (m)", "Z, height (m)")
    titles = ("forward motion", "lateral deviation", "vertical motion")
    for k, ax in enumerate(axes):
        ax.plot(t, r.qpos[e, :n + 1, k], lw=1.5, color=("tab:blue", "tab:orange", "tab:green")[k])
        ax.set_ylabel(labels[k])
        ax.set_title(titles[k])
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Torso position, episode {e}{note} (cf. paper Figs. 9 and 12)")
    return _save(fig, path)


def plot_orientation(r: Rollout, e: int, path: Path, note: str = "") -> Path:
    """Fig. 13: roll, pitch and yaw of the torso over one episode."""
    plt = _plt()
    n = int(r.length[e])
    t = np.arange(0, n + 1) * r.dt
    euler = np.degrees(euler_zyx(r.qpos[e, :n + 1, 3:7]))  # yaw, pitch, roll
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for ax, k, name in zip(axes, (2, 1, 0), ("roll (phi)", "pitch (theta)", "yaw (psi)")):
        ax.plot(t, euler[:, k], lw=1.5)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_ylabel(f"{name} (deg)")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Torso orientation, episode {e}{note} (cf. paper Fig. 13)")
    return _save(fig, path)


def plot_contact_timeline(r: Rollout, e: int, cfg: GaitConfig, path: Path, note: str = "") -> Path:
    """Gait diagram: when each foot is on the ground, with touchdowns marked."""
    plt = _plt()
    n = int(r.length[e])
    contact = foot_contacts(r.sole_height[e, :n], cfg)
    fig, axes = plt.subplots(2, 1, figsize=(11, 4.8), sharex=True, gridspec_kw={"height_ratios": [1.2, 1]})
    ax = axes[0]
    for row, (i, side) in enumerate(((1, "left"), (0, "right"))):
        on = contact[:, i]
        starts = np.flatnonzero(on & ~np.concatenate([[False], on[:-1]]))
        ends = np.flatnonzero(on & ~np.concatenate([on[1:], [False]]))
        ax.broken_barh([(s * r.dt, (t1 - s + 1) * r.dt) for s, t1 in zip(starts, ends)], (row - 0.35, 0.7),
                       color=SIDE_COLORS[side])
        td = touchdowns(on, cfg.min_swing_steps)
        ax.plot(td * r.dt, np.full(len(td), row + 0.45), "v", color="k", ms=4)
    ax.set_yticks([0, 1], ["left foot", "right foot"])
    ax.set_ylim(-0.6, 1.7)
    ax.set_title(f"Foot contacts, episode {e}{note}: bars on the ground, triangles touchdowns")
    ax.grid(axis="x", alpha=0.3)
    t = np.arange(1, n + 1) * r.dt
    for i, side in enumerate(SIDES):
        axes[1].plot(t, r.sole_height[e, :n, i] * 1000, lw=1.0, color=SIDE_COLORS[side], label=f"{side} foot")
    axes[1].axhline(cfg.contact_height * 1000, color="k", lw=0.8, ls="--", label="contact threshold")
    axes[1].set_ylabel("sole height (mm)\n(< 0: pressed in)")
    axes[1].set_xlabel("time (s)")
    axes[1].grid(alpha=0.3)
    _legend_right(axes[1])
    return _save(fig, path)


def plot_reward_by_gait(rewards: np.ndarray, labels: Sequence[str], path: Path) -> Path:
    """Fig. 11: evaluation episode rewards grouped by gait class."""
    plt = _plt()
    from matplotlib.ticker import MaxNLocator

    classes = list(GAIT_CLASSES) + [OTHER]
    rewards = np.asarray(rewards, np.float64)
    labels = np.asarray(labels)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), gridspec_kw={"width_ratios": [1.4, 1]})
    ax = axes[0]
    for c in classes:
        idx = np.flatnonzero(labels == c)
        if idx.size:
            ax.scatter(idx, rewards[idx], color=CLASS_COLORS[c], label=f"{c} ({idx.size})", zorder=3)
    ax.plot(np.arange(len(rewards)), np.cumsum(rewards) / np.arange(1, len(rewards) + 1), color="k",
            lw=1.0, label="running average")
    ax.set_xlabel("evaluation episode")
    ax.set_ylabel("episode reward")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("episode rewards by gait class")
    ax = axes[1]
    rng = np.random.default_rng(0)
    for k, c in enumerate(classes):
        v = rewards[labels == c]
        if v.size:
            ax.boxplot([v], positions=[k], widths=0.5, showfliers=False)
            ax.scatter(k + rng.uniform(-0.15, 0.15, v.size), v, color=CLASS_COLORS[c], s=14, zorder=3)
    ax.set_xticks(range(len(classes)), [f"{c}\nn={int((labels == c).sum())}" for c in classes])
    ax.set_xlim(-0.6, len(classes) - 0.4)
    ax.set_ylabel("episode reward")
    ax.grid(axis="y", alpha=0.3)
    ax.set_title("distribution per class")
    fig.suptitle("Reward per gait class (cf. paper Fig. 11): res1 left hop, res2 right hop, "
                 "res3 too fast, res4 good walk")
    return _save(fig, path)
