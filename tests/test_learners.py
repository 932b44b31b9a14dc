"""The learner conformance suite: every learner in `bipedjax.learners.LEARNERS` passes these by
being registered. Shapes and ranges of the protocol's functions, finite metrics with open names,
a training run that checkpoints and resumes bit for bit, its policy loaded back through the
learner, and evaluate.py on it."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bipedjax import load_policy, trainer
from bipedjax.config_io import replace_paths
from bipedjax.learners import LEARNERS, make_learner
from bipedjax.program import seed_keys
from bipedjax.robot import ACTION_SIZE
from bipedjax.task import OBS_SIZE
from learner_batches import random_batch
from trainer_tiny import tiny_config

ALGOS = sorted(LEARNERS)


def _config(ckpt_dir, algo, chunks=2, **train):
    return replace_paths(tiny_config(ckpt_dir, chunks=chunks, updates_per_step=2, **train), {"agent.algo": algo})


@pytest.mark.parametrize("algo", ALGOS)
def test_protocol_shapes_ranges_and_finite_metrics(algo, tmp_path):
    config = _config(tmp_path, algo)
    learner = make_learner(config, OBS_SIZE, ACTION_SIZE)
    assert learner.name == algo
    state = learner.init(jax.random.PRNGKey(0))
    obs = 3.0 * jax.random.normal(jax.random.PRNGKey(1), (5, OBS_SIZE))
    action = learner.policy(learner.policy_params(state), obs)
    assert action.shape == (5, ACTION_SIZE) and bool(jnp.all(jnp.abs(action) <= 1.0))
    assert learner.critic_value(state, obs, action).shape == (5,)

    xs = learner.explore_init(5)
    first = jnp.array([True, False, True, False, False])
    explored, xs2, metrics = jax.jit(learner.explore)(state, xs, obs, first, jnp.int32(0), jax.random.PRNGKey(2))
    assert explored.shape == (5, ACTION_SIZE) and bool(jnp.all(jnp.abs(explored) <= 1.0))
    assert jax.tree.structure(xs2) == jax.tree.structure(xs)
    assert all("/" in name and np.isfinite(float(v)) for name, v in metrics.items())

    batch = random_batch(jax.random.PRNGKey(3))
    new, metrics = jax.jit(lambda s, k: learner.learn(s, lambda _: batch, k))(state, jax.random.split(jax.random.PRNGKey(4), 2))
    assert jax.tree.structure(new) == jax.tree.structure(state)
    assert {"losses/critic", "losses/actor", "q/mean", "q/target"} <= set(metrics)
    for name, value in metrics.items():
        assert "/" in name and np.isfinite(float(value)), name
    changed = [not np.array_equal(a, b) for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(new))]
    assert any(changed)  # the update moved something (networks, optimizer states, counters)


@pytest.mark.e2e
@pytest.mark.parametrize("algo", ALGOS)
def test_trains_checkpoints_resumes_bit_for_bit_loads_and_evaluates(algo, tmp_path):
    straight = trainer.run(_config(tmp_path / "straight", algo), verbose=False)
    half = tmp_path / "half"
    trainer.run(_config(half, algo, chunks=1, save_replay=True), verbose=False)
    resumed = trainer.run(_config(half, algo, save_replay=True, resume=str(half)), verbose=False)
    assert resumed.fns is straight.fns and straight.fns.chunk._cache_size() == 1
    jax.tree.map(np.testing.assert_array_equal, resumed.state, straight.state)
    log = straight.records[0][-1]
    for key in ("losses/critic", "losses/actor", "q/mean", "q/target"):
        assert log[key] is not None and np.isfinite(log[key]), key  # the learner's metrics reach the log

    # the checkpoint's policy is the learner's policy of the saved state
    policy, config = load_policy(tmp_path / "straight" / "seed_1")
    assert config.agent.algo == algo and policy.which == "latest"
    learner = straight.fns.learner
    obs = np.asarray(straight.state.env_state.obs[1])
    expected = learner.policy(learner.policy_params(trainer.seed_slice(straight.state.agent, 1)), obs)
    np.testing.assert_array_equal(policy(obs), expected)

    import evaluate

    out = tmp_path / "eval"
    assert evaluate.main([str(tmp_path / "straight" / "seed_0"), "--episodes", "2", "--backend", "mujoco", "--no-video",
                          "--out", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["config"]["agent"]["algo"] == algo and report["episodes"] == 2
    assert sum(report["gait_counts"].values()) == 2


def test_the_registry_names_the_learners_and_their_settings():
    from bipedjax.config import Config

    config = Config()
    for name, cls in LEARNERS.items():
        assert cls.name == name
        for section in cls.settings:
            assert hasattr(config.algos, section), (name, section)
    assert seed_keys(config).shape == (1, 2)
