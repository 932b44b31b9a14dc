"""The paper's rewards as scale tables over small, named, unscaled reward terms.

reward = sum(scale[term] * term(inputs)) over the chosen table. Every term is positive-definite
or signed as printed in the paper, and every penalty enters its table with a negative scale, so
each table reads like its equation:

  r1 (Eq. 10) = v_x - 3 y^2 - 50 zhat^2 + 25 Ts/Tf - 0.02 sum(u_{t-1}^2)
  r2 (Eq. 11) = k1 v_x - k2 v_y - k3 v_z - k4 x^2 - k5 y^2 - k6 zhat^2 + k7 Ts/Tf
                - k8 sum(u_{t-1}^2) - k9 |(z - h)/h|
  r3 (Eq. 12) = b1 v_x - b2 ydot^2 - b3 zdot^2 - b4 (b5 theta^2 + b6 phi^2 + b7 psi^2)
                - b8 |zddot| - b9 sum(u^2)

Here theta, phi, psi are pitch, roll and yaw; u are the normalized torques (actions in [-1, 1]);
u_{t-1} is the action before the one just applied, as printed (it is in the observation);
zhat = z/z0 - 1 and h = z0, the env's initial torso height. Each term is logged, unscaled,
under `reward/<term>` whatever its scale, so a term switched off (scale 0) stays visible.

Three terms are in no table of the paper. feet_air_time and step_length look at the feet's
touchdowns (a foot touches down when its sole comes within `RewardConfig.touchdown_height` of
the floor after `min_air_time` in the air). forward_velocity_capped pays v_x only up to
`RewardConfig.forward_speed_cap`: the paper's v_x terms are linear, so a faster gait always
earns more, and runs that learn early speed past the res3 line. They are additions to any
reward through `RewardConfig.extra_scales` (e.g. {"step_length": 10.0}); r1, r2 and r3 stay as
printed. Two tables are not the paper's:

  r1-capped = min(v_x, cap) - 3 y^2 - 50 zhat^2 + 25 Ts/Tf - 0.02 sum(u_{t-1}^2)
  r1-swing  = r1-capped + 5 feet_air_time

r1-capped is r1 with its speed term capped at `RewardConfig.forward_speed_cap` (`--reward
r1-capped`; the default reward from 2026-12-21 until r1-swing; walking.md rows 39 to 42).
r1-swing adds the paper's swing-phase strategy to it: each touchdown pays 5 x the foot's time in
the air beyond `air_time_target` (`--reward r1-swing`, the default reward since 2026-12-21,
r1-capped before; walking.md rows 49 to 51).

r3's b1 weighs the capped speed term, not v_x (`RewardConfig.r3_speed_capped`, since 2026-12-21;
walking.md rows 48 and 53), and its table ends with the swing-phase term at 10
(`RewardConfig.r3_feet_air_time`, since 2026-12-21; walking.md row 58):

  r3 = b1 min(v_x, cap) - ... - b9 sum(u^2) + 10 feet_air_time

r3 as printed, b1 v_x with the same b1..b9 and no swing term, is the reward `r3-uncapped`.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace
from typing import Any, Callable, Dict, NamedTuple

import jax.numpy as jnp

from bipedjax.robot import euler_zyx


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
    foot_x: jnp.ndarray  # (2,) m, the feet's fore-aft positions after the step
    air_time_target: float  # s, the swing time feet_air_time pays from
    forward_speed_cap: float  # m/s, the speed above which forward_velocity_capped pays no more


def forward_velocity(i: RewardInputs):
    return i.qvel[0]


def forward_velocity_capped(i: RewardInputs):
    return jnp.minimum(i.qvel[0], i.forward_speed_cap)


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


def height_error(i: RewardInputs):
    return jnp.abs((i.qpos[2] - i.z0) / i.z0)


def alive(i: RewardInputs):
    return jnp.asarray(i.control_dt / i.episode_seconds, dtype=i.qpos.dtype)


def prev_action_effort(i: RewardInputs):
    return jnp.sum(i.prev_action**2)


def torque_effort(i: RewardInputs):
    return jnp.sum(i.action**2)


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


def feet_air_time(i: RewardInputs):
    """At each touchdown, the foot's time in the air beyond air_time_target (s): pays for real
    steps over shuffling (MuJoCo Playground's locomotion term of the same name)."""
    return jnp.sum(i.touchdown * (i.air_time - i.air_time_target))


def step_length(i: RewardInputs):
    """At each touchdown, how far (m) the landing foot is ahead of the other one: positive for
    every step of a walk, negative for the trailing foot of a split-stance skip, which never
    passes the leading one (the res1/res2 gaits)."""
    return jnp.sum(i.touchdown * (i.foot_x - i.foot_x[::-1]))


TERMS: Dict[str, Callable[[RewardInputs], jnp.ndarray]] = {
    f.__name__: f
    for f in (forward_velocity, forward_velocity_capped, lateral_velocity, vertical_velocity, forward_position_sq,
              lateral_position_sq, height_sq, height_error, alive, prev_action_effort,
              torque_effort, lateral_velocity_sq, vertical_velocity_sq, pitch_sq, roll_sq, yaw_sq,
              vertical_accel_abs, feet_air_time, step_length)
}
TERM_NAMES = tuple(TERMS)
MIRROR_ODD_TERMS = ("lateral_velocity",)
"""Terms that change sign under the robot's left-right mirror image (y -> -y); every other term
is unchanged by it. A reward that weighs one of them is not mirror-symmetric."""


def _r1(c) -> Dict[str, float]:
    return {
        "forward_velocity": c.r1_forward_velocity,
        "lateral_position_sq": -c.r1_lateral_position,
        "height_sq": -c.r1_height,
        "alive": c.r1_alive,
        "prev_action_effort": -c.r1_prev_action,
    }


def _speed_capped(weight: float) -> Dict[str, float]:
    """The scales that move a table's v_x weight to the capped speed term: forward_velocity kept
    in its place at scale 0 (logged), forward_velocity_capped appended. Applied to a table (or as
    extra_scales) they give the same terms in the same order as that table with these
    extra_scales, so both spellings sum bit for bit alike."""
    return {"forward_velocity": 0.0, "forward_velocity_capped": weight}


def _r1_capped(c) -> Dict[str, float]:
    return {**_r1(c), **_speed_capped(c.r1_forward_velocity)}


SWING_AIR_TIME_SCALE = 5.0
"""r1-swing's scale on feet_air_time (walking.md row 49 sizes it: the split stance and the walk
differ by about 0.013 in that term per step, 0.065 at this scale, against 0.15-0.30 of reward
per step). Another scale is `extra_scales {"feet_air_time": s}`, which replaces this one."""


def _r1_swing(c) -> Dict[str, float]:
    # r1-capped's table with feet_air_time appended last, as r1-capped with extra_scales
    # {"feet_air_time": 5} orders it: the two sum bit for bit alike, so its stored runs are its runs
    return {**_r1_capped(c), "feet_air_time": SWING_AIR_TIME_SCALE}


def _r2(c) -> Dict[str, float]:
    return {
        "forward_velocity": c.k1,
        "lateral_velocity": -c.k2,
        "vertical_velocity": -c.k3,
        "forward_position_sq": -c.k4,
        "lateral_position_sq": -c.k5,
        "height_sq": -c.k6,
        "alive": c.k7,
        "prev_action_effort": -c.k8,
        "height_error": -c.k9,
    }


def _r3_table(c, speed_capped: bool, feet_air_time: float = 0.0) -> Dict[str, float]:
    table = {
        "forward_velocity": c.b1,
        "lateral_velocity_sq": -c.b2,
        "vertical_velocity_sq": -c.b3,
        "pitch_sq": -c.b4 * c.b5,
        "roll_sq": -c.b4 * c.b6,
        "yaw_sq": -c.b4 * c.b7,
        "vertical_accel_abs": -c.b8,
        "torque_effort": -c.b9,
    }
    if speed_capped:  # as the r3-capped experiments' stored runs were trained (r3 with these extra_scales)
        table.update(_speed_capped(c.b1))
    if feet_air_time:  # appended last, as r3-swing's runs (r3 with extra_scales {"feet_air_time": 10}) order it
        table["feet_air_time"] = feet_air_time
    return table


def _r3(c) -> Dict[str, float]:
    return _r3_table(c, c.r3_speed_capped, c.r3_feet_air_time)


def _r3_uncapped(c) -> Dict[str, float]:
    return _r3_table(c, False)  # RewardConfig.r3_speed_capped and r3_feet_air_time do not apply to it


R3_UNTUNED = {"b1": 1.0, "b2": 1.0, "b3": 1.0, "b4": 1.0, "b5": 1.0, "b6": 1.0, "b7": 1.0, "b8": 0.01, "b9": 0.02}
"""r3's b1..b9 before the sweeps of `benchmarks/results/r3-sweep*/` (the defaults until 2026-12-16),
kept as the reward `r3-untuned`; the sweep's vector is `RewardConfig`'s default since."""


def _r3_untuned(c) -> Dict[str, float]:
    return _r3_table(SimpleNamespace(**R3_UNTUNED), False)  # the b fields of the config do not apply to it


REWARD_TABLES: Dict[str, Callable[[Any], Dict[str, float]]] = {"r1": _r1, "r2": _r2, "r3": _r3,
                                                               "r3-uncapped": _r3_uncapped,
                                                               "r3-untuned": _r3_untuned, "r1-capped": _r1_capped,
                                                               "r1-swing": _r1_swing}
"""The rewards by name: each maps a `RewardConfig`'s coefficients to its signed scale table.
`bipedjax.config` takes the reward names from here."""


def reward_scales(cfg) -> Dict[str, float]:
    """The chosen reward's table, term -> signed scale, with cfg.extra_scales applied (a
    `RewardConfig`, validated: its name and extra terms are known)."""
    table = REWARD_TABLES[cfg.name](cfg)
    for term, scale in cfg.extra_scales.items():
        table[term] = float(scale)
    return {term: float(scale) for term, scale in table.items()}


REWARD_ALIASES = {"r1-capped": "r1", "r1-swing": "r1"}
"""Reward names added as another reward's table with some scales changed, with that reward:
`r1-capped` is r1 with {"forward_velocity": 0, "forward_velocity_capped": 1} in its extra_scales
and `r1-swing` r1 with {"forward_velocity": 0, "forward_velocity_capped": 1, "feet_air_time": 5},
the same terms summed in the same order (tested), which is how their runs were configured before
the names existed."""


def unaliased(cfg):
    """The same reward spelled as its base table (`REWARD_ALIASES`) with the scales that differ
    in its extra_scales (a `RewardConfig`; one not named there is returned as it is): the store's
    keys and a resume's config check read a reward in this form, so that a run configured either
    way is the one run. r3 is spelled as before `RewardConfig.r3_speed_capped` and
    `r3_feet_air_time` existed: with v_x uncapped and, when capped, the swap in its extra_scales,
    then its swing term there (`r3-uncapped` is r3 with both off); a reward that does not read
    them has them off."""
    if cfg.name == "r3-uncapped":
        cfg = dataclasses.replace(cfg, name="r3", r3_speed_capped=False, r3_feet_air_time=0.0)
    elif cfg.name == "r3":
        # spelled as r3's runs before the two fields (the r3-capped and r3-swing experiments): v_x
        # uncapped, the swap and the swing term in extra_scales
        extra = {**(_speed_capped(cfg.b1) if cfg.r3_speed_capped else {}),
                 **({"feet_air_time": cfg.r3_feet_air_time} if cfg.r3_feet_air_time else {}), **cfg.extra_scales}
        cfg = dataclasses.replace(cfg, r3_speed_capped=False, r3_feet_air_time=0.0, extra_scales=extra)
    else:  # a reward that reads neither field
        cfg = dataclasses.replace(cfg, r3_speed_capped=False, r3_feet_air_time=0.0)
    base = REWARD_ALIASES.get(cfg.name)
    if base is None:
        return cfg
    plain = reward_scales(dataclasses.replace(cfg, name=base, extra_scales={}))
    changed = {term: scale for term, scale in reward_scales(cfg).items() if plain.get(term) != scale}
    return dataclasses.replace(cfg, name=base, extra_scales=changed)


def compute_terms(inputs: RewardInputs) -> Dict[str, jnp.ndarray]:
    """Every term's unscaled value (all are computed and logged, whichever reward is chosen)."""
    return {name: fn(inputs) for name, fn in TERMS.items()}


def total_reward(terms: Dict[str, jnp.ndarray], scales: Dict[str, float]) -> jnp.ndarray:
    """sum(scale * term) over the table."""
    return sum(scale * terms[name] for name, scale in scales.items())
