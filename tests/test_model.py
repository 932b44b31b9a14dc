"""The MJCF model: structure as the MathWorks robot, and stable under random torques (MuJoCo C)."""


import mujoco
import numpy as np
import pytest

from bipedjax import BipedEnv
from bipedjax.config import Config, EnvConfig
from bipedjax.envs.robot import JOINT_NAMES, load_model


@pytest.fixture(scope="module")
def model():
    return load_model(Config().env)


def test_structure(model):
    assert (model.nq, model.nv, model.nu) == (13, 12, 6)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(model.nu)]
    assert tuple(names) == JOINT_NAMES
    np.testing.assert_allclose(model.actuator_gear[:, 0], 3.0)  # +-1 -> +-3 N m
    np.testing.assert_allclose(model.actuator_ctrlrange, [[-1, 1]] * 6)
    # Masses of the example: torso 5x8x8 cm at 500 kg/m^3, feet 5x4x1 cm at 1000 kg/m^3.
    torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
    foot = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "right_foot")
    assert model.body_mass[torso] == pytest.approx(0.05 * 0.08 * 0.08 * 500)
    assert model.body_mass[foot] == pytest.approx(0.05 * 0.04 * 0.01 * 1000)
    assert model.body_subtreemass[torso] == pytest.approx(0.2707, abs=1e-3)
    # Only the two foot-floor pairs make contacts.
    assert model.npair == 2
    assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)
    assert model.opt.timestep == pytest.approx(0.005)


def test_initial_pose_stands_on_the_floor(model):
    import jax

    env = BipedEnv(Config(env=EnvConfig(init_joint_noise=0.0)))  # the fixed pose itself

    state = env.reset(jax.random.PRNGKey(0))
    data = mujoco.MjData(model)
    data.qpos[:] = np.asarray(state.pipeline_state.qpos)
    mujoco.mj_forward(model, data)
    hip = data.xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "right_thigh")]
    assert hip[2] == pytest.approx(Config().env.init_hip_height, abs=1e-5)
    # The soles start exactly at the floor; after a short settle all eight box corners touch it.
    mujoco.mj_step(model, data, nstep=20)
    assert data.ncon == 8
    assert np.abs(data.contact.dist).max() < 5e-3


def test_random_torque_episodes_stay_finite_and_bounded(model):
    """64 full-length (800-step) random-action episodes: no NaN, velocities within the bound."""
    env = BipedEnv()
    cfg = env.config.env
    import jax

    qpos0 = np.asarray(env.reset(jax.random.PRNGKey(0)).pipeline_state.qpos)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    max_speed = 0.0
    for _ in range(64):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = qpos0
        for _ in range(cfg.episode_steps):
            data.ctrl[:] = rng.uniform(-1, 1, model.nu)
            mujoco.mj_step(model, data, nstep=cfg.substeps)
            assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
            max_speed = max(max_speed, np.abs(data.qvel).max())
    assert max_speed < cfg.max_qvel
