"""The paper's gait classes: the rule that sorts evaluation episodes into res1..res4 or "other".

Gait classes (the paper, Section 5): res1 hops on the left leg (the left leg well ahead), res2
hops on the right leg, res3 uses both legs but far too fast, res4 walks well on both legs in a
straight line without falling. Episodes that fit none of them (a fall without a one-legged gait,
standing still, drifting off the line) are "other", with the reason. The rule, in order, over the
features of `gait_features` and the thresholds of `GaitConfig` below:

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
contacts let the standing feet sink slightly into the floor); a touchdown is the start of a
contact that follows at least `min_swing_steps` control steps in the air.

It reads recorded rollouts (`bipedjax.evaluation.rollout.Rollout`) of either engine alike;
evaluate.py's `--override gait.<field>=<value>` changes a threshold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from bipedjax.evaluation.stats import GRAVITY, euler_zyx
from bipedjax.config.checks import check, int_at_least, nonnegative, positive
from bipedjax.evaluation.rollout import Rollout


@dataclass(frozen=True)
class GaitConfig:
    """Thresholds of the gait classifier (`bipedjax.evaluation.gait.classify_gait`, where the rule is
    documented) that sorts evaluation episodes into the paper's res1..res4. Lengths relative to
    the leg are in leg lengths L = thigh + shank (0.2 m for the nominal robot). `evaluate.py
    --override gait.<field>=<value>` changes them."""

    contact_height: float = 0.001
    """A foot is on the ground while the lowest point of its box is below this, in metres (the
    standing feet sink slightly into MuJoCo's soft floor)."""
    min_swing_steps: int = 2
    """A touchdown (a step) needs at least this many control steps (2 = 50 ms) in the air before
    it; shorter flights are contact chatter."""
    min_touchdowns: int = 4
    """Touchdowns of both feet together needed before an episode can be called one-legged."""
    hop_step_share: float = 0.75
    """One-legged when one foot makes at least this share of all touchdowns (3:1 or worse)."""
    min_alternation: float = 0.5
    """One-legged when fewer than this fraction of consecutive touchdowns switch feet (walking:
    near 1, hopping on one foot: near 0)."""
    lead_threshold: float = 0.25
    """One-legged ("left leg significantly precedes the right") when one foot is ahead of the other
    by more than this, in leg lengths, averaged over the episode (0.25 L = 5 cm, a foot's length)."""
    min_steps_per_foot: int = 2
    """Both legs are used when each foot makes at least this many touchdowns."""
    max_froude: float = 0.1
    """Too fast (res3) above this Froude number v^2 / (g L) of the forward speed: 0.1 is 0.44 m/s
    for L = 0.2 m, 2.2 leg lengths per second, twice the r3 reward's design walking speed."""
    max_flight_fraction: float = 0.2
    """Too fast (res3, running or bounding) when both feet are off the ground for more than this
    fraction of the episode (walking has no flight phase)."""
    min_speed: float = 0.25
    """Good walking (res4) needs a forward speed of at least this, in leg lengths per second
    (0.05 m/s for L = 0.2 m)."""
    max_lateral_drift: float = 0.15
    """Good walking (res4) ends at most this far, in metres, to the side of its start."""
    max_heading: float = 0.35
    """Good walking (res4) ends with |yaw| at most this, in radians (20 degrees)."""

    def validate(self) -> "GaitConfig":
        for name in ("contact_height", "lead_threshold", "max_froude", "max_lateral_drift", "max_heading"):
            positive(f"gait.{name}", getattr(self, name))
        for name in ("min_speed", "max_flight_fraction"):
            nonnegative(f"gait.{name}", getattr(self, name))
        for name in ("min_swing_steps", "min_touchdowns", "min_steps_per_foot"):
            int_at_least(f"gait.{name}", getattr(self, name), 1)
        for name in ("hop_step_share", "min_alternation", "max_flight_fraction"):
            check(0.0 <= getattr(self, name) <= 1.0, f"gait.{name} must be in [0, 1], got {getattr(self, name)!r}")
        return self

GAIT_CLASSES = ("res1", "res2", "res3", "res4")
OTHER = "other"
GAIT_DESCRIPTIONS = {
    "res1": "hopping on the left leg (left leg well ahead)",
    "res2": "hopping on the right leg (right leg well ahead)",
    "res3": "both legs, excessively fast",
    "res4": "good walking on both legs, straight, no fall",
    OTHER: "none of the paper's classes (no steps, fell, too slow or not straight)",
}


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


def swing_clearances(contact: np.ndarray, sole_height: np.ndarray, touchdown_steps: np.ndarray) -> np.ndarray:
    """The highest lift of one foot's lowest point in each swing that ends in a touchdown, m.

    contact, sole_height: (T,) of one foot; touchdown_steps: its `touchdowns`. A swing is the run
    of steps in the air before a touchdown; flights that end the episode or are shorter are not
    swings."""
    heights = np.asarray(sole_height, float)
    lifts = []
    for t in touchdown_steps:
        start = t
        while start > 0 and not contact[start - 1]:
            start -= 1
        lifts.append(heights[start:t].max())
    return np.asarray(lifts, float)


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
                  dt: float, leg_length: float, fell: bool, cfg: GaitConfig,
                  sole_height: Optional[np.ndarray] = None) -> Dict[str, float]:
    """The numbers the gait rule looks at, for one episode's steps (all arrays cut to its length),
    and what the gait looks like: cadence (touchdowns of both feet per second), step length
    (forward distance per touchdown, m) and, given the sole heights (T, 2), foot clearance (the
    mean of each swing's highest lift, m; `swing_clearances`).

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
        "cadence": total / seconds,
        "step_length": distance / total if total else float("nan"),
        "foot_clearance": _mean_clearance(contact, sole_height, td),
    }


def _mean_clearance(contact: np.ndarray, sole_height: Optional[np.ndarray], td: Sequence[np.ndarray]) -> float:
    if sole_height is None:
        return float("nan")
    lifts = np.concatenate([swing_clearances(contact[:, i], sole_height[:, i], td[i]) for i in range(2)])
    return float(lifts.mean()) if lifts.size else float("nan")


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
                          float(r.leg_length[e]), bool(fell[e]), cfg, sole_height=r.sole_height[e, :n])
        label, reason = classify_gait(f, cfg)
        out.append({"class": label, "reason": reason, "features": f})
    return out


def gait_counts(labels: Sequence[str]) -> Dict[str, int]:
    """Episodes per class: res1..res4 and other."""
    return {c: int(sum(1 for x in labels if x == c)) for c in GAIT_CLASSES + (OTHER,)}
