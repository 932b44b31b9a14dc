"""Checkpoints: round trip, bit-for-bit resume with the replay saved, resume without it, config
mismatch, and clear errors for bad checkpoint directories."""

import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bipedjax import load_policy
from bipedjax.training import trainer
from bipedjax.runs.checkpoint import CheckpointError, load_config, load_learner_state
from bipedjax.config import ConfigError
from bipedjax.config.io import replace_path, replace_paths
from bipedjax.config import ALGOS
from trainer_tiny import CHUNK_STEPS, tiny_config

pytestmark = pytest.mark.e2e  # training runs, checkpoints and resumes


def _equal_trees(a, b):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return len(la) == len(lb) and all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("ckpt")
    straight = trainer.run(tiny_config(root / "straight", chunks=2), verbose=False)
    half = trainer.run(tiny_config(root / "half", chunks=1, save_replay=True), verbose=False)
    return root, straight, half


def test_round_trip_same_actions(runs):
    root, straight, _ = runs
    obs = np.asarray(straight.state.env_state.obs[1])  # (num_envs, 29) of seed 1
    policy, config = load_policy(root / "straight" / "seed_1")
    assert config == tiny_config(root / "straight", chunks=2)
    assert policy.step == 2 * CHUNK_STEPS
    learner = straight.fns.learner
    expected = learner.policy(learner.policy_params(trainer.seed_slice(straight.state.agent, 1)), obs)
    np.testing.assert_array_equal(policy(obs), expected)
    assert policy(obs[0]).shape == (6,)
    np.testing.assert_allclose(policy(obs[0]), expected[0], rtol=1e-6)


def test_resume_with_replay_is_bit_for_bit(runs):
    root, straight, _ = runs
    resumed_dir = root / "resumed"
    shutil.copytree(root / "half", resumed_dir)
    config = tiny_config(resumed_dir, chunks=2, resume=str(resumed_dir), save_replay=True)
    resumed = trainer.run(config, verbose=False)
    assert resumed.fns is straight.fns  # the same compiled program, restored carry included
    assert straight.fns.chunk._cache_size() == 1
    assert _equal_trees(resumed.state, straight.state)
    # the log continues: episode numbers go on, no duplicate steps
    lines = [json.loads(x) for x in (resumed_dir / "seed_0" / "metrics.jsonl").read_text().splitlines()]
    episodes = [r["episode"] for r in lines if r["kind"] == "episode"]
    assert episodes == list(range(1, len(episodes) + 1))
    assert [r["step"] for r in lines if r["kind"] == "log"] == [CHUNK_STEPS, 2 * CHUNK_STEPS]


def test_resume_without_replay_refills_the_buffer(runs, tmp_path):
    root, straight, _ = runs
    trainer.run(tiny_config(tmp_path, chunks=1), verbose=False)
    resumed = trainer.run(tiny_config(tmp_path, chunks=2, resume=str(tmp_path)), verbose=False)
    assert resumed.steps == 2 * CHUNK_STEPS
    assert int(resumed.state.replay.size[0]) == CHUNK_STEPS  # only the new chunk's transitions
    assert int(resumed.state.agent.updates[0]) > 0  # learning resumed after the refill


