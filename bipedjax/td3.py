"""TD3 (Fujimoto, van Hoof and Meger, 2018), the paper's and MathWorks' second agent, as DDPG
with only what TD3 changes.

  critic target  y = r + gamma (1 - d) min_i Q'_i(s', a'),
                 a' = clip(mu'(s') + clip(N(0, sigma_t), -c, c), -1, 1)   (target smoothing)
  critics        two, each regressed on the same y with DDPG's loss (its own L2, clipping and
                 Adam: the twin parameters are stacked on a leading axis of 2 and every critic
                 function is vmapped over it)
  actor          DDPG's loss through the first critic, one step every `policy_delay` critic
                 steps; all target networks move by tau at the same time

Networks, optimizers, L2, gradient clipping, replay and exploration are DDPG's
(`bipedjax.ddpg`). `update(state, batch, key)` is one critic step and, on every
`policy_delay`-th one, the actor step (a `lax.cond` on the update count). The trainer calls
`learn`, which scans over groups of `policy_delay` critic steps followed by one actor step: the
delay then costs nothing under the seed vmap, where a `lax.cond` on the seeds' (batched) counts
would become a select that computes the actor step every time. `key` draws the smoothing noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Tuple

import jax
import jax.numpy as jnp

from bipedjax.checks import check, int_at_least, nonnegative
from bipedjax.ddpg import DDPG, AgentState
from bipedjax.learner import Metrics, update_key
from bipedjax.replay import Transition

NUM_CRITICS = 2


@dataclass(frozen=True)
class TD3Config:
    """TD3's own settings (`config.algos.td3`; the rest are the shared `config.agent`)."""

    policy_delay: int = 2
    """Critic updates per actor update; the target networks move with the actor (MathWorks'
    PolicyUpdateFrequency and TargetUpdateFrequency, 2). It must divide updates_per_step."""
    target_noise: float = 0.2
    """Std of the Gaussian noise added to the target actor's action in the critic target
    (target policy smoothing; MathWorks 0.2)."""
    target_noise_clip: float = 0.5
    """The smoothing noise is clipped to +-this before it is added (MathWorks 0.5)."""

    def validate(self) -> None:
        int_at_least("algos.td3.policy_delay", self.policy_delay, 1)
        nonnegative("algos.td3.target_noise", self.target_noise)
        nonnegative("algos.td3.target_noise_clip", self.target_noise_clip)


def first_critic(critic_params):
    """Critic 1's parameters out of the stacked twins."""
    return jax.tree.map(lambda x: x[0], critic_params)


