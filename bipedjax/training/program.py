"""The training program: everything inside the jit boundary, as pure functions of a `TrainState`.

`make_train(config, learner)` does the static work (env, noise, buffer) in Python and returns
`TrainFns(init, chunk, ...)`, laid over the run's devices (`bipedjax.training.devices`):

  init(keys)  keys (num_seeds, 2) uint32 -> TrainState, every leaf with a leading seed axis
  chunk(ts)   -> (ts, ChunkMetrics): a lax.scan over `train.chunk_iterations` iterations of
              1. act in all envs: the learner's `explore` (by default mu(obs) + the configured
                 action noise, OU reset at each episode start), or uniform random actions while
                 the buffer holds fewer than `warmup_steps`,
              2. step all envs (auto-reset),
              3. insert the num_envs transitions (next_obs = the true final obs; done =
                 termination only, so time-limit truncations are bootstrapped),
              4. `learner.learn`: `updates_per_step` updates on uniform minibatches (skipped in
                 warm-up).
              The seeds are vmapped inside the scan (PureJaxRL's seed vmap, one program for all);
              the carry is donated, so the replay buffer is updated in place.

The chunk is one `jax.shard_map` over the layout's 1-D mesh (axis `devices.AXIS`), its body the
scan above on each device's share (`state_specs`, `metric_specs`):

  data   each device steps num_envs / D envs, keeps their transitions in its own ring of
         replay_capacity / D rows (`ReplayBuffer` as it is, one per device) and samples
         batch_size / D rows of every minibatch from it (mirrored halves included); the
         learner is built with `grad_axis`, so its optimizers average the gradients over the
         mesh and every device applies the same step to the same replicated parameters.
         Per-device random streams: the exploration, the minibatch sampling and the update's own
         noise use `fold_in(key, device index)`; the warm-up's uniform actions are drawn for all
         envs and sliced, and the resets are split over all envs before the state is laid out,
         so the warm-up does not depend on D. The metrics' means over envs are averaged over the
         mesh (equal shares: the global mean). With D = 1 nothing is folded, sliced or averaged
         away from the single-device program: it computes the same run bit for bit
         (tests/test_devices.py holds that program as it was).
  seeds  each device runs the whole program on num_seeds / D seeds; nothing crosses devices,
         so every seed computes what it computes alone (bit for bit, tests/test_devices.py).

The replay buffer of a seed is then `replay_shards(layout)` rings laid end to end in one
global (replay_capacity, ...) array; a checkpoint records that count (`bipedjax.runs.checkpoint`'s
layout item) and a resume onto another count re-lays the rings (`relay_replay`).

The learner is `bipedjax.agents.biped.biped_learner(config)` with the loop's agent-step `Clock`
(warm-up, agent steps per update) and learning-rate schedule (`train.lr_anneal_*`), which it
reads no other way. Its explore and update metrics pass through `ChunkMetrics.explore` and
`.update` whatever their names. The host loop around the chunks (logs, checkpoints, resume) is
`bipedjax.training.trainer`.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, NamedTuple, Optional

import jax
import jax.numpy as jnp
from flax import struct
from jax.sharding import PartitionSpec as P

from bipedjax.agents.biped import biped_learner
from bipedjax.agents.learner import Learner
from bipedjax.agents.optimizers import Clock, linear_anneal
from bipedjax.agents.replay import ReplayBuffer, ReplayState, Transition, relay_shards
from bipedjax.config import Config
from bipedjax.config.reward import MIRROR_ODD_TERMS
from bipedjax.envs.env import BipedEnv, State
from bipedjax.envs.task import mirror_action, mirror_obs
from bipedjax.training import devices
from bipedjax.training.devices import AXIS, Layout


def clock(config: Config) -> Clock:
    """The agent steps (per seed) of a learner's update count in this loop: `warmup_steps` before
    the first update, then num_envs / updates_per_step per update."""
    t = config.train
    return Clock(warmup=t.warmup_steps, per_update=t.num_envs / max(t.updates_per_step, 1))


def training_learner(config: Config, grad_axis: Optional[str] = None) -> Learner:
    """The run's learner with this loop's clock and learning-rate schedule (with `grad_axis`: its
    optimizers average gradients over that mesh axis)."""
    t = config.train
    return biped_learner(config, clock=clock(config),
                         lr_fraction=linear_anneal(t.lr_anneal_start, t.lr_anneal_steps, t.lr_anneal_to),
                         grad_axis=grad_axis)


@struct.dataclass
class TrainState:
    """One agent's whole training carry (a leading seed axis on every leaf inside `chunk`)."""

    agent: Any  # the learner's state
    env_state: State  # batched over envs: obs (num_envs, obs_dim), ...
    noise: Any  # the learner's exploration state, (num_envs, ...) leaves (default: the OU state)
    replay: ReplayState
    episode_return: jax.Array  # (num_envs,) return so far of each env's current episode
    episode_q0: jax.Array  # (num_envs,) Q(s0, mu(s0)) of each env's current episode
    iteration: jax.Array  # () int32, iterations done (agent steps per env)
    rng: jax.Array  # (2,) uint32


