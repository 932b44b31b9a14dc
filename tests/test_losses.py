"""The learners' pure losses (`bipedjax.agents.losses`): the TD target of DDPG, TD3 (the minimum
of the twins, target smoothing) and td3c51 (the categorical projection), its bound, the critic
and actor losses with their L2 terms and the mirror loss."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bipedjax.agents.learner import make_learner
from bipedjax.agents.losses import Mirror, categorical_projection, first_critic, make_losses
from bipedjax.agents.normalizer import ObsStats
from bipedjax.agents.optimizers import Clock
from bipedjax.config import AgentConfig, ConfigError, ExplorationConfig
from bipedjax.envs.task import mirror_action, mirror_obs
from learner_batches import ACT, N, OBS, random_batch

AGENT = AgentConfig(actor_hidden=(32, 32), critic_hidden=(32, 32), batch_size=N, normalize_observations=False,
                    actor_mirror_loss=0.0, critic_target_range=())  # each test turns on what it tests
KEY = jax.random.PRNGKey(3)


def learner_of(algo="td3", clock=None, **agent):
    return make_learner(dataclasses.replace(AGENT, algo=algo, **agent), ExplorationConfig(), 0.025, OBS, ACT,
                        clock=clock, mirror=Mirror(mirror_obs, mirror_action))


# the TD target ------------------------------------------------------------------------------------
def test_ddpg_target_bootstraps_truncations_and_not_terminations():
    learner = learner_of("ddpg")
    losses = learner.losses
    state = learner.init(jax.random.PRNGKey(6))
    state = state.replace(target_critic_params=jax.tree.map(lambda x: x + 0.1, state.target_critic_params))
    batch = random_batch(jax.random.PRNGKey(7), done=jnp.zeros(N))  # a time limit: done 0, next_obs the final obs
    next_q = losses.q_value(state.target_critic_params, batch.next_obs, losses.act(state.target_actor_params,
                                                                                   batch.next_obs))
    assert np.all(np.abs(next_q) > 1e-3)
    target, gap = losses.target(state, batch, KEY)
    np.testing.assert_allclose(target, batch.reward + AGENT.discount * next_q, rtol=1e-6)
    assert gap is None  # one critic
    fallen, _ = losses.target(state, batch.replace(done=jnp.ones(N)), KEY)
    np.testing.assert_allclose(fallen, batch.reward, rtol=1e-6)


def test_twin_critics_are_stacked_and_the_target_takes_their_minimum():
    learner = learner_of("td3", target_noise=0.0)  # no smoothing: the target action is mu'(s')
    losses = learner.losses
    state = learner.init(jax.random.PRNGKey(0))
    kernel = state.critic_params["params"]["obs_0"]["kernel"]
    assert kernel.shape[0] == 2 and not np.array_equal(kernel[0], kernel[1])
    assert jax.tree.leaves(state.critic_opt_state)[0].shape[:1] == (2,)  # one Adam state per critic
    batch = random_batch(jax.random.PRNGKey(2))
    # critic 2 sits 0.5 above critic 1 everywhere (the same weights, its output bias 0.5 higher)
    twins = jax.tree.map(lambda x: x.at[1].set(x[0]), state.target_critic_params)
    twins["params"]["out"]["bias"] = twins["params"]["out"]["bias"].at[1].add(0.5)
    state = state.replace(target_critic_params=twins)
    q = losses.q_values(twins, batch.next_obs, losses.act(state.target_actor_params, batch.next_obs))  # (N, 2)
    assert q.shape == (N, 2)
    np.testing.assert_allclose(q[:, 1] - q[:, 0], 0.5, rtol=1e-5)
    expected = batch.reward + AGENT.discount * (1 - batch.done) * q[:, 0]
    target, gap = losses.target(state, batch, KEY)
    np.testing.assert_allclose(target, expected, rtol=1e-6)
    assert float(gap) == pytest.approx(0.5, rel=1e-5)
    swapped = state.replace(target_critic_params=jax.tree.map(lambda x: x[::-1], twins))  # the minimum is critic 2's
    np.testing.assert_allclose(losses.target(swapped, batch, KEY)[0], expected, rtol=1e-6)


def test_smoothing_noise_is_clipped_and_actions_stay_in_range():
    wide = learner_of("td3", target_noise=10.0, target_noise_clip=0.3)
    state = wide.init(jax.random.PRNGKey(4))
    batch = random_batch(jax.random.PRNGKey(5), n=4096)
    act = wide.losses.act

    def smoothed(actor_params, key):
        """clip(mu'(s') + clip(N(0, 10), -0.3, 0.3), -1, 1), drawn as the target draws it"""
        noise = jnp.clip(10.0 * jax.random.normal(key, (4096, ACT)), -0.3, 0.3)
        return jnp.clip(act(actor_params, batch.next_obs) + noise, -1.0, 1.0)

    mu = np.asarray(act(state.target_actor_params, batch.next_obs))  # near 0: small final layer
    a = np.asarray(smoothed(state.target_actor_params, jax.random.PRNGKey(6)))
    assert np.all(np.abs(a - mu) <= 0.3 + 1e-6) and np.abs(a - mu).max() > 0.29
    # the losses' own target uses exactly that action: r + gamma Q'(s', a') with the same key
    target, _ = wide.losses.target(state, batch.replace(done=jnp.zeros(4096)), jax.random.PRNGKey(6))
    q = wide.losses.q_values(state.target_critic_params, batch.next_obs, jnp.asarray(a))
    np.testing.assert_allclose(target, batch.reward + AGENT.discount * jnp.min(q, -1), rtol=1e-5, atol=1e-6)
    big = jax.tree.map(lambda x: 1e3 * x, state.target_actor_params)  # a saturating actor
    mu_big = np.asarray(act(big, batch.next_obs))
    a = np.asarray(smoothed(big, jax.random.PRNGKey(7)))
    saturated = np.abs(mu_big) == 1.0
    assert a.min() >= -1.0 and a.max() <= 1.0 and saturated.mean() > 0.5
    assert np.mean(np.abs(a[saturated]) == 1.0) == pytest.approx(0.5, abs=0.05)  # outward noise clipped back


@pytest.mark.parametrize("algo", ["ddpg", "td3"])
def test_the_target_bound_clips_from_its_agent_step_on(algo):
    free = learner_of(algo)
    state = free.init(jax.random.PRNGKey(1))
    batch = random_batch(jax.random.PRNGKey(2))
    target = np.asarray(free.losses.target(state, batch, KEY)[0])
    low, high = (float(x) for x in np.percentile(target, [25, 75]))  # half the rows fall outside
    clipped = np.clip(target, low, high)
    # 64 envs, 2 updates per iteration, 1,000 warm-up steps: update u comes at 1,000 + 32 u agent steps
    clock = Clock(warmup=1_000, per_update=32.0)

    def at(start, updates):
        losses = learner_of(algo, clock=clock, critic_target_range=(low, high), critic_target_range_from=start).losses
        return np.asarray(jax.jit(losses.target)(state.replace(updates=jnp.int32(updates)), batch, KEY)[0])

    # from update (50,000 - 1,000) / 32 = 1,531.25 on: the first bounded one is 1,532; before it the
    # target is the unbounded one to the last bit (the default's bound starts at its budget: a 2.0M
    # run is the run without it)
    for updates, expected in ((0, target), (1_531, target), (1_532, clipped), (3_000, clipped)):
        np.testing.assert_array_equal(at(50_000, updates), np.asarray(expected, np.float32), err_msg=f"update {updates}")
    np.testing.assert_allclose(at(0, 0), clipped, rtol=1e-6)  # from the first update
    np.testing.assert_allclose(at(500, 0), clipped, rtol=1e-6)  # within the warm-up: the first update on
    assert np.mean((target < low) | (target > high)) >= 0.4


def test_the_bound_is_refused_where_it_cannot_apply():
    for bad in ((1.0,), (2.0, 1.0), (0.0, float("inf"))):
        with pytest.raises(ConfigError, match="critic_target_range"):
            dataclasses.replace(AGENT, critic_target_range=bad).validate()
    with pytest.raises(ConfigError, match="critic_target_range_from"):
        dataclasses.replace(AGENT, critic_target_range_from=-1).validate()
    # td3c51's support bounds its critic: it ignores the default range and refuses another
    AgentConfig(algo="td3c51").validate()
    with pytest.raises(ConfigError, match="td3c51"):
        AgentConfig(algo="td3c51", critic_target_range=(-1.0, 1.0)).validate()
    # a bound from a later step needs the clock that says where the run is
    losses = learner_of("td3", critic_target_range=(-1.0, 1.0), critic_target_range_from=10).losses
    state = learner_of("td3").init(jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match="clock"):
        losses.target(state, random_batch(KEY), KEY)


# td3c51 --------------------------------------------------------------------------------------------
SUPPORT = jnp.array([0.0, 1.0, 2.0])


def _project(probs, reward, discount, support=SUPPORT):
    return np.asarray(categorical_projection(jnp.asarray(probs, jnp.float32), jnp.asarray(reward, jnp.float32),
                                             jnp.asarray(discount, jnp.float32), support))


def test_projection_hand_worked():
    # no bootstrap: every atom lands on r = 0.5, half way between atoms 0 and 1
    np.testing.assert_allclose(_project([[0.2, 0.3, 0.5]], [0.5], [0.0]), [[0.5, 0.5, 0.0]], atol=1e-6)
    # r = 0.5, discount 1: atom 0 -> 0.5 (halves to 0 and 1), atom 1 -> 1.5 (halves to 1 and 2),
    # atom 2 -> 2.5, clipped to 2 (all to atom 2)
    np.testing.assert_allclose(_project([[0.2, 0.3, 0.5]], [0.5], [1.0]), [[0.1, 0.1 + 0.15, 0.15 + 0.5]], atol=1e-6)
    # r = 1, discount 0.5: z = (1, 1.5, 2): atom 1 takes 0.2 + half of 0.3, atom 2 the rest
    np.testing.assert_allclose(_project([[0.2, 0.3, 0.5]], [1.0], [0.5]), [[0.0, 0.35, 0.65]], atol=1e-6)
    np.testing.assert_allclose(_project([[0.2, 0.3, 0.5]], [-5.0], [1.0]), [[1.0, 0.0, 0.0]], atol=1e-6)  # below v_min


def _lu_projection(probs, reward, discount, support):
    """C51's projection as FastTD3 writes it (floor/ceil indices, the l == u case moved apart)."""
    n, a = probs.shape
    v_min, v_max = support[0], support[-1]
    dz = (v_max - v_min) / (a - 1)
    tz = np.clip(reward[:, None] + discount[:, None] * support[None, :], v_min, v_max)
    b = (tz - v_min) / dz
    lo, hi = np.floor(b).astype(int), np.ceil(b).astype(int)
    lo = np.where((hi > 0) & (lo == hi), lo - 1, lo)
    hi = np.where((lo < a - 1) & (lo == hi), hi + 1, hi)
    out = np.zeros_like(probs)
    for i in range(n):
        for j in range(a):
            out[i, lo[i, j]] += probs[i, j] * (hi[i, j] - b[i, j])
            out[i, hi[i, j]] += probs[i, j] * (b[i, j] - lo[i, j])
    return out


