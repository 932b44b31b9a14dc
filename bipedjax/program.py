"""The training program: everything inside the jit boundary, as pure functions of a `TrainState`.

`make_train(config, learner)` does the static work (env, noise, buffer) in Python and returns
`TrainFns(init, chunk)`:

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

The learner is any `bipedjax.learner.Learner`; `bipedjax.learners.make_learner` builds the one
`agent.algo` names. Its explore and update metrics pass through `ChunkMetrics.explore` and
`.update` whatever their names. The host loop around the chunks (logs, checkpoints, resume) is
`bipedjax.trainer`.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

from bipedjax.config import Config
from bipedjax.env import BipedEnv, State
from bipedjax.learner import Learner
from bipedjax.learners import make_learner
from bipedjax.replay import ReplayBuffer, ReplayState, Transition
from bipedjax.rewards import MIRROR_ODD_TERMS, reward_scales
from bipedjax.robot import ACTION_SIZE
from bipedjax.task import OBS_SIZE, mirror_action, mirror_obs


def biped_learner(config: Config) -> Learner:
    """The learner that `config.agent.algo` names, sized for the biped."""
    return make_learner(config, OBS_SIZE, ACTION_SIZE)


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


class TrainFns(NamedTuple):
    init: Callable[[jax.Array], TrainState]
    chunk: Callable[[TrainState], Any]
    env: BipedEnv
    learner: Learner
    buffer: ReplayBuffer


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
    return {t: s for t, s in reward_scales(config.reward).items() if t in MIRROR_ODD_TERMS and s != 0}


def seed_keys(config: Config) -> jax.Array:
    """(num_seeds, 2) keys: seed k of the run uses PRNGKey(train.seed + k)."""
    t = config.train
    return jnp.stack([jax.random.PRNGKey(t.seed + k) for k in range(t.num_seeds)])


def make_train(config: Config, learner: Learner = None) -> TrainFns:
    """Build the static parts once and return the jitted, seed-vmapped init and chunk."""
    config = config.validate()
    cfg_t = config.train
    env = BipedEnv(config)
    num_envs = cfg_t.num_envs
    obs_size, action_size = env.observation_size, env.action_size
    learner = learner if learner is not None else biped_learner(config)
    odd_scales = mirror_odd_scales(config)
    example = Transition(
        obs=jnp.zeros(obs_size, jnp.float32), action=jnp.zeros(action_size, jnp.float32),
        reward=jnp.zeros((), jnp.float32), next_obs=jnp.zeros(obs_size, jnp.float32),
        done=jnp.zeros((), jnp.float32), reward_odd=jnp.zeros((), jnp.float32) if odd_scales else None)
    buffer = ReplayBuffer(cfg_t.replay_capacity, example)
    warmup = min(cfg_t.warmup_steps, cfg_t.replay_capacity)
    batch_size = config.agent.batch_size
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

    def learn(agent, replay: ReplayState, key: jax.Array):
        """`updates_per_step` updates on minibatches of the replay; the mean update metrics."""

        def sample(k):
            if not config.agent.mirror_batches:
                return buffer.sample(replay, k, batch_size)
            half = buffer.sample(replay, k, batch_size // 2)
            return jax.tree.map(lambda a, b: jnp.concatenate([a, b]), half, mirror_transition(half))

        return learner.learn(agent, sample, jax.random.split(key, cfg_t.updates_per_step))

    def skip_learning(agent, replay: ReplayState, key: jax.Array):
        # Zeros shaped like whatever the learner reports, so both lax.cond branches match.
        metrics = jax.eval_shape(learn, agent, replay, key)[1]
        return agent, jax.tree.map(lambda m: jnp.zeros(m.shape, m.dtype), metrics)

    def iterate(ts: TrainState, learning: jax.Array):
        """One iteration for one seed: act, step all envs, store, learn."""
        rng, key_noise, key_random, key_learn = jax.random.split(ts.rng, 4)
        env_state = ts.env_state
        obs = env_state.obs  # (num_envs, obs_dim)
        first = env_state.info["step"] == 0  # (num_envs,) an episode starts with this obs

        explored, noise_state, explore_metrics = learner.explore(ts.agent, ts.noise, obs, first, ts.iteration,
                                                                 key_noise)  # (num_envs, action_dim)
        random_action = jax.random.uniform(key_random, explored.shape, jnp.float32, -1.0, 1.0)
        action = jnp.where(learning, explored, random_action)
        mu = learner.policy(learner.policy_params(ts.agent), obs)
        q_now = learner.critic_value(ts.agent, obs, mu)  # (num_envs,)
        episode_q0 = jnp.where(first, q_now, ts.episode_q0)

        next_state = step_envs(env_state, action)
        # The env's metrics hold every reward term unscaled (0 for an env whose physics blew up).
        reward_odd = (sum(s * next_state.metrics[f"reward/{t}"] for t, s in odd_scales.items()).astype(jnp.float32)
                      if odd_scales else None)
        transition = Transition(obs=obs, action=action, reward=next_state.reward,
                                next_obs=next_state.info["final_obs"], done=next_state.done, reward_odd=reward_odd)
        replay = buffer.insert(ts.replay, transition)
        if cfg_t.updates_per_step > 0:
            agent, update_metrics = jax.lax.cond(learning, learn, skip_learning, ts.agent, replay, key_learn)
        else:
            agent, update_metrics = ts.agent, {}

        finished = (next_state.done + next_state.truncation) > 0  # (num_envs,)
        episode_return = ts.episode_return + next_state.reward
        metrics = dict(
            finished=finished,
            episode_return=episode_return,
            episode_q0=episode_q0,
            episode_length=env_state.info["step"] + 1,
            terminated=next_state.done > 0,
            reward=jnp.mean(next_state.reward),
            terms={k: jnp.mean(v) for k, v in next_state.metrics.items() if k.startswith("reward/")},
            nonfinite_resets=jnp.sum(next_state.metrics["env/nonfinite_resets"]),
            explore=explore_metrics,
            update=update_metrics,
        )
        ts = TrainState(
            agent=agent, env_state=next_state, noise=noise_state, replay=replay,
            episode_return=jnp.where(finished, 0.0, episode_return), episode_q0=episode_q0,
            iteration=ts.iteration + 1, rng=rng)
        return ts, metrics

    def chunk(ts: TrainState):
        def iteration(ts, _):
            # All seeds insert the same number of transitions, so seed 0's buffer size decides
            # the warm-up for all; an unbatched predicate keeps lax.cond a real branch under vmap.
            learning = ts.replay.size[0] >= warmup
            ts, metrics = jax.vmap(lambda t: iterate(t, learning))(ts)
            return ts, ChunkMetrics(learning=learning, **metrics)

        return jax.lax.scan(iteration, ts, None, length=cfg_t.chunk_iterations)

    return TrainFns(
        init=jax.jit(jax.vmap(init_one)),
        chunk=jax.jit(chunk, donate_argnums=0),
        env=env, learner=learner, buffer=buffer)