@struct.dataclass
class ChunkMetrics:
    """What a chunk reports, stacked over iterations: leading axes (iterations, seeds)."""

    finished: jax.Array  # (K, S, num_envs) bool, an episode ended at this iteration
    episode_return: jax.Array  # (K, S, num_envs) its return (valid where finished)
    episode_q0: jax.Array  # (K, S, num_envs)
    episode_length: jax.Array  # (K, S, num_envs) int32
    terminated: jax.Array  # (K, S, num_envs) bool, a fall rather than the time limit
    reward: jax.Array  # (K, S) mean step reward over envs
    terms: Dict[str, jax.Array]  # reward/<term>: (K, S) means over envs
    nonfinite_resets: jax.Array  # (K, S) count over envs
    explore: Dict[str, jax.Array]  # the learner's exploration metrics (noise/sigma): (K, S)
    update: Dict[str, jax.Array]  # the learner's metrics: (K, S) means over the iteration's updates (0 in warm-up)
    learning: jax.Array  # (K,) bool, updates ran


def _same(x):
    return x


class TrainFns(NamedTuple):
    """A training program. Its carry is the seed-batched TrainState (the pipeline's carries more:
    `state_of` gives the TrainState a checkpoint and an evaluation read, `carry_of` the carry a
    restored TrainState continues as)."""

    init: Callable[[jax.Array], Any]  # keys -> carry
    chunk: Callable[[Any], Any]  # carry -> (carry, ChunkMetrics)
    env: BipedEnv
    learner: Learner
    buffer: ReplayBuffer  # one seed's whole replay buffer (all its shards)
    layout: Layout  # the devices, the mesh and how the state is laid on it
    shardings: Any  # a prefix pytree of shardings of the seed-batched TrainState
    seed_shardings: Any  # the same for one seed's TrainState (no seed axis; `seed_specs`)
    state_of: Callable[[Any], TrainState] = _same
    carry_of: Callable[[TrainState], Any] = _same


def mirror_transition(t: Transition) -> Transition:
    """The transitions of the robot's left-right mirror image: the reward's symmetric part is
    unchanged, its odd part `reward_odd` (where stored) changes sign."""
    t = t.replace(obs=mirror_obs(t.obs), action=mirror_action(t.action), next_obs=mirror_obs(t.next_obs))
    if t.reward_odd is None:
        return t
    return t.replace(reward=t.reward - 2.0 * t.reward_odd, reward_odd=-t.reward_odd)


def mirror_odd_scales(config: Config) -> Dict[str, float]:
    """The reward's terms that change sign in the mirror image, with their scales, when the run
    mirrors minibatches (empty otherwise: nothing extra is stored)."""
    if not config.agent.mirror_batches:
        return {}
    return {t: s for t, s in config.reward.table().items() if t in MIRROR_ODD_TERMS and s != 0}


def seed_keys(config: Config) -> jax.Array:
    """(num_seeds, 2) keys: seed k of the run uses PRNGKey(train.seed + k)."""
    t = config.train
    return jnp.stack([jax.random.PRNGKey(t.seed + k) for k in range(t.num_seeds)])


def state_specs(mode: str) -> TrainState:
    """The PartitionSpecs of a seed-batched `TrainState` over the mesh (a pytree prefix):

      data   parameters, optimizer states, counters and keys replicated; every env's arrays
             (env state, exploration state, episode accumulators) and the replay's rows split
             along the env axis (axis 1, after the seeds); the replay's ring position and size
             are each shard's own, the same on every device
      seeds  every leaf split along the seed axis (axis 0)
    """
    if mode == "seeds":
        return P(AXIS)
    per_env = P(None, AXIS)
    return TrainState(agent=P(), env_state=per_env, noise=per_env,
                      replay=ReplayState(data=per_env, insert_position=P(), size=P()),
                      episode_return=per_env, episode_q0=per_env, iteration=P(), rng=P())


