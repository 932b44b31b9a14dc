"""The reward terms: small, named, unscaled functions of the physics that the named rewards weigh
(their scale tables are data, `bipedjax.config.reward.REWARDS`, where the paper's equations are).

reward = sum(scale[term] * term(inputs)) over the run's table (`RewardConfig.table()`), summed
in the order of `TERMS`. Every term is positive-definite or signed as printed in the paper, so
each penalty enters its table with a negative scale. Every term is computed and logged, unscaled,
under `reward/<term>` whatever its scale.

Two terms are in no equation of the paper. forward_velocity_capped pays v_x only up to
`RewardConfig.forward_speed_cap`: the paper's v_x terms are linear, so a faster gait always earns
more, and runs learned early speed past the res3 line. feet_air_time pays, at each touchdown
(a foot's sole comes within `TOUCHDOWN_HEIGHT` of the floor after at least `MIN_AIR_TIME` in the
air), the foot's time in the air beyond `RewardConfig.air_time_target`: the paper's swing-phase
strategy, and MuJoCo Playground's locomotion term of the same name.
"""

from __future__ import annotations

from typing import Callable, Dict, NamedTuple

import jax.numpy as jnp

from bipedjax.config.reward import TERM_NAMES
from bipedjax.envs.robot import euler_zyx

TOUCHDOWN_HEIGHT = 0.001
"""A foot touches the ground when its sole is below this height, m (the gait classifier's
`GaitConfig.contact_height`)."""
MIN_AIR_TIME = 0.05
"""A foot's landing counts as a touchdown after at least this long in the air, s (shorter flights
are contact chatter; 2 control steps)."""


class RewardInputs(NamedTuple):
    """What a reward term may look at: the physics after the step and what led to it."""

    qpos: jnp.ndarray  # (nq,) after the step
    qvel: jnp.ndarray  # (nv,) after the step
    prev_qvel: jnp.ndarray  # (nv,) before the step (for the vertical acceleration)
    action: jnp.ndarray  # (6,) the action just applied, u_t
    prev_action: jnp.ndarray  # (6,) the action before it, u_{t-1}
    z0: jnp.ndarray  # () the env's initial torso height h
    control_dt: float  # Ts
    episode_seconds: float  # Tf
    touchdown: jnp.ndarray  # (2,) 1.0 for a foot (right, left) that touched down in this step
    air_time: jnp.ndarray  # (2,) s, how long each foot had been in the air before this step
    air_time_target: float  # s, the swing time feet_air_time pays from
    forward_speed_cap: float  # m/s, the speed above which forward_velocity_capped pays no more


def forward_velocity(i: RewardInputs):
    return i.qvel[0]


def lateral_velocity(i: RewardInputs):
    return i.qvel[1]


def vertical_velocity(i: RewardInputs):
    return i.qvel[2]


def forward_position_sq(i: RewardInputs):
    return i.qpos[0] ** 2


def lateral_position_sq(i: RewardInputs):
    return i.qpos[1] ** 2


def height_sq(i: RewardInputs):
    return (i.qpos[2] / i.z0 - 1.0) ** 2


def alive(i: RewardInputs):
    return jnp.asarray(i.control_dt / i.episode_seconds, dtype=i.qpos.dtype)


def prev_action_effort(i: RewardInputs):
    return jnp.sum(i.prev_action**2)


def height_error(i: RewardInputs):
    return jnp.abs((i.qpos[2] - i.z0) / i.z0)


def lateral_velocity_sq(i: RewardInputs):
    return i.qvel[1] ** 2


def vertical_velocity_sq(i: RewardInputs):
    return i.qvel[2] ** 2


def pitch_sq(i: RewardInputs):
    return euler_zyx(i.qpos[3:7])[1] ** 2


def roll_sq(i: RewardInputs):
    return euler_zyx(i.qpos[3:7])[2] ** 2


def yaw_sq(i: RewardInputs):
    return euler_zyx(i.qpos[3:7])[0] ** 2


def vertical_accel_abs(i: RewardInputs):
    return jnp.abs((i.qvel[2] - i.prev_qvel[2]) / i.control_dt)


def torque_effort(i: RewardInputs):
    return jnp.sum(i.action**2)


def forward_velocity_capped(i: RewardInputs):
    return jnp.minimum(i.qvel[0], i.forward_speed_cap)


def feet_air_time(i: RewardInputs):
    """At each touchdown, the foot's time in the air beyond air_time_target (s): pays for real
    steps over shuffling."""
    return jnp.sum(i.touchdown * (i.air_time - i.air_time_target))


TERMS: Dict[str, Callable[[RewardInputs], jnp.ndarray]] = {
    f.__name__: f
    for f in (forward_velocity, lateral_velocity, vertical_velocity, forward_position_sq, lateral_position_sq,
              height_sq, alive, prev_action_effort, height_error, lateral_velocity_sq, vertical_velocity_sq,
              pitch_sq, roll_sq, yaw_sq, vertical_accel_abs, torque_effort, forward_velocity_capped, feet_air_time)
}
"""Every term by name, in the order of the schema's `TERM_NAMES`, the order a reward sums them."""
if tuple(TERMS) != TERM_NAMES:  # one list of names: the schema validates tables against it
    raise ImportError(f"bipedjax.envs.rewards defines the terms {tuple(TERMS)}, the schema names {TERM_NAMES}")


def compute_terms(inputs: RewardInputs) -> Dict[str, jnp.ndarray]:
    """Every term's unscaled value (all are computed and logged, whichever reward is chosen)."""
    return {name: fn(inputs) for name, fn in TERMS.items()}


def total_reward(terms: Dict[str, jnp.ndarray], scales: Dict[str, float]) -> jnp.ndarray:
    """sum(scale * term) over the table's terms of nonzero scale, in the order of `TERMS`."""
    return sum(scales[name] * terms[name] for name in TERMS if scales.get(name, 0.0) != 0.0)
