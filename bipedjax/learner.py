"""What the trainer asks of a learner, the default exploration, and the gradient step every
learner shares.

A learner is a pure-function object over its own state pytree (static config in `self`), as
Brax's agents are, built by `bipedjax.learners.make_learner(config)` from the registry there.
The training program (`bipedjax.program`), the in-training evaluation and `load_policy` need
exactly this:

  name                                     the `agent.algo` it is registered under
  init(key) -> state                       networks, targets, optimizer states
  policy(params, obs) -> action            the deterministic actor, (..., obs) -> (..., 6) in [-1, 1]
  policy_params(state) -> params           what `policy` reads (evaluation, checkpoints' policy)
  critic_value(state, obs, action) -> q    Q(obs, action) for the logs' Q0, (...,)
  explore_init(num_envs) -> xs             the exploration state, (num_envs, ...) leaves
  explore(state, xs, obs, first, iteration, key) -> (action, xs, metrics)
                                           the actions taken while training, for obs
                                           (num_envs, obs_dim); `first` (num_envs,) marks
                                           episode starts, `iteration` counts agent steps per env
  update(state, batch, key) -> (state, metrics)
                                           one gradient step on one minibatch; `key` for any
                                           noise the update draws (TD3's target smoothing)
  learn(state, sample, keys) -> (state, metrics)
                                           len(keys) updates in a row, update i on
                                           sample(keys[i]); metrics are their means

`metrics` are open dicts of scalars named `<group>/<name>` (`losses/critic`, `q/mean`,
`noise/sigma`, ...): the trainer and the run log pass every key through to metrics.jsonl and
TensorBoard without listing them, so a learner adds a metric by returning it.

Data-parallel training (`bipedjax.program` on a mesh of devices, `train.parallel` data) builds
the learner with `grad_axis`, the name of the mesh axis the minibatch is split along: every
optimizer of the learner then averages its gradients over that axis (`lax.pmean`) before its
first link (`average_gradients`), so that each device's update on its share of the minibatch
applies the same averaged step to the same replicated parameters. A learner that makes its
optimizers with `make_optimizer(..., grad_axis)` needs nothing else; one built without it runs
anywhere (evaluation, `load_policy`, tests).

`ActionNoiseExploration` is the default `explore`: the deterministic policy plus the configured
action noise (`bipedjax.noise`: OU, Gaussian or none), clipped to [-1, 1]. A learner that
explores its own way (a stochastic actor, per-env noise scales) overrides the two methods.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, NamedTuple, Optional, Protocol, Tuple

import jax
import jax.numpy as jnp
import optax

from bipedjax.noise import ActionNoise

Metrics = Dict[str, jax.Array]


class Mirror(NamedTuple):
    """The task's left-right mirror image of observations and of actions, (..., obs_dim) and
    (..., action_dim) (`bipedjax.task.mirror_obs`, `mirror_action`): what `agent.actor_mirror_loss`
    holds the actor to. The task hands it to the learner (`bipedjax.program.biped_learner`), which
    knows nothing of the robot."""

    obs: Callable[[jax.Array], jax.Array]
    action: Callable[[jax.Array], jax.Array]


class Learner(Protocol):
    name: str

    def init(self, key: jax.Array) -> Any: ...

    def policy(self, params: Any, obs: jax.Array) -> jax.Array: ...

    def policy_params(self, state: Any) -> Any: ...

    def critic_value(self, state: Any, obs: jax.Array, action: jax.Array) -> jax.Array: ...

    def explore_init(self, num_envs: int) -> Any: ...

    def explore(self, state: Any, explore_state: Any, obs: jax.Array, first: jax.Array, iteration: jax.Array,
                key: jax.Array) -> Tuple[jax.Array, Any, Metrics]: ...

    def update(self, state: Any, batch: Any, key: jax.Array) -> Tuple[Any, Metrics]: ...

    def learn(self, state: Any, sample: Callable[[jax.Array], Any], keys: jax.Array) -> Tuple[Any, Metrics]: ...


class ActionNoiseExploration:
    """The default exploration (a mixin): mu(obs) plus `config.exploration`'s action noise.

    The noise state is the `ActionNoise` state (num_envs, action_size), reset at episode starts;
    sigma decays with the agent steps per env (`ExplorationConfig.sigma_decay`).
    """

    noise: ActionNoise

    def acting_params(self, state):
        """The parameters of the policy that explores (default: the learner's policy)."""
        return self.policy_params(state)

    def explore_init(self, num_envs: int) -> jax.Array:
        return self.noise.init(num_envs)

    def explore(self, state, noise_state: jax.Array, obs: jax.Array, first: jax.Array, iteration: jax.Array,
                key: jax.Array) -> Tuple[jax.Array, jax.Array, Metrics]:
        mu = self.policy(self.acting_params(state), obs)  # (num_envs, action_dim)
        sigma = self.noise.sigma(iteration)
        noise_state, eps = self.noise.sample(self.noise.reset(noise_state, first), key, sigma)
        metrics = {"noise/sigma": sigma}
        if self.noise.cfg.env_sigma_range:  # mixed exploration: sigma is only the range's reference
            spread = self.noise.env_sigmas(sigma, 2)
            metrics.update({"noise/env_sigma_low": spread[0, 0], "noise/env_sigma_high": spread[1, 0]})
        return jnp.clip(mu + eps, -1.0, 1.0), noise_state, metrics


def average_gradients(inner: optax.GradientTransformation, axis_name: str) -> optax.GradientTransformation:
    """`inner` on the gradients averaged over the mapped axis `axis_name` (`lax.pmean`): the
    data-parallel link, first in the chain. Its state is `inner`'s own (no extra `EmptyState`
    link), so an optimizer state and its checkpoint are the same with or without it."""

    def update(grads, state, params=None):
        return inner.update(jax.lax.pmean(grads, axis_name), state, params)

    return optax.GradientTransformation(inner.init, update)


def agent_steps_at(train, count: jax.Array, agent_steps_per_update: float) -> jax.Array:
    """The agent steps (per seed, float32) a run has taken when an optimizer that steps once per
    `agent_steps_per_update` agent steps after the warm-up has stepped `count` times: the clock of
    the learning rates' annealing and of the TD target's bound (`agent.critic_target_range_from`)."""
    return train.warmup_steps + count.astype(jnp.float32) * agent_steps_per_update


def target_bound_applies(config) -> bool:
    """Whether `agent.critic_target_range` is set from a step before `train.total_steps`: a bound
    that starts at or past the budget leaves the run's program the unbounded one."""
    a = config.agent
    return bool(a.critic_target_range) and a.critic_target_range_from < config.train.total_steps


def lr_schedule(train, agent_steps_per_update: float) -> Optional[Callable[[jax.Array], jax.Array]]:
    """The learning rate's fraction as a function of an optimizer's update count, from the
    train section's annealing (`train.lr_anneal_to`, `_start`, `_steps`, in agent steps), for an
    optimizer that steps once per `agent_steps_per_update` agent steps after the warm-up. None:
    constant learning rates."""
    if train.lr_anneal_to >= 1.0:
        return None

    def fraction(count: jax.Array) -> jax.Array:
        agent_steps = agent_steps_at(train, count, agent_steps_per_update)
        progress = jnp.clip((agent_steps - train.lr_anneal_start) / train.lr_anneal_steps, 0.0, 1.0)
        return 1.0 - (1.0 - train.lr_anneal_to) * progress

    return fraction


def scheduled(adam: optax.GradientTransformation, fraction: Callable[[jax.Array], jax.Array]
              ) -> optax.GradientTransformation:
    """optax.adam(lr) whose steps are scaled by `fraction(its update count)`: Adam's step is linear
    in lr, so this is Adam at lr * fraction. Written here, not as optax.adam(schedule), because
    that adds a schedule state beside Adam's: this one reads Adam's own count, so an optimizer
    state and its checkpoint are the same with or without annealing (a run saved without it can
    be resumed with it)."""

    def update(grads, state, params=None):
        updates, state = adam.update(grads, state, params)
        scale = fraction(state[0].count)  # optax.adam's state: (ScaleByAdamState, EmptyState)
        return jax.tree.map(lambda u: u * scale.astype(u.dtype), updates), state

    return optax.GradientTransformation(adam.init, update)


def make_optimizer(lr: float, grad_clip: float, grad_axis: Optional[str] = None,
                   fraction: Optional[Callable[[jax.Array], jax.Array]] = None) -> optax.GradientTransformation:
    """Adam after clipping the gradient's global L2 norm to `grad_clip` (0: no clipping); with
    `grad_axis`, the gradients are first averaged over that mapped axis (`average_gradients`),
    so the clipping sees the global minibatch's gradient; with `fraction` (`lr_schedule`), its
    learning rate is lr * fraction(update count)."""
    adam = optax.adam(lr) if fraction is None else scheduled(optax.adam(lr), fraction)
    optimizer = optax.chain(optax.clip_by_global_norm(grad_clip), adam) if grad_clip > 0 else adam
    return optimizer if grad_axis is None else average_gradients(optimizer, grad_axis)


def gradient_step(loss_fn: Callable[..., Tuple[jax.Array, Any]], optimizer: optax.GradientTransformation):
    """`step(params, opt_state, *args) -> (params, opt_state, aux)`: one optimizer step on
    `loss_fn(params, *args) -> (loss, aux)` (Brax's `gradient_update_fn`; the clipping is the
    first link of the optimizer chain)."""
    value_and_grad = jax.value_and_grad(loss_fn, has_aux=True)

    def step(params, opt_state, *args):
        (_, aux), grads = value_and_grad(params, *args)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, aux

    return step


def update_key(sample_key: jax.Array) -> jax.Array:
    """The update's own key, derived from its minibatch's sampling key (independent of it)."""
    return jax.random.fold_in(sample_key, 1)


def scan_updates(update, state, sample: Callable[[jax.Array], Any], keys: jax.Array) -> Tuple[Any, Metrics]:
    """`learn` as a plain scan: `update(state, sample(k), update_key(k))` for each k in keys."""

    def one(state, key):
        return update(state, sample(key), update_key(key))

    state, metrics = jax.lax.scan(one, state, keys)
    return state, jax.tree.map(jnp.mean, metrics)