class TD3(DDPG):
    """TD3 over `AgentState` with `critic_params` (and its target and Adam state) stacked (2, ...)."""

    name = "td3"
    settings = ("td3",)

    def __init__(self, config, obs_size: int, action_size: int, grad_axis: Optional[str] = None, mirror=None):
        self.td3 = config.algos.td3
        super().__init__(config, obs_size, action_size, grad_axis, mirror)

    @property
    def actor_period(self) -> int:
        return self.td3.policy_delay

    @classmethod
    def check_config(cls, config) -> None:
        # `learn` scans groups of policy_delay critic updates and one actor update, so an
        # iteration's updates come in whole groups.
        delay = config.algos.td3.policy_delay
        check(config.train.updates_per_step % delay == 0,
              f"algos.td3.policy_delay ({delay}) must divide train.updates_per_step "
              f"({config.train.updates_per_step}) for {config.agent.algo}")

    def init_critic(self, key: jax.Array, obs: jax.Array, action: jax.Array):
        return jax.vmap(lambda k: self.critic.init(k, obs, action))(jax.random.split(key, NUM_CRITICS))

    def init_critic_opt(self, critic_params):
        return jax.vmap(self.critic_opt.init)(critic_params)

    def q_values(self, critic_params, obs: jax.Array, action: jax.Array) -> jax.Array:
        """Both critics: (2, ...)."""
        return jax.vmap(self.q_value, in_axes=(0, None, None))(critic_params, obs, action)

    def critic_value(self, state: AgentState, obs: jax.Array, action: jax.Array) -> jax.Array:
        return self.q_value(first_critic(state.critic_params), self.observe(state, obs), action)

    def actor_critic_params(self, state: AgentState):
        return first_critic(state.critic_params)

    def smoothed_target_action(self, target_actor_params, next_obs: jax.Array, key: jax.Array) -> jax.Array:
        """clip(mu'(s') + clip(N(0, sigma_t), -c, c), -1, 1)."""
        cfg = self.td3
        action = self.act(target_actor_params, next_obs)
        noise = jnp.clip(cfg.target_noise * jax.random.normal(key, action.shape, action.dtype),
                         -cfg.target_noise_clip, cfg.target_noise_clip)
        return jnp.clip(action + noise, -1.0, 1.0)

    def critic_target(self, state: AgentState, batch: Transition, key: jax.Array) -> jax.Array:
        """y = r + gamma (1 - done) min(Q'_1, Q'_2)(s', smoothed mu'(s'))."""
        return self._target(state, batch, key)[0]

    def _target(self, state: AgentState, batch: Transition, key: jax.Array):
        next_action = self.smoothed_target_action(state.target_actor_params, batch.next_obs, key)
        next_q = self.q_values(state.target_critic_params, batch.next_obs, next_action)  # (2, N)
        target = batch.reward + self.cfg.discount * (1.0 - batch.done) * jnp.min(next_q, axis=0)
        target = self.bound_target(target, state)  # (N,)
        gap = jnp.mean(jnp.abs(next_q[0] - next_q[1]))  # how much the minimum takes off
        return target, gap

    def critic_update(self, state: AgentState, batch: Transition, key: jax.Array) -> Tuple[AgentState, Metrics]:
        """Both critics one step towards the same y."""
        target, gap = jax.lax.stop_gradient(self._target(state, batch, key))
        critic_params, critic_opt_state, stats = jax.vmap(self.critic_step, in_axes=(0, 0, None, None))(
            state.critic_params, state.critic_opt_state, target, batch)  # stats: (2,) each
        metrics = {"losses/critic": jnp.mean(stats.td_loss), "q/mean": stats.q_mean[0],
                   "q/mean_2": stats.q_mean[1], "q/target": stats.target_mean[0], "q/target_gap": gap}
        return state.replace(critic_params=critic_params, critic_opt_state=critic_opt_state,
                             updates=state.updates + 1), metrics

    def update(self, state: AgentState, batch: Transition, key: jax.Array) -> Tuple[AgentState, Metrics]:
        """One critic step; the actor and target step after every policy_delay-th one
        ("losses/actor" is NaN on the updates that leave the actor alone)."""
        state, batch = self.prepare(state, batch)
        state, critic_metrics = self.critic_update(state, batch, key)

        def skip_actor(state, batch):
            return state, {name: jnp.full((), jnp.nan, jnp.float32) for name in self.actor_metric_names}

        state, actor_metrics = jax.lax.cond(state.updates % self.td3.policy_delay == 0,
                                            self.actor_update, skip_actor, state, batch)
        return state, {**critic_metrics, **actor_metrics}

    def learn(self, state: AgentState, sample: Callable[[jax.Array], Transition], keys: jax.Array):
        """len(keys) updates (a multiple of policy_delay) as groups of policy_delay critic steps,
        the last one's minibatch also serving the actor step. The same as calling `update`
        len(keys) times from an update count that policy_delay divides."""
        delay = self.td3.policy_delay
        if keys.shape[0] % delay:
            raise ValueError(f"TD3.learn needs a multiple of policy_delay ({delay}) updates, got {keys.shape[0]}")

        def critic_only(state, key):
            state, batch = self.prepare(state, sample(key))
            return self.critic_update(state, batch, update_key(key))

        def group(state, group_keys):  # (delay, 2)
            state, first = jax.lax.scan(critic_only, state, group_keys[:-1])
            state, batch = self.prepare(state, sample(group_keys[-1]))
            state, last = self.critic_update(state, batch, update_key(group_keys[-1]))
            state, actor_metrics = self.actor_update(state, batch)
            critic_metrics = jax.tree.map(lambda a, b: jnp.concatenate([a, b[None]]), first, last)
            return state, (critic_metrics, actor_metrics)

        groups = keys.reshape(-1, delay, *keys.shape[1:])
        state, (critic_metrics, actor_metrics) = jax.lax.scan(group, state, groups)
        return state, jax.tree.map(jnp.mean, {**critic_metrics, **actor_metrics})
