"""What the trainer asks of a learner, and the gradient step every learner shares.

A learner is a pure-function object over its own state pytree (static config in `self`), as
Brax's agents are. The trainer (`bipedjax.program`) needs exactly this:

  init(key) -> state                       networks, targets, optimizer states
  policy(params, obs) -> action            the deterministic actor, (..., obs) -> (..., 6) in [-1, 1]
  policy_params(state) -> params           what `policy` (and a checkpoint's actor) reads
  critic_value(state, obs, action) -> q    Q(obs, action) for the logs' Q0, (...,)
  update(state, batch, key) -> (state, metrics)
                                           one gradient step on one minibatch; `key` for any
                                           noise the update draws (TD3's target smoothing)
  learn(state, sample, keys) -> (state, metrics)
                                           len(keys) updates in a row, update i on
                                           sample(keys[i]); metrics are their means

`metrics` is an open dict of scalars named `<group>/<name>` (`losses/critic`, `q/mean`, ...):
the trainer and the run log pass every key through to metrics.jsonl and TensorBoard without
listing them, so a learner adds a metric by returning it. `bipedjax.program.make_learner`
builds the one that `agent.algo` names.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Protocol, Tuple

import jax
import jax.numpy as jnp
import optax

Metrics = Dict[str, jax.Array]


class Learner(Protocol):
    def init(self, key: jax.Array) -> Any: ...

    def policy(self, params: Any, obs: jax.Array) -> jax.Array: ...

    def policy_params(self, state: Any) -> Any: ...

    def critic_value(self, state: Any, obs: jax.Array, action: jax.Array) -> jax.Array: ...

    def update(self, state: Any, batch: Any, key: jax.Array) -> Tuple[Any, Metrics]: ...

    def learn(self, state: Any, sample: Callable[[jax.Array], Any], keys: jax.Array) -> Tuple[Any, Metrics]: ...


def make_optimizer(lr: float, grad_clip: float) -> optax.GradientTransformation:
    """Adam after clipping the gradient's global L2 norm to `grad_clip` (0: no clipping)."""
    adam = optax.adam(lr)
    return optax.chain(optax.clip_by_global_norm(grad_clip), adam) if grad_clip > 0 else adam


def gradient_step(loss_fn: Callable[..., Tuple[jax.Array, Metrics]], optimizer: optax.GradientTransformation):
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
