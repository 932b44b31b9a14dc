"""The actor/learner pipeline (`train.parallel pipeline`, in the spirit of Podracer's Sebulba,
Cleanba and Parallel Q-Learning): the acting half and the learning half of the training chunk as
two jitted programs on two devices, dispatched asynchronously so that they run at once.

Each call of the pipeline's chunk dispatches

  learner  (device 1) stores the transitions the actor produced in the previous call and runs
           their iterations' updates (`program.make_parts`'s store_and_learn, scanned), from the
           newest parameters;
  actor    (device 0) acts and steps all envs for `train.chunk_iterations` iterations
           (`make_parts`'s act, scanned) with a copy of the parameters as they were when the call
           began,

so the actor acts with parameters one chunk old (they miss the updates of the learner chunk
running beside it: chunk_iterations x updates_per_step updates, 200 at the defaults) and the
learner learns from transitions one chunk old. Everything else is the fused program's: the same
per-seed functions, random streams (the actor draws each iteration's update key and hands it on
with the transitions), warm-up and metrics; with a chunk of one iteration and no updates it is
the same run. The update metrics of a call are those of the learner chunk that ran in it (its
`learning` flags are those iterations'), one chunk behind the acting metrics.

The carry (`Carry`) is the TrainState (its agent and replay on the learner's device, the envs and
the rest on the actor's) plus the pending transitions of the last actor chunk. A checkpoint and
an evaluation read `state_of(carry)`: the pending transitions stored in the replay without their
updates, so a resumed pipeline starts again with nothing pending (those updates are skipped once
per resume). The seeds of a run are vmapped inside both programs.

The two programs share the machine's cores: on a CPU host the two devices are XLA host devices
of one process. Nothing limits their threads: benchmarks/modes.py measured the usual limit
(`--xla_cpu_multi_thread_eigen=false`, Cleanba's and Stoix's setting) to change nothing here (a
one-device program keeps 1.5 cores busy with it and without), and the two programs at once keep
1.9 of the 2 cores busy as they are.
"""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
from flax import struct

from bipedjax.agents.learner import Learner
from bipedjax.agents.replay import Transition
from bipedjax.config import Config
from bipedjax.training import devices
from bipedjax.training.devices import Layout
from bipedjax.training.program import ChunkMetrics, TrainFns, TrainState, make_parts

@struct.dataclass
class Pending:
    """The transitions of the last actor chunk, not stored yet (on the learner's device)."""

    transitions: Transition  # leaves (K, S, num_envs, ...)
    keys: jax.Array  # (K, S, 2) each iteration's update key
    learning: jax.Array  # (K,) bool, each iteration learns


@struct.dataclass
class Carry:
    """The pipeline's carry between chunks."""

    ts: TrainState  # agent and replay on the learner's device (the newest agent), the rest on the actor's
    pending: Optional[Pending]


def make_pipeline(config: Config, learner: Optional[Learner] = None, layout: Optional[Layout] = None) -> TrainFns:
    """The pipelined program on the layout's two devices (actor on the first, learner on the
    second), with the fused program's interface (`program.TrainFns`)."""
    config = config.validate()
    layout = devices.layout(config) if layout is None else layout
    if layout.mode != "pipeline" or layout.size != 2:
        raise ValueError(f"make_pipeline needs the pipeline layout on 2 devices, got {layout.mode} on {layout.size}")
    parts = make_parts(config, learner, layout)
    actor_device, learner_device = layout.devices
    iterations, num_envs = config.train.chunk_iterations, config.train.num_envs

    def act_chunk(agent, ts: TrainState):
        def iteration(ts, _):
            # the fused program's warm-up test (buffer size >= warmup), counted by the actor
            learning = ts.iteration[0] * num_envs >= parts.warmup
            ts, transition, key, metrics = jax.vmap(lambda t: parts.act(t, learning))(ts)
            return ts, (transition, key, learning, metrics)

        ts, (transitions, keys, learning, metrics) = jax.lax.scan(iteration, ts.replace(agent=agent), None,
                                                                  length=iterations)
        return ts.replace(agent=None), Pending(transitions, keys, learning), metrics

    def learn_chunk(agent, replay, pending: Pending):
        def iteration(carry, step):
            agent, replay = carry
            transition, key, learning = step
            agent, replay, update = jax.vmap(
                lambda a, r, t, k: parts.store_and_learn(a, r, t, k, learning))(agent, replay, transition, key)
            return (agent, replay), update

        (agent, replay), update = jax.lax.scan(iteration, (agent, replay),
                                               (pending.transitions, pending.keys, pending.learning))
        return agent, replay, update

    def store_chunk(replay, pending: Pending):
        def iteration(replay, transition):
            return jax.vmap(parts.buffer.insert)(replay, transition), None

        return jax.lax.scan(iteration, replay, pending.transitions)[0]

    act = jax.jit(act_chunk, donate_argnums=1)
    learn = jax.jit(learn_chunk, donate_argnums=1)  # the replay; not the agent: the actor's copy may still be reading it
    store = jax.jit(store_chunk)
    init = jax.jit(jax.vmap(parts.init_one))  # on the default device, then laid out by carry_of
    no_updates = {}

    def on(device, tree):
        return jax.device_put(tree, device)

    def carry_of(ts: TrainState) -> Carry:
        learner_side = on(learner_device, (ts.agent, ts.replay))
        rest = on(actor_device, ts.replace(agent=None, replay=None))
        return Carry(ts=rest.replace(agent=learner_side[0], replay=learner_side[1]), pending=None)

    def state_of(carry: Carry) -> TrainState:
        if carry.pending is None:
            return carry.ts
        return carry.ts.replace(replay=store(carry.ts.replay, carry.pending))

    def zero_updates(carry: Carry, pending: Pending):
        """The update metrics of a call without a learner chunk (the first), shaped as one's."""
        if "shape" not in no_updates:
            no_updates["shape"] = jax.eval_shape(learn_chunk, carry.ts.agent, carry.ts.replay, pending)[2]
        return jax.tree.map(lambda m: jnp.zeros(m.shape, m.dtype), no_updates["shape"])

    def chunk(carry: Carry):
        ts = carry.ts
        stale = on(actor_device, ts.agent)  # the actor's copy of the parameters as this call begins
        if carry.pending is not None:  # dispatched first: the learner starts while the actor is queued
            agent, replay, update = learn(ts.agent, ts.replay, carry.pending)
            learned = carry.pending.learning
        else:
            agent, replay, update, learned = ts.agent, ts.replay, None, jnp.zeros(iterations, bool)
        acted, pending, metrics = act(stale, ts.replace(agent=None, replay=None))
        pending = on(learner_device, pending)
        if update is None:
            update = zero_updates(carry, pending)
        new = Carry(ts=acted.replace(agent=agent, replay=replay), pending=pending)
        return new, ChunkMetrics(learning=learned, update=update, **metrics)

    sharding = jax.sharding.SingleDeviceSharding(actor_device)
    every = TrainState(agent=sharding, env_state=sharding, noise=sharding, replay=sharding, episode_return=sharding,
                       episode_q0=sharding, iteration=sharding, rng=sharding)
    return TrainFns(init=init, chunk=chunk, env=parts.env, learner=parts.learner, buffer=parts.buffer, layout=layout,
                    shardings=every, seed_shardings=every, state_of=state_of, carry_of=carry_of)
