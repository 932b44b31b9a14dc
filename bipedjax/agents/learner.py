"""A learner: DDPG, TD3 or td3c51 (`agent.algo`) as pure functions over its `AgentState`, built
by `make_learner` from the losses (`bipedjax.agents.losses`) and one update builder.

What the training program, the in-training evaluation and `load_policy` use:

  name                                     the `agent.algo`
  init(key) -> state                       networks, targets, optimizer states
  policy(params, obs) -> action            the deterministic actor, (..., obs) -> (..., 6) in [-1, 1]
  policy_params(state) -> params           what `policy` reads (evaluation, checkpoints' policy)
  critic_value(state, obs, action) -> q    Q_1(obs, action) for the logs' Q0, (...,)
  explore_init(num_envs) -> xs             the exploration state (the OU state, (num_envs, 6))
  explore(state, xs, obs, first, key) -> (action, xs, metrics)
                                           mu(obs) plus the action noise, clipped to [-1, 1], for
                                           obs (num_envs, obs_dim); `first` marks episode starts
  update(state, batch, key) -> (state, metrics)
                                           one critic step on one minibatch and, on every
                                           policy_delay-th (DDPG: every one), the actor step
  learn(state, sample, keys) -> (state, metrics)
                                           len(keys) updates, update i on sample(keys[i]); the
                                           metrics are their means

One update on a minibatch: (observation normalization) add its observations to the running
statistics and normalize them; the critic step (each twin towards the common target, TD3's
vmapped over the stacked twins); then, when due, the actor step against the updated critic 1,
the targets' Polyak step (optax.incremental_update, rate tau) and the averaged actor's. TD3's
`learn` scans groups of policy_delay critic steps, the last one's minibatch also serving the
actor step: the delay then costs nothing under the seed vmap, where a `lax.cond` on the seeds'
batched counts would become a select that computes the actor step every time.

The pieces that cut across the algorithms are options, not subclasses: observation
normalization (`agent.normalize_observations`), the actor mirror loss (`actor_mirror_loss`), the
averaged actor (`policy_average`) and the TD target's bound (`critic_target_range`). The learner
knows nothing of the training loop: the agent-step `Clock` (the schedule's and the bound's time)
and the learning rates' `lr_fraction` of agent steps come in from the program.

`metrics` are open dicts of scalars named `<group>/<name>` (`losses/critic`, `q/mean`,
`noise/sigma`, ...) that the trainer passes through to metrics.jsonl and TensorBoard. With
`grad_axis` (data-parallel training) every optimizer averages its gradients over that mesh axis
first, and the observation statistics add the global minibatch's moments.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple, Optional, Tuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from bipedjax.agents.losses import Losses, Mirror, first_critic, make_losses
from bipedjax.agents.noise import ActionNoise
from bipedjax.agents.normalizer import ObsStats
from bipedjax.agents.optimizers import Clock, gradient_step, make_optimizer
from bipedjax.agents.replay import Transition


@struct.dataclass
class AgentState:
    """Everything the learner updates: online and target networks and both optimizer states (the
    critics' stacked (2, ...) for the twins)."""

    actor_params: Any
    critic_params: Any
    target_actor_params: Any
    target_critic_params: Any
    actor_opt_state: Any
    critic_opt_state: Any
    updates: jax.Array  # () int32, critic updates done
    average_actor_params: Any = None  # the Polyak-averaged actor (agent.policy_average > 0), else None
    obs_stats: Any = None  # ObsStats of the observations trained on (agent.normalize_observations), else None


class Learner(NamedTuple):
    name: str
    init: Callable
    policy: Callable
    policy_params: Callable
    critic_value: Callable
    explore_init: Callable
    explore: Callable
    update: Callable
    learn: Callable
    losses: Losses  # the networks and loss functions (tests, studies)
    grad_axis: Optional[str]  # the mesh axis the optimizers average over, or None


def update_key(sample_key: jax.Array) -> jax.Array:
    """The update's own key, derived from its minibatch's sampling key (independent of it)."""
    return jax.random.fold_in(sample_key, 1)


def make_learner(agent, exploration, control_dt: float, obs_size: int, action_size: int,
                 clock: Optional[Clock] = None, lr_fraction: Optional[Callable[[jax.Array], jax.Array]] = None,
                 grad_axis: Optional[str] = None, mirror: Optional[Mirror] = None) -> Learner:
    """The learner of `agent` (an `AgentConfig`), exploring with `exploration` (an
    `ExplorationConfig`) at the control period `control_dt`. `clock`: agent steps of the critic's
    update count (for `lr_fraction` and the TD target's bound); `lr_fraction(agent steps)`: the
    learning rates' fraction (None: constant); `grad_axis`: average gradients over that mesh
    axis; `mirror`: the task's mirror maps (`agent.actor_mirror_loss` needs them). A learner for
    acting only (a loaded policy) needs none of them."""
    losses = make_losses(agent, action_size, clock, mirror)
    n = losses.num_critics
    delay = 1 if agent.algo == "ddpg" else agent.policy_delay
    noise = ActionNoise(exploration, control_dt, action_size)
    normalize = agent.normalize_observations
    actor_metric_names = ("losses/actor",) + (("losses/actor_mirror",) if agent.actor_mirror_loss > 0 else ())

    def fraction_of(period: int):
        if lr_fraction is None:
            return None
        if clock is None:
            raise ValueError("a learning-rate schedule needs the learner's agent-step clock (make_learner(clock=...))")
        return lambda count: lr_fraction(clock.agent_steps(count, period))

    actor_opt = make_optimizer(agent.actor_lr, agent.grad_clip, grad_axis, fraction_of(delay))
    critic_opt = make_optimizer(agent.critic_lr, agent.grad_clip, grad_axis, fraction_of(1))
    critic_step = gradient_step(losses.critic_loss, critic_opt)
    actor_step = gradient_step(losses.actor_loss, actor_opt)
    if n > 1:  # each twin its own step towards the common target
        critic_step = jax.vmap(critic_step, in_axes=(0, 0, None, None))

    # setup and acting ----------------------------------------------------------------------
    def init(key: jax.Array) -> AgentState:
        key_actor, key_critic = jax.random.split(key)
        obs = jnp.zeros((1, obs_size), jnp.float32)
        action = jnp.zeros((1, action_size), jnp.float32)
        actor_params = losses.actor.init(key_actor, obs)
        if n == 1:
            critic_params = losses.critic.init(key_critic, obs, action)
            critic_opt_state = critic_opt.init(critic_params)
        else:
            critic_params = jax.vmap(lambda k: losses.critic.init(k, obs, action))(jax.random.split(key_critic, n))
            critic_opt_state = jax.vmap(critic_opt.init)(critic_params)
        return AgentState(
            actor_params=actor_params, critic_params=critic_params,
            target_actor_params=actor_params, target_critic_params=critic_params,  # Table 1, line 2
            actor_opt_state=actor_opt.init(actor_params), critic_opt_state=critic_opt_state,
            updates=jnp.zeros((), jnp.int32),
            average_actor_params=actor_params if agent.policy_average > 0 else None,
            obs_stats=ObsStats.initial(obs_size) if normalize else None)

    def bundle(state: AgentState, actor_params):
        return {"actor": actor_params, "obs_stats": state.obs_stats} if normalize else actor_params

    def policy(params, obs: jax.Array) -> jax.Array:
        """The deterministic action for raw observations; `params` are `policy_params`'."""
        if normalize:
            return losses.act(params["actor"], params["obs_stats"].normalize(obs))
        return losses.act(params, obs)

    def policy_params(state: AgentState):
        """The run's policy: the averaged actor with `agent.policy_average`, else the online one
        (with the observation statistics when normalizing)."""
        return bundle(state, state.average_actor_params if agent.policy_average > 0 else state.actor_params)

    def observe(state: AgentState, obs: jax.Array) -> jax.Array:
        return state.obs_stats.normalize(obs) if normalize else obs

    def critic_value(state: AgentState, obs: jax.Array, action: jax.Array) -> jax.Array:
        return losses.q_value(first_critic(state.critic_params, n), observe(state, obs), action)

    def explore(state: AgentState, noise_state: jax.Array, obs: jax.Array, first: jax.Array, key: jax.Array):
        mu = policy(bundle(state, state.actor_params), obs)  # (num_envs, action_dim), the online actor
        noise_state, eps = noise.sample(noise.reset(noise_state, first), key)
        metrics = {"noise/sigma": jnp.float32(exploration.sigma)}
        if exploration.env_sigma_range:  # mixed exploration: each env its own sigma
            spread = noise.sigmas(2)
            metrics.update({"noise/env_sigma_low": spread[0, 0], "noise/env_sigma_high": spread[1, 0]})
        return jnp.clip(mu + eps, -1.0, 1.0), noise_state, metrics

    # the update ------------------------------------------------------------------------------
    def prepare(state: AgentState, batch: Transition) -> Tuple[AgentState, Transition]:
        """With observation normalization: add the minibatch's observations to the statistics and
        normalize obs and next_obs with them."""
        if not normalize:
            return state, batch
        stats = state.obs_stats.add(batch.obs, grad_axis)
        return state.replace(obs_stats=stats), batch.replace(obs=stats.normalize(batch.obs),
                                                             next_obs=stats.normalize(batch.next_obs))

    def critic_update(state: AgentState, batch: Transition, key: jax.Array):
        """Table 1 line 10: every critic one step towards the common TD target."""
        target, gap = jax.lax.stop_gradient(losses.target(state, batch, key))
        critic_params, critic_opt_state, stats = critic_step(state.critic_params, state.critic_opt_state, target,
                                                             batch)
        if n == 1:
            metrics = {"losses/critic": stats.td_loss, "q/mean": stats.q_mean, "q/target": stats.target_mean}
        else:
            metrics = {"losses/critic": jnp.mean(stats.td_loss), "q/mean": stats.q_mean[0],
                       "q/mean_2": stats.q_mean[1], "q/target": stats.target_mean[0], "q/target_gap": gap}
        return state.replace(critic_params=critic_params, critic_opt_state=critic_opt_state,
                             updates=state.updates + 1), metrics

    def actor_update(state: AgentState, batch: Transition):
        """Table 1 lines 11-12: one actor step against the current critic 1, then every target
        network (and the averaged actor) moves towards its online network."""
        actor_params, actor_opt_state, actor_stats = actor_step(
            state.actor_params, state.actor_opt_state, first_critic(state.critic_params, n), batch, state.obs_stats)
        state = state.replace(
            actor_params=actor_params,
            target_actor_params=optax.incremental_update(actor_params, state.target_actor_params, agent.tau),
            target_critic_params=optax.incremental_update(state.critic_params, state.target_critic_params, agent.tau),
            actor_opt_state=actor_opt_state)
        if agent.policy_average > 0:
            state = state.replace(average_actor_params=optax.incremental_update(
                actor_params, state.average_actor_params, agent.policy_average))
        return state, dict(zip(actor_metric_names, actor_stats))

    def update(state: AgentState, batch: Transition, key: jax.Array):
        """One critic step and, after every policy_delay-th, the actor step ("losses/actor" is NaN
        on the updates that leave the actor alone)."""
        state, batch = prepare(state, batch)
        state, critic_metrics = critic_update(state, batch, key)
        if delay == 1:
            state, actor_metrics = actor_update(state, batch)
        else:
            def skip_actor(state, batch):
                return state, {name: jnp.full((), jnp.nan, jnp.float32) for name in actor_metric_names}

            state, actor_metrics = jax.lax.cond(state.updates % delay == 0, actor_update, skip_actor, state, batch)
        return state, {**critic_metrics, **actor_metrics}

    def learn(state: AgentState, sample: Callable[[jax.Array], Transition], keys: jax.Array):
        """len(keys) updates (a multiple of policy_delay): the same as calling `update` len(keys)
        times from an update count that policy_delay divides."""
        if delay == 1:
            def one(state, key):
                return update(state, sample(key), update_key(key))

            state, metrics = jax.lax.scan(one, state, keys)
            return state, jax.tree.map(jnp.mean, metrics)
        if keys.shape[0] % delay:
            raise ValueError(f"learn needs a multiple of policy_delay ({delay}) updates, got {keys.shape[0]}")

        def critic_only(state, key):
            state, batch = prepare(state, sample(key))
            return critic_update(state, batch, update_key(key))

        def group(state, group_keys):  # (delay, 2)
            state, first = jax.lax.scan(critic_only, state, group_keys[:-1])
            state, batch = prepare(state, sample(group_keys[-1]))
            state, last = critic_update(state, batch, update_key(group_keys[-1]))
            state, actor_metrics = actor_update(state, batch)
            critic_metrics = jax.tree.map(lambda a, b: jnp.concatenate([a, b[None]]), first, last)
            return state, (critic_metrics, actor_metrics)

        groups = keys.reshape(-1, delay, *keys.shape[1:])
        state, (critic_metrics, actor_metrics) = jax.lax.scan(group, state, groups)
        return state, jax.tree.map(jnp.mean, {**critic_metrics, **actor_metrics})

    return Learner(name=agent.algo, init=init, policy=policy, policy_params=policy_params, critic_value=critic_value,
                   explore_init=noise.init, explore=explore, update=update, learn=learn, losses=losses,
                   grad_axis=grad_axis)