def test_projection_equals_the_lu_form_and_keeps_the_mass():
    rng = np.random.default_rng(0)
    support = np.linspace(-10.0, 10.0, 21)
    logits = rng.normal(size=(64, 21))
    probs = np.exp(logits) / np.exp(logits).sum(1, keepdims=True)
    reward = rng.normal(scale=4.0, size=64)
    reward[:4] = [0.0, 1.0, -20.0, 30.0]  # on an atom, and clipped at both ends
    discount = rng.choice([0.0, 0.99, 1.0], size=64)
    ours = _project(probs, reward, discount, jnp.asarray(support, jnp.float32))
    np.testing.assert_allclose(ours, _lu_projection(probs, reward, discount, support), atol=1e-5)
    np.testing.assert_allclose(ours.sum(1), 1.0, atol=1e-5)


def test_c51_target_takes_the_twin_with_the_smaller_expected_value():
    learner = learner_of("td3c51", num_atoms=11, v_min=-5.0, v_max=5.0, target_noise=0.0)
    losses = learner.losses
    state = learner.init(jax.random.PRNGKey(0))
    support = np.linspace(-5.0, 5.0, 11)
    batch = random_batch(jax.random.PRNGKey(1)).replace(done=jnp.ones(N))  # no bootstrap: the reward itself
    target, _ = losses.target(state, batch, KEY)
    assert target.shape == (N, 11)
    np.testing.assert_allclose(np.asarray(target) @ support, np.clip(np.asarray(batch.reward), -5, 5), atol=1e-5)
    # bootstrapped: the projected expectation is r + gamma min(Q'_1, Q'_2), inside the support
    batch = batch.replace(done=jnp.zeros(N), reward=jnp.zeros(N))
    target, gap = losses.target(state, batch, KEY)
    q = losses.q_values(state.target_critic_params, batch.next_obs, losses.act(state.target_actor_params, batch.next_obs))
    np.testing.assert_allclose(np.asarray(target) @ support, 0.99 * np.asarray(q.min(-1)), atol=1e-4)
    assert float(gap) == pytest.approx(float(jnp.mean(jnp.abs(q[:, 0] - q[:, 1]))), rel=1e-5)


