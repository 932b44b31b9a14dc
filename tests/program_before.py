"""The single-device training program as it was before the device mesh (bipedjax.program at
commit 71e6ab0, `make_train` verbatim but for its name and the learner's API of today): the oracle of the test that a mesh of
one device computes the old program's run bit for bit (tests/test_devices.py). Not used
anywhere else; change it only with a change meant to alter the default run's numbers."""

import jax
import jax.numpy as jnp

from bipedjax.config import Config
from bipedjax.envs.env import BipedEnv
from bipedjax.agents.learner import Learner
from bipedjax.training.program import ChunkMetrics, TrainState, mirror_odd_scales, mirror_transition, training_learner
from bipedjax.agents.replay import ReplayBuffer, ReplayState, Transition


def make_train_before(config: Config, learner: Learner = None):
    """Build the static parts once and return the jitted, seed-vmapped init and chunk."""
    config = config.validate()
    cfg_t = config.train
    env = BipedEnv(config)
    num_envs = cfg_t.num_envs
    obs_size, action_size = env.observation_size, env.action_size
    learner = learner if learner is not None else training_learner(config)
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

        explored, noise_state, explore_metrics = learner.explore(ts.agent, ts.noise, obs, first,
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

    return jax.jit(jax.vmap(init_one)), jax.jit(chunk, donate_argnums=0)
