"""MJX against MuJoCo's C engine on the same model, state and actions."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from bipedjax import BipedEnv
from bipedjax.config import Config, EnvConfig, RandomizeConfig

STEPS = 40  # 1 s of control at Ts = 25 ms, 200 physics steps
POSITION_TOL = 1e-3  # m, torso position
JOINT_TOL = 1e-3  # rad


def balance_actions(qpos, qvel, q_target, rng, noise):
    """A PD hold of the initial pose plus noise, so the robot stands, sways and shifts its feet."""
    pd = np.clip(2.0 * (q_target - qpos[7:]) - 0.1 * qvel[6:], -1, 1)  # model order: hip, knee, ankle
    action = pd[[2, 1, 0, 5, 4, 3]]  # -> action order: ankle, knee, hip per leg
    return np.clip(action + noise * rng.normal(size=6), -1, 1).astype(np.float32)


@pytest.fixture(scope="module")
def nominal_env():
    # The nominal standing pose (no initial joint noise): both feet flat, a well-posed start to compare.
    env = BipedEnv(Config(env=EnvConfig(init_joint_noise=0.0), randomize=RandomizeConfig(stds={})), auto_reset=False)
    # The reset compiled too: an eager reset's state mixes committed and uncommitted arrays, and
    # the step would compile again for its own output.
    return env, jax.jit(env.reset), jax.jit(env.step)


@pytest.mark.parametrize("noise", [0.0, 0.2])
def test_mjx_follows_mujoco_c(nominal_env, noise):
    env, reset, step = nominal_env
    state = reset(jax.random.PRNGKey(0))
    model = env.task.mj_model
    data = mujoco.MjData(model)
    data.qpos[:] = np.asarray(state.pipeline_state.qpos)
    q_target = data.qpos[7:].copy()
    rng = np.random.default_rng(0)
    contacts = 0
    for k in range(STEPS):
        action = balance_actions(data.qpos, data.qvel, q_target, rng, noise)
        state = step(state, jnp.asarray(action))
        data.ctrl[:] = action
        mujoco.mj_step(model, data, nstep=env.config.env.substeps)
        contacts = max(contacts, data.ncon)
        qpos = np.asarray(state.pipeline_state.qpos)
        np.testing.assert_allclose(qpos[:3], data.qpos[:3], atol=POSITION_TOL, err_msg=f"torso position, step {k}")
        np.testing.assert_allclose(qpos[7:], data.qpos[7:], atol=JOINT_TOL, err_msg=f"joint angles, step {k}")
    assert contacts == 8  # the comparison covered both feet in contact, not free fall
