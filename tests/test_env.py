"""The batched MJX env: interface, observations, auto-reset, termination and NaN handling."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import Env as BraxEnv

from bipedjax import BipedEnv
from bipedjax.envs import rewards, task
from bipedjax.config import EnvConfig

N = 4


@pytest.fixture(scope="module")
def batch(short_env):
    keys = jax.random.split(jax.random.PRNGKey(0), N)
    return short_env, short_env.reset(keys)


def test_brax_interface(short_env):
    env = short_env.env
    assert isinstance(env, BraxEnv)
    assert env.observation_size == 29 and env.action_size == 6 and env.backend == "mjx"
    assert isinstance(BipedEnv().config.env.episode_steps, int) and BipedEnv().episode_steps == 800


def test_reset_observation_layout(batch):
    short_env, state = batch
    obs = np.asarray(state.obs)
    assert obs.shape == (N, task.OBS_SIZE) and len(task.OBS_NAMES) == task.OBS_SIZE
    a = short_env.env.task.hip_angle
    np.testing.assert_allclose(obs[:, :11], 0.0, atol=1e-6)  # centred, at z0, still, level
    np.testing.assert_allclose(obs[:, 11:17], np.tile([a, -2 * a, a], (N, 2)), atol=1e-6)  # ankle, knee, hip
    np.testing.assert_allclose(obs[:, 17:], 0.0)  # joint velocities and previous action
    assert state.done.shape == state.truncation.shape == (N,)
    assert set(state.metrics) == {f"reward/{t}" for t in rewards.TERM_NAMES} | {"env/nonfinite_resets"}


def test_step_is_deterministic_and_reports_every_term(batch):
    short_env, state = batch
    action = jnp.tile(jnp.linspace(-0.3, 0.3, 6), (N, 1))
    a, b = short_env.step(state, action), short_env.step(state, action)
    jax.tree.map(np.testing.assert_array_equal, a, b)
    assert np.all(np.asarray(a.obs[:, 23:]) == np.asarray(action))  # previous action is observed
    scales = short_env.env.task.reward_scales
    terms = {k.removeprefix("reward/"): v for k, v in a.metrics.items() if k.startswith("reward/")}
    np.testing.assert_allclose(a.reward, rewards.total_reward(terms, scales), rtol=1e-5, atol=1e-6)


def test_time_limit_truncates_and_resets_keeping_the_final_obs(batch):
    short_env, state = batch
    steps = short_env.env.episode_steps  # 10
    zero = jnp.zeros((N, 6))
    for _ in range(steps - 1):
        state = short_env.step(state, zero)
        assert not np.any(state.truncation)
    last = short_env.step(state, zero)
    assert np.all(last.truncation == 1) and np.all(last.done == 0)
    np.testing.assert_array_equal(last.info["step"], 0)
    # The final observation is where the episode ended; obs is the next episode's first.
    assert np.all(np.asarray(last.info["final_obs"][:, 2]) != 0.0)  # moving at the end (vx)
    np.testing.assert_allclose(last.obs[:, :11], 0.0, atol=1e-6)
    # New parameters were drawn at the reset.
    assert np.all(np.asarray(last.info["params"].friction) != np.asarray(state.info["params"].friction))


def test_termination_rule():
    cfg = EnvConfig()
    upright = np.zeros(13)
    upright[2], upright[3] = 0.22, 1.0
    assert not task.is_terminated(jnp.asarray(upright), cfg)
    for index, value in [(2, 0.09), (1, 1.01), (1, -1.01)]:
        q = upright.copy()
        q[index] = value
        assert task.is_terminated(jnp.asarray(q), cfg), (index, value)
    for axis in (1, 2, 3):  # roll, pitch, yaw just past pi/4
        q = upright.copy()
        q[3], q[3 + axis] = np.cos(0.4), np.sin(0.4)
        assert task.is_terminated(jnp.asarray(q), cfg), axis


def test_strayed_sideways_terminates_and_resets(batch):
    short_env, state = batch
    qpos = state.pipeline_state.qpos.at[0, 1].set(1.5)
    state = state.replace(pipeline_state=state.pipeline_state.replace(qpos=qpos))
    nxt = short_env.step(state, jnp.zeros((N, 6)))
    np.testing.assert_array_equal(nxt.done, [1, 0, 0, 0])
    assert nxt.truncation[0] == 0 and nxt.info["step"][0] == 0
    assert nxt.info["final_obs"][0, 0] == pytest.approx(1.5, abs=0.05)  # y where it ended
    assert nxt.obs[0, 0] == pytest.approx(0.0, abs=1e-6)  # and the new episode starts centred


def test_tipped_torso_terminates(batch):
    short_env, state = batch
    pitch = 1.0  # rad, beyond max_pitch = pi/4
    quat = jnp.asarray([np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0])
    qpos = state.pipeline_state.qpos.at[1, 3:7].set(quat)
    state = state.replace(pipeline_state=state.pipeline_state.replace(qpos=qpos))
    np.testing.assert_array_equal(short_env.step(state, jnp.zeros((N, 6))).done, [0, 1, 0, 0])


@pytest.mark.parametrize("bad", [np.nan, 1e6])
def test_blown_up_physics_is_reset_and_never_leaks(batch, bad):
    short_env, state = batch
    action = jnp.full((N, 6), 0.2, jnp.float32)  # not weakly typed: the compiled step of the tests above
    clean = short_env.step(state, action)
    qvel = state.pipeline_state.qvel.at[2, 0].set(bad)
    poisoned = state.replace(pipeline_state=state.pipeline_state.replace(qvel=qvel))
    nxt = short_env.step(poisoned, action)
    np.testing.assert_array_equal(nxt.metrics["env/nonfinite_resets"], [0, 0, 1, 0])
    np.testing.assert_array_equal(nxt.done, [0, 0, 1, 0])
    for leaf in jax.tree.leaves((nxt.obs, nxt.reward, nxt.info["final_obs"], nxt.metrics,
                                 nxt.pipeline_state.qpos, nxt.pipeline_state.qvel)):
        assert np.all(np.isfinite(np.asarray(leaf)))
    assert float(nxt.reward[2]) == 0.0
    np.testing.assert_array_equal(nxt.info["final_obs"][2], state.obs[2])  # last good observation
    # The other envs of the batch step exactly as without the bad one.
    keep = np.array([0, 1, 3])
    np.testing.assert_array_equal(np.asarray(nxt.obs)[keep], np.asarray(clean.obs)[keep])
    # And the reset env steps on normally.
    again = short_env.step(nxt, action)
    assert np.all(np.isfinite(np.asarray(again.obs))) and again.metrics["env/nonfinite_resets"][2] == 0
