"""Checkpoints: round trip, bit-for-bit resume with the replay saved, resume without it, config
mismatch, and clear errors for bad checkpoint directories."""

import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bipedjax import load_policy, trainer
from bipedjax.checkpoint import CheckpointError, load_config, load_learner_state
from bipedjax.config import ConfigError
from bipedjax.config_io import replace_path, replace_paths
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


def test_a_resume_may_anneal_the_learning_rates(runs, tmp_path):
    # the schedule plans the steps ahead: a run saved with another one (the default's, which
    # starts past this budget) resumes with this one, and its second chunk learns less far
    root, straight, _ = runs
    shutil.copytree(root / "half", tmp_path / "half")
    config = tiny_config(tmp_path / "half", chunks=2, resume=str(tmp_path / "half"))
    config = replace_paths(config, {"train.lr_anneal_to": 0.01, "train.lr_anneal_start": 0, "train.lr_anneal_steps": 1})
    annealed = trainer.run(config, verbose=False)
    before = load_learner_state(root / "half" / "seed_0", CHUNK_STEPS, load_config(root / "half" / "seed_0"))[1]

    def moved(state, seed):
        return sum(float(jnp.sum(jnp.abs(a - b))) for a, b in zip(
            jax.tree.leaves(trainer.seed_slice(state.agent.actor_params, seed)), jax.tree.leaves(before.actor_params)))

    assert 0 < moved(annealed.state, 0) < 0.1 * moved(straight.state, 0)
    saved = load_config(tmp_path / "half" / "seed_0")
    assert saved.train.lr_anneal_to == 0.01  # the new checkpoints keep the schedule they ran with


def test_a_resume_may_switch_the_critic_to_the_huber_loss(runs, tmp_path):
    # the loss enters no state: a run saved with the squared error resumes with a Huber loss
    # (narrow enough here that the tiny run's errors reach past it) and learns differently
    root, straight, _ = runs
    shutil.copytree(root / "half", tmp_path / "half")
    config = tiny_config(tmp_path / "half", chunks=2, resume=str(tmp_path / "half"))
    switched = trainer.run(replace_path(config, "agent.critic_huber_delta", 1e-3), verbose=False)
    assert switched.steps == 2 * CHUNK_STEPS
    assert not _equal_trees(switched.state.agent.critic_params, straight.state.agent.critic_params)
    assert load_config(tmp_path / "half" / "seed_0").agent.critic_huber_delta == 1e-3


def test_a_resume_past_the_bound_s_start_bounds_the_td_target_and_a_bound_at_the_budget_is_no_bound(runs, tmp_path):
    # the default bound starts at the default budget: a run that ends there is the unbounded run,
    # bit for bit (what keeps the default's store key), and a plain resume past it is bounded
    root, straight, _ = runs
    bound = {"agent.critic_target_range": (-1e-3, 1e-3)}  # narrower than the tiny run's targets
    late = trainer.run(replace_paths(tiny_config(tmp_path / "late", chunks=2),
                                     {**bound, "agent.critic_target_range_from": 2 * CHUNK_STEPS}), verbose=False)
    assert _equal_trees(late.state, straight.state)
    shutil.copytree(root / "half", tmp_path / "half")
    config = tiny_config(tmp_path / "half", chunks=2, resume=str(tmp_path / "half"))
    resumed = trainer.run(replace_paths(config, {**bound, "agent.critic_target_range_from": CHUNK_STEPS}), verbose=False)
    assert not _equal_trees(resumed.state.agent.critic_params, straight.state.agent.critic_params)
    logs = [json.loads(x) for x in (tmp_path / "half" / "seed_0" / "metrics.jsonl").read_text().splitlines()]
    targets = {r["step"]: r["q/target"] for r in logs if r["kind"] == "log"}
    assert abs(targets[CHUNK_STEPS]) > 2e-3 and abs(targets[2 * CHUNK_STEPS]) <= 1e-3 * (1 + 1e-6)  # unbounded, then bounded
    assert load_config(tmp_path / "half" / "seed_0").agent.critic_target_range_from == CHUNK_STEPS


