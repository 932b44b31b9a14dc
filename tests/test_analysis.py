"""The gait classifier on synthetic contact sequences (one per class), torque math, statistics."""

import math

import numpy as np
import pytest

from bipedjax import analysis
from bipedjax.config import ConfigError, GaitConfig

DT = 0.025
LEG = 0.2
CFG = GaitConfig()


def _gait(steps=400, period=20, speed=0.1, stance=12, offset=10, lead=0.0, swing=0.03,
          right=True, left=True, lateral=0.0, fell=False):
    """Synthetic episode: each foot in stance `stance` of every `period` steps, the left foot's
    cycle shifted by `offset`; feet swing +-`swing` m about the torso, the left `lead` m ahead."""
    t = np.arange(steps)
    phase_r = t % period
    phase_l = (t - offset) % period
    contact = np.stack([(phase_r < stance) & right, (phase_l < stance) & left], -1)
    x = speed * t * DT
    wave = swing * np.sin(2 * np.pi * t / period)
    foot_x = np.stack([x + wave, x - wave + lead], -1)
    torso = np.stack([speed * np.arange(steps + 1) * DT, np.linspace(0, lateral, steps + 1)], -1)
    return analysis.gait_features(contact, foot_x, torso, np.zeros(steps), DT, LEG, fell, CFG)


def _classify(**kw):
    return analysis.classify_gait(_gait(**kw), CFG)[0]


def test_alternating_walk_is_res4():
    f = _gait()
    assert f["touchdowns_right"] >= 19 and f["touchdowns_left"] >= 19
    assert f["alternation"] == pytest.approx(1.0)
    assert abs(f["lead_left"]) < 0.05
    assert analysis.classify_gait(f, CFG)[0] == "res4"


def test_hopping_on_the_left_is_res1_and_right_is_res2():
    # one foot hops (short stance, short flight), the other stays in the air
    assert _classify(period=8, stance=4, right=False, lead=0.0) == "res1"
    assert _classify(period=8, stance=4, left=False, lead=0.0) == "res2"


def test_left_leg_well_ahead_is_res1_even_when_both_step():
    assert _classify(lead=0.08) == "res1"  # 0.4 leg lengths ahead
    assert _classify(lead=-0.08) == "res2"


def test_same_foot_twice_in_a_row_is_one_legged():
    # right foot steps twice per left step: touchdowns R R L R R L ... -> alternation 2/3 ...
    steps = 600
    contact = np.zeros((steps, 2), bool)
    for k, start in enumerate(range(0, steps, 10)):
        foot = 1 if k % 3 == 2 else 0
        contact[start:start + 5, foot] = True
    foot_x = np.zeros((steps, 2))
    torso = np.stack([0.1 * np.arange(steps + 1) * DT, np.zeros(steps + 1)], -1)
    cfg = GaitConfig(max_flight_fraction=1.0)  # the synthetic feet leave flight phases: ignore them
    f = analysis.gait_features(contact, foot_x, torso, np.zeros(steps), DT, LEG, False, cfg)
    assert f["step_share_left"] == pytest.approx(1 / 3, abs=0.02)
    assert f["alternation"] == pytest.approx(2 / 3, abs=0.02)
    # share 2/3 < 0.75 and alternation ~2/3 >= 0.5: still counted as walking ...
    assert analysis.classify_gait(f, cfg)[0] == "res4"
    # ... but a stricter share threshold calls it hopping on the right
    strict = GaitConfig(hop_step_share=0.6, max_flight_fraction=1.0)
    assert analysis.classify_gait(f, strict)[0] == "res2"


def test_fast_walk_and_running_are_res3():
    assert _classify(speed=0.6) == "res3"  # Froude 0.18
    # both feet in the air 40% of the time at walking speed: bounding
    assert _classify(period=20, stance=6, offset=10) == "res3"


def test_other_cases():
    assert _classify(fell=True) == analysis.OTHER
    assert _classify(speed=0.0, swing=0.0) == analysis.OTHER
    assert _classify(lateral=0.5) == analysis.OTHER
    # standing: both feet down all the time, no touchdowns at all
    f = _gait(stance=20)
    assert f["touchdowns_right"] == 0 and f["touchdowns_left"] == 0
    label, reason = analysis.classify_gait(f, CFG)
    assert label == analysis.OTHER and "few steps" in reason


def test_touchdowns_ignore_initial_contact_and_chatter():
    c = np.array([1, 1, 0, 1, 1, 0, 0, 0, 1, 1, 0, 0, 1], bool)
    # step 0 is the start; the 1-step flight at 2 is chatter; flights of 3 and 2 steps count
    assert analysis.touchdowns(c, 2).tolist() == [8, 12]
    assert analysis.touchdowns(c, 1).tolist() == [3, 8, 12]
    assert math.isnan(analysis.alternation_index(np.array([4]), np.array([], int)))
    assert analysis.alternation_index(np.array([0, 20]), np.array([10, 30])) == 1.0
    assert analysis.alternation_index(np.array([0, 10, 20]), np.array([], int)) == 0.0


