"""Reward terms on hand-made states, and the named scale tables against the printed equations."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from bipedjax.config import Config, ConfigError, RewardConfig
from bipedjax.config.reward import REWARDS, TERM_NAMES
from bipedjax.envs import rewards

TS, TF, Z0 = 0.025, 20.0, 0.22


def quat_from_euler(yaw=0.0, pitch=0.0, roll=0.0):
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def inputs(x=0.0, y=0.0, z=Z0, euler=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), prev_v=(0.0, 0.0, 0.0),
           action=np.zeros(6), prev_action=np.zeros(6), touchdown=(0.0, 0.0), air_time=(0.0, 0.0)):
    qpos = np.zeros(13)
    qpos[:3] = x, y, z
    qpos[3:7] = quat_from_euler(*euler)
    qvel, prev_qvel = np.zeros(12), np.zeros(12)
    qvel[:3], prev_qvel[:3] = v, prev_v
    return rewards.RewardInputs(jnp.asarray(qpos, jnp.float32), jnp.asarray(qvel, jnp.float32),
                                jnp.asarray(prev_qvel, jnp.float32), jnp.asarray(action, jnp.float32),
                                jnp.asarray(prev_action, jnp.float32), jnp.asarray(Z0, jnp.float32), TS, TF,
                                jnp.asarray(touchdown, jnp.float32), jnp.asarray(air_time, jnp.float32), 0.1, 0.35)


def terms(**kw):
    return {k: float(v) for k, v in rewards.compute_terms(inputs(**kw)).items()}


def test_the_schema_and_the_env_name_the_same_terms():
    assert tuple(rewards.TERMS) == TERM_NAMES
    for name, table in REWARDS.items():
        assert set(table) <= set(TERM_NAMES), name


def test_standing_still_costs_nothing_but_effort():
    t = terms(action=np.full(6, 0.5), prev_action=np.full(6, 0.1))
    for name in set(TERM_NAMES) - {"alive", "torque_effort", "prev_action_effort"}:
        assert t[name] == pytest.approx(0.0, abs=1e-7), name
    assert t["alive"] == pytest.approx(TS / TF)
    assert t["torque_effort"] == pytest.approx(6 * 0.25)
    assert t["prev_action_effort"] == pytest.approx(6 * 0.01)


def test_moving_forward_and_sideways():
    t = terms(x=2.0, y=-0.3, v=(0.5, -0.2, 0.0))
    assert t["forward_velocity"] == pytest.approx(0.5)
    assert t["lateral_velocity"] == pytest.approx(-0.2)  # r2's linear v_y keeps its sign
    assert t["lateral_velocity_sq"] == pytest.approx(0.04)
    assert t["forward_position_sq"] == pytest.approx(4.0)
    assert t["lateral_position_sq"] == pytest.approx(0.09)


def test_tilted_torso():
    t = terms(euler=(0.1, 0.3, -0.2))
    assert t["yaw_sq"] == pytest.approx(0.01, rel=1e-4)
    assert t["pitch_sq"] == pytest.approx(0.09, rel=1e-4)
    assert t["roll_sq"] == pytest.approx(0.04, rel=1e-4)


def test_falling():
    t = terms(z=0.11, v=(0.0, 0.0, -1.0), prev_v=(0.0, 0.0, -0.5))
    assert t["vertical_velocity"] == pytest.approx(-1.0)
    assert t["vertical_velocity_sq"] == pytest.approx(1.0)
    assert t["height_sq"] == pytest.approx(0.25, rel=1e-5)  # zhat = 0.11/0.22 - 1 = -0.5
    assert t["height_error"] == pytest.approx(0.5, rel=1e-5)
    assert t["vertical_accel_abs"] == pytest.approx(0.5 / TS, rel=1e-5)


def test_the_swing_phase_term_pays_the_air_time_past_the_target_at_a_touchdown():
    assert terms(touchdown=(0.0, 1.0), air_time=(0.0, 0.3))["feet_air_time"] == pytest.approx(0.3 - 0.1)
    assert terms(touchdown=(1.0, 1.0), air_time=(0.05, 0.3))["feet_air_time"] == pytest.approx(-0.05 + 0.2)
    assert terms(air_time=(0.5, 0.5))["feet_air_time"] == 0.0  # no touchdown, nothing paid


def test_the_capped_speed_term_pays_up_to_the_cap_and_no_more():
    assert terms(v=(0.2, 0.0, 0.0))["forward_velocity_capped"] == pytest.approx(0.2)
    assert terms(v=(0.6, 0.0, 0.0))["forward_velocity_capped"] == pytest.approx(0.35)
    assert terms(v=(-0.3, 0.0, 0.0))["forward_velocity_capped"] == pytest.approx(-0.3)  # backwards still costs


STATE = dict(x=0.4, y=0.1, z=0.2, euler=(0.05, -0.1, 0.2), v=(0.3, 0.1, -0.2), prev_v=(0.3, 0.1, 0.1),
             action=np.linspace(-1, 1, 6), prev_action=np.full(6, 0.3), touchdown=(1.0, 0.0), air_time=(0.3, 0.0))


def total(cfg, **state):
    t = rewards.compute_terms(inputs(**{**STATE, **state}))
    return float(rewards.total_reward(t, cfg.table()))


def test_r1_is_eq10():
    y, z = STATE["y"], STATE["z"]
    vx = STATE["v"][0]
    zhat = z / Z0 - 1
    expected = vx - 3 * y**2 - 50 * zhat**2 + 25 * TS / TF - 0.02 * np.sum(STATE["prev_action"] ** 2)
    assert total(RewardConfig(name="r1")) == pytest.approx(expected, rel=1e-5)


K = dict(zip(("k1", "k2", "k3", "k4", "k5", "k6", "k7", "k8", "k9"), (1.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)))
R2_TERMS = ("forward_velocity", "lateral_velocity", "vertical_velocity", "forward_position_sq", "lateral_position_sq",
            "height_sq", "alive", "prev_action_effort", "height_error")
R2_SIGNS = (1, -1, -1, -1, -1, -1, 1, -1, -1)


def test_r2_is_eq11_with_any_k():
    scales = {t: s * k for t, s, k in zip(R2_TERMS, R2_SIGNS, K.values())}
    c = K
    x, y, z = STATE["x"], STATE["y"], STATE["z"]
    vx, vy, vz = STATE["v"]
    zhat = z / Z0 - 1
    expected = (c["k1"] * vx - c["k2"] * vy - c["k3"] * vz - c["k4"] * x**2 - c["k5"] * y**2 - c["k6"] * zhat**2
                + c["k7"] * TS / TF - c["k8"] * np.sum(STATE["prev_action"] ** 2) - c["k9"] * abs((z - Z0) / Z0))
    assert total(RewardConfig(name="r2", scales=scales)) == pytest.approx(expected, rel=1e-5)
    assert set(REWARDS["r2"]) == set(R2_TERMS)  # the table has exactly Eq. 11's terms, signed as printed
    assert all(np.sign(REWARDS["r2"][t]) == s for t, s in zip(R2_TERMS, R2_SIGNS))


def test_r3_is_eq12():
    b = dict(zip(("b1", "b2", "b3", "b4", "b5", "b6", "b7", "b8", "b9"), (1.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)))
    scales = {"forward_velocity": b["b1"], "lateral_velocity_sq": -b["b2"], "vertical_velocity_sq": -b["b3"],
              "pitch_sq": -b["b4"] * b["b5"], "roll_sq": -b["b4"] * b["b6"], "yaw_sq": -b["b4"] * b["b7"],
              "vertical_accel_abs": -b["b8"], "torque_effort": -b["b9"]}
    assert set(REWARDS["r3"]) == set(scales)
    yaw, pitch, roll = STATE["euler"]
    vx, vy, vz = STATE["v"]
    zddot = (vz - STATE["prev_v"][2]) / TS
    expected = (b["b1"] * vx - b["b2"] * vy**2 - b["b3"] * vz**2
                - b["b4"] * (b["b5"] * pitch**2 + b["b6"] * roll**2 + b["b7"] * yaw**2)
                - b["b8"] * abs(zddot) - b["b9"] * np.sum(STATE["action"] ** 2))
    assert total(RewardConfig(name="r3", scales=scales)) == pytest.approx(expected, rel=1e-4)


@pytest.mark.parametrize("name, printed", [("default", "r1"), ("r3-tuned", "r3")])
def test_the_projects_tables_are_the_printed_ones_with_the_speed_capped_and_the_swing_term(name, printed):
    table, base = REWARDS[name], REWARDS[printed]
    assert table["forward_velocity_capped"] == base["forward_velocity"] and "forward_velocity" not in table
    assert table["feet_air_time"] > 0
    assert {t: s for t, s in table.items() if t not in ("forward_velocity_capped", "feet_air_time")} == \
        {t: s for t, s in base.items() if t != "forward_velocity"}
    # below the cap and without a touchdown it pays what the printed reward pays
    slow = dict(touchdown=(0.0, 0.0))
    assert total(RewardConfig(name=name), **slow) == pytest.approx(total(RewardConfig(name=printed), **slow), rel=1e-6)


def test_scales_change_add_and_turn_off_terms():
    base = RewardConfig(name="r3")
    with_alive = dataclasses.replace(base, scales={"alive": 10.0})
    assert total(with_alive) == pytest.approx(total(base) + 10.0 * TS / TF, rel=1e-5)
    without_v = dataclasses.replace(base, scales={"forward_velocity": 0.0})
    assert total(without_v) == pytest.approx(total(base) - REWARDS["r3"]["forward_velocity"] * STATE["v"][0], rel=1e-5)
    assert without_v.table()["forward_velocity"] == 0.0  # still in the table (logged alike)


def test_the_sum_does_not_depend_on_how_a_table_is_written():
    """A table is data: its total is summed in the order of the terms, and a zero scale adds
    nothing, so a reordered table or one with a term at 0 gives the same float."""
    t = rewards.compute_terms(inputs(**STATE))
    table = RewardConfig(name="r2").table()
    reordered = dict(reversed(list(table.items())))
    with_zero = {"forward_velocity_capped": 0.0, **table}
    values = [np.float32(rewards.total_reward(t, x)) for x in (table, reordered, with_zero)]
    assert values[0] == values[1] == values[2]


def test_unknown_reward_and_term_are_refused():
    with pytest.raises(ConfigError, match="unknown reward 'r9'"):
        Config(reward=RewardConfig(name="r9")).validate()
    with pytest.raises(ConfigError, match="unknown reward term 'speed'"):
        Config(reward=RewardConfig(scales={"speed": 1.0})).validate()
    with pytest.raises(ConfigError, match=r"reward.scales\['alive'\] must be a finite number"):
        Config(reward=RewardConfig(scales={"alive": float("nan")})).validate()
    with pytest.raises(ConfigError, match="reward.forward_speed_cap must be"):
        Config(reward=RewardConfig(forward_speed_cap=0.0)).validate()