def test_bad_support_is_refused():
    with pytest.raises(ConfigError, match="v_min < v_max"):
        AgentConfig(v_min=5.0, v_max=1.0).validate()
    with pytest.raises(ConfigError, match="num_atoms"):
        AgentConfig(num_atoms=1).validate()


# the losses ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("algo", ["ddpg", "td3c51"])
def test_the_l2_term_is_an_explicit_loss_term_over_the_kernels(algo):
    learner = learner_of(algo)
    losses = learner.losses
    state = learner.init(jax.random.PRNGKey(8))
    batch = random_batch(jax.random.PRNGKey(9))
    target, _ = losses.target(state, batch, KEY)
    critic = first_critic(state.critic_params, losses.num_critics)
    loss, stats = losses.critic_loss(critic, target, batch)
    kernels = sum(float(jnp.sum(x**2)) for path, x in jax.tree_util.tree_flatten_with_path(critic)[0]
                  if path[-1].key == "kernel")
    np.testing.assert_allclose(float(loss) - float(stats.td_loss), 0.5 * AGENT.critic_l2 * kernels, rtol=1e-4)
    actor_loss, (pg,) = losses.actor_loss(state.actor_params, critic, batch)
    actor_kernels = sum(float(jnp.sum(x**2)) for path, x in jax.tree_util.tree_flatten_with_path(state.actor_params)[0]
                        if path[-1].key == "kernel")
    np.testing.assert_allclose(float(actor_loss) - float(pg), 0.5 * AGENT.actor_l2 * actor_kernels, rtol=1e-2)  # float32 difference


