"""Action noise for exploration: Ornstein-Uhlenbeck (the paper's), Gaussian, or none.

OU, per env and per action, with the MathWorks discretization (Ts = the env's control period):

    x <- x + theta (mu - x) Ts + sigma sqrt(Ts) N(0, 1)

reset to 0 at each env's episode start (MATLAB's InitialAction 0). Its stationary variance is
sigma^2 Ts / (1 - (1 - theta Ts)^2), about sigma^2 / (2 theta): std 0.0712 at the defaults
(theta 1, sigma 0.1, Ts 0.025). Gaussian noise is i.i.d. sigma N(0, 1) per step (TD3's usual
exploration); `none` adds nothing. sigma decays per agent step as MATLAB's
StandardDeviationDecayRate: sigma_k = max(sigma_min, sigma (1 - decay)^k).

The noise state is a plain array (num_envs, action_size) in the training carry, the same shape
for every kind, so switching kinds never changes the carry's structure.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


class ActionNoise:
    """Pure functions over the noise state x (..., action_size); the config (a
    `bipedjax.config.ExplorationConfig`) is static."""

    def __init__(self, cfg, dt: float, action_size: int):
        self.cfg = cfg
        self.dt = float(dt)
        self.action_size = action_size

    def init(self, num_envs: int) -> jax.Array:
        return jnp.zeros((num_envs, self.action_size), jnp.float32)  # (num_envs, action_size)

    def sigma(self, step: jax.Array) -> jax.Array:
        """The (decayed) sigma after `step` agent steps per env."""
        cfg = self.cfg
        sigma = jnp.float32(cfg.sigma)
        if cfg.sigma_decay > 0:
            decay = jnp.power(jnp.float32(1.0 - cfg.sigma_decay), step.astype(jnp.float32))
            sigma = jnp.maximum(jnp.float32(cfg.sigma_min), sigma * decay)
        return sigma

    def reset(self, x: jax.Array, first: jax.Array) -> jax.Array:
        """Zero the state of the envs whose episode just started (`first`: (num_envs,) bool)."""
        return jnp.where(first[:, None], 0.0, x)

    def env_sigmas(self, sigma: jax.Array, num_envs: int) -> jax.Array:
        """Each env's std: sigma, or with `env_sigma_range` (low, high) the envs' evenly spread
        stds, scaled by the same decay as sigma; (num_envs, 1)."""
        low, high = self.cfg.env_sigma_range
        spread = jnp.linspace(low, high, num_envs, dtype=jnp.float32) / jnp.float32(self.cfg.sigma)
        return (sigma * spread)[:, None]

    def sample(self, x: jax.Array, key: jax.Array, sigma: jax.Array):
        """One noise step: returns (new state, noise to add to the action), both like x."""
        cfg = self.cfg
        if cfg.noise == "none":
            return x, jnp.zeros_like(x)
        if cfg.env_sigma_range:
            sigma = self.env_sigmas(sigma, x.shape[0])
        eps = jax.random.normal(key, x.shape, x.dtype)
        if cfg.noise == "gaussian":
            return x, sigma * eps
        dt = self.dt
        x = x + cfg.theta * (cfg.mu - x) * dt + sigma * jnp.sqrt(dt) * eps
        return x, x

    def stationary_std(self, sigma: float | None = None) -> float:
        """The std the noise settles to (OU: exact for the discretization)."""
        cfg = self.cfg
        sigma = cfg.sigma if sigma is None else sigma
        if cfg.noise == "none":
            return 0.0
        if cfg.noise == "gaussian":
            return float(sigma)
        a = 1.0 - cfg.theta * self.dt
        return float(sigma * (self.dt / (1.0 - a * a)) ** 0.5) if abs(a) < 1 else float("inf")
