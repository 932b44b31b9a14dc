"""Reward terms on hand-made states, and the r1/r2/r3 tables against the printed equations."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from bipedjax import rewards
from bipedjax.config import Config, ConfigError, RewardConfig

TS, TF, Z0 = 0.025, 20.0, 0.22


def quat_from_euler(yaw=0.0, pitch=0.0, roll=0.0):
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def inputs(x=0.0, y=0.0, z=Z0, euler=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), prev_v=(0.0, 0.0, 0.0),
           action=np.zeros(6), prev_action=np.zeros(6), touchdown=(0.0, 0.0), air_time=(0.0, 0.0),
           foot_x=(0.0, 0.0)):
    qpos = np.zeros(13)
    qpos[:3] = x, y, z
    qpos[3:7] = quat_from_euler(*euler)
    qvel, prev_qvel = np.zeros(12), np.zeros(12)
    qvel[:3], prev_qvel[:3] = v, prev_v
    return rewards.RewardInputs(jnp.asarray(qpos), jnp.asarray(qvel), jnp.asarray(prev_qvel),
                                jnp.asarray(action), jnp.asarray(prev_action), jnp.asarray(Z0), TS, TF,
                                jnp.asarray(touchdown), jnp.asarray(air_time), jnp.asarray(foot_x), 0.1, 0.35)


def terms(**kw):
    return {k: float(v) for k, v in rewards.compute_terms(inputs(**kw)).items()}


def test_standing_still_costs_nothing_but_effort():
    t = terms(action=np.full(6, 0.5), prev_action=np.full(6, 0.1))
    for name in ("forward_velocity", "lateral_velocity", "vertical_velocity", "forward_position_sq",
                 "lateral_position_sq", "height_sq", "height_error", "lateral_velocity_sq",
                 "vertical_velocity_sq", "pitch_sq", "roll_sq", "yaw_sq", "vertical_accel_abs",
                 "feet_air_time", "step_length"):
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


STATE = dict(x=0.4, y=0.1, z=0.2, euler=(0.05, -0.1, 0.2), v=(0.3, 0.1, -0.2), prev_v=(0.3, 0.1, 0.1),
             action=np.linspace(-1, 1, 6), prev_action=np.full(6, 0.3))


def total(cfg):
    t = rewards.compute_terms(inputs(**STATE))
    return float(rewards.total_reward(t, rewards.reward_scales(cfg)))


def test_r1_is_eq10():
    y, z = STATE["y"], STATE["z"]
    vx = STATE["v"][0]
    zhat = z / Z0 - 1
    expected = vx - 3 * y**2 - 50 * zhat**2 + 25 * TS / TF - 0.02 * np.sum(STATE["prev_action"] ** 2)
    assert total(RewardConfig(name="r1")) == pytest.approx(expected, rel=1e-5)


def test_r2_is_eq11():
    c = RewardConfig(name="r2", k1=1.1, k2=0.2, k3=0.3, k4=0.4, k5=0.5, k6=0.6, k7=0.7, k8=0.8, k9=0.9)
    x, y, z = STATE["x"], STATE["y"], STATE["z"]
    vx, vy, vz = STATE["v"]
    zhat = z / Z0 - 1
    expected = (c.k1 * vx - c.k2 * vy - c.k3 * vz - c.k4 * x**2 - c.k5 * y**2 - c.k6 * zhat**2
                + c.k7 * TS / TF - c.k8 * np.sum(STATE["prev_action"] ** 2) - c.k9 * abs((z - Z0) / Z0))
    assert total(c) == pytest.approx(expected, rel=1e-5)


def test_r3_is_eq12():
    c = RewardConfig(name="r3", r3_speed_capped=False, b1=1.1, b2=0.2, b3=0.3, b4=0.4, b5=0.5, b6=0.6, b7=0.7, b8=0.8, b9=0.9)
    yaw, pitch, roll = STATE["euler"]
    vx, vy, vz = STATE["v"]
    zddot = (vz - STATE["prev_v"][2]) / TS
    expected = (c.b1 * vx - c.b2 * vy**2 - c.b3 * vz**2 - c.b4 * (c.b5 * pitch**2 + c.b6 * roll**2 + c.b7 * yaw**2)
                - c.b8 * abs(zddot) - c.b9 * np.sum(STATE["action"] ** 2))
    assert total(c) == pytest.approx(expected, rel=1e-4)


def test_r3_untuned_is_r3_with_the_old_vector_whatever_the_b_fields():
    old = RewardConfig(name="r3", r3_speed_capped=False, r3_feet_air_time=0.0, **rewards.R3_UNTUNED)
    assert rewards.reward_scales(RewardConfig(name="r3-untuned", b1=5.0, b9=0.0)) == rewards.reward_scales(old)
    Config(reward=RewardConfig(name="r3-untuned")).validate()


def test_extra_scales_add_and_turn_off_terms():
    base = RewardConfig(name="r3-uncapped")
    with_alive = dataclasses.replace(base, extra_scales={"alive": 10.0})
    assert total(with_alive) == pytest.approx(total(base) + 10.0 * TS / TF, rel=1e-5)
    without_v = dataclasses.replace(base, extra_scales={"forward_velocity": 0.0})
    assert total(without_v) == pytest.approx(total(base) - base.b1 * STATE["v"][0], rel=1e-5)
    assert rewards.reward_scales(without_v)["forward_velocity"] == 0.0  # still in the table


def test_unknown_reward_and_term_are_refused():
    with pytest.raises(ConfigError, match="unknown reward 'r9'"):
        Config(reward=RewardConfig(name="r9")).validate()
    with pytest.raises(ConfigError, match="unknown reward term 'speed'"):
        Config(reward=RewardConfig(extra_scales={"speed": 1.0})).validate()
    with pytest.raises(ConfigError, match="reward.b8 must be a finite number"):
        Config(reward=RewardConfig(b8=float("nan"))).validate()


def test_touchdown_terms_pay_steps_that_pass_the_other_foot():
    # the left foot lands 6 cm ahead of the right after 0.3 s in the air: a walking step
    t = terms(touchdown=(0.0, 1.0), air_time=(0.0, 0.3), foot_x=(0.10, 0.16))
    assert t["step_length"] == pytest.approx(0.06) and t["feet_air_time"] == pytest.approx(0.3 - 0.1)
    # the trailing foot of a skip lands behind the leading one: the step counts against it
    assert terms(touchdown=(1.0, 0.0), air_time=(0.2, 0.0), foot_x=(0.10, 0.16))["step_length"] == pytest.approx(-0.06)
    # no touchdown, nothing paid, wherever the feet are
    assert terms(foot_x=(0.0, 0.3), air_time=(0.5, 0.5))["step_length"] == 0.0
    for name in ("feet_air_time", "step_length", "forward_velocity_capped"):  # opt-in: in no table of the paper
        assert all(name not in rewards.reward_scales(RewardConfig(name=r)) for r in ("r1", "r2", "r3-uncapped"))
    with_step = RewardConfig(name="r1", extra_scales={"step_length": 10.0})
    assert rewards.reward_scales(with_step)["step_length"] == 10.0


def test_capped_speed_term_pays_up_to_the_cap_and_no_more():
    assert terms(v=(0.2, 0.0, 0.0))["forward_velocity_capped"] == pytest.approx(0.2)  # below: v_x
    assert terms(v=(0.6, 0.0, 0.0))["forward_velocity_capped"] == pytest.approx(0.35)  # above: the cap
    assert terms(v=(-0.3, 0.0, 0.0))["forward_velocity_capped"] == pytest.approx(-0.3)  # backwards still costs
    capped_r1 = RewardConfig(name="r1", extra_scales={"forward_velocity": 0.0, "forward_velocity_capped": 1.0})
    scales = rewards.reward_scales(capped_r1)
    assert scales["forward_velocity"] == 0.0 and scales["forward_velocity_capped"] == 1.0
    # r1-capped is that table, term for term and in the same order (the sum is taken in it, so the
    # two are the same float sum: the store keys them as one arm, `rewards.REWARD_ALIASES`)
    assert list(rewards.reward_scales(RewardConfig(name="r1-capped")).items()) == list(scales.items())
    doubled = rewards.reward_scales(RewardConfig(name="r1-capped", r1_forward_velocity=2.0))
    assert doubled["forward_velocity_capped"] == 2.0 and doubled["forward_velocity"] == 0.0
    with pytest.raises(ConfigError, match="reward.forward_speed_cap must be"):
        Config(reward=RewardConfig(forward_speed_cap=0.0)).validate()


def test_a_run_of_r1_with_the_capped_term_resumes_as_r1_capped():
    """Runs configured as r1 with the capped speed term in extra_scales (before the name existed;
    the default's stored runs) are r1-capped's: a resume at today's default does not refuse them."""
    from bipedjax.checkpoint import config_differences

    old_spelling = Config(reward=RewardConfig(name="r1", extra_scales={"forward_velocity": 0.0,
                                                                      "forward_velocity_capped": 1.0}))
    # (r1 does not read r3_speed_capped or r3_feet_air_time: unaliased turns them off)
    assert rewards.unaliased(RewardConfig(name="r1-capped")) == \
        dataclasses.replace(old_spelling.reward, r3_speed_capped=False, r3_feet_air_time=0.0)
    assert config_differences(old_spelling, Config(reward=RewardConfig(name="r1-capped"))) == []
    assert config_differences(Config(reward=RewardConfig(name="r1")), Config(reward=RewardConfig(name="r1-capped")))
    assert config_differences(old_spelling, Config(reward=RewardConfig(name="r1-capped", forward_speed_cap=0.5)))


def test_r1_swing_is_r1_capped_with_the_swing_phase_term_its_runs_were_stored_as():
    """r1-swing's runs were trained as r1-capped with extra_scales {"feet_air_time": 5} (the
    feet-air-time experiments): the same terms in the same order, so the same float sum, and a
    run of either spelling resumes as the other."""
    from bipedjax.checkpoint import config_differences

    old_spelling = RewardConfig(name="r1-capped", extra_scales={"feet_air_time": 5.0})
    swing = rewards.reward_scales(RewardConfig(name="r1-swing"))
    assert list(swing.items()) == list(rewards.reward_scales(old_spelling).items())
    assert swing["feet_air_time"] == rewards.SWING_AIR_TIME_SCALE == 5.0 and swing["forward_velocity"] == 0.0
    assert rewards.unaliased(RewardConfig(name="r1-swing")) == rewards.unaliased(old_spelling)
    assert config_differences(Config(reward=old_spelling), Config(reward=RewardConfig(name="r1-swing"))) == []
    assert config_differences(Config(reward=RewardConfig(name="r1-capped")), Config(reward=RewardConfig(name="r1-swing")))
    # another scale on the term replaces r1-swing's
    assert rewards.reward_scales(RewardConfig(name="r1-swing", extra_scales={"feet_air_time": 2.0}))["feet_air_time"] == 2.0


def test_r3_pays_b1_on_the_capped_speed_and_the_swing_term_as_its_runs_were_stored():
    """r3's default since 2026-12-21 is the r3-swing experiment's arm, trained as r3 with
    extra_scales {"forward_velocity": 0, "forward_velocity_capped": b1, "feet_air_time": 10} before
    the two fields: the same terms in the same order, so the same float sum, and runs of either
    spelling resume as the other. Without the swing term it is the r3-capped experiments' arm
    (the swap alone); r3 as printed is r3-uncapped, and a config saved before the fields reads as it."""
    from bipedjax.checkpoint import config_differences
    from bipedjax.config_io import from_dict, to_dict

    swapped = {"forward_velocity": 0.0, "forward_velocity_capped": 2.0}
    old_spelling = RewardConfig(name="r3", r3_speed_capped=False, r3_feet_air_time=0.0,
                                extra_scales={**swapped, "feet_air_time": 10.0})
    default = rewards.reward_scales(RewardConfig(name="r3"))
    assert list(default.items()) == list(rewards.reward_scales(old_spelling).items())
    assert default["forward_velocity"] == 0.0 and default["forward_velocity_capped"] == RewardConfig().b1 == 2.0
    assert default["feet_air_time"] == RewardConfig().r3_feet_air_time == 10.0
    assert total(RewardConfig(name="r3")) == total(old_spelling)
    capped_spelling = RewardConfig(name="r3", r3_speed_capped=False, r3_feet_air_time=0.0, extra_scales=swapped)
    no_swing = RewardConfig(name="r3", r3_feet_air_time=0.0)
    assert list(rewards.reward_scales(no_swing).items()) == list(rewards.reward_scales(capped_spelling).items())
    assert total(no_swing) == total(capped_spelling)
    printed = rewards.reward_scales(RewardConfig(name="r3", r3_speed_capped=False, r3_feet_air_time=0.0))
    assert rewards.reward_scales(RewardConfig(name="r3-uncapped")) == printed == \
        rewards.reward_scales(RewardConfig(name="r3-uncapped", r3_speed_capped=False, r3_feet_air_time=3.0))
    assert printed["forward_velocity"] == 2.0 and "forward_velocity_capped" not in printed and "feet_air_time" not in printed
    new, old = Config(reward=RewardConfig(name="r3")), Config(reward=old_spelling)
    assert config_differences(old, new) == [] == config_differences(new, old)
    assert config_differences(Config(reward=capped_spelling), Config(reward=no_swing)) == []
    assert config_differences(Config(reward=no_swing), new)  # the swing term is part of the run
    assert config_differences(Config(reward=RewardConfig(name="r3-uncapped")), new)
    assert config_differences(Config(reward=RewardConfig(name="r3-uncapped")),
                              Config(reward=RewardConfig(name="r3", r3_speed_capped=False, r3_feet_air_time=0.0))) == []
    # a config saved before the fields existed meant r3 as printed
    saved = to_dict(Config(reward=RewardConfig(name="r3")))
    del saved["reward"]["r3_speed_capped"], saved["reward"]["r3_feet_air_time"]
    assert from_dict(saved).reward.r3_speed_capped is False and from_dict(saved).reward.r3_feet_air_time == 0.0
    # the paper's preset keeps its r3 as printed; the other rewards read neither field
    from bipedjax.presets import preset

    assert preset("paper").reward.r3_speed_capped is False and preset("paper").reward.r3_feet_air_time == 0.0
    for name in ("r1", "r2", "r1-swing", "r3-untuned"):
        assert rewards.reward_scales(RewardConfig(name=name)) == \
            rewards.reward_scales(RewardConfig(name=name, r3_speed_capped=False, r3_feet_air_time=0.0))
    with pytest.raises(ConfigError, match="reward.r3_speed_capped must be true or false"):
        Config(reward=RewardConfig(r3_speed_capped=1)).validate()
    with pytest.raises(ConfigError, match="reward.r3_feet_air_time must be a finite number"):
        Config(reward=RewardConfig(r3_feet_air_time=float("nan"))).validate()

