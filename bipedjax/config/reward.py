"""The reward's section of the config: the named rewards as scale tables over the reward terms.

A reward is sum(scale[term] * term) over its table; the terms are small, unscaled, named
functions of the physics (`bipedjax.envs.rewards`, in the order of `TERM_NAMES`, which is also
the order they are summed in). Every penalty enters its table with a negative scale, so each
table reads like its equation. With theta, phi, psi pitch, roll and yaw, u the normalized
torques, u_{t-1} the action before the one just applied, zhat = z / z0 - 1 and h = z0 the env's
initial torso height:

  r1 (Eq. 10) = v_x - 3 y^2 - 50 zhat^2 + 25 Ts/Tf - 0.02 sum(u_{t-1}^2)
  r2 (Eq. 11) = k1 v_x - k2 v_y - k3 v_z - k4 x^2 - k5 y^2 - k6 zhat^2 + k7 Ts/Tf
                - k8 sum(u_{t-1}^2) - k9 |(z - h)/h|
  r3 (Eq. 12) = b1 v_x - b2 ydot^2 - b3 zdot^2 - b4 (b5 theta^2 + b6 phi^2 + b7 psi^2)
                - b8 |zddot| - b9 sum(u^2)

The paper gives r1's numbers; k1..k9 and b1..b9 are not given, the values below are ours (r2's
keep r1's weights where r2 repeats its terms; r3's are the best vector of the r3 sweeps,
docs/notebook/walking.md). Two tables are not the paper's, and each is named:

  r3-tuned = r3 with b1 on min(v_x, cap) and the swing-phase term at 10 (walks on every seed;
             claim C1's r3 arm)
  default  = min(v_x, cap) - 3 y^2 - 50 zhat^2 + 25 Ts/Tf - 0.02 sum(u_{t-1}^2)
             + 5 feet_air_time: r1 with its speed term capped and the paper's swing-phase
             strategy (the project's default reward)

`reward.scales` changes or adds terms on top of the chosen table: {"yaw_sq": -1} adds a yaw
penalty, a scale of 0 turns a term off (every term stays logged as reward/<term>).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, Literal, get_args

from bipedjax.config.checks import check, known_keys, nonnegative, positive, table_field

TERM_NAMES = ("forward_velocity", "lateral_velocity", "vertical_velocity", "forward_position_sq",
              "lateral_position_sq", "height_sq", "alive", "prev_action_effort", "height_error",
              "lateral_velocity_sq", "vertical_velocity_sq", "pitch_sq", "roll_sq", "yaw_sq", "vertical_accel_abs",
              "torque_effort", "forward_velocity_capped", "feet_air_time")
"""The reward terms (`bipedjax.envs.rewards` defines each), in the order a reward sums them, so
that a table's total does not depend on how its dict was written."""

MIRROR_ODD_TERMS = ("lateral_velocity",)
"""Terms that change sign under the robot's left-right mirror image (y -> -y); every other term
is unchanged by it. A reward that weighs one of them is not mirror-symmetric."""

_R3_B = {"b1": 2.0, "b2": 1.0, "b3": 1.0, "b4": 3.0, "b5": 1.0, "b6": 1.0, "b7": 0.3, "b8": 0.005, "b9": 0.01}
"""Our b1..b9 of r3 (the paper gives none): v_x weighs 2 against the velocity penalties' 1, the
torso's pitch (b4 b5 = 3) costs more than an early dive earns, yaw, |zddot| and effort are light."""

REWARDS: Dict[str, Dict[str, float]] = {
    "r1": {"forward_velocity": 1.0, "lateral_position_sq": -3.0, "height_sq": -50.0, "alive": 25.0,
           "prev_action_effort": -0.02},
    # k1..k9 = 1, 0.05, 0.05, 0.001, 3, 50, 25, 0.02, 1. As printed, -k2 v_y and -k3 v_z are linear
    # (v_y > 0 is penalized, v_y < 0 rewarded) and -k4 x^2 penalizes progress: they stay small.
    "r2": {"forward_velocity": 1.0, "lateral_velocity": -0.05, "vertical_velocity": -0.05,
           "forward_position_sq": -0.001, "lateral_position_sq": -3.0, "height_sq": -50.0, "alive": 25.0,
           "prev_action_effort": -0.02, "height_error": -1.0},
    "r3": {"forward_velocity": _R3_B["b1"], "lateral_velocity_sq": -_R3_B["b2"], "vertical_velocity_sq": -_R3_B["b3"],
           "pitch_sq": -_R3_B["b4"] * _R3_B["b5"], "roll_sq": -_R3_B["b4"] * _R3_B["b6"],
           "yaw_sq": -_R3_B["b4"] * _R3_B["b7"], "vertical_accel_abs": -_R3_B["b8"], "torque_effort": -_R3_B["b9"]},
}
REWARDS["r3-tuned"] = {**{k: v for k, v in REWARDS["r3"].items() if k != "forward_velocity"},
                       "forward_velocity_capped": _R3_B["b1"], "feet_air_time": 10.0}
REWARDS["default"] = {**{k: v for k, v in REWARDS["r1"].items() if k != "forward_velocity"},
                      "forward_velocity_capped": 1.0, "feet_air_time": 5.0}
"""The named rewards, name -> {term: signed scale} (see the module docstring). r3-tuned's swing
term of 10 keeps the default's ratio of swing pay to speed pay (r3 pays b1 = 2 on the speed, r1
1); the default's 5 makes the gap between a walk and a split stance's short flights about 0.065
a step, against 0.15-0.30 of reward (walking.md row 49)."""

RewardName = Literal[tuple(REWARDS)]


@dataclass(frozen=True)
class RewardConfig:
    """The reward: a named scale table (`REWARDS`) with its term scales changed or added by
    `scales`, and the settings of the terms that have any."""

    name: RewardName = "default"
    """Which reward: r1 (Heess et al., Eq. 10; the MathWorks example's), r2 (Eq. 11), r3 (the
    paper's proposal, Eq. 12, as printed), r3-tuned (r3 with its speed term capped and the
    swing-phase term: walks on every seed) or default (r1 with its speed term capped and the
    swing-phase term; the project's default). The tables: `bipedjax.config.reward.REWARDS`."""
    scales: table_field("TERM=SCALE") = field(default_factory=dict)
    """Term scales on top of the named table, term -> scale (e.g. {"yaw_sq": -1} adds a yaw
    penalty); 0 turns a term off, and it stays logged. Terms: `TERM_NAMES`."""
    forward_speed_cap: float = 0.35
    """The forward_velocity_capped term pays v_x up to this, in m/s, and no more (0.35: the
    default's walk, below the gait classes' res3 line at 0.44 m/s for the nominal leg)."""
    air_time_target: float = 0.1
    """feet_air_time pays, at each touchdown, the foot's time in the air beyond this, s (MuJoCo
    Playground's 0.1)."""

    def table(self) -> Dict[str, float]:
        """The reward's terms and signed scales: the named table with `scales` applied."""
        return {term: float(scale) for term, scale in {**REWARDS[self.name], **self.scales}.items()}

    def validate(self) -> None:
        check(self.name in REWARDS, f"reward.name: unknown reward {self.name!r}; choose one of {', '.join(REWARDS)}")
        known_keys("reward.scales", self.scales, TERM_NAMES, "reward term")
        positive("reward.forward_speed_cap", self.forward_speed_cap)
        nonnegative("reward.air_time_target", self.air_time_target)


REWARD_NAMES = get_args(RewardName)