def test_the_actor_loss_ascends_q():
    learner = learner_of("ddpg")
    losses = learner.losses
    state = learner.init(jax.random.PRNGKey(2))
    batch = random_batch(jax.random.PRNGKey(3))

    def mean_q(actor_params):
        return jnp.mean(losses.q_value(state.critic_params, batch.obs, losses.act(actor_params, batch.obs)))

    grads = jax.grad(lambda p: losses.actor_loss(p, state.critic_params, batch)[0])(state.actor_params)
    stepped = jax.tree.map(lambda p, g: p - 1e-2 * g, state.actor_params, grads)
    assert float(mean_q(stepped)) > float(mean_q(state.actor_params))


def test_the_mirror_loss_is_the_actors_distance_from_its_own_mirror_image():
    plain, weighted = learner_of("td3", final_init=0.5), learner_of("td3", final_init=0.5, actor_mirror_loss=4.0)
    state = plain.init(jax.random.PRNGKey(5))
    batch = random_batch(jax.random.PRNGKey(6))
    critic = first_critic(state.critic_params, 2)
    loss, (pg,) = plain.losses.actor_loss(state.actor_params, critic, batch)
    loss_w, (pg_w, error) = weighted.losses.actor_loss(state.actor_params, critic, batch)
    act = plain.losses.act
    by_hand = np.mean(np.sum((np.asarray(act(state.actor_params, mirror_obs(batch.obs)))
                              - np.asarray(mirror_action(act(state.actor_params, batch.obs)))) ** 2, axis=-1))
    assert float(error) == pytest.approx(by_hand, rel=1e-5) and by_hand > 1e-2
    assert float(pg_w) == pytest.approx(float(pg)) and float(loss_w) == pytest.approx(float(loss) + 4.0 * by_hand,
                                                                                      rel=1e-5)
    with pytest.raises(ValueError, match="mirror maps"):
        make_losses(dataclasses.replace(AGENT, actor_mirror_loss=1.0), ACT)


def test_the_mirror_loss_on_normalized_observations_mirrors_the_raw_observation():
    """The actor sees normalized states; its mirror loss compares the policy on the raw state's
    mirror image with the mirrored policy, as the policy acts."""
    learner = learner_of("ddpg", normalize_observations=True, actor_mirror_loss=1.0, final_init=0.5)
    raw = random_batch(jax.random.PRNGKey(40))
    raw = raw.replace(obs=1.0 + 0.5 * raw.obs, next_obs=1.0 + 0.5 * raw.next_obs)  # statistics far from (0, 1)
    state = learner.init(jax.random.PRNGKey(41))
    stats = ObsStats.initial(OBS).add(raw.obs)
    seen = stats.normalize(raw.obs)
    _, (_, error) = learner.losses.actor_loss(state.actor_params, state.critic_params, raw.replace(obs=seen), stats)
    policy = {"actor": state.actor_params, "obs_stats": stats}  # raw observations in, as evaluation and acting
    by_hand = np.mean(np.sum((np.asarray(learner.policy(policy, mirror_obs(raw.obs)))
                              - np.asarray(mirror_action(learner.policy(policy, raw.obs)))) ** 2, axis=-1))
    assert float(error) == pytest.approx(by_hand, rel=1e-4) and by_hand > 1e-2
    # mirroring the normalized vector as if it were raw is another, wrong, number
    _, (_, naive) = learner.losses.actor_loss(state.actor_params, state.critic_params, raw.replace(obs=seen))
    assert abs(float(naive) - by_hand) > 0.05 * by_hand
