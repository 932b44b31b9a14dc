"""Exploration noise: OU mean reversion, stationary std, episode reset, correlation; none; the
envs' spread of sigma."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bipedjax.config import ExplorationConfig
from bipedjax.agents.noise import ActionNoise

TS = 0.025
ONE_SIGMA = dict(env_sigma_range=())
"""One std in every env (the default spreads them over the envs: mixed exploration)."""


def _roll(noise, x, steps, key):
    def body(x, k):
        x, eps = noise.sample(x, k)
        return x, eps

    return jax.lax.scan(body, x, jax.random.split(key, steps))


def test_ou_stationary_std_and_mean():
    cfg = ExplorationConfig(noise="ou", theta=1.0, sigma=0.1, mu=0.2, **ONE_SIGMA)
    noise = ActionNoise(cfg, TS, 6)
    x, _ = jax.jit(lambda x, k: _roll(noise, x, 600, k))(noise.init(2048), jax.random.PRNGKey(0))
    expected = np.sqrt(0.1**2 * TS / (1 - (1 - TS) ** 2))  # exact for the discretization, ~0.0712
    assert abs(noise.stationary_std() - expected) < 1e-9
    # 600 steps = 15 time constants: started at 0, the mean is 0.2 (1 - 0.975^600) ~ 0.2
    np.testing.assert_allclose(np.std(x), expected, rtol=0.03)
    np.testing.assert_allclose(np.mean(x), 0.2, atol=0.005)


def test_ou_mean_reversion_rate():
    noise = ActionNoise(ExplorationConfig(noise="ou", theta=2.0, sigma=0.1, **ONE_SIGMA), TS, 6)
    x0 = jnp.ones((4096, 6))
    x, _ = _roll(noise, x0, 20, jax.random.PRNGKey(1))
    np.testing.assert_allclose(np.mean(x), (1 - 2.0 * TS) ** 20, atol=0.003)
    # with sigma 0 the decay is exactly geometric
    quiet = ActionNoise(ExplorationConfig(noise="ou", theta=2.0, sigma=0.0, **ONE_SIGMA), TS, 6)
    x, _ = _roll(quiet, x0, 20, jax.random.PRNGKey(1))
    np.testing.assert_allclose(x, (1 - 2.0 * TS) ** 20, rtol=1e-5)


def test_ou_is_correlated_and_none_is_nothing():
    key = jax.random.PRNGKey(2)
    ou = ActionNoise(ExplorationConfig(noise="ou", **ONE_SIGMA), TS, 6)
    _, eps = _roll(ou, ou.init(256), 200, key)  # (200, 256, 6)
    lag1 = np.corrcoef(np.asarray(eps[100:-1]).ravel(), np.asarray(eps[101:]).ravel())[0, 1]
    assert lag1 == pytest.approx(1 - TS, abs=0.01)  # 1 - theta Ts = 0.975
    n = ActionNoise(ExplorationConfig(noise="none"), TS, 6)
    _, eps = _roll(n, n.init(4), 3, key)
    assert not np.any(eps)


def test_reset_zeroes_only_new_episodes():
    noise = ActionNoise(ExplorationConfig(), TS, 6)
    x = jnp.ones((3, 6))
    x = noise.reset(x, jnp.array([False, True, False]))
    np.testing.assert_array_equal(x[:, 0], [1.0, 0.0, 1.0])


def test_env_sigma_range_spreads_the_noise_over_the_envs():
    noise = ActionNoise(ExplorationConfig(sigma=0.2, env_sigma_range=(0.0, 0.4)), TS, 6)
    np.testing.assert_allclose(np.asarray(noise.sigmas(5))[:, 0], [0.0, 0.1, 0.2, 0.3, 0.4], rtol=1e-6)
    _, x = _roll(noise, noise.init(5), 400, jax.random.PRNGKey(0))  # (400, 5, 6) the OU states
    x = np.asarray(x)
    assert np.all(x[:, 0] == 0.0)
    # each env's innovation x_{t+1} - (1 - theta Ts) x_t is its own sigma sqrt(Ts) N(0, 1)
    innovation = x[1:] - (1 - TS) * x[:-1]
    np.testing.assert_allclose(innovation.std(axis=(0, 2))[1:], np.array([0.1, 0.2, 0.3, 0.4]) * np.sqrt(TS), rtol=0.08)
    assert np.asarray(ActionNoise(ExplorationConfig(**ONE_SIGMA), TS, 6).sigmas(5)).shape == ()  # one sigma
