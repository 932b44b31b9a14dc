"""Ring replay buffer: wrap-around, size, uniform sampling over the filled rows."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bipedjax.agents.replay import ReplayBuffer, Transition


def _example(obs=3, act=2):
    return Transition(obs=jnp.zeros(obs), action=jnp.zeros(act), reward=jnp.zeros(()),
                      next_obs=jnp.zeros(obs), done=jnp.zeros(()))


def _batch(start, n, obs=3, act=2):
    ids = jnp.arange(start, start + n, dtype=jnp.float32)
    return Transition(obs=jnp.tile(ids[:, None], (1, obs)), action=jnp.tile(-ids[:, None], (1, act)),
                      reward=ids, next_obs=jnp.tile(ids[:, None] + 0.5, (1, obs)), done=ids % 2)


def test_memory_size():
    buf = ReplayBuffer(1000, _example(29, 6))
    assert buf.bytes_per_transition == (29 + 6 + 1 + 29 + 1) * 4
    assert buf.nbytes == 264_000


def test_insert_wraps_around():
    buf = ReplayBuffer(10, _example())
    insert = jax.jit(buf.insert)
    state = buf.init()
    for k in range(3):  # 12 transitions into 10 rows: ids 10 and 11 overwrite rows 0 and 1
        state = insert(state, _batch(4 * k, 4))
    assert int(state.size) == 10 and int(state.insert_position) == 2
    np.testing.assert_array_equal(state.data.reward, [10, 11, 2, 3, 4, 5, 6, 7, 8, 9])
    np.testing.assert_array_equal(state.data.obs[:, 0], state.data.reward)
    np.testing.assert_array_equal(state.data.next_obs[:, 1], state.data.reward + 0.5)
    np.testing.assert_array_equal(state.data.done, state.data.reward % 2)


def test_insert_larger_than_capacity_is_refused():
    buf = ReplayBuffer(3, _example())
    with pytest.raises(ValueError):
        buf.insert(buf.init(), _batch(0, 4))


def test_sampling_is_uniform_over_filled_rows():
    buf = ReplayBuffer(16, _example())
    state = buf.insert(buf.init(), _batch(0, 5))  # rows 0..4 filled
    sample = jax.jit(lambda s, k: buf.sample(s, k, 50_000))(state, jax.random.PRNGKey(0))
    ids = np.asarray(sample.reward).astype(int)
    assert set(ids) == {0, 1, 2, 3, 4}
    counts = np.bincount(ids, minlength=5)
    chi2 = np.sum((counts - 10_000) ** 2 / 10_000)
    assert chi2 < 20  # 4 degrees of freedom: p ~ 5e-4
    np.testing.assert_array_equal(np.asarray(sample.obs[:, 0]), ids)  # fields stay together
