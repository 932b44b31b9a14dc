"""The task module: MathWorks' randomized reset (stance by inverse kinematics, initial speed)."""

import jax
import mujoco
import numpy as np
import pytest

from bipedjax.config import Config, EnvConfig, RandomizeConfig, RewardConfig
from bipedjax.envs.robot import leg_geometry
from bipedjax.envs.task import Task, leg_angles

N = 256


def _task(**env):
    env.setdefault("init_joint_noise", 0.0)  # the stance itself, without the default joint noise
    return Task(Config(env=EnvConfig(**env)).validate())


def _draws(task, n=N, seed=0):
    return jax.jit(jax.vmap(task.draw_episode))(jax.random.split(jax.random.PRNGKey(seed), n))


def test_leg_angles_invert_the_leg():
    g = leg_geometry(_task().nominal)
    a = _task().hip_angle
    height = (g.thigh + g.shank) * np.cos(a)
    np.testing.assert_allclose(leg_angles(0.0, height, g.thigh, g.shank), [a, -2 * a, a], atol=1e-6)
    for ahead, thigh, shank in ((0.04, 0.1, 0.1), (-0.03, 0.11, 0.09)):
        hip, knee, ankle = np.asarray(leg_angles(ahead, 0.17, thigh, shank), np.float64)
        x = thigh * np.sin(hip) + shank * np.sin(hip + knee)  # forward kinematics, positive = forward
        z = -(thigh * np.cos(hip) + shank * np.cos(hip + knee))
        assert (x, z) == pytest.approx((ahead, -0.17), abs=1e-6)
        assert hip + knee + ankle == pytest.approx(0.0, abs=1e-6)  # the foot stays level


def test_mathworks_reset_stances_stand_flat_with_mirrored_feet():
    task = _task(reset_randomize=1.0)
    ep = _draws(task)
    model = task.mj_model
    data = mujoco.MjData(model)
    feet = task.nominal.foot_geoms
    ankles = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{s}_foot") for s in ("right", "left")]
    hips = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{s}_thigh") for s in ("right", "left")]
    leads = []
    for i in range(N):
        data.qpos[:] = np.asarray(ep.qpos[i])
        mujoco.mj_kinematics(model, data)
        for g in feet:  # both soles on the floor, level
            assert data.geom_xpos[g, 2] - model.geom_size[g, 2] == pytest.approx(0.0, abs=1e-5)
            assert data.geom_xmat[g, 8] == pytest.approx(1.0, abs=1e-6)
        lead = data.xpos[ankles][:, 0] - data.xpos[hips][:, 0]  # (right, left) ankle ahead of its hip
        assert lead[0] == pytest.approx(-lead[1], abs=1e-5)
        leads.append(lead[1])
    leads = np.asarray(leads)
    assert np.abs(leads).max() <= 0.05 + 1e-5 and np.abs(leads).max() > 0.045 and np.std(leads) > 0.02
    v = np.asarray(ep.qvel)
    moving = np.any(v != 0, axis=1)
    assert 0.35 < moving.mean() < 0.65  # MathWorks' probability 0.5 of a moving start
    assert np.abs(v[:, 0]).max() <= 0.05 and np.abs(v[:, 1]).max() <= 0.025 and np.all(v[:, 2:] == 0)
    np.testing.assert_allclose(ep.obs[:, 2:4], v[:, :2], atol=1e-7)  # the first observation sees the speed
    np.testing.assert_allclose(ep.z0, np.asarray(_draws(_task()).z0), rtol=1e-6)  # hips at the nominal height


def test_half_the_episodes_start_from_the_nominal_pose_at_rest():
    nominal = _draws(_task())
    ep = _draws(_task(reset_randomize=0.5))
    at_nominal = np.all(np.abs(np.asarray(ep.qpos[:, 7:13]) - np.asarray(nominal.qpos[:, 7:13])) < 1e-5, axis=1)
    assert 0.4 < at_nominal.mean() < 0.6
    assert np.all(np.asarray(ep.qvel)[at_nominal] == 0)
    moving = np.any(np.asarray(ep.qvel) != 0, axis=1)
    assert 0.15 < moving.mean() < 0.35  # half of the randomized half


def test_randomized_stance_follows_the_sampled_leg_lengths():
    cfg = Config(env=EnvConfig(reset_randomize=1.0, init_joint_noise=0.0),
                 randomize=RandomizeConfig(stds={"leg_length": 0.1, "foot_size": 0.1, "torso_size": 0.1})).validate()
    task = Task(cfg)
    ep = _draws(task, n=32)
    for i in range(32):
        params = jax.tree.map(lambda x: x[i], ep.params)
        m = mujoco.MjModel.from_xml_path(cfg.env.model_path)
        task.write_physics(m, params)
        d = mujoco.MjData(m)
        d.qpos[:] = np.asarray(ep.qpos[i])
        mujoco.mj_kinematics(m, d)
        for g in task.nominal.foot_geoms:
            assert d.geom_xpos[g, 2] - m.geom_size[g, 2] == pytest.approx(0.0, abs=1e-5)


def _mirror_state(qpos, qvel):
    """The physics state of the left-right mirror image (y -> -y)."""
    qpos, qvel = np.array(qpos), np.array(qvel)
    qpos[1] *= -1
    qpos[[4, 6]] *= -1  # quaternion (w, x, y, z) -> (w, -x, y, -z)
    qpos[7:13] = np.concatenate([qpos[10:13], qpos[7:10]])
    qvel[1] *= -1
    qvel[[3, 5]] *= -1  # angular velocity about x and z
    qvel[6:12] = np.concatenate([qvel[9:12], qvel[6:9]])
    return qpos, qvel


