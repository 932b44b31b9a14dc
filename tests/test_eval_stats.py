"""Torque math and episode statistics on synthetic rollouts; the training log the figures read."""

import numpy as np
import pytest

from bipedjax.evaluation import stats as eval_stats
from bipedjax.runs import log as runlog
from bipedjax.evaluation.rollout import Rollout

DT = 0.025
LEG = 0.2


def _rollout(steps=40, episodes=2, tau=2.0, omega=1.0, speed=0.1):
    """Constant torque tau on every joint at constant joint speed omega, torso moving at speed."""
    nq, nv = 13, 12
    qpos = np.zeros((episodes, steps + 1, nq))
    qpos[..., 3] = 1.0  # identity quaternion
    qpos[..., 0] = speed * np.arange(steps + 1) * DT
    qpos[..., 2] = 0.2
    terminated = np.zeros((episodes, steps), bool)
    terminated[1, 9] = True  # episode 1 falls at step 10
    return Rollout(
        qpos=qpos, qvel=np.zeros((episodes, steps + 1, nv)), torque=np.full((episodes, steps, 6), tau),
        joint_vel=np.full((episodes, steps + 1, 6), omega), reward=np.ones((episodes, steps)),
        terminated=terminated, truncated=np.zeros((episodes, steps), bool) | (np.arange(steps) == steps - 1),
        nonfinite=np.zeros((episodes, steps), bool), foot_pos=np.zeros((episodes, steps, 2, 3)),
        sole_height=np.zeros((episodes, steps, 2)), mass=np.full(episodes, 0.5), leg_length=np.full(episodes, LEG),
        params=[{}] * episodes, dt=DT, episode_steps=steps)


def test_torque_math():
    r = _rollout(tau=2.0, omega=-1.5)
    assert r.length.tolist() == [40, 10]
    rep = eval_stats.torque_report(r, min_cot_distance=0.0)
    for j in eval_stats.joint_names():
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
    assert rep["cost_of_transport"] == pytest.approx(work_per_second / (0.5 * eval_stats.GRAVITY * 0.1))


def test_mid_step_velocity_is_trapezoid():
    w = np.array([[0.0] * 6, [2.0] * 6, [4.0] * 6])
    tau = np.ones((2, 6))
    assert eval_stats.mechanical_work(tau, w, 0.5)[:, 0].tolist() == [3 * 1.0 * 0.5, 3 * 3.0 * 0.5]


def test_episode_stats_and_summary():
    r = _rollout()
    s = eval_stats.episode_stats(r)
    assert s["reward"].tolist() == [40.0, 10.0]
    assert s["fell"].tolist() == [False, True]
    assert s["forward_distance"] == pytest.approx([0.1 * 40 * DT, 0.1 * 10 * DT])
    assert s["forward_speed"] == pytest.approx([0.1, 0.1])
    assert eval_stats.summary([1.0, 2.0, 6.0]) == {"mean": 3.0, "median": 2.0, "std": pytest.approx(np.std([1, 2, 6])),
                                                  "min": 1.0, "max": 6.0}


def test_running_average_and_log(tmp_path):
    assert eval_stats.running_average(np.array([1.0, 3.0, 5.0]), 2).tolist() == [1.0, 2.0, 4.0]
    log = tmp_path / "metrics.jsonl"
    log.write_text('{"kind": "episode", "episode": 1, "reward": 2.0, "q0": 1.0, "average_reward": 2.0}\n'
                   '{"kind": "log", "episode_reward": 9.0}\nnot json\n'
                   '{"kind": "episode", "episode": 2, "reward": 4.0, "q0": 1.5, "average_reward": 3.0}\n')
    rec = runlog.read_training_log(log)  # the reader of the log the figures plot
    assert rec["episode_reward"].tolist() == [2.0, 4.0]
    assert rec["q0"].tolist() == [1.0, 1.5]
    assert rec["average_reward"].tolist() == [2.0, 3.0]


def test_fall_causes_name_the_broken_condition():
    from bipedjax.config import EnvConfig
    env_cfg = EnvConfig()
    r = _rollout(episodes=4)
    r.terminated[2, 19] = r.terminated[3, 4] = True
    yaw = env_cfg.max_tilt + 0.1  # episode 1 ends turned past the yaw limit
    r.qpos[1, 10, 3:7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    r.qpos[2, 20, 2] = env_cfg.fall_height / 2  # episode 2 ends with the torso down
    causes = eval_stats.fall_causes(r, env_cfg)  # episode 3 ends upright: no condition holds
    assert causes == [[], ["yaw"], ["height"], ["unknown"]]
    counts = eval_stats.fall_cause_counts(causes)
    assert counts == {"height": 1, "lateral": 0, "roll": 0, "pitch": 0, "yaw": 1, "blow_up": 0, "unknown": 1}