def metric_specs(mode: str) -> ChunkMetrics:
    """The PartitionSpecs of a chunk's `ChunkMetrics` (leading axes iterations, seeds)."""
    if mode == "seeds":
        per_seed = P(None, AXIS)
        return ChunkMetrics(finished=per_seed, episode_return=per_seed, episode_q0=per_seed,
                            episode_length=per_seed, terminated=per_seed, reward=per_seed, terms=per_seed,
                            nonfinite_resets=per_seed, explore=per_seed, update=per_seed, learning=P())
    per_env = P(None, None, AXIS)
    return ChunkMetrics(finished=per_env, episode_return=per_env, episode_q0=per_env, episode_length=per_env,
                        terminated=per_env, reward=P(), terms=P(), nonfinite_resets=P(), explore=P(), update=P(),
                        learning=P())


def seed_specs(mode: str) -> TrainState:
    """The PartitionSpecs of one seed's `TrainState` (no seed axis), as a checkpoint restores it:
    data as `state_specs` less the seed axis; seeds whole on every device (the stack into the
    seed-batched state then keeps each device's seeds)."""
    return jax.tree.map(lambda spec: P(*spec[1:]), state_specs(mode))


def replay_shards(layout: Layout) -> int:
    """Into how many rings each seed's replay buffer is split (`bipedjax.agents.replay.relay_shards`)."""
    return layout.size if layout.mode == "data" else 1


class Parts(NamedTuple):
    """One seed's pure functions of an iteration (`make_parts`), for the programs built of them."""

    init_one: Callable[[jax.Array], TrainState]
    act: Callable  # (ts, learning) -> (ts, transition, key_learn, metrics but update)
    store_and_learn: Callable  # (agent, replay, transition, key_learn, learning) -> (agent, replay, update metrics)
    iterate: Callable  # (ts, learning) -> (ts, metrics): act, then store and learn
    env: BipedEnv
    learner: Learner
    buffer: ReplayBuffer  # one seed's whole buffer
    warmup: int  # transitions of uniform random actions before the first update


def make_train(config: Config, learner: Learner = None, layout: Optional[Layout] = None) -> TrainFns:
    """Build the static parts once and return the jitted init and chunk over the run's device
    layout (`bipedjax.training.devices.layout(config)` unless given): one `shard_map` over the mesh, the
    seeds vmapped inside it (the pipeline layout's two programs are `bipedjax.training.pipeline`'s)."""
    config = config.validate()
    layout = devices.layout(config) if layout is None else layout
    if layout.mode == "pipeline":
        raise ValueError("make_train builds the data and seeds layouts; the pipeline is bipedjax.training.pipeline's")
    parts = make_parts(config, learner, layout)
    cfg_t = config.train
    mode, shards = layout.mode, replay_shards(layout)
    init_one, iterate, warmup, buffer = parts.init_one, parts.iterate, parts.warmup, parts.buffer

    def chunk(ts: TrainState):
        def iteration(ts, _):
            # All seeds insert the same number of transitions, so seed 0's buffer size decides
            # the warm-up for all; an unbatched predicate keeps lax.cond a real branch under vmap.
            # Each of the `shards` rings holds an equal share of the seed's transitions.
            learning = ts.replay.size[0] * shards >= warmup
            ts, metrics = jax.vmap(lambda t: iterate(t, learning))(ts)
            return ts, ChunkMetrics(learning=learning, **metrics)

        return jax.lax.scan(iteration, ts, None, length=cfg_t.chunk_iterations)

    specs = state_specs(mode)
    shardings = jax.tree.map(layout.sharding, specs)
    metric_shardings = jax.tree.map(layout.sharding, metric_specs(mode))
    # check_vma off: MJX's solver has lax.conds whose branches jax's varying-axes check cannot
    # match; what replication would prove is tested instead (tests/test_devices.py: the
    # replicated parameters are identical on every device).
    chunk_on_mesh = jax.shard_map(chunk, mesh=layout.mesh, in_specs=(specs,), out_specs=(specs, metric_specs(mode)),
                                  check_vma=False)
    return TrainFns(
        init=jax.jit(jax.vmap(init_one), out_shardings=shardings),
        # The carry keeps its shardings from call to call: one compile (tests/test_trainer.py counts).
        chunk=jax.jit(chunk_on_mesh, in_shardings=(shardings,), out_shardings=(shardings, metric_shardings),
                      donate_argnums=0),
        env=parts.env, learner=parts.learner, buffer=buffer, layout=layout, shardings=shardings,
        seed_shardings=jax.tree.map(layout.sharding, seed_specs(mode)))


