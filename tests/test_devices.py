"""The device mesh (bipedjax.training.devices, the program's layouts): a mesh of one device is the
single-device program bit for bit; data-parallel on 2 devices keeps its replicated parameters
identical and matches 1 device where the random streams allow it; seeds on the mesh give each
seed its result alone; a resume onto another device count; the one-line refusals.

This process has 2 XLA host devices (tests/conftest.py).
"""

import os

import jax
import numpy as np
import pytest

from bipedjax.runs import checkpoint
from bipedjax.training import devices, program, resume, trainer
from bipedjax.config import ConfigError
from bipedjax.config.io import replace_paths
from bipedjax.agents.replay import relay_shards
from trainer_tiny import CHUNK, CHUNK_STEPS, NUM_ENVS, tiny_config

def _on(config, count, parallel="auto"):
    return replace_paths(config, {"train.devices": count, "train.parallel": parallel})


def _leaves_equal(a, b):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert len(la) == len(lb)
    return all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb))


# ---------------------------------------------------------------------------------------------
# Without a program: the rules
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fields, words", [
    ({"train.num_envs": 3}, "train.num_envs (3) must be a multiple of the 2 devices"),
    ({"train.replay_capacity": 63}, "train.replay_capacity (63) must be a multiple of the 2 devices"),
    ({"agent.batch_size": 18}, "agent.batch_size (18) must be a multiple of 4"),
    ({"train.num_seeds": 3, "train.parallel": "seeds"}, "train.num_seeds (3) must be a multiple of the 2 devices"),
    ({"train.devices": 0}, "train.devices must be a positive integer or auto"),
    ({"train.parallel": "tensor"}, "train.parallel: unknown layout 'tensor'"),
])
def test_counts_that_do_not_divide_are_refused_in_one_line(fields, words, tmp_path):
    config = replace_paths(tiny_config(tmp_path), {"train.devices": 2, "train.parallel": "data", **fields})
    with pytest.raises(ConfigError, match=words.replace("(", r"\(").replace(")", r"\)")) as err:
        config.validate()
    assert "\n" not in str(err.value)


def test_auto_layouts_and_more_devices_than_there_are(tmp_path):
    config = tiny_config(tmp_path)  # 2 seeds
    assert devices.layout(config).mode == "data" and devices.layout(config).size == 1
    assert devices.layout(_on(config, 2)).mode == "seeds"  # 2 seeds fill 2 devices
    assert devices.layout(_on(replace_paths(config, {"train.num_seeds": 1}), 2)).mode == "pipeline"  # measured fastest
    assert devices.layout(_on(replace_paths(config, {"train.num_seeds": 3}), 2)).mode == "pipeline"
    assert devices.resolve_mode("auto", 2, 1, processes=2) == "data"  # the pipeline runs in one process
    assert devices.resolve_mode("auto", 4, 1) == "data" and devices.resolve_mode("auto", 4, 8) == "seeds"
    assert devices.layout(_on(config, "auto")).size == jax.device_count()
    with pytest.raises(ConfigError, match=f"{jax.device_count() + 2} devices asked for, this process sees"):
        devices.layout(_on(replace_paths(config, {"train.num_envs": 8, "agent.batch_size": 64}),
                           jax.device_count() + 2, "data"))


def test_set_host_devices_edits_xla_flags_before_jax_starts(monkeypatch):
    monkeypatch.setattr(devices, "backend_started", lambda: False)
    monkeypatch.setenv("XLA_FLAGS", "--xla_backend_optimization_level=0 --xla_force_host_platform_device_count=3")
    devices.set_host_devices(5)
    assert os.environ["XLA_FLAGS"] == "--xla_backend_optimization_level=0 --xla_force_host_platform_device_count=5"
    monkeypatch.setattr(devices, "backend_started", lambda: True)
    with pytest.raises(RuntimeError, match="already started"):
        devices.set_host_devices(jax.device_count() + 7)
    assert devices.host_device_count("auto") == devices.physical_cores() >= 1


