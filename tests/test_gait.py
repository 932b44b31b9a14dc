"""The gait classifier on synthetic contact sequences (one per class), and its thresholds."""

import math

import numpy as np
import pytest

from bipedjax.evaluation import gait
from bipedjax.config import ConfigError
from bipedjax.evaluation.gait import GaitConfig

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
    return gait.gait_features(contact, foot_x, torso, np.zeros(steps), DT, LEG, fell, CFG)


def _classify(**kw):
    return gait.classify_gait(_gait(**kw), CFG)[0]


def test_alternating_walk_is_res4():
    f = _gait()
    assert f["touchdowns_right"] >= 19 and f["touchdowns_left"] >= 19
    assert f["alternation"] == pytest.approx(1.0)
    assert abs(f["lead_left"]) < 0.05
    assert gait.classify_gait(f, CFG)[0] == "res4"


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
    f = gait.gait_features(contact, foot_x, torso, np.zeros(steps), DT, LEG, False, cfg)
    assert f["step_share_left"] == pytest.approx(1 / 3, abs=0.02)
    assert f["alternation"] == pytest.approx(2 / 3, abs=0.02)
    # share 2/3 < 0.75 and alternation ~2/3 >= 0.5: still counted as walking ...
    assert gait.classify_gait(f, cfg)[0] == "res4"
    # ... but a stricter share threshold calls it hopping on the right
    strict = GaitConfig(hop_step_share=0.6, max_flight_fraction=1.0)
    assert gait.classify_gait(f, strict)[0] == "res2"


def test_fast_walk_and_running_are_res3():
    assert _classify(speed=0.6) == "res3"  # Froude 0.18
    # both feet in the air 40% of the time at walking speed: bounding
    assert _classify(period=20, stance=6, offset=10) == "res3"


def test_other_cases():
    assert _classify(fell=True) == gait.OTHER
    assert _classify(speed=0.0, swing=0.0) == gait.OTHER
    assert _classify(lateral=0.5) == gait.OTHER
    # standing: both feet down all the time, no touchdowns at all
    f = _gait(stance=20)
    assert f["touchdowns_right"] == 0 and f["touchdowns_left"] == 0
    label, reason = gait.classify_gait(f, CFG)
    assert label == gait.OTHER and "few steps" in reason


def test_touchdowns_ignore_initial_contact_and_chatter():
    c = np.array([1, 1, 0, 1, 1, 0, 0, 0, 1, 1, 0, 0, 1], bool)
    # step 0 is the start; the 1-step flight at 2 is chatter; flights of 3 and 2 steps count
    assert gait.touchdowns(c, 2).tolist() == [8, 12]
    assert gait.touchdowns(c, 1).tolist() == [3, 8, 12]
    assert math.isnan(gait.alternation_index(np.array([4]), np.array([], int)))
    assert gait.alternation_index(np.array([0, 20]), np.array([10, 30])) == 1.0
    assert gait.alternation_index(np.array([0, 10, 20]), np.array([], int)) == 0.0


def test_gait_config_is_validated():
    with pytest.raises(ConfigError, match="gait.hop_step_share"):
        GaitConfig(hop_step_share=1.5).validate()
    with pytest.raises(ConfigError, match="gait.min_swing_steps"):
        GaitConfig(min_swing_steps=0).validate()


def test_cadence_step_length_and_foot_clearance_of_a_known_walk():
    # each foot: stance 12, swing 8 of every 20 steps (0.5 s); in each swing the sole rises to 2 cm
    steps, period, stance = 400, 20, 12
    t = np.arange(steps)
    phases = np.stack([t % period, (t - 10) % period], -1)
    contact = phases < stance
    lift = 0.02 * np.sin(np.pi * np.clip(phases - stance + 1, 0, period - stance) / (period - stance + 1))
    sole = np.where(contact, 0.0, lift)
    torso = np.stack([0.1 * np.arange(steps + 1) * DT, np.zeros(steps + 1)], -1)
    f = gait.gait_features(contact, np.zeros((steps, 2)), torso, np.zeros(steps), DT, LEG, False, CFG,
                           sole_height=sole)
    touchdowns = f["touchdowns_right"] + f["touchdowns_left"]
    assert f["cadence"] == pytest.approx(touchdowns / (steps * DT))
    assert f["cadence"] == pytest.approx(4.0, abs=0.15)  # two feet, one step each per 0.5 s
    assert f["step_length"] == pytest.approx(0.1 * steps * DT / touchdowns)
    assert f["foot_clearance"] == pytest.approx(sole.max(), rel=1e-6)
    # a swing's clearance is its own highest lift: one 5 cm swing among 2 cm ones
    assert not contact[52:55, 0].any()  # the right foot swings from step 52 (phase 12) to 59
    sole[52:55, 0] = 0.05
    lifts = gait.swing_clearances(contact[:, 0], sole[:, 0], gait.touchdowns(contact[:, 0], CFG.min_swing_steps))
    assert lifts.max() == pytest.approx(0.05) and np.sum(lifts > 0.03) == 1
    assert math.isnan(gait.gait_features(contact, np.zeros((steps, 2)), torso, np.zeros(steps), DT, LEG,
                                         False, CFG)["foot_clearance"])  # no sole heights given
