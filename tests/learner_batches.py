"""Random minibatches for the learner tests (DDPG, TD3)."""

import jax
import jax.numpy as jnp

from bipedjax.agents.replay import Transition

OBS, ACT, N = 29, 6, 32


def random_batch(key, done=None, n: int = N) -> Transition:
    """n transitions of standard-normal observations, uniform actions, and 30% terminations."""
    k = jax.random.split(key, 5)
    return Transition(
        obs=jax.random.normal(k[0], (n, OBS)), action=jax.random.uniform(k[1], (n, ACT), minval=-1, maxval=1),
        reward=jax.random.normal(k[2], (n,)), next_obs=jax.random.normal(k[3], (n, OBS)),
        done=(jax.random.uniform(k[4], (n,)) < 0.3).astype(jnp.float32) if done is None else done)