def test_a_resume_may_anneal_the_rates_and_bound_the_target_from_its_step_on(runs, tmp_path):
    # the schedule and the bound plan the steps ahead: a run saved without them resumes with them
    # (here both from the resume's step), and its second chunk learns less far and fits a bounded target
    root, straight, _ = runs
    shutil.copytree(root / "half", tmp_path / "half")
    config = replace_paths(tiny_config(tmp_path / "half", chunks=2, resume=str(tmp_path / "half")), {
        "train.lr_anneal_to": 0.01, "train.lr_anneal_start": 0, "train.lr_anneal_steps": 1,
        "agent.critic_target_range": (-1e-3, 1e-3), "agent.critic_target_range_from": CHUNK_STEPS})
    resumed = trainer.run(config, verbose=False)
    before = load_learner_state(root / "half" / "seed_0", CHUNK_STEPS, load_config(root / "half" / "seed_0"))[1]

    def moved(state, seed):
        return sum(float(jnp.sum(jnp.abs(a - b))) for a, b in zip(
            jax.tree.leaves(trainer.seed_slice(state.agent.actor_params, seed)), jax.tree.leaves(before.actor_params)))

    assert 0 < moved(resumed.state, 0) < 0.1 * moved(straight.state, 0)
    logs = [json.loads(x) for x in (tmp_path / "half" / "seed_0" / "metrics.jsonl").read_text().splitlines()]
    targets = {r["step"]: r["q/target"] for r in logs if r["kind"] == "log"}
    assert abs(targets[CHUNK_STEPS]) > 2e-3 and abs(targets[2 * CHUNK_STEPS]) <= 1e-3 * (1 + 1e-6)  # then bounded
    saved = load_config(tmp_path / "half" / "seed_0")  # the new checkpoints keep what they ran with
    assert saved.train.lr_anneal_to == 0.01 and saved.agent.critic_target_range_from == CHUNK_STEPS


def test_a_best_from_the_trajectory_a_resume_abandoned_is_replaced(runs, tmp_path):
    """A run stopped after a new best but before its next checkpoint resumes from the older step and
    may find a best again at that step, or at an earlier one: the new best replaces the old."""
    from bipedjax.runs import checkpoint

    _, _, half = runs
    state, config = trainer.seed_slice(half.state, 0), tiny_config(tmp_path)
    mgr = checkpoint.best_manager(tmp_path)
    for step in (30, 30, 20):  # the abandoned trajectory's best, then the resumed run's two
        checkpoint.save_best(mgr, step, state, config, {"best_step": step})
    mgr.close()
    assert checkpoint.best_step(tmp_path) == 20 and sorted(p.name for p in (tmp_path / "best").iterdir()) == ["20"]
    assert load_policy(tmp_path / "best")[0].step == 20


def test_config_mismatch_is_refused(runs):
    root, _, _ = runs
    config = replace_path(tiny_config(root / "half", chunks=2, resume=str(root / "half")), "agent.actor_lr", 5e-4)
    with pytest.raises(ConfigError, match="agent.actor_lr"):
        trainer.run(config, verbose=False)


def test_load_config_and_steps(runs):
    root, _, _ = runs
    assert load_config(root / "straight").train.num_seeds == 2  # the parent reads seed_0's
    policy, _ = load_policy(root / "straight" / "seed_0", step=CHUNK_STEPS)
    assert policy.step == CHUNK_STEPS
    with pytest.raises(CheckpointError, match="no step 7"):
        load_policy(root / "straight" / "seed_0", step=7)


def test_unfinished_save_leaves_the_last_checkpoint_usable(runs, tmp_path):
    root, _, _ = runs
    run_dir = tmp_path / "run"
    shutil.copytree(root / "straight" / "seed_0", run_dir)
    broken = run_dir / f"{3 * CHUNK_STEPS}.orbax-checkpoint-tmp-1234567"
    (broken / "state").mkdir(parents=True)
    (broken / "state" / "junk").write_bytes(b"\0" * 10)
    policy, _ = load_policy(run_dir)
    assert policy.step == 2 * CHUNK_STEPS


def test_bad_checkpoint_dirs_name_the_dir(runs, tmp_path):
    root, _, _ = runs
    missing = tmp_path / "nope"
    with pytest.raises(CheckpointError, match=f"{missing}.*does not exist"):
        load_policy(missing)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(CheckpointError, match=f"{empty}.*no finished checkpoint"):
        load_policy(empty)
    with pytest.raises(CheckpointError, match="seed_0"):
        load_policy(root / "straight")  # per-seed runs: pass one of them
    corrupt = tmp_path / "corrupt"
    shutil.copytree(root / "straight" / "seed_0", corrupt)
    step_dir = corrupt / str(2 * CHUNK_STEPS) / "state"
    for f in step_dir.rglob("*"):
        if f.is_file():
            f.write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match=f"{corrupt}.*corrupt"):
        load_policy(corrupt)
    shutil.rmtree(corrupt / str(2 * CHUNK_STEPS) / "config")
    with pytest.raises(CheckpointError, match="missing config"):
        load_policy(corrupt)
    with pytest.raises(CheckpointError, match="does not exist"):
        trainer.run(tiny_config(tmp_path / "r", resume=str(missing)), verbose=False)