@pytest.mark.parametrize("reward", ["r1", "r2", "r3-tuned", "default"])
def test_mirror_maps_match_the_mirrored_physics(reward):
    """The mirrored transition (obs, action, and for r2 the reward's odd part) is what the
    mirrored physics does."""
    from bipedjax.config import RewardConfig
    from bipedjax.envs.gym import BipedGymEnv
    from bipedjax.training.program import mirror_odd_scales, mirror_transition
    from bipedjax.agents.replay import Transition
    from bipedjax.envs.task import mirror_action, mirror_obs

    config = Config(env=EnvConfig(reset_randomize=1.0), reward=RewardConfig(name=reward)).validate()
    odd_scales = mirror_odd_scales(config)
    assert bool(odd_scales) == (reward == "r2")
    a, b = BipedGymEnv(config), BipedGymEnv(config)
    rng = np.random.default_rng(0)
    key = jax.random.PRNGKey(5)
    a.reset(options={"key": key})
    b.reset(options={"key": key})
    for _ in range(6):  # move away from the symmetric-looking start, feet in contact
        a.step(rng.uniform(-0.5, 0.5, 6).astype(np.float32))
    # the feet's contact state too (right, left swapped): r3's swing-phase term reads it
    feet_b = tuple(np.asarray(x)[::-1] for x in a._feet)
    obs_b = b.set_state(*_mirror_state(a.data.qpos, a.data.qvel), prev_action=mirror_action(a._prev_action), z0=a._z0,
                        feet=feet_b)
    np.testing.assert_allclose(obs_b, mirror_obs(a._obs), atol=1e-6)
    obs_prev = a._obs
    for _ in range(20):
        action = rng.uniform(-1, 1, 6).astype(np.float32)
        obs_a, reward_a, _, _, info_a = a.step(action)
        obs_b, reward_b, *_ = b.step(np.asarray(mirror_action(action)))
        np.testing.assert_allclose(obs_b, mirror_obs(obs_a), atol=1e-4)
        odd = sum(scale * info_a[f"reward/{t}"] for t, scale in odd_scales.items()) if odd_scales else None
        mirrored = mirror_transition(Transition(obs=obs_prev, action=action, reward=np.float32(reward_a),
                                                next_obs=obs_a, done=np.float32(0), reward_odd=odd))
        assert float(mirrored.reward) == pytest.approx(reward_b, abs=1e-5)
        np.testing.assert_allclose(mirrored.next_obs, obs_b, atol=1e-4)
        obs_prev = obs_a
    assert np.abs(obs_a[0]) > 1e-4  # the trajectory did leave the symmetry plane
    a.close()
    b.close()


def test_touchdowns_are_seen_and_paid_their_air_time():
    from bipedjax.envs import rewards
    from bipedjax.envs.gym import BipedGymEnv

    config = Config(env=EnvConfig(episode_seconds=3.0)).validate()
    env = BipedGymEnv(config)
    env.reset(options={"key": jax.random.PRNGKey(0)})
    rng = np.random.default_rng(1)
    touchdowns = 0
    for _ in range(config.env.episode_steps):
        before = env._feet
        _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 6).astype(np.float32))
        sole = env.task.sole_heights(env.data.geom_xpos, env.data.geom_xmat, env.model.geom_size)
        air = np.asarray(before.air_time) + config.env.control_dt
        landed = (sole < rewards.TOUCHDOWN_HEIGHT) & (np.asarray(before.contact) == 0) & (air >= rewards.MIN_AIR_TIME)
        assert info["reward/feet_air_time"] == pytest.approx(float(np.sum(landed * (air - 0.1))), abs=1e-6)
        touchdowns += int(landed.sum())
        if terminated or truncated:
            break
    env.close()
    assert touchdowns >= 3  # random torques make the feet leave and touch the ground


def test_initial_joint_noise_perturbs_the_stance_within_its_bound():
    a = _task().hip_angle
    stance = np.tile([a, -2 * a, a], 2)
    exact = np.asarray(_draws(_task()).qpos)[:, 7:13]
    np.testing.assert_allclose(exact, np.tile(stance, (N, 1)), atol=1e-6)
    noisy = np.asarray(_draws(_task(init_joint_noise=0.15)).qpos)[:, 7:13] - stance
    assert np.abs(noisy).max() <= 0.15 + 1e-6 and np.abs(noisy).max() > 0.14  # uniform over the whole range
    assert np.abs(noisy.mean(axis=0)).max() < 0.02 and noisy.std(axis=0).min() > 0.07  # centred, U(+-0.15) per episode


def test_the_capped_speed_term_reads_the_configured_cap():
    from bipedjax.envs.gym import BipedGymEnv

    cap = 0.02
    env = BipedGymEnv(Config(env=EnvConfig(episode_seconds=1.0), reward=RewardConfig(forward_speed_cap=cap)).validate())
    env.reset(options={"key": jax.random.PRNGKey(0)})
    rng = np.random.default_rng(2)
    above = 0
    for _ in range(env.config.env.episode_steps):
        _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 6).astype(np.float32))
        speed = info["reward/forward_velocity"]
        assert info["reward/forward_velocity_capped"] == pytest.approx(min(speed, cap), abs=1e-6)
        above += speed > cap
        if terminated or truncated:
            break
    env.close()
    assert above > 0  # random torques move the torso forward faster than the cap at some step
