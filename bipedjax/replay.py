"""A uniform-sampling ring replay buffer of device arrays, used inside the jitted training chunk.

Why not brax's `UniformSamplingQueue`: once full, its `insert` `jnp.roll`s the whole buffer to make
room at the end (brax/training/replay_buffers.py, `insert_internal`), i.e. it copies all
capacity x 264 bytes (264 MB at 1e6 transitions) on every insert: measured here on the 2-core
CPU, 237 ms per insert of 256 transitions into a full 1e6 buffer, against 0.016 ms for the ring
write below (a scatter at (position + i) % capacity, done in place by XLA inside the scan), i.e.
the roll alone would cost more than the env step. Its `insert` also keeps a host-side size
counter that must not be jitted. This buffer keeps brax's shape: a pure-function object over a
pytree state, `insert(state, batch)`, `sample(state, key)`.

The stored `Transition` holds `next_obs` = the env's `info["final_obs"]` (the true last
observation, before an auto-reset) and `done` = termination only, so a time-limit truncation is
bootstrapped (the target uses gamma Q'(next_obs)) and a fall is not.
"""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct


@struct.dataclass
class Transition:
    """One step of one env (or a batch of them, with leading axes)."""

    obs: jax.Array  # (..., obs_dim)
    action: jax.Array  # (..., action_dim) the action applied (with noise)
    reward: jax.Array  # (...)
    next_obs: jax.Array  # (..., obs_dim) info["final_obs"]
    done: jax.Array  # (...) 1.0 for a termination (not for a time-limit truncation)
    # The part of `reward` that changes sign in the left-right mirror image, stored only when the
    # run mirrors minibatches with a reward that has one (r2's linear v_y); None (no leaf) otherwise.
    reward_odd: Optional[jax.Array] = None  # (...)


@struct.dataclass
class ReplayState:
    data: Transition  # each field (capacity, ...)
    insert_position: jax.Array  # () int32, next row to write
    size: jax.Array  # () int32, rows filled (<= capacity)


class ReplayBuffer:
    """Ring buffer of `capacity` transitions shaped like `example` (one transition, no batch axes)."""

    def __init__(self, capacity: int, example: Transition):
        self.capacity = int(capacity)
        self.example = jax.tree.map(lambda x: jax.ShapeDtypeStruct(np.shape(x), jnp.asarray(x).dtype), example)

    @property
    def bytes_per_transition(self) -> int:
        return int(sum(np.prod(x.shape, dtype=np.int64) * x.dtype.itemsize for x in jax.tree.leaves(self.example)))

    @property
    def nbytes(self) -> int:
        return self.bytes_per_transition * self.capacity

    def init(self) -> ReplayState:
        data = jax.tree.map(lambda x: jnp.zeros((self.capacity, *x.shape), x.dtype), self.example)
        return ReplayState(data=data, insert_position=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))

    def insert(self, state: ReplayState, batch: Transition) -> ReplayState:
        """Write a batch (leading axis n <= capacity) after the last one, wrapping around."""
        n = jax.tree.leaves(batch)[0].shape[0]
        if n > self.capacity:
            raise ValueError(f"cannot insert {n} transitions into a replay buffer of {self.capacity}")
        rows = (state.insert_position + jnp.arange(n, dtype=jnp.int32)) % self.capacity  # (n,)
        data = jax.tree.map(lambda buf, x: buf.at[rows].set(x.astype(buf.dtype), unique_indices=True), state.data, batch)
        return ReplayState(
            data=data,
            insert_position=(state.insert_position + n) % self.capacity,
            size=jnp.minimum(state.size + n, self.capacity).astype(jnp.int32),
        )

    def sample(self, state: ReplayState, key: jax.Array, batch_size: int) -> Transition:
        """Uniform sample with replacement over the filled rows (the buffer must not be empty)."""
        rows = jax.random.randint(key, (batch_size,), 0, jnp.maximum(state.size, 1))  # (batch_size,)
        return jax.tree.map(lambda buf: jnp.take(buf, rows, axis=0), state.data)
