"""DDPG update: critic regression, actor ascent, soft targets, L2 term, truncation vs termination."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from bipedjax.config import AgentConfig, Config
from bipedjax.ddpg import DDPG
from learner_batches import ACT, N, OBS, random_batch as _batch

KEY = jax.random.PRNGKey(99)  # the update's key (DDPG draws nothing with it)
CFG = AgentConfig(actor_hidden=(32, 32), critic_hidden=(32, 32), batch_size=N, normalize_observations=False,
                  actor_mirror_loss=0.0)  # the learner's own parts; each test turns on what it tests


@pytest.fixture(scope="module")
def learner():
    return DDPG(Config(agent=CFG), OBS, ACT)


@pytest.fixture(scope="module")
def update(learner):
    return jax.jit(learner.update)


def test_critic_loss_decreases_on_a_fixed_batch(learner):
    learner = DDPG(Config(agent=dataclasses.replace(CFG, discount=0.0)), OBS, ACT)  # target = r: plain regression
    state = learner.init(jax.random.PRNGKey(0))
    batch = _batch(jax.random.PRNGKey(1))

    def body(state, _):
        return learner.update(state, batch, KEY)

    _, metrics = jax.jit(lambda s: jax.lax.scan(body, s, None, length=200))(state)
    losses = np.asarray(metrics["losses/critic"])
    assert losses[-1] < 0.2 * losses[0]
    assert np.all(np.isfinite(np.asarray(metrics["losses/actor"])))


def test_actor_gradient_ascends_q(learner, update):
    state = learner.init(jax.random.PRNGKey(2))
    batch = _batch(jax.random.PRNGKey(3))

    def mean_q(actor_params):
        return jnp.mean(learner.q_value(state.critic_params, batch.obs, learner.policy(actor_params, batch.obs)))

    grads = jax.grad(lambda p: learner.actor_loss(p, state.critic_params, batch)[0])(state.actor_params)
    stepped = jax.tree.map(lambda p, g: p - 1e-2 * g, state.actor_params, grads)
    assert float(mean_q(stepped)) > float(mean_q(state.actor_params))
    # and the real update (Adam) does too, judged against the updated critic it used
    new, _ = update(state, batch, KEY)
    q_after = jnp.mean(learner.q_value(new.critic_params, batch.obs, learner.policy(new.actor_params, batch.obs)))
    q_before = jnp.mean(learner.q_value(new.critic_params, batch.obs, learner.policy(state.actor_params, batch.obs)))
    assert float(q_after) > float(q_before)


def test_soft_target_update(learner, update):
    state = learner.init(jax.random.PRNGKey(4))
    # make the targets differ from the online nets first
    state = state.replace(target_critic_params=jax.tree.map(lambda x: x + 1.0, state.target_critic_params),
                          target_actor_params=jax.tree.map(lambda x: x - 1.0, state.target_actor_params))
    new, _ = update(state, _batch(jax.random.PRNGKey(5)), KEY)
    tau = CFG.tau
    for online, old_t, new_t in ((new.critic_params, state.target_critic_params, new.target_critic_params),
                                 (new.actor_params, state.target_actor_params, new.target_actor_params)):
        expected = jax.tree.map(lambda o, t: tau * o + (1 - tau) * t, online, old_t)
        jax.tree.map(lambda e, n: np.testing.assert_allclose(n, e, rtol=1e-6, atol=1e-7), expected, new_t)
    assert int(new.updates) == 1


def test_truncation_bootstraps_termination_does_not(learner):
    state = learner.init(jax.random.PRNGKey(6))
    state = state.replace(target_critic_params=jax.tree.map(lambda x: x + 0.1, state.target_critic_params))
    batch = _batch(jax.random.PRNGKey(7), done=jnp.zeros(N))  # a time limit: done = 0, next_obs = final obs
    next_q = learner.q_value(state.target_critic_params, batch.next_obs,
                             learner.policy(state.target_actor_params, batch.next_obs))
    assert np.all(np.abs(next_q) > 1e-3)
    np.testing.assert_allclose(learner.critic_target(state, batch), batch.reward + CFG.discount * next_q, rtol=1e-6)
    fallen = batch.replace(done=jnp.ones(N))
    np.testing.assert_allclose(learner.critic_target(state, fallen), batch.reward, rtol=1e-6)


def test_l2_is_an_explicit_loss_term(learner):
    state = learner.init(jax.random.PRNGKey(8))
    batch = _batch(jax.random.PRNGKey(9))
    target = learner.critic_target(state, batch)
    loss, aux = learner.critic_loss(state.critic_params, target, batch)
    kernels = sum(float(jnp.sum(x**2)) for path, x in jax.tree_util.tree_flatten_with_path(state.critic_params)[0]
                  if path[-1].key == "kernel")
    np.testing.assert_allclose(float(loss) - float(aux.td_loss), 0.5 * CFG.critic_l2 * kernels, rtol=1e-4)


def test_huber_critic_loss_is_the_squared_error_within_delta_and_linear_beyond(learner):
    state = learner.init(jax.random.PRNGKey(8))
    batch = _batch(jax.random.PRNGKey(9))
    q = learner.q_value(state.critic_params, batch.obs, batch.action)
    error = jnp.where(jnp.arange(N) % 2 == 0, 0.5, -40.0)  # half the rows inside delta, half far out
    target = q + error
    huber = DDPG(Config(agent=dataclasses.replace(CFG, critic_huber_delta=1.0)), OBS, ACT)
    squared, aux = learner.critic_loss(state.critic_params, target, batch)
    robust, robust_aux = huber.critic_loss(state.critic_params, target, batch)
    l2 = float(squared) - float(aux.td_loss)
    np.testing.assert_allclose(float(aux.td_loss), (0.25 + 1600.0) / 2, rtol=1e-4)
    np.testing.assert_allclose(float(robust_aux.td_loss), float(aux.td_loss), rtol=1e-6)  # it logs the squared error
    np.testing.assert_allclose(float(robust) - l2, (0.25 + (2 * 40.0 - 1.0)) / 2, rtol=1e-4)
    with pytest.raises(ValueError, match="critic_huber_delta"):
        dataclasses.replace(CFG, critic_huber_delta=-1.0).validate()
    with pytest.raises(ValueError, match="td3c51"):
        Config(agent=dataclasses.replace(CFG, algo="td3c51", critic_huber_delta=1.0)).validate()  # td3c51 refuses it


def test_gradient_clipping_uses_the_global_norm():
    learner = DDPG(Config(agent=dataclasses.replace(CFG, grad_clip=0.5)), OBS, ACT)
    params = learner.init(jax.random.PRNGKey(10)).critic_params
    grads = jax.tree.map(lambda x: 1e3 * jnp.ones_like(x), params)
    _, (_, adam_state) = learner.critic_opt.update(grads, learner.critic_opt.init(params), params)
    # Adam's first moment after one step is (1 - b1) x the clipped gradient, of global norm 0.5
    np.testing.assert_allclose(optax.tree.norm(adam_state[0].mu), 0.1 * 0.5, rtol=1e-5)


def test_policy_average_is_the_policy_and_follows_the_actor():
    cfg = dataclasses.replace(CFG, policy_average=0.25)
    learner = DDPG(Config(agent=cfg), OBS, ACT)
    state = learner.init(jax.random.PRNGKey(20))
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(state.average_actor_params),
                                                    jax.tree.leaves(state.actor_params)))
    new, _ = jax.jit(learner.update)(state, _batch(jax.random.PRNGKey(21)), KEY)
    expected = jax.tree.map(lambda avg, actor: 0.75 * avg + 0.25 * actor, state.average_actor_params, new.actor_params)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7), new.average_actor_params, expected)
    assert learner.policy_params(new) is new.average_actor_params  # what evaluation and checkpoints use
    assert learner.acting_params(new) is new.actor_params  # exploration stays with the online actor
    acting = DDPG(Config(agent=dataclasses.replace(cfg, act_with_average=True)), OBS, ACT)
    assert acting.acting_params(new) is new.average_actor_params
    # off (the default): no average in the state, the online actor is the policy
    plain = DDPG(Config(agent=CFG), OBS, ACT).init(jax.random.PRNGKey(20))
    assert plain.average_actor_params is None


def test_observation_normalization_keeps_running_statistics_and_is_part_of_the_policy():
    from bipedjax.ddpg import ObsStats

    stats = ObsStats.initial(OBS)
    a, b = _batch(jax.random.PRNGKey(30)), _batch(jax.random.PRNGKey(31))
    both = np.concatenate([np.asarray(a.obs), np.asarray(b.obs)])
    stats = stats.add(a.obs).add(b.obs)
    np.testing.assert_allclose(np.asarray(stats.mean), both.mean(0), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(np.asarray(stats.var), both.var(0), rtol=1e-3, atol=1e-5)

    learner = DDPG(Config(agent=dataclasses.replace(CFG, normalize_observations=True)), OBS, ACT)
    state = learner.init(jax.random.PRNGKey(32))
    new, metrics = jax.jit(learner.update)(state, a, KEY)
    assert float(new.obs_stats.count) == pytest.approx(N, rel=1e-3) and np.isfinite(float(metrics["losses/critic"]))
    obs = 5.0 * np.asarray(b.obs)
    expected = learner.act(new.actor_params, np.clip((obs - new.obs_stats.mean) / np.sqrt(new.obs_stats.var + 1e-6),
                                                     -10, 10))
    np.testing.assert_allclose(learner.policy(learner.policy_params(new), obs), expected, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("algo", ["ddpg", "td3"])
def test_actor_mirror_loss_adds_the_mirror_error_and_makes_the_actor_its_own_mirror(algo):
    from bipedjax.learner import Mirror
    from bipedjax.learners import LEARNERS
    from bipedjax.task import mirror_action, mirror_obs

    def make(weight):
        return LEARNERS[algo](Config(agent=dataclasses.replace(CFG, actor_mirror_loss=weight, actor_lr=3e-3,
                                                                     actor_final_init=0.5)), OBS, ACT,
                               mirror=Mirror(mirror_obs, mirror_action))

    plain, weighted = make(0.0), make(4.0)
    state = plain.init(jax.random.PRNGKey(5))
    batch = _batch(jax.random.PRNGKey(6))
    critic = plain.actor_critic_params(state)
    loss, (pg,) = plain.actor_loss(state.actor_params, critic, batch)
    loss_w, (pg_w, error) = weighted.actor_loss(state.actor_params, critic, batch)
    # by hand: the actor on the mirrored states against the mirrored actions
    action = np.asarray(plain.policy(state.actor_params, batch.obs))
    on_mirror = np.asarray(plain.policy(state.actor_params, mirror_obs(batch.obs)))
    by_hand = np.mean(np.sum((on_mirror - np.asarray(mirror_action(action))) ** 2, axis=-1))
    assert float(error) == pytest.approx(by_hand, rel=1e-5) and by_hand > 1e-2
    assert float(pg_w) == pytest.approx(float(pg)) and float(loss_w) == pytest.approx(float(loss) + 4.0 * by_hand, rel=1e-5)

    def train(learner):
        def body(state, _):
            return learner.update(state, batch, KEY)
        return jax.jit(lambda s: jax.lax.scan(body, s, None, length=100))(state)

    (plain_state, plain_metrics), (mirror_state, mirror_metrics) = train(plain), train(weighted)
    assert "losses/actor_mirror" in mirror_metrics and "losses/actor_mirror" not in plain_metrics
    after = float(weighted.mirror_error(mirror_state.actor_params, batch.obs))
    without = float(weighted.mirror_error(plain_state.actor_params, batch.obs))
    assert after < 0.2 * without, (after, without)


def test_actor_mirror_loss_on_normalized_observations_mirrors_the_raw_observation():
    """With observation normalization the actor sees normalized states: its mirror loss compares
    the policy on the raw state's mirror image with the mirrored policy, as the policy acts."""
    from bipedjax.ddpg import ObsStats
    from bipedjax.learner import Mirror
    from bipedjax.task import mirror_action, mirror_obs

    learner = DDPG(Config(agent=dataclasses.replace(CFG, normalize_observations=True, actor_mirror_loss=1.0,
                                                    actor_final_init=0.5)), OBS, ACT,
                   mirror=Mirror(mirror_obs, mirror_action))
    raw = _batch(jax.random.PRNGKey(40))
    raw = raw.replace(obs=1.0 + 0.5 * raw.obs, next_obs=1.0 + 0.5 * raw.next_obs)  # stats far from (0, 1)
    state = learner.init(jax.random.PRNGKey(41))
    state = state.replace(obs_stats=ObsStats.initial(OBS).add(raw.obs))
    state, seen = learner.prepare(state, raw)
    _, (_, error) = learner.actor_loss(state.actor_params, state.critic_params, seen, state.obs_stats)
    policy = learner.policy_params(state)  # raw observations in, as evaluation and acting use it
    by_hand = np.mean(np.sum((np.asarray(learner.policy(policy, mirror_obs(raw.obs)))
                              - np.asarray(mirror_action(learner.policy(policy, raw.obs)))) ** 2, axis=-1))
    assert float(error) == pytest.approx(by_hand, rel=1e-4) and by_hand > 1e-2
    # mirroring the normalized vector as if it were raw is another, wrong, number
    naive = float(learner.mirror_error(state.actor_params, seen.obs))
    assert abs(naive - by_hand) > 0.05 * by_hand
    # and the trainer's update passes the statistics: the loss it logs is the same
    _, metrics = learner.actor_update(state, seen)
    assert float(metrics["losses/actor_mirror"]) == pytest.approx(by_hand, rel=1e-4)


