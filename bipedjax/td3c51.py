"""TD3 with a distributional critic (C51; Bellemare, Dabney and Munos 2017), as FastTD3 (Seo et
al. 2025, younggyoseo/FastTD3 `DistributionalQNetwork`) uses it: `--algo td3c51`.

Each critic gives logits over `num_atoms` fixed atoms z_j, evenly spaced on [v_min, v_max];
Q(s, a) = sum_j softmax(logits)_j z_j. Everything else is TD3's (`bipedjax.td3`: twin critics,
target smoothing, delayed actor and targets, `config.algos.td3`), with the critic target and loss
replaced:

  target     a' = TD3's smoothed target action; of the two target critics, per transition, the
             distribution p' of the one with the smaller expected value (clipped double-Q)
             is projected onto the atoms after the Bellman shift r + gamma (1 - d) z_j
             (`categorical_projection`)
  loss       the cross-entropy -sum_j target_j log softmax(logits(s, a))_j, both critics
             against the same target, plus DDPG's L2 term
  actor      DDPG's loss on the expected value of critic 1

FastTD3 projects both target critics and keeps the one whose projected value is smaller; here
the choice is made on the unprojected expectations Q'_i(s', a'), i.e. TD3's min rule, before one
projection (they differ only where clipping to [v_min, v_max] reorders the two).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import jax
import jax.numpy as jnp

from bipedjax.checks import check, finite, int_at_least
from bipedjax.ddpg import AgentState, CriticStats
from bipedjax.networks import l2_penalty, make_networks
from bipedjax.replay import Transition
from bipedjax.td3 import TD3


@dataclass(frozen=True)
class TD3C51Config:
    """The distributional critic's support (`config.algos.td3c51`); TD3's settings are
    `config.algos.td3`."""

    num_atoms: int = 101
    """Atoms of the return distribution (FastTD3: 101)."""
    v_min: float = -20.0
    """Lowest atom: returns below it are counted at it."""
    v_max: float = 60.0
    """Highest atom: returns above it are counted at it. The defaults cover the discounted
    returns of r1 and r2 at gamma 0.99 (about 0.3-0.5 per step at a walk, so 30-50)."""

    def validate(self) -> None:
        int_at_least("algos.td3c51.num_atoms", self.num_atoms, 2)
        finite("algos.td3c51.v_min", self.v_min)
        finite("algos.td3c51.v_max", self.v_max)
        check(self.v_min < self.v_max, f"algos.td3c51: need v_min < v_max, got {self.v_min} and {self.v_max}")


def categorical_projection(probs: jax.Array, reward: jax.Array, discount: jax.Array,
                           support: jax.Array) -> jax.Array:
    """Project the shifted distribution sum_i probs_i delta(r + discount z_i) onto the atoms.

    probs (N, A), reward and discount (N,), support (A,) evenly spaced. Each shifted atom, clipped
    to [v_min, v_max] and at fractional position b = (Tz - v_min) / dz, gives its mass to the atoms
    floor(b) and floor(b) + 1 in proportion 1 - |b - j| (all of it to floor(b) when b is an
    integer): C51's l/u projection, as two scatter-adds (an (N, A, A) product of the same weights
    measured 8x slower here at N 256, A 101).
    """
    n, num_atoms = probs.shape
    v_min, v_max = support[0], support[-1]
    delta = (v_max - v_min) / (num_atoms - 1)
    shifted = jnp.clip(reward[:, None] + discount[:, None] * support[None, :], v_min, v_max)  # (N, A)
    position = (shifted - v_min) / delta  # (N, A) in [0, A - 1]
    lower = jnp.clip(jnp.floor(position), 0, num_atoms - 1)
    upper_share = position - lower  # (N, A): what goes to the atom above
    lower = lower.astype(jnp.int32)
    upper = jnp.minimum(lower + 1, num_atoms - 1)
    rows = jnp.broadcast_to(jnp.arange(n)[:, None], (n, num_atoms))
    projected = jnp.zeros_like(probs).at[rows, lower].add(probs * (1.0 - upper_share))
    return projected.at[rows, upper].add(probs * upper_share)


class TD3C51(TD3):
    """TD3 whose two critics are categorical distributions over `support`."""

    name = "td3c51"
    settings = ("td3", "td3c51")
    bounds_target = False  # its support bounds the critic: it ignores agent.critic_target_range's default

    def __init__(self, config, obs_size: int, action_size: int, grad_axis: Optional[str] = None, mirror=None):
        self.c51 = config.algos.td3c51
        self.support = jnp.linspace(self.c51.v_min, self.c51.v_max, self.c51.num_atoms, dtype=jnp.float32)  # (A,)
        super().__init__(config, obs_size, action_size, grad_axis, mirror)

    @classmethod
    def check_config(cls, config) -> None:
        super().check_config(config)
        agent = config.agent
        check(agent.critic_target_range in ((), type(agent).critic_target_range),  # unset, or the class default
              "agent.critic_target_range is for ddpg and td3; td3c51's support (algos.td3c51.v_min, "
              "v_max) bounds its critic (it ignores the default range)")
        check(agent.critic_huber_delta == 0,
              "agent.critic_huber_delta is for the squared-error critics (ddpg, td3); td3c51's "
              "critic fits a distribution by cross-entropy")

    def make_networks(self):
        return make_networks(self.cfg, self.action_size, critic_outputs=self.c51.num_atoms)

    def logits(self, critic_params, obs: jax.Array, action: jax.Array) -> jax.Array:
        return self.critic.apply(critic_params, obs, action)  # (..., A)

    def q_value(self, critic_params, obs: jax.Array, action: jax.Array) -> jax.Array:
        """The expected value under the critic's distribution, (...,)."""
        return jax.nn.softmax(self.logits(critic_params, obs, action)) @ self.support

    def _target(self, state: AgentState, batch: Transition, key: jax.Array) -> Tuple[jax.Array, jax.Array]:
        """The target distribution (N, A) and the twins' mean |Q'_1 - Q'_2|."""
        next_action = self.smoothed_target_action(state.target_actor_params, batch.next_obs, key)
        logits = jax.vmap(self.logits, in_axes=(0, None, None))(state.target_critic_params, batch.next_obs,
                                                                 next_action)  # (2, N, A)
        probs = jax.nn.softmax(logits)
        values = probs @ self.support  # (2, N)
        smaller = jnp.where((values[0] <= values[1])[:, None], probs[0], probs[1])  # (N, A)
        discount = self.cfg.discount * (1.0 - batch.done)
        target = categorical_projection(smaller, batch.reward, discount, self.support)
        return target, jnp.mean(jnp.abs(values[0] - values[1]))

    def critic_loss(self, critic_params, target: jax.Array, batch: Transition) -> Tuple[jax.Array, CriticStats]:
        logits = self.logits(critic_params, batch.obs, batch.action)  # (N, A)
        cross_entropy = -jnp.mean(jnp.sum(target * jax.nn.log_softmax(logits), axis=-1))
        loss = cross_entropy + 0.5 * self.cfg.critic_l2 * l2_penalty(critic_params)
        q = jax.nn.softmax(logits) @ self.support
        return loss, CriticStats(td_loss=cross_entropy, q_mean=jnp.mean(q), target_mean=jnp.mean(target @ self.support))