@pytest.mark.parametrize("algo", ALGOS)
def test_every_learners_state_checkpoints_and_loads_back_as_its_policy(algo, tmp_path):
    """The checkpoint knows nothing of a learner's insides: DDPG's one critic, TD3's stacked
    twins and td3c51's logits save as the learner's state and load back through its own
    structure (Brax's load_policy rebuilds from the config alike)."""
    from bipedjax.runs import checkpoint
    from bipedjax.training.program import make_train, seed_keys

    config = replace_paths(tiny_config(tmp_path, num_seeds=1), {"agent.algo": algo})
    fns = make_train(config)
    state = trainer.seed_slice(fns.init(seed_keys(config)), 0)  # the init program only: no chunk compiled
    mgr = checkpoint.manager(tmp_path, 1)
    checkpoint.save(mgr, 7, state, config, {}, False)
    mgr.close()
    policy, loaded = load_policy(tmp_path)
    assert loaded == config and policy.step == 7
    obs = np.asarray(state.env_state.obs)
    np.testing.assert_array_equal(policy(obs), fns.learner.policy(fns.learner.policy_params(state.agent), obs))
    learner, agent = load_learner_state(tmp_path, 7, loaded)
    assert jax.tree.structure(agent) == jax.tree.structure(state.agent) and _equal_trees(agent, state.agent)
    np.testing.assert_array_equal(learner.critic_value(agent, obs, policy(obs)),
                                  fns.learner.critic_value(state.agent, obs, policy(obs)))


def test_a_checkpoint_of_the_older_config_format_is_refused_in_one_line(runs, tmp_path):
    from bipedjax.config.io import FORMAT_1_COMMIT

    root, _, _ = runs
    old = tmp_path / "old"
    shutil.copytree(root / "straight" / "seed_0", old)
    path = old / str(2 * CHUNK_STEPS) / "config" / "metadata"  # orbax JsonSave: the config as plain JSON
    saved = json.loads(path.read_text())
    del saved["format"]
    path.write_text(json.dumps(saved))
    with pytest.raises(CheckpointError, match=f"format 1 .*check out commit {FORMAT_1_COMMIT}") as err:
        load_policy(old)
    assert str(old) in str(err.value) and "\n" not in str(err.value)
    path.write_text(json.dumps({**saved, "format": 3}))
    with pytest.raises(CheckpointError, match="format 3"):
        load_policy(old)


def test_a_reward_term_added_since_the_save_restores_as_zeros():
    # a checkpoint from before a reward term existed has no env_state.metrics["reward/<term>"]:
    # each step writes those anew, so it restores as zeros; any other missing leaf is refused
    from typing import Any, NamedTuple

    from bipedjax.runs.checkpoint import as_structure

    class Env(NamedTuple):
        obs: Any
        metrics: Any

    class State(NamedTuple):
        env_state: Any
        updates: Any

    f32 = lambda *shape: jax.ShapeDtypeStruct(shape, jnp.float32)  # noqa: E731
    template = State(Env(f32(2, 3), {"reward/alive": f32(2), "reward/new_term": f32(2)}), f32(1))
    saved = {"env_state": {"obs": np.ones((2, 3)), "metrics": {"reward/alive": np.full(2, 0.5)}}, "updates": np.ones(1)}
    state = as_structure(template, saved)
    np.testing.assert_array_equal(state.env_state.metrics["reward/new_term"], np.zeros(2))
    np.testing.assert_array_equal(state.env_state.metrics["reward/alive"], np.full(2, 0.5))
    del saved["updates"]
    with pytest.raises(KeyError):
        as_structure(template, saved)
