"""The update built from the losses (`bipedjax.agents.learner`): DDPG, TD3 and td3c51 through one
builder. Soft targets, the delayed actor, the grouped `learn`, the averaged actor, observation
normalization, the optimizers (global-norm clipping, the learning-rate schedule), the protocol
every learner keeps, and the data-parallel update."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from bipedjax.agents.learner import make_learner, update_key
from bipedjax.agents.losses import Mirror, first_critic
from bipedjax.agents.normalizer import ObsStats
from bipedjax.agents.optimizers import Clock, linear_anneal, make_optimizer
from bipedjax.config import ALGOS, AgentConfig, ConfigError, ExplorationConfig
from bipedjax.envs.task import mirror_action, mirror_obs
from learner_batches import ACT, N, OBS, random_batch

AGENT = AgentConfig(actor_hidden=(32, 32), critic_hidden=(32, 32), batch_size=N, normalize_observations=False,
                    actor_mirror_loss=0.0, critic_target_range=())
KEY = jax.random.PRNGKey(99)


def learner_of(algo="ddpg", exploration=ExplorationConfig(), **agent):
    return make_learner(dataclasses.replace(AGENT, algo=algo, **agent), exploration, 0.025, OBS, ACT,
                        mirror=Mirror(mirror_obs, mirror_action))


def _equal(a, b):
    return all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def _scan(learner, state, batch, length):
    def body(state, key):
        return learner.update(state, batch, key)

    return jax.jit(lambda s: jax.lax.scan(body, s, jax.random.split(KEY, length)))(state)


@pytest.mark.parametrize("algo", ALGOS)
def test_the_critic_fits_a_fixed_batch(algo):
    learner = learner_of(algo, discount=0.0, critic_lr=3e-3, num_atoms=21, v_min=-4.0, v_max=4.0)  # target = r
    state = learner.init(jax.random.PRNGKey(0))
    batch = random_batch(jax.random.PRNGKey(1))
    final, metrics = _scan(learner, state, batch, 200)
    losses = np.asarray(metrics["losses/critic"])
    assert losses[-1] < 0.5 * losses[0]
    error = lambda s: float(jnp.mean(jnp.abs(learner.critic_value(s, batch.obs, batch.action) - batch.reward)))  # noqa: E731
    assert error(final) < 0.3 * error(state)


def test_soft_targets_follow_the_online_networks():
    learner = learner_of("ddpg")
    state = learner.init(jax.random.PRNGKey(4))
    state = state.replace(target_critic_params=jax.tree.map(lambda x: x + 1.0, state.target_critic_params),
                          target_actor_params=jax.tree.map(lambda x: x - 1.0, state.target_actor_params))
    new, _ = jax.jit(learner.update)(state, random_batch(jax.random.PRNGKey(5)), KEY)
    tau = AGENT.tau
    for online, old_t, new_t in ((new.critic_params, state.target_critic_params, new.target_critic_params),
                                 (new.actor_params, state.target_actor_params, new.target_actor_params)):
        expected = jax.tree.map(lambda o, t: tau * o + (1 - tau) * t, online, old_t)
        jax.tree.map(lambda e, n: np.testing.assert_allclose(n, e, rtol=1e-6, atol=1e-7), expected, new_t)
    assert int(new.updates) == 1


def test_both_twins_step_towards_the_one_target_with_their_own_optimizer():
    td3 = learner_of("td3")
    state = td3.init(jax.random.PRNGKey(9))
    batch = random_batch(jax.random.PRNGKey(10))
    key = jax.random.PRNGKey(11)
    new, metrics = jax.jit(td3.update)(state, batch, key)
    target, _ = td3.losses.target(state, batch, key)
    critic_opt = make_optimizer(AGENT.critic_lr, AGENT.grad_clip)
    for i in range(2):
        params_i = jax.tree.map(lambda x: x[i], state.critic_params)
        grads = jax.grad(lambda p: td3.losses.critic_loss(p, target, batch)[0])(params_i)
        updates, _ = critic_opt.update(grads, jax.tree.map(lambda x: x[i], state.critic_opt_state), params_i)
        expected = optax.apply_updates(params_i, updates)
        jax.tree.map(lambda e, g: np.testing.assert_allclose(g, e, rtol=1e-5, atol=1e-7), expected,
                     jax.tree.map(lambda x: x[i], new.critic_params))
    assert set(metrics) >= {"losses/critic", "q/mean", "q/mean_2", "q/target", "q/target_gap"}
    assert float(metrics["q/target_gap"]) > 0
    np.testing.assert_array_equal(td3.critic_value(state, batch.obs, batch.action),
                                  td3.losses.q_value(first_critic(state.critic_params, 2), batch.obs, batch.action))


def test_the_actor_and_targets_move_every_policy_delay_updates():
    td3 = learner_of("td3")
    update = jax.jit(td3.update)
    state = td3.init(jax.random.PRNGKey(12))
    for i in range(1, 5):
        before = state
        key = jax.random.PRNGKey(100 + i)
        state, metrics = update(state, random_batch(key), update_key(key))
        assert int(state.updates) == i and not _equal(state.critic_params, before.critic_params)
        moved = i % AGENT.policy_delay == 0
        for name in ("actor_params", "target_actor_params", "target_critic_params", "actor_opt_state"):
            assert _equal(getattr(state, name), getattr(before, name)) != moved, (i, name)
        assert np.isnan(float(metrics["losses/actor"])) != moved


@pytest.mark.parametrize("algo", ["td3", "td3c51"])
def test_the_grouped_learn_equals_calling_update_in_turn(algo):
    learner = learner_of(algo)
    state = learner.init(jax.random.PRNGKey(13))
    keys = jax.random.split(jax.random.PRNGKey(14), 4)
    grouped, metrics = jax.jit(lambda s, k: learner.learn(s, random_batch, k))(state, keys)
    one_by_one, actor_losses = state, []
    update = jax.jit(learner.update)
    for k in keys:
        one_by_one, m = update(one_by_one, random_batch(k), update_key(k))
        actor_losses.append(float(m["losses/actor"]))
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5), grouped, one_by_one)
    assert int(grouped.updates) == 4
    assert float(metrics["losses/actor"]) == pytest.approx(np.nanmean(actor_losses), rel=1e-5)
    with pytest.raises(ValueError, match="multiple of policy_delay"):
        learner.learn(state, random_batch, keys[:3])


def test_the_delay_must_divide_the_updates_per_iteration():
    from bipedjax.config import Config
    from bipedjax.config.io import replace_paths

    with pytest.raises(ConfigError, match="policy_delay.*updates_per_step"):
        replace_paths(Config(), {"train.updates_per_step": 3}).validate()
    replace_paths(Config(), {"train.updates_per_step": 3, "agent.algo": "ddpg"}).validate()  # DDPG has no delay


def test_the_averaged_actor_is_the_policy_and_follows_the_actor():
    learner = learner_of("ddpg", policy_average=0.25)
    state = learner.init(jax.random.PRNGKey(20))
    assert _equal(state.average_actor_params, state.actor_params)
    new, _ = jax.jit(learner.update)(state, random_batch(jax.random.PRNGKey(21)), KEY)
    expected = jax.tree.map(lambda avg, actor: 0.75 * avg + 0.25 * actor, state.average_actor_params, new.actor_params)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7), new.average_actor_params, expected)
    assert learner.policy_params(new) is new.average_actor_params  # what evaluation and checkpoints use
    # exploration stays with the online actor: without noise it takes the online actor's actions
    quiet = learner_of("ddpg", policy_average=0.25, exploration=ExplorationConfig(noise="none", env_sigma_range=()))
    obs = random_batch(KEY).obs
    explored, _, _ = quiet.explore(new, quiet.explore_init(N), obs, jnp.zeros(N, bool), KEY)
    np.testing.assert_allclose(explored, quiet.losses.act(new.actor_params, obs), rtol=1e-6)
    assert learner_of("ddpg").init(jax.random.PRNGKey(20)).average_actor_params is None  # off: no average kept


def test_observation_normalization_keeps_running_statistics_and_is_part_of_the_policy():
    a, b = random_batch(jax.random.PRNGKey(30)), random_batch(jax.random.PRNGKey(31))
    both = np.concatenate([np.asarray(a.obs), np.asarray(b.obs)])
    stats = ObsStats.initial(OBS).add(a.obs).add(b.obs)
    np.testing.assert_allclose(np.asarray(stats.mean), both.mean(0), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(np.asarray(stats.var), both.var(0), rtol=1e-3, atol=1e-5)
    learner = learner_of("ddpg", normalize_observations=True)
    new, metrics = jax.jit(learner.update)(learner.init(jax.random.PRNGKey(32)), a, KEY)
    assert float(new.obs_stats.count) == pytest.approx(N, rel=1e-3) and np.isfinite(float(metrics["losses/critic"]))
    obs = 5.0 * np.asarray(b.obs)
    normalized = np.clip((obs - new.obs_stats.mean) / np.sqrt(new.obs_stats.var + 1e-6), -10, 10)
    np.testing.assert_allclose(learner.policy(learner.policy_params(new), obs),
                               learner.losses.act(new.actor_params, normalized), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("algo", ["ddpg", "td3"])
def test_the_mirror_loss_makes_the_actor_its_own_mirror_image(algo):
    plain = learner_of(algo, actor_lr=3e-3, final_init=0.5)
    weighted = learner_of(algo, actor_lr=3e-3, final_init=0.5, actor_mirror_loss=4.0)
    state = plain.init(jax.random.PRNGKey(5))
    batch = random_batch(jax.random.PRNGKey(6))
    (plain_state, plain_metrics), (mirror_state, mirror_metrics) = (_scan(x, state, batch, 100)
                                                                    for x in (plain, weighted))
    assert "losses/actor_mirror" in mirror_metrics and "losses/actor_mirror" not in plain_metrics

    def error(actor_params):
        act = plain.losses.act
        return float(jnp.mean(jnp.sum(jnp.square(act(actor_params, mirror_obs(batch.obs))
                                                 - mirror_action(act(actor_params, batch.obs))), -1)))

    assert error(mirror_state.actor_params) < 0.2 * error(plain_state.actor_params)


def test_gradient_clipping_uses_the_global_norm():
    optimizer = make_optimizer(3e-4, 0.5)
    params = learner_of("ddpg").init(jax.random.PRNGKey(10)).critic_params
    grads = jax.tree.map(lambda x: 1e3 * jnp.ones_like(x), params)
    _, (_, adam_state) = optimizer.update(grads, optimizer.init(params), params)
    # Adam's first moment after one step is (1 - b1) x the clipped gradient, of global norm 0.5
    np.testing.assert_allclose(optax.tree.norm(adam_state[0].mu), 0.1 * 0.5, rtol=1e-5)


def test_the_schedule_is_adam_at_its_fraction_of_the_agent_steps_with_the_same_state():
    # 16 agent steps per critic update after a warm-up of 1,000: annealed from 2,600 agent steps
    # (critic update 100) to a quarter over 1,600 (update 200); Adam counts the step it takes
    clock, fraction = Clock(warmup=1_000, per_update=16.0), linear_anneal(2_600, 1_600, 0.25)
    assert linear_anneal(0, 1, 1.0) is None  # constant rates: no schedule at all
    params = learner_of("ddpg").init(jax.random.PRNGKey(11)).critic_params
    base = make_optimizer(3e-4, 1.0)
    annealed = make_optimizer(3e-4, 1.0, fraction=lambda count: fraction(clock.agent_steps(count)))
    state = base.init(params)
    assert jax.tree.structure(annealed.init(params)) == jax.tree.structure(state)  # a resume may change the schedule
    grads = jax.tree.map(lambda x: jnp.full_like(x, 0.3), params)
    for count, expected in ((0, 1.0), (99, 1.0), (149, 0.625), (199, 0.25), (5_000, 0.25)):
        at = (state[0], (state[1][0]._replace(count=jnp.asarray(count, jnp.int32)),) + tuple(state[1][1:]))
        step_plain, _ = base.update(grads, at, params)
        step_annealed, new_state = annealed.update(grads, at, params)
        assert int(new_state[1][0].count) == count + 1
        for a, p in zip(jax.tree.leaves(step_annealed), jax.tree.leaves(step_plain)):
            if expected == 1.0:  # before the start, Adam's step to the last bit (a run that ends there is unchanged)
                np.testing.assert_array_equal(a, p)
            else:
                np.testing.assert_allclose(a, expected * p, rtol=1e-6)
    # the learners build them from the clock: TD3's actor steps once per policy_delay (2) critic
    # updates, 32 agent steps an actor step, so its actor step 75 is at 3,400 agent steps, half-way
    batch = random_batch(KEY)
    for algo, period, count in (("ddpg", 1, 149), ("td3", 2, 74)):
        on, off = (make_learner(dataclasses.replace(AGENT, algo=algo), ExplorationConfig(), 0.025, OBS, ACT,
                                clock=clock, lr_fraction=schedule) for schedule in (fraction, None))
        state = on.init(jax.random.PRNGKey(12))
        opt = state.actor_opt_state
        opt = (opt[0], (opt[1][0]._replace(count=jnp.asarray(count, jnp.int32)),) + tuple(opt[1][1:]))
        state = state.replace(actor_opt_state=opt, updates=jnp.int32(count * period + period - 1))
        moved = [jax.jit(x.update)(state, batch, KEY)[0].actor_params for x in (on, off)]
        step_on, step_off = (jax.tree.leaves(jax.tree.map(lambda n, o: n - o, m, state.actor_params))[0] for m in moved)
        np.testing.assert_allclose(step_on, 0.625 * step_off, rtol=1e-4, atol=1e-9)


@pytest.mark.parametrize("algo", ALGOS)
def test_every_learner_keeps_the_protocol(algo):
    learner = learner_of(algo, normalize_observations=True, actor_mirror_loss=1.0)
    assert learner.name == algo
    state = learner.init(jax.random.PRNGKey(0))
    obs = 3.0 * jax.random.normal(jax.random.PRNGKey(1), (5, OBS))
    action = learner.policy(learner.policy_params(state), obs)
    assert action.shape == (5, ACT) and bool(jnp.all(jnp.abs(action) <= 1.0))
    assert learner.critic_value(state, obs, action).shape == (5,)
    xs = learner.explore_init(5)
    first = jnp.array([True, False, True, False, False])
    explored, xs2, metrics = jax.jit(learner.explore)(state, xs, obs, first, jax.random.PRNGKey(2))
    assert explored.shape == (5, ACT) and bool(jnp.all(jnp.abs(explored) <= 1.0))
    assert jax.tree.structure(xs2) == jax.tree.structure(xs)
    assert all("/" in name and np.isfinite(float(v)) for name, v in metrics.items())
    batch = random_batch(jax.random.PRNGKey(3))
    new, metrics = jax.jit(lambda s, k: learner.learn(s, lambda _: batch, k))(state, jax.random.split(KEY, 2))
    assert jax.tree.structure(new) == jax.tree.structure(state)
    assert {"losses/critic", "losses/actor", "losses/actor_mirror", "q/mean", "q/target"} <= set(metrics)
    assert all("/" in name and np.isfinite(float(v)) for name, v in metrics.items())
    assert not _equal(state, new)


@pytest.mark.e2e  # a 2-device program: the slow tier
@pytest.mark.parametrize("algo, obs_norm", [("td3", True), ("td3c51", False)], ids=["td3-obs-norm", "td3c51-raw"])
def test_data_parallel_updates_match_one_device_on_the_same_global_batch(algo, obs_norm):
    """Built with grad_axis, a learner on 2 devices, each updating on its half of a minibatch,
    takes the same steps as the learner on 1 device and the whole minibatch: the gradient average
    is its optimizers' first link. To float32 summation order: rtol 1e-5. TD3's target smoothing
    is off here (noise 0), since each device would draw it for its own rows; with observation
    normalization each device adds the global minibatch's moments, not its half's. (DDPG's update
    is TD3's with fewer pieces.)"""
    from jax.sharding import Mesh, PartitionSpec as P

    from bipedjax.training.devices import AXIS

    agent = dataclasses.replace(AGENT, algo=algo, target_noise=0.0, normalize_observations=obs_norm)
    one, split = (make_learner(agent, ExplorationConfig(), 0.025, OBS, ACT, grad_axis=axis) for axis in (None, AXIS))
    state = one.init(jax.random.PRNGKey(0))
    batch = random_batch(jax.random.PRNGKey(3))
    keys = jax.random.split(jax.random.PRNGKey(4), 4)  # 4 updates: TD3's actor steps twice

    def learn(learner):
        return lambda s, b, k: learner.learn(s, lambda _: b, k)[0]

    expected = jax.jit(learn(one))(state, batch, keys)
    mesh = Mesh(np.array(jax.devices()[:2]), (AXIS,))  # conftest gives this process 2 XLA host devices
    got = jax.jit(jax.shard_map(learn(split), mesh=mesh, in_specs=(P(), P(AXIS), P()), out_specs=P(),
                                check_vma=False))(state, batch, keys)
    for path, a in jax.tree_util.tree_leaves_with_path(got):
        shards = [np.asarray(s.data) for s in a.addressable_shards]
        assert all(np.array_equal(shards[0], x) for x in shards[1:]), f"{path}: devices disagree"
    for (path, a), b in zip(jax.tree_util.tree_leaves_with_path(got), jax.tree.leaves(expected)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-7, err_msg=str(path))
    # without the average each device would follow its own half: the comparison can fail
    alone = jax.jit(learn(one))(state, jax.tree.map(lambda x: x[: x.shape[0] // 2], batch), keys)
    assert not all(np.allclose(a, b, rtol=1e-5, atol=1e-7) for a, b in zip(jax.tree.leaves(alone),
                                                                             jax.tree.leaves(expected)))
