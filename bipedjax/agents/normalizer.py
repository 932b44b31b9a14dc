"""Observation normalization (`agent.normalize_observations`): running statistics of the
observations trained on, as FastTD3 and brax keep them; part of the policy."""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
from flax import struct

OBS_CLIP = 10.0
"""Normalized observations are clipped to +-this many standard deviations."""


@struct.dataclass
class ObsStats:
    """Running mean and variance of the observations the learner has trained on (Chan et al.'s
    parallel update over each minibatch)."""

    count: jax.Array  # ()
    mean: jax.Array  # (obs_dim,)
    var: jax.Array  # (obs_dim,)

    @classmethod
    def initial(cls, obs_size: int) -> "ObsStats":
        # a tiny prior count: the first minibatch sets the statistics
        return cls(jnp.full((), 1e-4, jnp.float32), jnp.zeros(obs_size, jnp.float32), jnp.ones(obs_size, jnp.float32))

    def add(self, obs: jax.Array, axis_name: Optional[str] = None) -> "ObsStats":
        """With a batch (N, obs_dim) of observations; with `axis_name`, the batch is this device's
        equal share of the global one along that mapped axis, and the global batch's moments are
        added (every device then holds the same statistics, as with one device)."""
        n = jnp.float32(obs.shape[0])
        batch_mean, batch_var = jnp.mean(obs, 0), jnp.var(obs, 0)
        if axis_name is not None:
            n = n * jax.lax.psum(1.0, axis_name)
            local_mean, batch_mean = batch_mean, jax.lax.pmean(batch_mean, axis_name)
            batch_var = jax.lax.pmean(batch_var + jnp.square(local_mean - batch_mean), axis_name)
        total = self.count + n
        delta = batch_mean - self.mean
        m2 = self.var * self.count + batch_var * n + jnp.square(delta) * self.count * n / total
        return ObsStats(count=total, mean=self.mean + delta * n / total, var=m2 / total)

    def normalize(self, obs: jax.Array) -> jax.Array:
        return jnp.clip((obs - self.mean) / jnp.sqrt(self.var + 1e-6), -OBS_CLIP, OBS_CLIP)

    def denormalize(self, normalized: jax.Array) -> jax.Array:
        """The raw observation a normalized one stands for (exact but where it was clipped)."""
        return normalized * jnp.sqrt(self.var + 1e-6) + self.mean