def test_gait_config_is_validated():
    with pytest.raises(ConfigError, match="gait.hop_step_share"):
        GaitConfig(hop_step_share=1.5).validate()
    with pytest.raises(ConfigError, match="gait.min_swing_steps"):
        GaitConfig(min_swing_steps=0).validate()


def _rollout(steps=40, episodes=2, tau=2.0, omega=1.0, speed=0.1):
    """Constant torque tau on every joint at constant joint speed omega, torso moving at speed."""
    nq, nv = 13, 12
    qpos = np.zeros((episodes, steps + 1, nq))
    qpos[..., 3] = 1.0  # identity quaternion
    qpos[..., 0] = speed * np.arange(steps + 1) * DT
    qpos[..., 2] = 0.2
    terminated = np.zeros((episodes, steps), bool)
    terminated[1, 9] = True  # episode 1 falls at step 10
    return analysis.Rollout(
        qpos=qpos, qvel=np.zeros((episodes, steps + 1, nv)), torque=np.full((episodes, steps, 6), tau),
        joint_vel=np.full((episodes, steps + 1, 6), omega), reward=np.ones((episodes, steps)),
        terminated=terminated, truncated=np.zeros((episodes, steps), bool) | (np.arange(steps) == steps - 1),
        nonfinite=np.zeros((episodes, steps), bool), foot_pos=np.zeros((episodes, steps, 2, 3)),
        sole_height=np.zeros((episodes, steps, 2)), mass=np.full(episodes, 0.5), leg_length=np.full(episodes, LEG),
        params=[{}] * episodes, dt=DT, episode_steps=steps)


def test_torque_math():
    r = _rollout(tau=2.0, omega=-1.5)
    assert r.length.tolist() == [40, 10]
    rep = analysis.torque_report(r, min_cot_distance=0.0)
    for j in analysis.joint_names():
        assert rep["joints"][j]["rms"] == pytest.approx(2.0)
        assert rep["joints"][j]["peak"] == pytest.approx(2.0)
    right = rep["legs"]["right"]
    # per episode: 3 joints * tau^2 * steps * dt; mean over the 40- and 10-step episodes
    assert right["torque_energy"] == pytest.approx(3 * 4.0 * (40 + 10) / 2 * DT)
    assert right["mechanical_work"] == pytest.approx(3 * 2.0 * 1.5 * (40 + 10) / 2 * DT)
    assert right["mechanical_power_mean"] == pytest.approx(3 * 2.0 * 1.5)
    assert right["torque_energy_per_second"] == pytest.approx(3 * 4.0)
    # CoT = (W_r + W_l) / (m g d) per episode, d = speed * seconds: the same for both episodes
    work_per_second = 6 * 2.0 * 1.5
    assert rep["cost_of_transport"] == pytest.approx(work_per_second / (0.5 * analysis.GRAVITY * 0.1))


def test_mid_step_velocity_is_trapezoid():
    w = np.array([[0.0] * 6, [2.0] * 6, [4.0] * 6])
    tau = np.ones((2, 6))
    assert analysis.mechanical_work(tau, w, 0.5)[:, 0].tolist() == [3 * 1.0 * 0.5, 3 * 3.0 * 0.5]


def test_episode_stats_and_summary():
    r = _rollout()
    s = analysis.episode_stats(r)
    assert s["reward"].tolist() == [40.0, 10.0]
    assert s["fell"].tolist() == [False, True]
    assert s["forward_distance"] == pytest.approx([0.1 * 40 * DT, 0.1 * 10 * DT])
    assert s["forward_speed"] == pytest.approx([0.1, 0.1])
    assert analysis.summary([1.0, 2.0, 6.0]) == {"mean": 3.0, "median": 2.0, "std": pytest.approx(np.std([1, 2, 6])),
                                                  "min": 1.0, "max": 6.0}


def test_sole_height_of_a_tilted_box():
    half = np.array([0.025, 0.02, 0.005])
    identity = np.eye(3).reshape(9)
    assert analysis.sole_heights(np.array([0, 0, 0.005]), identity, half) == pytest.approx(0.0)
    a = 0.1  # pitched about y: the toe dips by 0.025 sin(a), the sole by 0.005 cos(a)
    rot = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]]).reshape(9)
    expected = 0.01 - 0.025 * math.sin(a) - 0.005 * math.cos(a)
    assert analysis.sole_heights(np.array([0, 0, 0.01]), rot, half) == pytest.approx(expected)


def test_running_average_and_log(tmp_path):
    assert analysis.running_average(np.array([1.0, 3.0, 5.0]), 2).tolist() == [1.0, 2.0, 4.0]
    log = tmp_path / "metrics.jsonl"
    log.write_text('{"kind": "episode", "episode": 1, "reward": 2.0, "q0": 1.0, "average_reward": 2.0}\n'
                   '{"kind": "log", "episode_reward": 9.0}\nnot json\n'
                   '{"kind": "episode", "episode": 2, "reward": 4.0, "q0": 1.5, "average_reward": 3.0}\n')
    rec = analysis.read_training_log(log)
    assert rec["episode_reward"].tolist() == [2.0, 4.0]
    assert rec["q0"].tolist() == [1.0, 1.5]
    assert rec["average_reward"].tolist() == [2.0, 3.0]