def test_relay_shards_moves_each_envs_transitions_between_rings():
    """A ring per device along the envs, re-laid onto another count and back: every env's
    transitions stay in their slots (4 envs, 3 slots of capacity 12, 2 slots filled)."""
    from bipedjax.agents.replay import ReplayState

    num_envs, slots = 4, 3
    # the single-device ring: row = slot * num_envs + env, tagged 100 slot + env
    one = np.array([100 * s + e for s in range(slots) for e in range(num_envs)], np.float32)
    state = ReplayState(data={"x": one}, insert_position=np.int32(2 * num_envs), size=np.int32(2 * num_envs))
    two = relay_shards(state, num_envs, 1, 2)
    # ring 0 holds envs 0-1, ring 1 envs 2-3, each slot after slot; counters per ring
    expected = [100 * s + e for d in range(2) for s in range(slots) for e in (2 * d, 2 * d + 1)]
    np.testing.assert_array_equal(two.data["x"], expected)
    assert (int(two.insert_position), int(two.size)) == (4, 4)
    back = relay_shards(two, num_envs, 2, 1)
    np.testing.assert_array_equal(back.data["x"], one)
    assert (int(back.insert_position), int(back.size)) == (8, 8)
    four = relay_shards(two, num_envs, 2, 4)
    np.testing.assert_array_equal(four.data["x"], [100 * s + e for e in range(4) for s in range(slots)])
    with pytest.raises(ValueError, match="cannot re-lay"):
        relay_shards(ReplayState(data={"x": one[:10]}, insert_position=np.int32(0), size=np.int32(0)), 4, 1, 2)


# ---------------------------------------------------------------------------------------------
# Programs on the mesh
# ---------------------------------------------------------------------------------------------
def _two_chunks(fns, config):
    ts = fns.init(program.seed_keys(config))
    ts, m1 = fns.chunk(ts)
    ts, m2 = fns.chunk(ts)
    return ts, jax.tree.map(lambda a, b: np.concatenate([np.asarray(a), np.asarray(b)]), m1, m2)


@pytest.fixture(scope="module")
def one_device(tmp_path_factory):
    """The tiny run (one seed) on a mesh of one device: the trainer's memoized program, which the
    data-parallel, resume and seeds-on-the-mesh tests reuse."""
    config = tiny_config(tmp_path_factory.mktemp("one"), num_seeds=1)
    fns = trainer.get_train(config)
    return config, fns, _two_chunks(fns, config)


@pytest.mark.e2e
def test_a_mesh_of_one_device_is_the_single_device_program_bit_for_bit(one_device):
    from program_before import make_train_before

    config, fns, (state, metrics) = one_device
    assert fns.layout.size == 1 and fns.layout.mode == "data"
    init, chunk = make_train_before(config)
    ts = init(program.seed_keys(config))
    ts, m1 = chunk(ts)
    ts, m2 = chunk(ts)
    assert _leaves_equal(state, ts)  # networks, optimizer states, envs, noise, replay, keys
    assert _leaves_equal(metrics, jax.tree.map(lambda a, b: np.concatenate([a, b]), m1, m2))
    assert int(state.agent.updates[0]) > 0


