"""TD3: clipped double-Q target, target smoothing, twin critics on one target, the delayed actor,
the grouped `learn`, and a resume that may not switch the algorithm."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bipedjax import trainer
from bipedjax.config import AgentConfig, Config, ConfigError
from bipedjax.config_io import replace_path
from bipedjax.ddpg import DDPG
from bipedjax.learner import update_key
from bipedjax.learners import bounds_td_target
from bipedjax.td3 import TD3, first_critic
from learner_batches import ACT, N, OBS, random_batch as _batch
from trainer_tiny import tiny_config

CFG = Config(agent=AgentConfig(algo="td3", actor_hidden=(32, 32), critic_hidden=(32, 32), batch_size=N,
                              normalize_observations=False, actor_mirror_loss=0.0))


def _leaves_equal(a, b):
    return all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


@pytest.fixture(scope="module")
def learner():
    return TD3(CFG, OBS, ACT)


@pytest.fixture(scope="module")
def update(learner):
    return jax.jit(learner.update)


def test_twin_critics_are_stacked_and_differ(learner):
    state = learner.init(jax.random.PRNGKey(0))
    kernel = state.critic_params["params"]["obs_0"]["kernel"]
    assert kernel.shape[0] == 2 and not np.array_equal(kernel[0], kernel[1])
    assert jax.tree.leaves(state.critic_opt_state)[0].shape[:1] == (2,)  # one Adam state per critic


def test_target_is_the_minimum_of_the_two_target_critics(learner):
    state = learner.init(jax.random.PRNGKey(1))
    batch = _batch(jax.random.PRNGKey(2))
    key = jax.random.PRNGKey(3)
    # critic 2's target sits 0.5 above critic 1's everywhere (its output bias), so min = critic 1
    bias = state.target_critic_params["params"]["out"]["bias"]
    shifted = jax.tree.map(lambda x: x, state.target_critic_params)
    shifted["params"]["out"]["bias"] = bias.at[1].set(bias[0] + 0.5)
    for k in ("obs_0", "obs_1", "action", "out"):
        shifted["params"][k]["kernel"] = shifted["params"][k]["kernel"].at[1].set(shifted["params"][k]["kernel"][0])
        if k != "out":
            shifted["params"][k]["bias"] = shifted["params"][k]["bias"].at[1].set(shifted["params"][k]["bias"][0])
    state = state.replace(target_critic_params=shifted)
    action = learner.smoothed_target_action(state.target_actor_params, batch.next_obs, key)
    q = learner.q_values(state.target_critic_params, batch.next_obs, action)
    np.testing.assert_allclose(q[1] - q[0], 0.5, rtol=1e-5)
    expected = batch.reward + CFG.agent.discount * (1 - batch.done) * q[0]
    np.testing.assert_allclose(learner.critic_target(state, batch, key), expected, rtol=1e-6)
    # and the other way round: the minimum picks critic 2 where it is lower
    swapped = state.replace(target_critic_params=jax.tree.map(lambda x: x[::-1], shifted))
    np.testing.assert_allclose(learner.critic_target(swapped, batch, key), expected, rtol=1e-6)


@pytest.mark.parametrize("algo", ["ddpg", "td3"])
def test_critic_target_range_clips_the_target_and_nothing_else(algo):
    config = Config(agent=dataclasses.replace(CFG.agent, algo=algo, critic_target_range=()))
    free = (DDPG if algo == "ddpg" else TD3)(config, OBS, ACT)
    state = free.init(jax.random.PRNGKey(1))
    batch = _batch(jax.random.PRNGKey(2))
    key = jax.random.PRNGKey(3)
    target = np.asarray(free.critic_target(state, batch, key))
    low, high = np.percentile(target, [25, 75])  # a range half the rows fall outside of
    bounded = (DDPG if algo == "ddpg" else TD3)(
        Config(agent=dataclasses.replace(config.agent, critic_target_range=(float(low), float(high)),
                                         critic_target_range_from=0)), OBS, ACT)
    np.testing.assert_allclose(bounded.critic_target(state, batch, key), np.clip(target, low, high), rtol=1e-6)
    assert np.mean((target < low) | (target > high)) >= 0.4
    for bad in ((1.0,), (2.0, 1.0), (0.0, float("inf"))):
        with pytest.raises(ConfigError, match="critic_target_range"):
            dataclasses.replace(config.agent, critic_target_range=bad).validate()
    with pytest.raises(ConfigError, match="td3c51"):
        Config(agent=dataclasses.replace(config.agent, algo="td3c51", critic_target_range=(-1.0, 1.0))).validate()


@pytest.mark.parametrize("algo", ["ddpg", "td3"])
def test_critic_target_range_from_bounds_the_target_once_the_run_has_taken_that_many_agent_steps(algo):
    # 64 envs, 2 updates per iteration, 1,000 warm-up steps: update u comes at 1,000 + 32 u agent steps
    train = dataclasses.replace(CFG.train, num_envs=64, updates_per_step=2, warmup_steps=1_000, total_steps=100_000)
    make = DDPG if algo == "ddpg" else TD3
    free = make(Config(agent=dataclasses.replace(CFG.agent, algo=algo, critic_target_range=()), train=train), OBS, ACT)
    state = free.init(jax.random.PRNGKey(1))
    batch, key = _batch(jax.random.PRNGKey(2)), jax.random.PRNGKey(3)
    target = np.asarray(free.critic_target(state, batch, key))
    low, high = (float(x) for x in np.percentile(target, [25, 75]))

    def gated(start, total_steps=100_000):
        agent = dataclasses.replace(CFG.agent, algo=algo, critic_target_range=(low, high),
                                    critic_target_range_from=start)
        return make(Config(agent=agent, train=dataclasses.replace(train, total_steps=total_steps)), OBS, ACT)

    at = jax.jit(lambda learner, updates: learner.critic_target(state.replace(updates=jnp.int32(updates)), batch, key),
                 static_argnums=0)
    clipped = np.clip(target, low, high)
    bound = gated(50_000)  # from update (50,000 - 1,000) / 32 = 1,531.25 on: the first bounded one is 1,532
    for updates, expected in ((0, target), (1_531, target), (1_532, clipped), (3_000, clipped)):
        np.testing.assert_allclose(at(bound, updates), expected, rtol=1e-6, err_msg=f"update {updates}")
    # within the warm-up: bounded from the first update
    np.testing.assert_allclose(at(gated(0), 0), clipped, rtol=1e-6)
    # a bound that starts at or past the budget never applies: that run is the unbounded one
    np.testing.assert_allclose(at(gated(100_000), 10**6), target, rtol=1e-6)
    with pytest.raises(ConfigError, match="critic_target_range_from"):
        dataclasses.replace(CFG.agent, critic_target_range_from=-1).validate()
    # td3c51's support bounds its critic: it ignores the default range and refuses another
    Config(agent=dataclasses.replace(CFG.agent, algo="td3c51")).validate()
    past_budget = replace_path(Config(), "train.total_steps", 4_000_000)
    assert bounds_td_target(past_budget) and not bounds_td_target(Config())  # the default: past 2.0M only
    assert not bounds_td_target(replace_path(past_budget, "agent.algo", "td3c51"))


def test_smoothing_noise_is_clipped_and_actions_stay_in_range():
    wide = TD3(replace_path(replace_path(CFG, "algos.td3.target_noise", 10.0), "algos.td3.target_noise_clip", 0.3),
               OBS, ACT)
    state = wide.init(jax.random.PRNGKey(4))
    obs = jax.random.normal(jax.random.PRNGKey(5), (4096, OBS))
    mu = np.asarray(wide.policy(state.target_actor_params, obs))  # near 0: small final layer
    a = np.asarray(wide.smoothed_target_action(state.target_actor_params, obs, jax.random.PRNGKey(6)))
    assert np.all(np.abs(a - mu) <= 0.3 + 1e-6) and np.abs(a - mu).max() > 0.29  # clipped at +-c, and reached
    big = jax.tree.map(lambda x: 1e3 * x, state.target_actor_params)  # a saturating actor
    mu_big = np.asarray(wide.policy(big, obs))
    a = np.asarray(wide.smoothed_target_action(big, obs, jax.random.PRNGKey(7)))
    assert a.min() >= -1.0 and a.max() <= 1.0 and np.all(np.abs(a - mu_big) <= 0.3 + 1e-6)
    # where mu' = +-1, noise pushing outwards is clipped back to +-1 (about half the draws)
    saturated = np.abs(mu_big) == 1.0
    assert saturated.mean() > 0.5 and np.mean(np.abs(a[saturated]) == 1.0) == pytest.approx(0.5, abs=0.05)
    # the default smoothing is sigma 0.2, clipped at 0.5
    td3 = TD3(CFG, OBS, ACT)
    noise = np.asarray(td3.smoothed_target_action(state.target_actor_params, obs, jax.random.PRNGKey(8))) - mu
    assert np.std(noise) == pytest.approx(0.2, rel=0.1) and np.abs(noise).max() <= 0.5 + 1e-6


def test_both_critics_regress_on_the_same_target(learner):
    state = learner.init(jax.random.PRNGKey(9))
    batch = _batch(jax.random.PRNGKey(10))
    key = jax.random.PRNGKey(11)
    new, metrics = learner.critic_update(state, batch, key)
    y = learner.critic_target(state, batch, key)
    ddpg = DDPG(CFG, OBS, ACT)  # DDPG's own critic step, on each critic with the one target y
    for i in range(2):
        params_i = jax.tree.map(lambda x: x[i], state.critic_params)
        opt_i = jax.tree.map(lambda x: x[i], state.critic_opt_state)
        expected, _, _ = ddpg.critic_step(params_i, opt_i, y, batch)
        got = jax.tree.map(lambda x: x[i], new.critic_params)
        jax.tree.map(lambda e, g: np.testing.assert_allclose(g, e, rtol=1e-5, atol=1e-7), expected, got)
    assert set(metrics) >= {"losses/critic", "q/mean", "q/mean_2", "q/target", "q/target_gap"}
    assert float(metrics["q/target_gap"]) > 0


def test_actor_and_targets_move_only_every_policy_delay_updates(learner, update):
    state = learner.init(jax.random.PRNGKey(12))
    for i in range(1, 5):
        before = state
        key = jax.random.PRNGKey(100 + i)
        state, metrics = update(state, _batch(key), update_key(key))
        assert int(state.updates) == i
        assert not _leaves_equal(state.critic_params, before.critic_params)  # critics: every update
        moved = i % CFG.algos.td3.policy_delay == 0
        for name in ("actor_params", "target_actor_params", "target_critic_params", "actor_opt_state"):
            assert _leaves_equal(getattr(state, name), getattr(before, name)) != moved, (i, name)
        assert np.isnan(float(metrics["losses/actor"])) != moved


def test_grouped_learn_equals_calling_update_in_turn(learner, update):
    state = learner.init(jax.random.PRNGKey(13))
    keys = jax.random.split(jax.random.PRNGKey(14), 4)
    grouped, metrics = jax.jit(lambda s, k: learner.learn(s, _batch, k))(state, keys)
    one_by_one = state
    actor_losses = []
    for k in keys:
        one_by_one, m = update(one_by_one, _batch(k), update_key(k))
        actor_losses.append(float(m["losses/actor"]))
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6), grouped, one_by_one)
    assert int(grouped.updates) == 4
    assert float(metrics["losses/actor"]) == pytest.approx(np.nanmean(actor_losses), rel=1e-5)
    with pytest.raises(ValueError, match="multiple of policy_delay"):
        learner.learn(state, _batch, keys[:3])


def test_critic_value_is_the_first_critic(learner):
    state = learner.init(jax.random.PRNGKey(15))
    batch = _batch(jax.random.PRNGKey(16))
    np.testing.assert_array_equal(learner.critic_value(state, batch.obs, batch.action),
                                  learner.q_value(first_critic(state.critic_params), batch.obs, batch.action))


def test_delay_must_divide_the_updates_per_iteration(tmp_path):
    config = replace_path(tiny_config(tmp_path, updates_per_step=3), "agent.algo", "td3")
    with pytest.raises(ConfigError, match="policy_delay.*updates_per_step"):
        config.validate()


def _td3_config(ckpt_dir, chunks, **train):
    return replace_path(tiny_config(ckpt_dir, chunks=chunks, updates_per_step=2, **train), "agent.algo", "td3")


@pytest.mark.e2e
def test_a_resume_may_not_switch_the_algorithm(tmp_path):
    # training, checkpoints, resume and loading are the learner conformance suite's (test_learners.py)
    run_dir = tmp_path / "td3"
    trainer.run(_td3_config(run_dir, chunks=1), verbose=False)
    ddpg = replace_path(tiny_config(run_dir, chunks=2, updates_per_step=2, resume=str(run_dir)), "agent.algo", "ddpg")
    with pytest.raises(ConfigError, match="agent.algo \\(saved 'td3', now 'ddpg'\\)"):
        trainer.run(ddpg, verbose=False)
