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

Data-parallel training splits each seed's buffer into one ring per device along the envs
(`bipedjax.training.program`): device d's ring holds its own envs' transitions and is this same buffer
of capacity / devices rows. `relay_shards` re-lays such a split buffer onto another device
count (a resume on other devices).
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


def can_relay(capacity: int, num_envs: int) -> bool:
    """Whether a buffer split into shards along the envs can be re-laid onto another shard count:
    when its capacity is a whole number of iterations (every ring then holds whole slots of its
    envs' transitions, one slot per iteration)."""
    return capacity % num_envs == 0


def relay_shards(state: ReplayState, num_envs: int, from_shards: int, to_shards: int) -> ReplayState:
    """One seed's buffer of `from_shards` equal rings, ring d holding the transitions of envs
    [d n / from_shards, (d + 1) n / from_shards) one iteration after another (the data-parallel
    program's layout, `bipedjax.training.devices`), as `to_shards` such rings: the same transitions in the
    same slots, so sampling, the ring order and what is overwritten next carry on. One ring is
    the single-device buffer. Needs `can_relay(capacity, num_envs)`."""
    capacity = jax.tree.leaves(state.data)[0].shape[0]
    if not can_relay(capacity, num_envs) or num_envs % from_shards or num_envs % to_shards:
        raise ValueError(f"cannot re-lay a buffer of {capacity} rows and {num_envs} envs from {from_shards} to "
                         f"{to_shards} shards")
    slots = capacity // num_envs
    old, new = num_envs // from_shards, num_envs // to_shards  # envs per ring

    def relay(x):
        rest = x.shape[1:]
        by_slot = jnp.swapaxes(x.reshape(from_shards, slots, old, *rest), 0, 1).reshape(slots, num_envs, *rest)
        return jnp.swapaxes(by_slot.reshape(slots, to_shards, new, *rest), 0, 1).reshape(capacity, *rest)

    return ReplayState(data=jax.tree.map(relay, state.data),
                       insert_position=(state.insert_position // old * new).astype(jnp.int32),
                       size=(state.size // old * new).astype(jnp.int32))
