"""DDPG (Lillicrap et al.; the paper's Table 1): losses, gradient step, soft target updates.

One `update(state, batch)` is Table 1's lines 10-12 on one minibatch of N transitions:

  line 10 (Eq. 7), critic:  y_i = r_i + gamma (1 - d_i) Q'(s'_i, mu'(s'_i))
                            L_Q = 1/N sum_i (y_i - Q(s_i, a_i))^2 + lambda_Q / 2 sum W_Q^2
  line 11 (Eq. 8), actor:   L_mu = -1/N sum_i Q(s_i, mu(s_i)) + lambda_mu / 2 sum W_mu^2
                            (its gradient is the sampled deterministic policy gradient; the
                            critic is the one just updated)
  line 12, targets:         theta' <- tau theta + (1 - tau) theta'  (optax.incremental_update)

d_i is 1 only for a termination (a fall): a time-limit truncation is bootstrapped, since the
replay stores the env's true last observation as s'_i (see `bipedjax.replay`).

L2 regularization is an explicit loss term over the weight matrices (not biases), lambda / 2 sum
W^2, as MATLAB's L2RegularizationFactor that the MathWorks example sets (critic 2e-4, actor 1e-5),
so its gradient lambda W goes through the gradient clipping and Adam's scaling with the rest; it
is not optax.adamw's decoupled decay. Each network's optimizer is
optax.chain(clip_by_global_norm(grad_clip), adam(lr)); MATLAB's default "l2norm" threshold clips
each parameter array's gradient separately, the global norm clips them together (a documented
deviation; both bound the step).
"""

from __future__ import annotations

from typing import Any, Dict, Tuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from bipedjax.config import AgentConfig
from bipedjax.networks import l2_penalty, make_networks
from bipedjax.replay import Transition


@struct.dataclass
class AgentState:
    """Everything the learner updates: online and target networks and both optimizer states."""

    actor_params: Any
    critic_params: Any
    target_actor_params: Any
    target_critic_params: Any
    actor_opt_state: Any
    critic_opt_state: Any
    updates: jax.Array  # () int32, gradient updates done


def make_optimizer(lr: float, grad_clip: float) -> optax.GradientTransformation:
    adam = optax.adam(lr)
    return optax.chain(optax.clip_by_global_norm(grad_clip), adam) if grad_clip > 0 else adam


class DDPG:
    """The DDPG learner as pure functions over `AgentState`; the config is static."""

    def __init__(self, cfg: AgentConfig, obs_size: int, action_size: int):
        self.cfg = cfg
        self.obs_size = obs_size
        self.action_size = action_size
        self.actor, self.critic = make_networks(cfg, action_size)
        self.actor_opt = make_optimizer(cfg.actor_lr, cfg.grad_clip)
        self.critic_opt = make_optimizer(cfg.critic_lr, cfg.grad_clip)

    # setup -------------------------------------------------------------------------------
    def init(self, key: jax.Array) -> AgentState:
        key_actor, key_critic = jax.random.split(key)
        obs = jnp.zeros((1, self.obs_size), jnp.float32)
        action = jnp.zeros((1, self.action_size), jnp.float32)
        actor_params = self.actor.init(key_actor, obs)
        critic_params = self.critic.init(key_critic, obs, action)
        return AgentState(
            actor_params=actor_params,
            critic_params=critic_params,
            target_actor_params=actor_params,  # targets start as copies (Table 1, line 2)
            target_critic_params=critic_params,
            actor_opt_state=self.actor_opt.init(actor_params),
            critic_opt_state=self.critic_opt.init(critic_params),
            updates=jnp.zeros((), jnp.int32),
        )

    # acting ------------------------------------------------------------------------------
    def policy(self, actor_params, obs: jax.Array) -> jax.Array:
        """The deterministic action mu(obs), (..., obs_dim) -> (..., action_dim)."""
        return self.actor.apply(actor_params, obs)

    def q_value(self, critic_params, obs: jax.Array, action: jax.Array) -> jax.Array:
        return self.critic.apply(critic_params, obs, action)

    # losses ------------------------------------------------------------------------------
    def critic_target(self, state: AgentState, batch: Transition) -> jax.Array:
        """y = r + gamma (1 - done) Q'(s', mu'(s')): truncations bootstrap, terminations do not."""
        next_action = self.policy(state.target_actor_params, batch.next_obs)
        next_q = self.q_value(state.target_critic_params, batch.next_obs, next_action)
        return batch.reward + self.cfg.discount * (1.0 - batch.done) * next_q  # (N,)

    def critic_loss(self, critic_params, target: jax.Array, batch: Transition) -> Tuple[jax.Array, Dict]:
        q = self.q_value(critic_params, batch.obs, batch.action)  # (N,)
        td_loss = jnp.mean(jnp.square(target - q))
        loss = td_loss + 0.5 * self.cfg.critic_l2 * l2_penalty(critic_params)
        return loss, {"critic_loss": td_loss, "q_mean": jnp.mean(q), "target_mean": jnp.mean(target)}

    def actor_loss(self, actor_params, critic_params, batch: Transition) -> Tuple[jax.Array, Dict]:
        q = self.q_value(critic_params, batch.obs, self.policy(actor_params, batch.obs))  # (N,)
        pg_loss = -jnp.mean(q)
        loss = pg_loss + 0.5 * self.cfg.actor_l2 * l2_penalty(actor_params)
        return loss, {"actor_loss": pg_loss}

    # update ------------------------------------------------------------------------------
    def update(self, state: AgentState, batch: Transition) -> Tuple[AgentState, Dict[str, jax.Array]]:
        """Table 1 lines 10-12 on one minibatch."""
        target = jax.lax.stop_gradient(self.critic_target(state, batch))
        (_, critic_metrics), critic_grads = jax.value_and_grad(self.critic_loss, has_aux=True)(
            state.critic_params, target, batch)
        critic_params, critic_opt_state = _apply(self.critic_opt, critic_grads, state.critic_opt_state, state.critic_params)

        (_, actor_metrics), actor_grads = jax.value_and_grad(self.actor_loss, has_aux=True)(
            state.actor_params, critic_params, batch)
        actor_params, actor_opt_state = _apply(self.actor_opt, actor_grads, state.actor_opt_state, state.actor_params)

        tau = self.cfg.tau
        state = state.replace(
            actor_params=actor_params,
            critic_params=critic_params,
            target_actor_params=optax.incremental_update(actor_params, state.target_actor_params, tau),
            target_critic_params=optax.incremental_update(critic_params, state.target_critic_params, tau),
            actor_opt_state=actor_opt_state,
            critic_opt_state=critic_opt_state,
            updates=state.updates + 1,
        )
        return state, {**critic_metrics, **actor_metrics}


def _apply(optimizer: optax.GradientTransformation, grads, opt_state, params):
    updates, opt_state = optimizer.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state
