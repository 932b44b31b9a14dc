"""The Gymnasium C-engine env: Gymnasium's checker, and the same task as the MJX env.

Tolerances (float32 MJX against float64 MuJoCo C, from the same state and action): one step
gives observations equal to ~1e-6 and rewards to ~1e-6 on most steps; at a step where a foot's
contact starts or ends the two constraint solves differ by up to ~0.1 rad/s in an angular rate
(the float32 / float64 contact activation and the 3-iteration Newton solve). So every step must
agree to OBS_TOL_ANY / REWARD_TOL, and at least 80% of steps to OBS_TOL_MOST.
"""

import gymnasium
import jax
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from bipedjax.envs import robot, task
from bipedjax.envs.gym import ENV_ID, BipedGymEnv
from bipedjax.envs.randomize import model_fields

OBS_TOL_MOST = 1e-4
OBS_TOL_ANY = 0.3
REWARD_TOL = 0.02
N = 4


@pytest.fixture(scope="module")
def c_env(short_env):
    env = BipedGymEnv(short_env.env.config)
    yield env
    env.close()


def test_registered_and_passes_the_gymnasium_checker(short_env):
    env = gymnasium.make(ENV_ID, config=short_env.env.config)
    assert env.spec.id == "bipedjax/Biped-v0"
    assert env.observation_space.shape == (task.OBS_SIZE,) and env.action_space.shape == (robot.ACTION_SIZE,)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_same_key_same_physics_and_first_observation(short_env, c_env):
    keys = jax.random.split(jax.random.PRNGKey(7), N)
    mjx_state = short_env.reset(keys)
    nominal = short_env.env.task.nominal
    for i in range(N):
        obs, info = c_env.reset(options={"key": keys[i]})
        np.testing.assert_allclose(obs, np.asarray(mjx_state.obs[i]), atol=1e-6)
        np.testing.assert_allclose(c_env.data.qpos, np.asarray(mjx_state.pipeline_state.qpos[i]), atol=1e-6)
        params = jax.tree.map(lambda x: x[i], mjx_state.info["params"])
        assert info["params"]["friction"] == pytest.approx(float(params.friction))
        for name, value in model_fields(nominal, params).items():  # the noise reached the C model
            np.testing.assert_allclose(getattr(c_env.model, name), np.asarray(value), rtol=1e-6, atol=1e-9)


def test_same_state_and_action_give_the_same_observation_and_reward(short_env):
    keys = jax.random.split(jax.random.PRNGKey(3), N)
    state = short_env.reset(keys)
    rng = np.random.default_rng(0)
    obs_err, rew_err = [], []
    alive = np.ones(N, bool)
    envs = [BipedGymEnv(short_env.env.config) for _ in range(N)]
    for i, e in enumerate(envs):
        e.reset(options={"key": keys[i]})
    for _ in range(short_env.env.episode_steps - 1):  # the last step auto-resets the MJX envs
        actions = rng.uniform(-0.5, 0.5, (N, 6)).astype(np.float32)
        d = state.pipeline_state
        for i in np.flatnonzero(alive):
            envs[i].set_state(d.qpos[i], d.qvel[i], state.info["prev_action"][i], qacc_warmstart=d.qacc_warmstart[i],
                              feet=jax.tree.map(lambda x: x[i], state.info["feet"]))
        state = short_env.step(state, actions)
        for i in np.flatnonzero(alive):
            obs, reward, terminated, truncated, info = envs[i].step(actions[i])
            obs_err.append(np.abs(obs - np.asarray(state.info["final_obs"][i])).max())
            rew_err.append(abs(reward - float(state.reward[i])))
            assert terminated == bool(state.done[i]) and truncated == bool(state.truncation[i])
            if terminated:
                alive[i] = False  # the MJX env has reset it
    for e in envs:
        e.close()
    obs_err, rew_err = np.asarray(obs_err), np.asarray(rew_err)
    assert obs_err.size >= 20
    assert obs_err.max() < OBS_TOL_ANY and rew_err.max() < REWARD_TOL, (obs_err.max(), rew_err.max())
    assert np.mean(obs_err < OBS_TOL_MOST) >= 0.8, np.sort(obs_err)[-5:]


def test_time_limit_truncates(c_env):
    c_env.reset(seed=0)
    steps = c_env.episode_steps
    for k in range(steps):
        _, _, terminated, truncated, info = c_env.step(np.zeros(6, np.float32))
        assert not terminated
        assert truncated == (k == steps - 1)
    assert info["step"] == steps and "reward/forward_velocity" in info


def test_blown_up_physics_terminates_with_zero_reward(c_env):
    obs0, _ = c_env.reset(seed=1)
    qvel = np.zeros(c_env.model.nv)
    qvel[6] = 1e3  # far beyond env.max_qvel
    before = c_env.set_state(c_env.data.qpos.copy(), qvel)
    obs, reward, terminated, truncated, info = c_env.step(np.zeros(6, np.float32))
    assert terminated and not truncated and info["nonfinite"] and reward == 0.0
    np.testing.assert_array_equal(obs, before)  # the last good observation


def test_param_scale_multiplies_the_drawn_physics(short_env, c_env):
    key = jax.random.PRNGKey(11)
    c_env.reset(options={"key": key})
    drawn = c_env.params
    friction = c_env.model.pair_friction.copy()
    c_env.reset(options={"key": key, "param_scale": {"friction": 0.5, "mass": 2.0}})
    assert float(c_env.params.friction) == pytest.approx(0.5 * float(drawn.friction))
    assert float(c_env.params.mass) == pytest.approx(2.0 * float(drawn.mass))
    np.testing.assert_allclose(c_env.model.pair_friction[:, :2], 0.5 * friction[:, :2], rtol=1e-6)
    with pytest.raises(ValueError, match="leg_length"):
        c_env.reset(options={"key": key, "param_scale": {"leg_length": 2.0}})


def test_seeded_resets_are_reproducible(c_env):
    a, _ = c_env.reset(seed=5)
    pa = c_env.params
    b, _ = c_env.reset(seed=5)
    np.testing.assert_array_equal(a, b)
    assert float(pa.friction) == float(c_env.params.friction)


def test_render_gives_an_rgb_frame(short_env):
    env = BipedGymEnv(short_env.env.config, render_mode="rgb_array", width=96, height=64)
    env.reset(seed=0)
    try:
        frame = env.render()
    except Exception as err:  # no OpenGL on this machine
        pytest.skip(f"no offscreen OpenGL: {err}")
    finally:
        env.close()
    assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8 and frame.std() > 0
