"""Action noise for exploration: Ornstein-Uhlenbeck (the paper's), or none.

OU, per env and per action, with the MathWorks discretization (Ts = the env's control period):

    x <- x + theta (mu - x) Ts + sigma sqrt(Ts) N(0, 1)

reset to 0 at each env's episode start (MATLAB's InitialAction 0). Its stationary variance is
sigma^2 Ts / (1 - (1 - theta Ts)^2), about sigma^2 / (2 theta): std 0.0712 at theta 1, sigma 0.1,
Ts 0.025. With `env_sigma_range` each env has its own sigma, spread evenly over the range
(mixed exploration). `none` adds nothing.

The noise state is a plain array (num_envs, action_size) in the training carry, whatever the kind.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


class ActionNoise:
    """Pure functions over the noise state x (..., action_size); the config (an
    `ExplorationConfig`) is static."""

    def __init__(self, cfg, dt: float, action_size: int):
        self.cfg = cfg
        self.dt = float(dt)
        self.action_size = action_size

    def init(self, num_envs: int) -> jax.Array:
        return jnp.zeros((num_envs, self.action_size), jnp.float32)  # (num_envs, action_size)

    def reset(self, x: jax.Array, first: jax.Array) -> jax.Array:
        """Zero the state of the envs whose episode just started (`first`: (num_envs,) bool)."""
        return jnp.where(first[:, None], 0.0, x)

    def sigmas(self, num_envs: int) -> jax.Array:
        """Each env's sigma, (num_envs, 1) or () for one sigma in every env: with
        `env_sigma_range` (low, high) the envs' evenly spread stds, in units of `sigma` (the range
        over sigma, times sigma: how mixed exploration was measured, to the last bit)."""
        sigma = jnp.float32(self.cfg.sigma)
        if not self.cfg.env_sigma_range:
            return sigma
        low, high = self.cfg.env_sigma_range
        return (sigma * (jnp.linspace(low, high, num_envs, dtype=jnp.float32) / sigma))[:, None]

    def sample(self, x: jax.Array, key: jax.Array):
        """One noise step: returns (new state, noise to add to the action), both like x."""
        cfg = self.cfg
        if cfg.noise == "none":
            return x, jnp.zeros_like(x)
        sigma = self.sigmas(x.shape[0])
        eps = jax.random.normal(key, x.shape, x.dtype)
        dt = self.dt
        x = x + cfg.theta * (cfg.mu - x) * dt + sigma * jnp.sqrt(dt) * eps
        return x, x

    def stationary_std(self, sigma: float | None = None) -> float:
        """The std the noise settles to at `sigma` (default: the config's), exact for the
        discretization."""
        sigma = self.cfg.sigma if sigma is None else sigma
        if self.cfg.noise == "none":
            return 0.0
        a = 1.0 - self.cfg.theta * self.dt
        return float(sigma * (self.dt / (1.0 - a * a)) ** 0.5) if abs(a) < 1 else float("inf")