def make_parts(config: Config, learner: Optional[Learner], layout: Layout) -> Parts:
    """The env, learner and buffer, and one seed's iteration as pure functions on this device's
    share of the work (`layout`: data-parallel splits the envs, replay and minibatch)."""
    cfg_t = config.train
    mode, shards = layout.mode, replay_shards(layout)
    split_envs = mode == "data" and layout.size > 1  # each device its own envs and random streams
    env = BipedEnv(config)
    num_envs = cfg_t.num_envs
    local_envs = num_envs // shards
    obs_size, action_size = env.observation_size, env.action_size
    if learner is None:
        learner = training_learner(config, grad_axis=AXIS if mode == "data" else None)
    elif split_envs and getattr(learner, "grad_axis", None) != AXIS:
        raise ValueError(f"a data-parallel program needs a learner whose optimizers average over {AXIS!r} "
                         f"(make_learner(..., grad_axis={AXIS!r}))")
    odd_scales = mirror_odd_scales(config)
    example = Transition(
        obs=jnp.zeros(obs_size, jnp.float32), action=jnp.zeros(action_size, jnp.float32),
        reward=jnp.zeros((), jnp.float32), next_obs=jnp.zeros(obs_size, jnp.float32),
        done=jnp.zeros((), jnp.float32), reward_odd=jnp.zeros((), jnp.float32) if odd_scales else None)
    buffer = ReplayBuffer(cfg_t.replay_capacity, example)  # one seed's whole buffer (all its shards)
    shard_buffer = ReplayBuffer(cfg_t.replay_capacity // shards, example)  # what one device holds
    warmup = min(cfg_t.warmup_steps, cfg_t.replay_capacity)
    batch_size = config.agent.batch_size // shards  # each device's share of the minibatch
    step_envs = jax.vmap(env.step)

    def init_one(key: jax.Array) -> TrainState:
        key_agent, key_env, key_run = jax.random.split(key, 3)
        zeros = jnp.zeros(num_envs, jnp.float32)
        return TrainState(
            agent=learner.init(key_agent),
            env_state=jax.vmap(env.reset)(jax.random.split(key_env, num_envs)),
            noise=learner.explore_init(num_envs),
            replay=buffer.init(),
            episode_return=zeros,
            episode_q0=zeros,
            iteration=jnp.zeros((), jnp.int32),
            rng=key_run,
        )

    def own(key: jax.Array) -> jax.Array:
        """This device's own stream of a key that every device holds (data-parallel)."""
        return jax.random.fold_in(key, jax.lax.axis_index(AXIS)) if split_envs else key

    def own_envs(x: jax.Array) -> jax.Array:
        """This device's envs' rows of an (num_envs, ...) array that every device computed."""
        if not split_envs:
            return x
        return jax.lax.dynamic_slice_in_dim(x, jax.lax.axis_index(AXIS) * local_envs, local_envs)

    def over_mesh(x, reduce=jax.lax.pmean):
        """A reduction over the envs finished over the mesh (data-parallel)."""
        return jax.tree.map(lambda v: reduce(v, AXIS), x) if mode == "data" else x

    def learn(agent, replay: ReplayState, key: jax.Array):
        """`updates_per_step` updates on minibatches of the replay; the mean update metrics."""

        def sample(k):
            if not config.agent.mirror_batches:
                return shard_buffer.sample(replay, k, batch_size)
            half = shard_buffer.sample(replay, k, batch_size // 2)
            return jax.tree.map(lambda a, b: jnp.concatenate([a, b]), half, mirror_transition(half))

        agent, metrics = learner.learn(agent, sample, jax.random.split(own(key), cfg_t.updates_per_step))
        return agent, over_mesh(metrics)

    def skip_learning(agent, replay: ReplayState, key: jax.Array):
        # Zeros shaped like whatever the learner reports, so both lax.cond branches match.
        metrics = jax.eval_shape(learn, agent, replay, key)[1]
        return agent, jax.tree.map(lambda m: jnp.zeros(m.shape, m.dtype), metrics)

    def act(ts: TrainState, learning: jax.Array):
        """The acting half of an iteration for one seed: act with `ts.agent`, step all envs (this
        device's share); (ts with the envs, noise, episode accumulators, iteration and key moved
        on but the agent and replay as they were, the transition to store, the key of the
        iteration's updates, the metrics but `update`)."""
        rng, key_noise, key_random, key_learn = jax.random.split(ts.rng, 4)
        env_state = ts.env_state
        obs = env_state.obs  # (local_envs, obs_dim)
        first = env_state.info["step"] == 0  # (local_envs,) an episode starts with this obs

        explored, noise_state, explore_metrics = learner.explore(ts.agent, ts.noise, obs, first,
                                                                 own(key_noise))  # (local_envs, action_dim)
        # Drawn for all envs and sliced: the warm-up's actions do not depend on the device count.
        random_action = own_envs(jax.random.uniform(key_random, (num_envs, action_size), jnp.float32, -1.0, 1.0))
        action = jnp.where(learning, explored, random_action)
        mu = learner.policy(learner.policy_params(ts.agent), obs)
        q_now = learner.critic_value(ts.agent, obs, mu)  # (local_envs,)
        episode_q0 = jnp.where(first, q_now, ts.episode_q0)

        next_state = step_envs(env_state, action)
        # The env's metrics hold every reward term unscaled (0 for an env whose physics blew up).
        reward_odd = (sum(s * next_state.metrics[f"reward/{t}"] for t, s in odd_scales.items()).astype(jnp.float32)
                      if odd_scales else None)
        transition = Transition(obs=obs, action=action, reward=next_state.reward,
                                next_obs=next_state.info["final_obs"], done=next_state.done, reward_odd=reward_odd)
        finished = (next_state.done + next_state.truncation) > 0  # (local_envs,)
        episode_return = ts.episode_return + next_state.reward
        metrics = dict(
            finished=finished,
            episode_return=episode_return,
            episode_q0=episode_q0,
            episode_length=env_state.info["step"] + 1,
            terminated=next_state.done > 0,
            reward=over_mesh(jnp.mean(next_state.reward)),
            terms=over_mesh({k: jnp.mean(v) for k, v in next_state.metrics.items() if k.startswith("reward/")}),
            nonfinite_resets=over_mesh(jnp.sum(next_state.metrics["env/nonfinite_resets"]), jax.lax.psum),
            explore=over_mesh(explore_metrics),
        )
        ts = ts.replace(env_state=next_state, noise=noise_state,
                        episode_return=jnp.where(finished, 0.0, episode_return), episode_q0=episode_q0,
                        iteration=ts.iteration + 1, rng=rng)
        return ts, transition, key_learn, metrics

    def store_and_learn(agent, replay: ReplayState, transition: Transition, key_learn: jax.Array,
                        learning: jax.Array):
        """The learning half for one seed: store the transition, then the iteration's updates
        (skipped in the warm-up); (agent, replay, the update metrics)."""
        replay = shard_buffer.insert(replay, transition)
        if cfg_t.updates_per_step > 0:
            agent, update_metrics = jax.lax.cond(learning, learn, skip_learning, agent, replay, key_learn)
        else:
            update_metrics = {}
        return agent, replay, update_metrics

    def iterate(ts: TrainState, learning: jax.Array):
        """One iteration for one seed: act, step all envs, store, learn (the envs and the replay
        are this device's share of them)."""
        acted, transition, key_learn, metrics = act(ts, learning)
        agent, replay, update_metrics = store_and_learn(ts.agent, ts.replay, transition, key_learn, learning)
        return acted.replace(agent=agent, replay=replay), {**metrics, "update": update_metrics}

    return Parts(init_one=init_one, act=act, store_and_learn=store_and_learn, iterate=iterate, env=env,
                 learner=learner, buffer=buffer, warmup=warmup)


def seed_template(fns: TrainFns, config: Config) -> TrainState:
    """One seed's TrainState as ShapeDtypeStructs carrying the layout's shardings (what a
    checkpoint restores onto)."""
    shapes = jax.eval_shape(fns.init, seed_keys(config))

    def with_sharding(sharding, subtree):
        return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype, sharding=sharding), subtree)

    return jax.tree.map(with_sharding, fns.seed_shardings, shapes)


def stack_seeds(fns: TrainFns, states) -> TrainState:
    """Per-seed TrainStates (laid out as `seed_template`) as the seed-batched state on the mesh."""
    stack = jax.jit(lambda trees: jax.tree.map(lambda *xs: jnp.stack(xs), *trees), out_shardings=fns.shardings)
    return stack(list(states))


def empty_replay(fns: TrainFns) -> ReplayState:
    """One seed's empty replay buffer, laid out as `seed_template`'s."""
    return jax.jit(fns.buffer.init, out_shardings=fns.seed_shardings.replay)()


def relay_replay(fns: TrainFns, replay: ReplayState, from_shards: int) -> ReplayState:
    """One seed's replay saved in `from_shards` rings, re-laid for this program's layout
    (`bipedjax.agents.replay.relay_shards`; the caller checks `can_relay`)."""
    to_shards = replay_shards(fns.layout)
    num_envs = fns.env.config.train.num_envs
    relay = jax.jit(lambda r: relay_shards(r, num_envs, from_shards, to_shards), out_shardings=fns.seed_shardings.replay)
    return relay(replay)
