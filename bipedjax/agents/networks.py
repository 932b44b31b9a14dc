"""The actor and critic of the MathWorks biped example (and the paper), as flax linen modules.

  actor:  obs -> 400 -> ReLU -> 300 -> ReLU -> 6 -> tanh
  critic: obs -> 400 -> ReLU -> 300 ┐
          action -> 300 ────────────┴ add -> ReLU -> 1

Initialization as Lillicrap et al. / the MathWorks example: every hidden layer's weights and
biases U(-1/sqrt(fan_in), 1/sqrt(fan_in)); the last layer of each network U(-c, c) with c small
(`AgentConfig.final_init`), so that the initial actions and Q values are near zero. The modules
have no default sizes: `make_networks(agent)` builds them from the `AgentConfig`, the one place
the sizes are set. Parameters are plain pytrees
(`module.init`), which drop into the training state, the seed vmap and orbax.
"""

from __future__ import annotations

from typing import Optional, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


def uniform_init(limit: float):
    """U(-limit, limit) initializer for any shape."""

    def init(key, shape, dtype=jnp.float32):
        return jax.random.uniform(key, shape, dtype, -limit, limit)

    return init


def fan_in_dense(features: int, fan_in: int, name: str) -> nn.Dense:
    """A dense layer with weights and biases U(+-1/sqrt(fan_in))."""
    limit = 1.0 / float(fan_in) ** 0.5
    return nn.Dense(features, kernel_init=uniform_init(limit), bias_init=uniform_init(limit), name=name)


class Actor(nn.Module):
    """Deterministic policy mu(obs) in [-1, 1]^action_size."""

    action_size: int
    hidden: Sequence[int]
    final_init: float

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:  # (..., obs_dim) -> (..., action_size)
        x = obs
        for i, size in enumerate(self.hidden):
            x = nn.relu(fan_in_dense(size, x.shape[-1], f"hidden_{i}")(x))
        limit = self.final_init
        x = nn.Dense(self.action_size, kernel_init=uniform_init(limit), bias_init=uniform_init(limit), name="out")(x)
        return jnp.tanh(x)


class Critic(nn.Module):
    """Q(obs, action): observation path and action path, added, ReLU, linear output.
    `num_outputs` None gives one value per input (..., ); an int gives that many,
    (..., num_outputs) (a distributional critic's logits)."""

    hidden: Sequence[int]
    final_init: float
    num_outputs: Optional[int] = None

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:  # (..., obs), (..., act) -> (...)
        x = obs
        *inner, last = self.hidden
        for i, size in enumerate(inner):
            x = nn.relu(fan_in_dense(size, x.shape[-1], f"obs_{i}")(x))
        x = fan_in_dense(last, x.shape[-1], f"obs_{len(inner)}")(x)  # no ReLU before the add
        a = fan_in_dense(last, action.shape[-1], "action")(action)
        h = nn.relu(x + a)
        limit = self.final_init
        q = nn.Dense(self.num_outputs or 1, kernel_init=uniform_init(limit), bias_init=uniform_init(limit),
                     name="out")(h)
        return q if self.num_outputs else q[..., 0]


def make_networks(agent, action_size: int, critic_outputs: Optional[int] = None):
    """(actor, critic) modules sized by `agent` (an `AgentConfig`); the critic with
    `critic_outputs` outputs (`Critic.num_outputs`)."""
    actor = Actor(action_size=action_size, hidden=tuple(agent.actor_hidden), final_init=agent.final_init)
    critic = Critic(hidden=tuple(agent.critic_hidden), final_init=agent.final_init, num_outputs=critic_outputs)
    return actor, critic


def l2_penalty(params) -> jax.Array:
    """sum(W^2) over the weight matrices ('kernel' leaves), biases excluded (MATLAB's default
    BiasL2Factor 0)."""
    leaves = jax.tree_util.tree_flatten_with_path(params)[0]
    total = jnp.zeros((), jnp.float32)
    for path, leaf in leaves:
        if getattr(path[-1], "key", None) == "kernel":
            total = total + jnp.sum(jnp.square(leaf))
    return total