def test_actor_mirror_loss_without_the_tasks_mirror_maps_is_refused():
    learner = DDPG(Config(agent=dataclasses.replace(CFG, actor_mirror_loss=1.0)), OBS, ACT)
    state = learner.init(jax.random.PRNGKey(7))
    with pytest.raises(ValueError, match="needs the task's mirror maps"):
        learner.actor_loss(state.actor_params, state.critic_params, _batch(jax.random.PRNGKey(8)))


def test_lr_annealing_is_adam_at_the_scheduled_fraction_with_the_same_state():
    # 64 envs x 4 updates: 16 agent steps per critic update after a warm-up of 1,000 steps;
    # annealed from 2,600 agent steps (critic update 100) to a quarter over 1,600 (update 200)
    train = dataclasses.replace(Config().train, num_envs=64, updates_per_step=4, warmup_steps=1_000,
                                lr_anneal_to=0.25, lr_anneal_start=2_600, lr_anneal_steps=1_600)
    annealed = DDPG(Config(agent=CFG, train=train), OBS, ACT)
    plain = DDPG(Config(agent=CFG, train=dataclasses.replace(train, lr_anneal_to=1.0)), OBS, ACT)
    params = plain.init(jax.random.PRNGKey(11)).critic_params
    grads = jax.tree.map(lambda x: jnp.full_like(x, 0.3), params)
    state = plain.critic_opt.init(params)
    assert jax.tree.structure(annealed.critic_opt.init(params)) == jax.tree.structure(state)
    for count, fraction in ((0, 1.0), (99, 1.0), (149, 0.625), (199, 0.25), (5_000, 0.25)):
        at = (state[0], (state[1][0]._replace(count=jnp.asarray(count, jnp.int32)),) + tuple(state[1][1:]))
        step_plain, _ = plain.critic_opt.update(grads, at, params)
        step_annealed, new_state = annealed.critic_opt.update(grads, at, params)
        assert int(new_state[1][0].count) == count + 1
        for a, p in zip(jax.tree.leaves(step_annealed), jax.tree.leaves(step_plain)):
            np.testing.assert_allclose(a, fraction * p, rtol=1e-6)
    # TD3's actor steps once per policy_delay (2) critic updates: 32 agent steps per actor update,
    # so actor update 75 is at 3,400 agent steps, half-way
    from bipedjax.td3 import TD3
    td3 = TD3(Config(agent=CFG, train=train), OBS, ACT)
    actor = td3.init(jax.random.PRNGKey(12)).actor_params
    state = td3.actor_opt.init(actor)
    state = (state[0], (state[1][0]._replace(count=jnp.asarray(74, jnp.int32)),) + tuple(state[1][1:]))
    ones = jax.tree.map(jnp.ones_like, actor)
    annealed_step, _ = td3.actor_opt.update(ones, state, actor)
    plain_step, _ = TD3(Config(agent=CFG, train=dataclasses.replace(train, lr_anneal_to=1.0)), OBS, ACT
                        ).actor_opt.update(ones, state, actor)
    np.testing.assert_allclose(jax.tree.leaves(annealed_step)[0], 0.625 * jax.tree.leaves(plain_step)[0], rtol=1e-6)
