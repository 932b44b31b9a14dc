"""The learner conformance suite: every learner in `bipedjax.learners.LEARNERS` passes these by
being registered. Shapes and ranges of the protocol's functions, finite metrics with open names,
a training run that checkpoints and resumes bit for bit, its policy loaded back through the
learner, and evaluate.py on it (the default learner's run: `OTHER_ALGOS`)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bipedjax import load_policy, trainer
from bipedjax.config import AgentConfig
from bipedjax.config_io import replace_paths
from bipedjax.learners import LEARNERS
from bipedjax.program import biped_learner, seed_keys
from bipedjax.robot import ACTION_SIZE
from bipedjax.task import OBS_SIZE
from learner_batches import random_batch
from trainer_tiny import tiny_config

ALGOS = sorted(LEARNERS)
OTHER_ALGOS = [algo for algo in ALGOS if algo != AgentConfig().algo]
"""The learners but the default. The default's run, bit-for-bit resume and loaded policy are
tests/test_checkpoint.py's (on the tiny program), its logged metrics test_trainer.py's and its
evaluation test_evaluate.py's: one more training program compiled for it here cost the suite
about three minutes and tested nothing more."""


def _config(ckpt_dir, algo, chunks=2, **train):
    return replace_paths(tiny_config(ckpt_dir, chunks=chunks, updates_per_step=2, **train), {"agent.algo": algo})


@pytest.mark.parametrize("algo", ALGOS)
def test_protocol_shapes_ranges_and_finite_metrics(algo, tmp_path):
    config = _config(tmp_path, algo)
    learner = biped_learner(config)  # with the task's mirror maps, as the default's mirror loss needs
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


@pytest.mark.parametrize("obs_norm", [False, True], ids=["raw", "obs-norm"])
@pytest.mark.parametrize("algo", ALGOS)
def test_data_parallel_updates_match_one_device_on_the_same_global_batch(algo, obs_norm, tmp_path):
    """Built with grad_axis, a learner on 2 devices, each updating on its half of a minibatch,
    takes the same steps as the learner on 1 device and the whole minibatch: the gradient
    average is its optimizers' first link. To float32 summation order (the mean of two half
    means against one mean): rtol 1e-5. TD3's target smoothing is off here (noise 0), since each
    device would draw it for its own rows. With observation normalization each device adds the
    global minibatch's moments, not its half's."""
    from jax.sharding import Mesh, PartitionSpec as P

    from bipedjax.devices import AXIS

    if jax.device_count() < 2:
        pytest.skip("needs 2 devices (tests/conftest.py gives this process 2 XLA host devices)")
    config = replace_paths(_config(tmp_path, algo), {"algos.td3.target_noise": 0.0,
                                                     "agent.normalize_observations": obs_norm})
    one = biped_learner(config)
    split = biped_learner(config, grad_axis=AXIS)
    state = one.init(jax.random.PRNGKey(0))
    batch = random_batch(jax.random.PRNGKey(3))
    keys = jax.random.split(jax.random.PRNGKey(4), 4)  # 4 updates: TD3's actor steps twice

    def learn(learner):
        return lambda s, b, k: learner.learn(s, lambda _: b, k)[0]

    expected = jax.jit(learn(one))(state, batch, keys)
    mesh = Mesh(np.array(jax.devices()[:2]), (AXIS,))
    on_mesh = jax.jit(jax.shard_map(learn(split), mesh=mesh, in_specs=(P(), P(AXIS), P()), out_specs=P(),
                                    check_vma=False))
    got = on_mesh(state, batch, keys)
    for path, a in jax.tree_util.tree_leaves_with_path(got):
        shards = [np.asarray(s.data) for s in a.addressable_shards]
        assert all(np.array_equal(shards[0], x) for x in shards[1:]), f"{path}: devices disagree"
    for (path, a), b in zip(jax.tree_util.tree_leaves_with_path(got), jax.tree.leaves(expected)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-7, err_msg=str(path))
    moved = [not np.array_equal(a, b) for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(expected))]
    assert any(moved)
    # without the average each device would follow its own half: the comparison can fail
    alone = jax.jit(learn(one))(state, jax.tree.map(lambda x: x[: x.shape[0] // 2], batch), keys)
    assert not all(np.allclose(a, b, rtol=1e-5, atol=1e-7)
                   for a, b in zip(jax.tree.leaves(alone), jax.tree.leaves(expected)))


@pytest.mark.e2e
@pytest.mark.parametrize("algo", OTHER_ALGOS)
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
