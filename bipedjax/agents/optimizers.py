"""The optimizers every learner uses, the learning rates' schedule, and the agent-step clock the
training program hands a learner.

Each network's optimizer is optax.chain(clip_by_global_norm(grad_clip), adam(lr)): MATLAB's
default "l2norm" threshold clips each parameter array's gradient separately, the global norm
clips them together (a documented deviation; both bound the step). Data-parallel training
averages the gradients over the mesh axis first (`average_gradients`), so the clipping sees the
global minibatch's gradient and every device applies the same step.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple, Optional, Tuple

import jax
import jax.numpy as jnp
import optax


class Clock(NamedTuple):
    """Agent steps (per seed) as a function of a learner's critic-update count: the training loop
    takes `warmup` agent steps before the first update and `per_update` agent steps per update
    after it (num_envs / updates_per_step). The learner reads it for the learning rates'
    schedule and the TD target's bound; it knows nothing else of the loop."""

    warmup: int
    per_update: float

    def agent_steps(self, count: jax.Array, period: int = 1) -> jax.Array:
        """The agent steps (float32) when an optimizer that steps every `period`-th critic update
        has stepped `count` times."""
        return self.warmup + count.astype(jnp.float32) * (self.per_update * period)


def average_gradients(inner: optax.GradientTransformation, axis_name: str) -> optax.GradientTransformation:
    """`inner` on the gradients averaged over the mapped axis `axis_name` (`lax.pmean`): the
    data-parallel link, first in the chain. Its state is `inner`'s own (no extra `EmptyState`
    link), so an optimizer state and its checkpoint are the same with or without it."""

    def update(grads, state, params=None):
        return inner.update(jax.lax.pmean(grads, axis_name), state, params)

    return optax.GradientTransformation(inner.init, update)


def scheduled(adam: optax.GradientTransformation, fraction: Callable[[jax.Array], jax.Array]
              ) -> optax.GradientTransformation:
    """optax.adam(lr) whose steps are scaled by `fraction(its update count)`: Adam's step is linear
    in lr, so this is Adam at lr * fraction. Written here, not as optax.adam(schedule), because
    that adds a schedule state beside Adam's: this one reads Adam's own count, so an optimizer
    state and its checkpoint are the same with or without a schedule, and a resume may change it."""

    def update(grads, state, params=None):
        updates, state = adam.update(grads, state, params)
        scale = fraction(state[0].count)  # optax.adam's state: (ScaleByAdamState, EmptyState)
        return jax.tree.map(lambda u: u * scale.astype(u.dtype), updates), state

    return optax.GradientTransformation(adam.init, update)


def make_optimizer(lr: float, grad_clip: float, grad_axis: Optional[str] = None,
                   fraction: Optional[Callable[[jax.Array], jax.Array]] = None) -> optax.GradientTransformation:
    """Adam after clipping the gradient's global L2 norm to `grad_clip` (0: no clipping); with
    `grad_axis`, the gradients are first averaged over that mapped axis; with `fraction` (of the
    optimizer's update count), its learning rate is lr * fraction."""
    adam = optax.adam(lr) if fraction is None else scheduled(optax.adam(lr), fraction)
    optimizer = optax.chain(optax.clip_by_global_norm(grad_clip), adam) if grad_clip > 0 else adam
    return optimizer if grad_axis is None else average_gradients(optimizer, grad_axis)


def gradient_step(loss_fn: Callable[..., Tuple[jax.Array, Any]], optimizer: optax.GradientTransformation):
    """`step(params, opt_state, *args) -> (params, opt_state, aux)`: one optimizer step on
    `loss_fn(params, *args) -> (loss, aux)` (Brax's `gradient_update_fn`)."""
    value_and_grad = jax.value_and_grad(loss_fn, has_aux=True)

    def step(params, opt_state, *args):
        (_, aux), grads = value_and_grad(params, *args)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, aux

    return step


def linear_anneal(start: int, steps: int, to: float) -> Optional[Callable[[jax.Array], jax.Array]]:
    """The learning rates' fraction as a function of agent steps: 1 until `start`, then linearly
    down to `to` over `steps`, and `to` after (the train section's lr_anneal_*). None when `to` is
    1: constant learning rates."""
    if to >= 1.0:
        return None

    def fraction(agent_steps: jax.Array) -> jax.Array:
        progress = jnp.clip((agent_steps - start) / steps, 0.0, 1.0)
        return 1.0 - (1.0 - to) * progress

    return fraction
