"""The training loop: logs, no recompiles, determinism, truncation bookkeeping, seed vmap."""

import json
from pathlib import Path

import jax
import numpy as np
import pytest

from bipedjax.training import devices, trainer
from bipedjax.training.program import seed_keys
from bipedjax.runs.checkpoint import run_dirs
from bipedjax.config.io import replace_path
from bipedjax.envs.rewards import TERM_NAMES
from trainer_tiny import CHUNK, CHUNK_STEPS, NUM_ENVS, tiny_config

pytestmark = pytest.mark.e2e  # the training loop end to end


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("run")
    config = replace_path(tiny_config(root, chunks=3), "train.tensorboard", True)
    return config, trainer.run(config, verbose=False)


def _read(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_run_writes_logs_per_seed(first_run):
    config, result = first_run
    root = config.train.ckpt_dir
    assert result.steps == 3 * CHUNK_STEPS
    for k in range(2):
        run_dir = run_dirs(config.train.ckpt_dir, 2)[k]
        assert str(run_dir).endswith(f"seed_{k}")
        assert any((run_dir / "tb").iterdir())
        lines = _read(run_dir / "metrics.jsonl")
        assert lines[0]["kind"] == "start" and lines[0]["replay_bytes"] == 64 * 264
        episodes = [r for r in lines if r["kind"] == "episode"]
        logs = [r for r in lines if r["kind"] == "log"]
        assert [r["step"] for r in logs] == [CHUNK_STEPS, 2 * CHUNK_STEPS, 3 * CHUNK_STEPS]
        # 10-step episodes in 2 envs over 15 iterations: at least 2 end (all by the time limit or a fall)
        assert len(episodes) >= 2 and [r["episode"] for r in episodes] == list(range(1, len(episodes) + 1))
        rewards = [r["reward"] for r in episodes]
        for i, r in enumerate(episodes):
            assert set(r) >= {"step", "env", "reward", "average_reward", "q0", "length", "terminated"}
            np.testing.assert_allclose(r["average_reward"], np.mean(rewards[max(0, i - 249): i + 1]), rtol=1e-6)
            assert r["length"] <= 10 and (r["terminated"] or r["length"] == 10)
        last = logs[-1]
        for key in ("episodes/average_reward", "losses/critic", "losses/actor", "q/mean", "q/target",
                    "noise/sigma", "env/nonfinite_resets", "sps/agent", "sps/physics", "sps/updates", "sys/rss_mb"):
            assert key in last and last[key] is not None, key
        for key in ("episodes/reward", "episodes/q0", "episodes/length"):  # null in an interval where no episode ended
            assert key in last and any(r[key] is not None for r in logs), key
        assert all(f"reward/{t}" in last for t in TERM_NAMES)
        # mixed exploration (the default) logs the envs' sigma range, which the log line prints
        low, high = config.exploration.env_sigma_range
        assert (last["noise/env_sigma_low"], last["noise/env_sigma_high"]) == pytest.approx((low, high))
        assert f"sigma {low:.3g}-{high:.3g} over the envs" in trainer._log_line(last, 2)
        # physics steps per agent step as the env does them: its clock's advance in one step over
        # the model's timestep
        env = result.fns.env
        start = env.reset(jax.random.PRNGKey(0))
        advance = env.step(start, np.zeros(env.action_size, np.float32)).pipeline_state.time - start.pipeline_state.time
        substeps = float(advance) / float(env.mjx_model.opt.timestep)
        assert last["sps/physics"] / last["sps/agent"] == pytest.approx(substeps, rel=1e-4)
        # agent steps/s (both seeds) times only the chunks, so at least the steps over the wall time
        # between the last two log lines
        wall = logs[-1]["time"] - logs[-2]["time"]
        assert last["sps/agent"] >= 0.99 * 2 * (logs[-1]["step"] - logs[-2]["step"]) / wall
        assert [r["step"] for r in result.records[k]] == [r["step"] for r in logs]  # what run() returns is the log
    assert sorted(p.name for p in Path(root).iterdir()) == ["seed_0", "seed_1"]


def test_no_recompiles_after_the_first_chunk(first_run):
    config, result = first_run
    fns = result.fns
    assert fns.chunk._cache_size() == 1
    state = fns.init(seed_keys(config))
    for _ in range(2):  # fresh carries and returned carries alike
        state, _ = fns.chunk(state)
    assert fns.chunk._cache_size() == 1
    # a second run (other seed, other dir) reuses the compiled program
    assert trainer.get_train(replace_path(config, "train.seed", 5)) is fns


def test_same_seed_same_parameters(first_run, tmp_path):
    config, result = first_run
    again = trainer.run(replace_path(replace_path(config, "train.ckpt_dir", str(tmp_path)), "train.tensorboard", False),
                        verbose=False)
    leaves = jax.tree.leaves(result.state.agent), jax.tree.leaves(again.state.agent)
    assert all(np.array_equal(a, b) for a, b in zip(*leaves))
    # the two seeds of one run are different agents
    actor = again.state.agent.actor_params
    assert not np.array_equal(jax.tree.leaves(actor)[0][0], jax.tree.leaves(actor)[0][1])


def test_transitions_store_final_obs_and_termination_only(first_run):
    config, result = first_run
    fns = result.fns
    state = fns.init(seed_keys(config))
    state, m1 = fns.chunk(state)
    state, m2 = fns.chunk(state)  # 10 iterations: every env's first episode ends at iteration 9 at the latest
    finished = np.concatenate([m1.finished, m2.finished])[:, 0]  # (10, num_envs), seed 0
    terminated = np.concatenate([m1.terminated, m2.terminated])[:, 0]
    data = jax.tree.map(lambda x: np.asarray(x[0]), state.replay.data)

    def row(it, env):  # capacity 64 > 20 rows: no wrap yet
        return it * NUM_ENVS + env

    reset_obs = np.asarray(state.env_state.obs[0])
    assert finished.any()
    for it in range(2 * CHUNK):
        for env in range(NUM_ENVS):
            r = row(it, env)
            assert data.done[r] == float(terminated[it, env])
            if it + 1 < 2 * CHUNK:
                continues = np.array_equal(data.next_obs[r], data.obs[row(it + 1, env)])
                assert continues != finished[it, env]  # next_obs is the true last obs, not the reset obs
            elif finished[it, env]:
                assert not np.array_equal(data.next_obs[r], reset_obs[env])
    # truncated episodes (length 10) are stored with done = 0: bootstrapped
    assert np.all(data.done[[row(it, e) for it, e in zip(*np.nonzero(finished & ~terminated))]] == 0)


def test_warmup_then_learning(first_run):
    config, result = first_run
    records = result.records[0]
    assert records[0]["train/learning"] and records[-1]["sps/updates"] > 0
    # warm-up = 8 transitions from 2 envs: the first 4 iterations act randomly without updates,
    # the 5th (the buffer holds 8) learns
    fns = result.fns
    state, metrics = fns.chunk(fns.init(seed_keys(config)))
    assert np.asarray(metrics.learning).tolist() == [False, False, False, False, True]
    assert np.asarray(state.agent.updates).tolist() == [config.train.updates_per_step] * 2  # none in warm-up
    critic = np.asarray(metrics.update["losses/critic"])  # (iterations, seeds)
    assert np.all(critic[:4] == 0) and np.all(critic[4] > 0)


def test_evaluation_inside_training_keeps_the_best_checkpoint(tmp_path):
    from bipedjax import load_policy

    # two seeds, as first_run: evaluation settings stay outside the compiled program, so this run
    # reuses it; seed 0's run directory is checked
    config = tiny_config(tmp_path, chunks=3, eval_interval=CHUNK_STEPS, eval_episodes=3, max_to_keep=1)
    result = trainer.run(config, verbose=False)
    tmp_path = tmp_path / "seed_0"
    evals = [r for r in _read(tmp_path / "metrics.jsonl") if r["kind"] == "eval"]
    assert [r["step"] for r in evals] == [CHUNK_STEPS, 2 * CHUNK_STEPS, 3 * CHUNK_STEPS]
    for r in evals:
        assert set(r) >= {"eval/return", "eval/falls", "eval/length", "eval/forward_speed", "eval/lateral_drift",
                          "eval/walk_fraction", "eval/score", "eval/best", "wall_seconds"}
        assert 0 <= r["eval/falls"] <= 3 and 0.0 <= r["eval/walk_fraction"] <= 1.0
    scores = [r["eval/score"] for r in evals]
    best = int(np.argmax(scores))  # the first of equal scores
    assert [r["eval/best"] for r in evals] == [i == 0 or s > max(scores[:i]) for i, s in enumerate(scores)]
    assert [r["wall_seconds"] for r in evals] == sorted(r["wall_seconds"] for r in evals)
    policy, _ = load_policy(tmp_path)  # the best by default
    assert (policy.which, policy.step) == ("best", evals[best]["step"])
    latest, _ = load_policy(tmp_path, step="latest")
    assert (latest.which, latest.step) == ("latest", 3 * CHUNK_STEPS)
    assert result.steps == 3 * CHUNK_STEPS
    # the evaluation's episodes are deterministic: the final actor scores the same again, on the
    # rollout the run compiled, which every run of the program shares (other host fields, here
    # the budget and the directory, are the same program)
    learner = result.fns.learner
    evaluator = trainer.get_evaluator(config, result.fns)
    later = tiny_config(tmp_path.parent / "later", chunks=5, eval_interval=CHUNK_STEPS, eval_episodes=3, max_to_keep=1)
    assert trainer.get_train(later) is result.fns
    assert trainer.get_evaluator(later, result.fns).rollout is evaluator.rollout
    params = devices.local_copy(learner.policy_params(trainer.seed_slice(result.state.agent, 0)))
    again = evaluator(params)
    assert again == {k: v for k, v in evals[-1].items() if k.startswith("eval/") and k != "eval/best"}


def test_mirrored_batches_with_r2_store_the_reward_odd_part(first_run, tmp_path):
    """r2's k2 v_y changes sign in the mirror image: the replay keeps that part of each reward
    (-k2 v_y of the step's end state), and a mirror-symmetric reward stores nothing extra."""
    from bipedjax.training.program import make_train
    from bipedjax.envs.task import OBS_NAMES

    config, result = first_run
    assert config.agent.mirror_batches and result.state.replay.data.reward_odd is None  # the default: symmetric
    config = replace_path(tiny_config(tmp_path, num_seeds=1), "reward.name", "r2")
    fns = make_train(config)
    state, _ = fns.chunk(fns.init(seed_keys(config)))
    data = jax.tree.map(lambda x: np.asarray(x[0]), state.replay.data)
    filled = int(state.replay.size[0])
    lateral_velocity = data.next_obs[:filled, OBS_NAMES.index("vy")]
    odd = config.reward.table()["lateral_velocity"] * lateral_velocity  # r2's -k2 v_y
    np.testing.assert_allclose(data.reward_odd[:filled], odd, rtol=1e-4, atol=1e-6)
    assert np.abs(data.reward_odd[:filled]).max() > 0


def test_the_training_program_learns_with_the_actor_mirror_loss(first_run):
    """`agent.actor_mirror_loss` (on by default) through the trainer's program: the task's mirror
    maps reach the learner (`program.training_learner`) and the loss is logged."""
    config, result = first_run
    assert config.agent.actor_mirror_loss > 0
    mirror = [r["losses/actor_mirror"] for r in result.records[0] if r.get("losses/actor_mirror") is not None]
    assert mirror and np.all(np.isfinite(mirror)) and max(mirror) > 0