def test_annealing_that_starts_at_the_budget_leaves_the_run_bit_for_bit(runs, tmp_path):
    # what lets a schedule past the budget stay out of the runner's keys (`experiment._spec_config`)
    root, straight, _ = runs
    config = replace_paths(tiny_config(tmp_path, chunks=2), {"train.lr_anneal_to": 0.1,
                                                             "train.lr_anneal_start": 2 * CHUNK_STEPS})
    late = trainer.run(config, verbose=False)
    assert late.fns is not straight.fns  # its own program, with the schedule in it
    assert _equal_trees(late.state, straight.state)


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


def test_td_report_takes_the_learners_own_critic_loss_apart(runs):
    """`td_errors.td_report` over a saved replay buffer: every stored row, and the mean of its
    per-row squared errors is the loss the learner's own critic update computes on those rows."""
    from bipedjax.checkpoint import load_learner_state, load_replay_rows
    from bipedjax.td_errors import td_report

    root, _, _ = runs
    run_dir, step = root / "half" / "seed_1", CHUNK_STEPS
    report = td_report(run_dir, step)
    rows = load_replay_rows(run_dir, step)
    assert report.rows == rows.reward.shape[0] == CHUNK_STEPS  # each agent step of the seed, stored once
    learner, agent = load_learner_state(run_dir, step, load_config(run_dir, step))
    # one chunk of rows: the report's smoothing noise is drawn with fold_in(PRNGKey(0), 0)
    _, metrics = learner.critic_update(agent, rows, jax.random.fold_in(jax.random.PRNGKey(0), 0))
    assert report.mean == pytest.approx(float(metrics["losses/critic"]), rel=1e-4)
    # the learner is the run's own, mirror maps included: its actor update (the mirror loss) runs
    assert learner.cfg.actor_mirror_loss > 0
    _, actor_metrics = learner.actor_update(*learner.prepare(agent, rows))
    assert np.isfinite(float(actor_metrics["losses/actor_mirror"]))
    assert report.median <= report.p99 <= report.max and 0 < report.top_share[1e-4] <= report.top_share[1e-2] <= 1
    assert report.reward_range == (float(rows.reward.min()), float(rows.reward.max()))
    # where the rows lie, recomputed row by row as the report draws them (one chunk, its key)
    seen = rows.replace(obs=learner.observe(agent, rows.obs), next_obs=learner.observe(agent, rows.next_obs))
    target = learner.critic_target(agent, seen, jax.random.fold_in(jax.random.PRNGKey(0), 0))
    q = np.asarray(learner.q_values(agent.critic_params, seen.obs, seen.action))
    order = np.argsort(-np.mean(np.square(q - np.asarray(target)), axis=0))
    k = max(1, len(order) // 1000)  # the top 0.1% of rows, at least one
    top, others = order[:k], order[k:]
    gap, extent = np.abs(q[0] - q[1]), np.max(np.abs(np.asarray(seen.obs)), axis=-1)
    assert report.critic_gap == pytest.approx((np.median(gap[top]), np.median(gap[others])), rel=1e-4)
    assert report.input_extent == pytest.approx((np.median(extent[top]), np.median(extent[others])), rel=1e-5)
    with pytest.raises(CheckpointError, match="holds no replay buffer"):
        td_report(root / "straight" / "seed_0", 2 * CHUNK_STEPS)


def test_a_reward_term_added_since_the_save_restores_as_zeros():
    # a checkpoint from before a reward term existed has no env_state.metrics["reward/<term>"]:
    # each step writes those anew, so it restores as zeros; any other missing leaf is refused
    from typing import Any, NamedTuple

    from bipedjax.checkpoint import _as_structure

    class Env(NamedTuple):
        obs: Any
        metrics: Any

    class State(NamedTuple):
        env_state: Any
        updates: Any

    f32 = lambda *shape: jax.ShapeDtypeStruct(shape, jnp.float32)  # noqa: E731
    template = State(Env(f32(2, 3), {"reward/alive": f32(2), "reward/new_term": f32(2)}), f32(1))
    saved = {"env_state": {"obs": np.ones((2, 3)), "metrics": {"reward/alive": np.full(2, 0.5)}}, "updates": np.ones(1)}
    state = _as_structure(template, saved)
    np.testing.assert_array_equal(state.env_state.metrics["reward/new_term"], np.zeros(2))
    np.testing.assert_array_equal(state.env_state.metrics["reward/alive"], np.full(2, 0.5))
    del saved["updates"]
    with pytest.raises(KeyError):
        _as_structure(template, saved)
