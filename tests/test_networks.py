"""Actor and critic: shapes, the MathWorks structure and initialization, configurable sizes."""

import jax
import jax.numpy as jnp
import numpy as np

from bipedjax.config import AgentConfig
from bipedjax.agents.networks import Actor, Critic, l2_penalty, make_networks

OBS, ACT = 29, 6


def _params(module, *inputs):
    return module.init(jax.random.PRNGKey(0), *inputs)["params"]


def test_actor_shape_range_and_batching():
    actor = Actor(action_size=ACT, hidden=(64, 48), final_init=5e-3)
    params = actor.init(jax.random.PRNGKey(0), jnp.zeros((1, OBS)))
    obs = 10.0 * jax.random.normal(jax.random.PRNGKey(1), (5, OBS))
    batch = actor.apply(params, obs)
    assert batch.shape == (5, ACT)
    assert np.all(np.abs(batch) <= 1.0)
    np.testing.assert_allclose(actor.apply(params, obs[2]), batch[2], rtol=1e-5, atol=1e-6)


def test_paper_structure_is_the_mathworks_one():
    from bipedjax.config.presets import preset

    actor, critic = make_networks(preset("paper").agent, ACT)
    a = _params(actor, jnp.zeros((1, OBS)))
    assert [a[k]["kernel"].shape for k in ("hidden_0", "hidden_1", "out")] == [(OBS, 400), (400, 300), (300, ACT)]
    c = _params(critic, jnp.zeros((1, OBS)), jnp.zeros((1, ACT)))
    assert c["obs_0"]["kernel"].shape == (OBS, 400)
    assert c["obs_1"]["kernel"].shape == (400, 300)
    assert c["action"]["kernel"].shape == (ACT, 300)
    assert c["out"]["kernel"].shape == (300, 1)


def test_initialization_ranges():
    cfg = AgentConfig(actor_hidden=(400, 300), critic_hidden=(400, 300), final_init=3e-3)
    actor, critic = make_networks(cfg, ACT)
    a = _params(actor, jnp.zeros((1, OBS)))
    c = _params(critic, jnp.zeros((1, OBS)), jnp.zeros((1, ACT)))
    for layer, fan_in in ((a["hidden_0"], OBS), (a["hidden_1"], 400), (c["obs_0"], OBS), (c["obs_1"], 400),
                          (c["action"], ACT)):
        limit = 1 / np.sqrt(fan_in)
        for leaf in (layer["kernel"], layer["bias"]):
            assert np.max(np.abs(leaf)) <= limit
            assert np.max(np.abs(leaf)) > 0.8 * limit  # uniform over the whole range, not narrower
    assert np.max(np.abs(a["out"]["kernel"])) <= 3e-3 and np.max(np.abs(a["out"]["bias"])) <= 3e-3
    assert np.max(np.abs(c["out"]["kernel"])) <= 3e-3 and np.max(np.abs(c["out"]["kernel"])) > 2e-3


def test_critic_adds_paths_and_is_scalar():
    critic = Critic(hidden=(16, 8), final_init=5e-3)
    params = critic.init(jax.random.PRNGKey(0), jnp.zeros((1, OBS)), jnp.zeros((1, ACT)))
    q = critic.apply(params, jnp.ones((7, OBS)), jnp.ones((7, ACT)))
    assert q.shape == (7,)
    p = params["params"]
    x = jnp.ones(OBS)
    h = jax.nn.relu(x @ p["obs_0"]["kernel"] + p["obs_0"]["bias"]) @ p["obs_1"]["kernel"] + p["obs_1"]["bias"]
    h = jax.nn.relu(h + jnp.ones(ACT) @ p["action"]["kernel"] + p["action"]["bias"])
    np.testing.assert_allclose(q[0], (h @ p["out"]["kernel"] + p["out"]["bias"])[0], rtol=1e-5)


def test_l2_penalty_counts_weights_not_biases():
    params = {"params": {"a": {"kernel": jnp.full((2, 3), 2.0), "bias": jnp.full(3, 100.0)}}}
    assert float(l2_penalty(params)) == 24.0