@pytest.mark.e2e
def test_data_parallel_on_two_devices(one_device, tmp_path):
    """Replicated parameters identical on both devices; the warm-up (reset states, uniform random
    actions drawn for all envs and sliced) the 1-device run's, replay rows included once
    re-laid: the same episodes exactly, the floats to rtol and atol 1e-5 (MJX on a batch of n / 2 envs
    rounds the last bit differently from a batch of n); afterwards each device explores and
    samples with its own streams, so the runs part ways (the updates themselves match 1 device
    on the same global minibatch: tests/test_learner.py)."""
    config, _, (state1, metrics1) = one_device
    config2 = _on(config, 2, "data")
    fns = trainer.get_train(config2)  # the program the resume test below runs too
    assert fns.layout.size == 2 and fns.learner.grad_axis == devices.AXIS
    state2, metrics2 = _two_chunks(fns, config2)

    for path, leaf in jax.tree_util.tree_leaves_with_path(state2.agent):
        shards = [np.asarray(s.data) for s in leaf.addressable_shards]
        assert len(shards) == 2 and np.array_equal(shards[0], shards[1]), jax.tree_util.keystr(path)
    assert state2.env_state.obs.sharding.spec == jax.sharding.PartitionSpec(None, devices.AXIS)
    np.testing.assert_array_equal(state2.agent.updates, state1.agent.updates)

    warm = config.train.warmup_steps // NUM_ENVS  # iterations of uniform random actions
    assert not metrics2.learning[:warm].any() and metrics2.learning[warm:].all()
    for name in ("finished", "episode_length", "terminated"):
        np.testing.assert_array_equal(getattr(metrics2, name)[:warm], getattr(metrics1, name)[:warm], err_msg=name)
    for name in ("episode_return", "reward"):
        np.testing.assert_allclose(getattr(metrics2, name)[:warm], getattr(metrics1, name)[:warm], rtol=1e-5,
                                   err_msg=name)
    relaid = jax.vmap(lambda r: relay_shards(r, NUM_ENVS, 2, 1))(state2.replay)
    rows = warm * NUM_ENVS
    for a, b in zip(jax.tree.leaves(relaid.data), jax.tree.leaves(state1.replay.data)):
        np.testing.assert_allclose(np.asarray(a)[:, :rows], np.asarray(b)[:, :rows], rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(relaid.size, state1.replay.size)
    assert not _leaves_equal(state2.agent.actor_params, state1.agent.actor_params)  # other minibatches
    assert np.isfinite(metrics2.update["losses/critic"]).all() and (metrics2.update["losses/critic"][warm:] > 0).all()


@pytest.mark.e2e
def test_resume_onto_another_device_count(tmp_path):
    """Save on 2 devices, resume on 1, and the reverse: the state is restored onto the new
    shardings and the replay rings re-laid (the tiny capacity is a whole number of
    iterations); the resumed run carries on."""
    two = tmp_path / "two"  # one seed: the run directory is the seed's (the programs of the tests above)
    saved = trainer.run(_on(tiny_config(two, chunks=1, save_replay=True, num_seeds=1), 2, "data"), verbose=False)
    # resumed on 1 device without training further: the restored state is the saved one, re-laid
    same = trainer.run(tiny_config(two, chunks=1, save_replay=True, num_seeds=1, resume=str(two)), verbose=False)
    assert same.fns.layout.size == 1 and same.steps == CHUNK_STEPS
    relaid = jax.vmap(lambda r: relay_shards(r, NUM_ENVS, 2, 1))(saved.state.replay)
    assert _leaves_equal(same.state.replace(replay=None), saved.state.replace(replay=None))
    assert _leaves_equal(same.state.replay, relaid)
    on_one = trainer.run(tiny_config(two, chunks=2, save_replay=True, num_seeds=1, resume=str(two)), verbose=False)
    assert on_one.steps == 2 * CHUNK_STEPS and int(on_one.state.replay.size[0]) == 2 * CHUNK_STEPS
    assert checkpoint.saved_layout(two, CHUNK_STEPS) == {"devices": 2, "parallel": "data", "replay_shards": 2}
    assert checkpoint.saved_layout(two, 2 * CHUNK_STEPS) == {"devices": 1, "parallel": "data", "replay_shards": 1}
    # and back onto 2 devices, data-parallel, from the 1-device checkpoint
    back = trainer.run(_on(tiny_config(two, chunks=2, save_replay=True, num_seeds=1, resume=str(two)), 2, "data"),
                       verbose=False)
    assert back.fns.layout.size == 2
    assert _leaves_equal(jax.vmap(lambda r: relay_shards(r, NUM_ENVS, 2, 1))(back.state.replay), on_one.state.replay)
    assert _leaves_equal(back.state.agent, on_one.state.agent)


@pytest.mark.e2e
def test_seeds_on_the_mesh_give_each_seed_its_result_alone(one_device, tmp_path):
    """2 seeds on 2 devices, one each: every leaf of each seed's state and metrics bit for bit
    that seed trained alone (no collective: each device runs the one-seed program)."""
    config = _on(tiny_config(tmp_path), 2)
    fns = program.make_train(config)
    assert fns.layout.mode == "seeds"
    state, metrics = _two_chunks(fns, config)
    alone_config, alone, _ = one_device
    for k in range(2):
        cfg_k = replace_paths(alone_config, {"train.seed": alone_config.train.seed + k})
        state_k, metrics_k = _two_chunks(alone, cfg_k)
        assert _leaves_equal(trainer.seed_slice(state, k), trainer.seed_slice(state_k, 0)), k
        per_seed = jax.tree.map(lambda x: x[:, k], metrics.replace(learning=None))
        assert _leaves_equal(per_seed, jax.tree.map(lambda x: x[:, 0], metrics_k.replace(learning=None))), k


def test_the_replay_rule_at_resume():
    rule = resume.replay_rule  # (saved?, saved rings, this run's rings, capacity, num_envs)
    assert rule(True, 2, 2, 64, 2) == ("keep", "")
    action, note = rule(True, 2, 1, 64, 2)
    assert action == "relay" and "re-laid from the saving run's 2 device shard(s) onto 1" in note
    action, note = rule(True, 2, 1, 66, 4)
    assert action == "refill" and "replay_capacity 66 is not a multiple of num_envs 4" in note and "\n" not in note
    assert rule(False, 2, 1, 64, 2)[0] == "refill"


# ---------------------------------------------------------------------------------------------
# The actor/learner pipeline
# ---------------------------------------------------------------------------------------------
def _pipelined(config):
    return _on(config, 2, "pipeline")


@pytest.mark.e2e
def test_the_pipeline_without_updates_is_the_fused_run(tmp_path):
    """With no updates the actor's stale parameters are the learner's: the pipeline's two programs
    then compute the fused program's run (envs, noise, replay, keys, metrics), which checks that
    the transitions, their order, the warm-up and the random streams cross over intact."""
    config = replace_paths(tiny_config(tmp_path), {"train.updates_per_step": 0})
    fused = program.make_train(config)
    state, metrics = _two_chunks(fused, config)
    piped = trainer.get_train(_pipelined(config))
    assert piped.layout.mode == "pipeline"
    carry = piped.carry_of(piped.init(program.seed_keys(config)))
    carry, m1 = piped.chunk(carry)
    carry, m2 = piped.chunk(carry)
    assert carry.pending is not None  # the second chunk's transitions wait for the next learner chunk
    assert _leaves_equal(piped.state_of(carry), state)
    acting = lambda m: m.replace(update=None, learning=None)  # noqa: E731  (the learner's flags lag a chunk)
    joined = jax.tree.map(lambda a, b: np.concatenate([np.asarray(a), np.asarray(b)]), acting(m1), acting(m2))
    assert _leaves_equal(joined, acting(metrics))


@pytest.mark.e2e
def test_the_pipeline_learns_one_chunk_behind_and_resumes_fused(tmp_path):
    """3 chunks of 5 iterations, a warm-up of 4: the learner has run the updates of the first two
    chunks only (6 learning iterations x 4 updates), the checkpoint holds every transition, and a
    fused 1-device run resumes it."""
    run_dir = tmp_path / "piped"
    config = _pipelined(tiny_config(run_dir, chunks=3, save_replay=True))
    result = trainer.run(config, verbose=False)
    u = config.train.updates_per_step
    warm = config.train.warmup_steps // NUM_ENVS
    np.testing.assert_array_equal(result.state.agent.updates, [u * (2 * CHUNK - warm)] * 2)
    np.testing.assert_array_equal(result.state.replay.size, [3 * CHUNK_STEPS] * 2)
    losses = [r["losses/critic"] for r in result.records[0] if r.get("losses/critic") is not None]
    assert len(losses) == 2 and np.isfinite(losses).all()  # chunks 2 and 3 ran the learner
    assert checkpoint.saved_layout(run_dir / "seed_0", 3 * CHUNK_STEPS)["parallel"] == "pipeline"
    resumed = trainer.run(tiny_config(run_dir, chunks=4, save_replay=True, resume=str(run_dir)), verbose=False)
    assert resumed.fns.layout.mode == "data" and resumed.steps == 4 * CHUNK_STEPS
    assert (np.asarray(resumed.state.agent.updates) == u * (3 * CHUNK - warm)).all()
