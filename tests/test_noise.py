"""Exploration noise: OU mean reversion, stationary std, episode reset; Gaussian; none; sigma decay."""

import jax
import jax.numpy as jnp
import numpy as np

from bipedjax.config import ExplorationConfig
from bipedjax.noise import ActionNoise

TS = 0.025
ONE_SIGMA = dict(env_sigma_range=())
"""One std in every env (the default spreads them over the envs: mixed exploration)."""


def _roll(noise, x, steps, key):
    def body(x, k):
        x, eps = noise.sample(x, k, noise.sigma(jnp.int32(0)))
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


def test_ou_is_correlated_gaussian_is_not():
    key = jax.random.PRNGKey(2)
    ou = ActionNoise(ExplorationConfig(noise="ou", **ONE_SIGMA), TS, 6)
    _, eps = _roll(ou, ou.init(256), 200, key)  # (200, 256, 6)
    lag1 = np.corrcoef(np.asarray(eps[100:-1]).ravel(), np.asarray(eps[101:]).ravel())[0, 1]
    assert lag1 > 0.9  # 1 - theta Ts = 0.975
    g = ActionNoise(ExplorationConfig(noise="gaussian", sigma=0.3, **ONE_SIGMA), TS, 6)
    _, eps = _roll(g, g.init(256), 200, key)
    assert abs(np.corrcoef(np.asarray(eps[:-1]).ravel(), np.asarray(eps[1:]).ravel())[0, 1]) < 0.02
    np.testing.assert_allclose(np.std(eps), 0.3, rtol=0.02)
    n = ActionNoise(ExplorationConfig(noise="none"), TS, 6)
    _, eps = _roll(n, n.init(4), 3, key)
    assert not np.any(eps)


def test_reset_zeroes_only_new_episodes():
    noise = ActionNoise(ExplorationConfig(), TS, 6)
    x = jnp.ones((3, 6))
    x = noise.reset(x, jnp.array([False, True, False]))
    np.testing.assert_array_equal(x[:, 0], [1.0, 0.0, 1.0])


def test_sigma_decay_and_floor():
    noise = ActionNoise(ExplorationConfig(sigma=0.2, sigma_decay=0.01, sigma_min=0.05), TS, 6)
    np.testing.assert_allclose(noise.sigma(jnp.int32(0)), 0.2)
    np.testing.assert_allclose(noise.sigma(jnp.int32(10)), 0.2 * 0.99**10, rtol=1e-5)
    np.testing.assert_allclose(noise.sigma(jnp.int32(100000)), 0.05)


def test_env_sigma_range_spreads_the_noise_over_the_envs():
    cfg = ExplorationConfig(noise="gaussian", sigma=0.2, env_sigma_range=(0.0, 0.4))
    noise = ActionNoise(cfg, 0.025, 6)
    x = noise.init(5)
    _, eps = noise.sample(x, jax.random.PRNGKey(0), noise.sigma(jnp.int32(0)))
    np.testing.assert_allclose(np.asarray(noise.env_sigmas(jnp.float32(0.2), 5))[:, 0], [0.0, 0.1, 0.2, 0.3, 0.4],
                               rtol=1e-6)
    assert np.all(np.asarray(eps)[0] == 0.0) and np.std(np.asarray(eps)[4]) > np.std(np.asarray(eps)[1])
    # a decayed sigma scales every env alike
    np.testing.assert_allclose(np.asarray(noise.env_sigmas(jnp.float32(0.1), 5))[:, 0], [0.0, 0.05, 0.1, 0.15, 0.2],
                               rtol=1e-6)
