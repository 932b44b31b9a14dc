"""TD3 with the distributional (C51) critic: the categorical projection on hand-worked examples and
against C51's l/u form, the target's clipped double-Q choice, and a critic that learns."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bipedjax.config import AgentConfig, Config
from bipedjax.config_io import replace_paths
from bipedjax.learners import make_learner
from bipedjax.td3c51 import categorical_projection
from learner_batches import ACT, N, OBS, random_batch

SUPPORT = jnp.array([0.0, 1.0, 2.0])


def _project(probs, reward, discount, support=SUPPORT):
    return np.asarray(categorical_projection(jnp.asarray(probs, jnp.float32), jnp.asarray(reward, jnp.float32),
                                             jnp.asarray(discount, jnp.float32), support))


def test_projection_hand_worked():
    # no bootstrap: every atom lands on r = 0.5, half way between atoms 0 and 1
    np.testing.assert_allclose(_project([[0.2, 0.3, 0.5]], [0.5], [0.0]), [[0.5, 0.5, 0.0]], atol=1e-6)
    # r = 0.5, discount 1: atom 0 -> 0.5 (halves to 0 and 1), atom 1 -> 1.5 (halves to 1 and 2),
    # atom 2 -> 2.5, clipped to 2 (all to atom 2)
    np.testing.assert_allclose(_project([[0.2, 0.3, 0.5]], [0.5], [1.0]),
                               [[0.1, 0.1 + 0.15, 0.15 + 0.5]], atol=1e-6)
    # r = 1, discount 0.5: z = (1, 1.5, 2): atom 1 takes 0.2 + half of 0.3, atom 2 the rest
    np.testing.assert_allclose(_project([[0.2, 0.3, 0.5]], [1.0], [0.5]), [[0.0, 0.35, 0.65]], atol=1e-6)
    # below v_min: everything at atom 0
    np.testing.assert_allclose(_project([[0.2, 0.3, 0.5]], [-5.0], [1.0]), [[1.0, 0.0, 0.0]], atol=1e-6)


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


def _learner(critic_lr=3e-4, **c51):
    config = Config(agent=AgentConfig(algo="td3c51", actor_hidden=(32, 32), critic_hidden=(32, 32), batch_size=N,
                                      critic_lr=critic_lr, normalize_observations=False, actor_mirror_loss=0.0))
    return make_learner(replace_paths(config, {f"algos.td3c51.{k}": v for k, v in c51.items()}), OBS, ACT)


def test_target_takes_the_twin_with_the_smaller_expected_value():
    learner = _learner(num_atoms=11, v_min=-5.0, v_max=5.0)
    state = learner.init(jax.random.PRNGKey(0))
    batch = random_batch(jax.random.PRNGKey(1)).replace(done=jnp.ones(N))  # no bootstrap: target = reward
    target, gap = learner._target(state, batch, jax.random.PRNGKey(2))
    assert target.shape == (N, 11)
    np.testing.assert_allclose(np.asarray(target @ learner.support), np.clip(np.asarray(batch.reward), -5, 5),
                               atol=1e-5)
    # with bootstrapping, the projected expectation is r + gamma * min(Q'_1, Q'_2) (inside the support)
    batch = batch.replace(done=jnp.zeros(N), reward=jnp.zeros(N))
    target, _ = learner._target(state, batch, jax.random.PRNGKey(2))
    action = learner.smoothed_target_action(state.target_actor_params, batch.next_obs, jax.random.PRNGKey(2))
    q = learner.q_values(state.target_critic_params, batch.next_obs, action)  # (2, N)
    np.testing.assert_allclose(np.asarray(target @ learner.support), 0.99 * np.asarray(q.min(0)), atol=1e-4)


def test_the_critic_learns_the_return_distribution_of_a_fixed_batch():
    learner = _learner(critic_lr=3e-3, num_atoms=21, v_min=-4.0, v_max=4.0)
    config = learner.config
    state = learner.init(jax.random.PRNGKey(3))
    batch = random_batch(jax.random.PRNGKey(4)).replace(done=jnp.ones(N))  # target: the reward itself

    def body(state, key):
        return learner.update(state, batch, key)

    final, metrics = jax.jit(lambda s: jax.lax.scan(body, s, jax.random.split(jax.random.PRNGKey(5), 300)))(state)
    losses = np.asarray(metrics["losses/critic"])
    assert losses[-1] < 0.5 * losses[0] and config.agent.algo == "td3c51"
    error = lambda s: float(jnp.mean(jnp.abs(learner.critic_value(s, batch.obs, batch.action) - batch.reward)))
    assert error(final) < 0.3 * error(state)


def test_bad_support_is_refused():
    from bipedjax.config import ConfigError

    with pytest.raises(ConfigError, match="v_min < v_max"):
        replace_paths(Config(), {"algos.td3c51.v_min": 5.0, "algos.td3c51.v_max": 1.0}).validate()
    with pytest.raises(ConfigError, match="num_atoms"):
        replace_paths(Config(), {"algos.td3c51.num_atoms": 1}).validate()
