"""DDPG (Lillicrap et al.; the paper's Table 1): losses, gradient step, soft target updates.

A `bipedjax.learner.Learner`. One `update(state, batch, key)` is Table 1's lines 10-12 on one
minibatch of N transitions (DDPG draws no noise in its update; the key is unused):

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
optax.chain(clip_by_global_norm(grad_clip), adam(lr)) (`learner.make_optimizer`); MATLAB's default "l2norm" threshold clips
each parameter array's gradient separately, the global norm clips them together (a documented
deviation; both bound the step).
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple, Optional, Tuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from bipedjax.learner import (ActionNoiseExploration, Metrics, Mirror, agent_steps_at, gradient_step, lr_schedule,
                              make_optimizer, scan_updates, target_bound_applies)
from bipedjax.networks import l2_penalty, make_networks
from bipedjax.noise import ActionNoise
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
    average_actor_params: Any = None  # the Polyak-averaged actor (agent.policy_average > 0), else None
    obs_stats: Any = None  # ObsStats of the observations trained on (agent.normalize_observations), else None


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


OBS_CLIP = 10.0
"""Normalized observations are clipped to +-this many standard deviations."""


class CriticStats(NamedTuple):
    """What a critic loss reports besides its value (means over the minibatch)."""

    td_loss: jax.Array  # the mean squared TD error (whatever agent.critic_huber_delta), or C51's cross-entropy
    q_mean: jax.Array  # Q(s, a) of the online critic
    target_mean: jax.Array  # the TD target's (expected) value


class DDPG(ActionNoiseExploration):
    """The DDPG learner as pure functions over `AgentState`; the config is static.

    Its settings are the shared `config.agent` (`bipedjax.learners.AgentConfig`); it explores
    with `config.exploration`'s action noise (`learner.ActionNoiseExploration`).
    """

    name = "ddpg"
    settings: Tuple[str, ...] = ()
    """The `config.algos` sections this learner reads (DDPG: none of its own)."""
    bounds_target = True
    """Whether its TD target reads `agent.critic_target_range` (`bound_target`)."""

    def __init__(self, config, obs_size: int, action_size: int, grad_axis: Optional[str] = None,
                 mirror: Optional[Mirror] = None):
        self.config = config
        self.mirror = mirror  # the task's mirror maps, for agent.actor_mirror_loss
        self.cfg = config.agent
        self.grad_axis = grad_axis  # data-parallel: the mesh axis the optimizers average gradients over
        self.obs_size = obs_size
        self.action_size = action_size
        self.noise = ActionNoise(config.exploration, config.env.control_dt, action_size)
        self.actor, self.critic = self.make_networks()
        # agent steps per critic update after the warm-up; the actor steps every actor_period-th
        steps_per_update = config.train.num_envs / max(config.train.updates_per_step, 1)
        self.steps_per_update = steps_per_update
        self.actor_opt = make_optimizer(self.cfg.actor_lr, self.cfg.grad_clip, grad_axis,
                                        lr_schedule(config.train, steps_per_update * self.actor_period))
        self.critic_opt = make_optimizer(self.cfg.critic_lr, self.cfg.grad_clip, grad_axis,
                                         lr_schedule(config.train, steps_per_update))
        self.critic_step = gradient_step(self.critic_loss, self.critic_opt)
        self.actor_step = gradient_step(self.actor_loss, self.actor_opt)

    @property
    def actor_period(self) -> int:
        """Critic updates per actor update (DDPG: 1; TD3: its policy delay)."""
        return 1

    @classmethod
    def check_config(cls, config) -> None:
        """Refuse (ConfigError) settings this learner cannot run with; DDPG runs with any."""

    def make_networks(self):
        return make_networks(self.cfg, self.action_size)

    # setup -------------------------------------------------------------------------------
    def init_critic(self, key: jax.Array, obs: jax.Array, action: jax.Array):
        """The online critic's parameters (TD3: the stacked twins)."""
        return self.critic.init(key, obs, action)

    def init_critic_opt(self, critic_params):
        return self.critic_opt.init(critic_params)

    def init(self, key: jax.Array) -> AgentState:
        key_actor, key_critic = jax.random.split(key)
        obs = jnp.zeros((1, self.obs_size), jnp.float32)
        action = jnp.zeros((1, self.action_size), jnp.float32)
        actor_params = self.actor.init(key_actor, obs)
        critic_params = self.init_critic(key_critic, obs, action)
        return AgentState(
            actor_params=actor_params,
            critic_params=critic_params,
            target_actor_params=actor_params,  # targets start as copies (Table 1, line 2)
            target_critic_params=critic_params,
            actor_opt_state=self.actor_opt.init(actor_params),
            critic_opt_state=self.init_critic_opt(critic_params),
            updates=jnp.zeros((), jnp.int32),
            average_actor_params=actor_params if self.cfg.policy_average > 0 else None,
            obs_stats=ObsStats.initial(self.obs_size) if self.cfg.normalize_observations else None,
        )

    # acting ------------------------------------------------------------------------------
    def act(self, actor_params, obs: jax.Array) -> jax.Array:
        """mu(obs) of the actor network on observations as the networks see them (normalized
        with `agent.normalize_observations`), (..., obs_dim) -> (..., action_dim)."""
        return self.actor.apply(actor_params, obs)

    def policy(self, params, obs: jax.Array) -> jax.Array:
        """The deterministic action for raw observations: `params` are `policy_params`' (the actor,
        or the actor and the observation statistics)."""
        if self.cfg.normalize_observations:
            return self.act(params["actor"], params["obs_stats"].normalize(obs))
        return self.act(params, obs)

    def _bundle(self, state: AgentState, actor_params):
        return {"actor": actor_params, "obs_stats": state.obs_stats} if self.cfg.normalize_observations else actor_params

    def policy_params(self, state: AgentState):
        """The run's policy: the averaged actor when `agent.policy_average` > 0, else the online one
        (with the observation statistics when normalizing)."""
        return self._bundle(state, state.average_actor_params if self.cfg.policy_average > 0 else state.actor_params)

    def acting_params(self, state: AgentState):
        """The actor that explores: the online one, or the averaged one with `agent.act_with_average`."""
        return self._bundle(state, state.average_actor_params if self.cfg.act_with_average else state.actor_params)

    def observe(self, state: AgentState, obs: jax.Array) -> jax.Array:
        """Raw observations as the networks see them."""
        return state.obs_stats.normalize(obs) if self.cfg.normalize_observations else obs

    def q_value(self, critic_params, obs: jax.Array, action: jax.Array) -> jax.Array:
        return self.critic.apply(critic_params, obs, action)

    def critic_value(self, state: AgentState, obs: jax.Array, action: jax.Array) -> jax.Array:
        return self.q_value(state.critic_params, self.observe(state, obs), action)

    def prepare(self, state: AgentState, batch: Transition) -> Tuple[AgentState, Transition]:
        """Before an update: with `agent.normalize_observations`, add the minibatch's observations
        to the running statistics and normalize them (both obs and next_obs) with them."""
        if not self.cfg.normalize_observations:
            return state, batch
        stats = state.obs_stats.add(batch.obs, self.grad_axis)  # data-parallel: the global minibatch's moments
        return state.replace(obs_stats=stats), batch.replace(obs=stats.normalize(batch.obs),
                                                             next_obs=stats.normalize(batch.next_obs))

    # losses ------------------------------------------------------------------------------
    def critic_target(self, state: AgentState, batch: Transition, key: jax.Array = None) -> jax.Array:
        """y = r + gamma (1 - done) Q'(s', mu'(s')): truncations bootstrap, terminations do not."""
        next_action = self.act(state.target_actor_params, batch.next_obs)
        next_q = self.q_value(state.target_critic_params, batch.next_obs, next_action)
        return self.bound_target(batch.reward + self.cfg.discount * (1.0 - batch.done) * next_q, state)  # (N,)

    def bound_target(self, target: jax.Array, state: AgentState) -> jax.Array:
        """The TD target clipped to `agent.critic_target_range` where it is set, once the run has
        taken `agent.critic_target_range_from` agent steps (`state.updates` critic updates say
        where it is, as Adam's count does for the learning rates' annealing)."""
        if not target_bound_applies(self.config):
            return target  # unbounded within this run's budget: the unbounded program itself
        start = self.cfg.critic_target_range_from
        low, high = self.cfg.critic_target_range
        bounded = jnp.clip(target, low, high)
        if start <= self.config.train.warmup_steps:
            return bounded  # from the first update
        return jnp.where(agent_steps_at(self.config.train, state.updates, self.steps_per_update) >= start,
                         bounded, target)

    def critic_loss(self, critic_params, target: jax.Array, batch: Transition) -> Tuple[jax.Array, CriticStats]:
        q = self.q_value(critic_params, batch.obs, batch.action)  # (N,)
        td_loss = jnp.mean(jnp.square(target - q))  # reported as is, so runs of either loss compare
        delta = self.cfg.critic_huber_delta
        # twice optax's Huber loss: the squared error itself within +-delta, 2 delta |e| - delta^2
        # beyond it, so the L2 term keeps its weight against the TD term
        fit = td_loss if delta == 0 else 2.0 * jnp.mean(optax.huber_loss(q, target, delta=delta))
        loss = fit + 0.5 * self.cfg.critic_l2 * l2_penalty(critic_params)
        return loss, CriticStats(td_loss=td_loss, q_mean=jnp.mean(q), target_mean=jnp.mean(target))

    @property
    def actor_metric_names(self) -> Tuple[str, ...]:
        """The metrics of an actor update (`actor_update`)."""
        return ("losses/actor",) + (("losses/actor_mirror",) if self.cfg.actor_mirror_loss > 0 else ())

    def mirror_error(self, actor_params, obs: jax.Array, action: Optional[jax.Array] = None,
                     obs_stats: Optional[ObsStats] = None) -> jax.Array:
        """mean |mu(mirror(s)) - mirror(mu(s))|^2 over observations (N, obs_dim) as the actor sees
        them: how far the actor is from acting as its own mirror image (`agent.actor_mirror_loss`).
        Raw observations, or ones normalized by `obs_stats`: then the mirror image is that of the
        raw observation each stands for, normalized by the same statistics (the mirror maps are
        maps of raw observations). `action`: mu(obs) where the caller has it already."""
        if self.mirror is None:
            raise ValueError("agent.actor_mirror_loss needs the task's mirror maps: build the learner with "
                             "make_learner(..., mirror=Mirror(...)), as bipedjax.program.biped_learner does")
        action = self.act(actor_params, obs) if action is None else action
        if obs_stats is None:
            mirrored = self.mirror.obs(obs)
        else:
            mirrored = obs_stats.normalize(self.mirror.obs(obs_stats.denormalize(obs)))
        return jnp.mean(jnp.sum(jnp.square(self.act(actor_params, mirrored) - self.mirror.action(action)), axis=-1))

    def actor_loss(self, actor_params, critic_params, batch: Transition,
                   obs_stats: Optional[ObsStats] = None) -> Tuple[jax.Array, Tuple[jax.Array, ...]]:
        """-mean Q(s, mu(s)) (+ L2, + the mirror loss) on a minibatch as the networks see it;
        `obs_stats`: the statistics it was normalized with (for the mirror loss), else None."""
        action = self.act(actor_params, batch.obs)
        q = self.q_value(critic_params, batch.obs, action)  # (N,)
        pg_loss = -jnp.mean(q)
        loss = pg_loss + 0.5 * self.cfg.actor_l2 * l2_penalty(actor_params)
        if self.cfg.actor_mirror_loss > 0:
            mirror = self.mirror_error(actor_params, batch.obs, action, obs_stats)
            return loss + self.cfg.actor_mirror_loss * mirror, (pg_loss, mirror)
        return loss, (pg_loss,)

    # update ------------------------------------------------------------------------------
    def critic_update(self, state: AgentState, batch: Transition, key: jax.Array) -> Tuple[AgentState, Metrics]:
        """Table 1 line 10: one critic step on the TD target (counts as one update)."""
        target = jax.lax.stop_gradient(self.critic_target(state, batch, key))
        critic_params, critic_opt_state, stats = self.critic_step(
            state.critic_params, state.critic_opt_state, target, batch)
        metrics = {"losses/critic": stats.td_loss, "q/mean": stats.q_mean, "q/target": stats.target_mean}
        return state.replace(critic_params=critic_params, critic_opt_state=critic_opt_state,
                             updates=state.updates + 1), metrics

    def actor_critic_params(self, state: AgentState):
        """The critic whose gradient the actor follows."""
        return state.critic_params

    def actor_update(self, state: AgentState, batch: Transition) -> Tuple[AgentState, Metrics]:
        """Table 1 lines 11-12: one actor step against the current critic, then every target
        network moves by tau towards its online network."""
        actor_params, actor_opt_state, actor_stats = self.actor_step(
            state.actor_params, state.actor_opt_state, self.actor_critic_params(state), batch,
            state.obs_stats)  # None without agent.normalize_observations
        tau = self.cfg.tau
        state = state.replace(
            actor_params=actor_params,
            target_actor_params=optax.incremental_update(actor_params, state.target_actor_params, tau),
            target_critic_params=optax.incremental_update(state.critic_params, state.target_critic_params, tau),
            actor_opt_state=actor_opt_state,
        )
        if self.cfg.policy_average > 0:
            state = state.replace(average_actor_params=optax.incremental_update(
                actor_params, state.average_actor_params, self.cfg.policy_average))
        return state, dict(zip(self.actor_metric_names, actor_stats))

    def update(self, state: AgentState, batch: Transition, key: jax.Array) -> Tuple[AgentState, Metrics]:
        """Table 1 lines 10-12 on one minibatch."""
        state, batch = self.prepare(state, batch)
        state, critic_metrics = self.critic_update(state, batch, key)
        state, actor_metrics = self.actor_update(state, batch)
        return state, {**critic_metrics, **actor_metrics}

    def learn(self, state: AgentState, sample: Callable[[jax.Array], Transition], keys: jax.Array):
        """len(keys) updates, each on a minibatch sample(key); the metrics' means."""
        return scan_updates(self.update, state, sample, keys)
