"""The experiment runner end to end on a tiny spec: 2 arms x 2 seeds, a few dozen steps, 2 episodes
per checkpoint on both engines and one perturbation. results.json has every seed, report.md has
the intervals, a run killed after its first arm resumes without retraining it, the store keys
an arm by its whole config, an older store is refused, and the command line reports in one line."""

import dataclasses
import json

import numpy as np
import pytest

from bipedjax.config import Config
from bipedjax.config.io import to_dict
from bipedjax.experiments import report as experiment_report
from bipedjax.experiments.runner import run
from bipedjax.experiments.spec import Arm, Experiment, ExperimentError, Perturbation, Protocol, arm_config
from bipedjax.experiments.store import StoredArm, arm_key, train_arm
from bipedjax.training import trainer

TINY = {"env.episode_seconds": 0.25, "agent.actor_hidden": (32, 32), "agent.critic_hidden": (32, 32),
        "agent.batch_size": 16}
TRAIN = {"num_envs": 2, "chunk_iterations": 5, "warmup_steps": 8, "replay_capacity": 64, "log_interval": 10,
         "checkpoint_interval": 10, "eval_episodes": 2, "tensorboard": False}


def _spec(**changes):
    spec = dict(
        name="tiny", description="a tiny experiment for the tests",
        # the arms differ in how often they evaluate only, a setting outside the compiled program:
        # one training program and one rollout program serve both (compile time)
        arms=(Arm("a", {**TINY, "train.eval_interval": 10}), Arm("b", {**TINY, "train.eval_interval": 15})),
        seeds=(0, 1), total_steps=30, pairs=(("b", "a"),), train=dict(TRAIN),
        protocol=Protocol(episodes=2, perturbations=(
            Perturbation("friction x0.5", "friction", 0.5, ("physics.friction=0.5",), baseline_size=1.0),)))
    spec.update(changes)
    return Experiment(**spec)


class Killed(Exception):
    pass


@pytest.fixture(scope="module", autouse=True)
def few_resamples():
    """Reports of tiny experiments with 200 bootstrap resamples an interval, not 2,000 (what is
    tested is the report's content; tests/test_seedstats.py checks the intervals themselves)."""
    from bipedjax.experiments import seedstats

    saved, seedstats.BOOTSTRAP_REPS = seedstats.BOOTSTRAP_REPS, 200
    yield
    seedstats.BOOTSTRAP_REPS = saved


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """The experiment killed as its second arm starts training, then the same command again."""
    root = tmp_path_factory.mktemp("experiments")
    exp = _spec()
    runs = []
    original = trainer.run

    def counting(config, **kw):
        runs.append(config.train.eval_interval)
        if len(runs) == 2 and not getattr(counting, "resumed", False):
            raise Killed  # the machine went down as arm 2 started
        return original(config, **kw)

    trainer.run = counting
    try:
        with pytest.raises(Killed):
            run(exp, root, say=lambda msg: None)
        counting.resumed = True
        results = run(exp, root, say=lambda msg: None)
    finally:
        trainer.run = original
    return exp, root, results, runs


@pytest.mark.e2e
def test_killed_after_the_first_arm_resumes_without_retraining_it(tiny_run):
    exp, root, results, runs = tiny_run
    assert runs == [10, 15, 15]  # arm a trained once; arm b killed as it started, then trained
    key = arm_key(arm_config(exp, exp.arms[0]))
    assert (root / "store" / key / "s0-2" / "seed_1").is_dir()


@pytest.mark.e2e
def test_results_hold_every_seed_and_its_evaluations(tiny_run):
    exp, root, results, _ = tiny_run
    saved = json.loads((root / "tiny" / "results.json").read_text())
    assert set(saved["arms"]) == {"a", "b"} and saved["git"]["commit"] and saved["machine"]["cores"] >= 1
    assert saved["experiment"]["seeds"] == [0, 1]
    for arm in saved["arms"].values():
        assert [s["seed"] for s in arm["seeds"]] == [0, 1]
        for s in arm["seeds"]:
            assert set(s["evaluations"]) == {"best-mjx", "best-mujoco", "latest-mjx", "latest-mujoco"}
            for e in s["evaluations"].values():
                assert e["episodes"] == 2 and 0.0 <= e["up_rate"] <= 1.0
                assert 0.0 <= e["pitch_fall_share"] + e["yaw_fall_share"] <= 2 * (1.0 - e["up_rate"])
            assert s["evaluations"]["latest-mjx"]["step"] == 30
            assert s["perturbations"]["friction x0.5"]["episodes"] == 2
            steps = [10, 20, 30] if arm["overrides"]["train.eval_interval"] == 10 else [20, 30]
            assert [e["step"] for e in s["eval"]] == steps and s["train"]
            assert all(rev["commit"] == saved["git"]["commit"] for rev in s["trained_by"])
            # every training episode of the log is in its reward statistics (what the paper's Fig. 5 reports)
            logged = [json.loads(line) for line in open(f"{s['run_dir']}/metrics.jsonl")]
            finished = [r["reward"] for r in logged if r.get("kind") == "episode" and r.get("reward") is not None]
            stats = s["train_episode_reward"]
            assert stats["episodes"] == len(finished) > 0
            assert stats["min"] <= stats["median"] <= stats["max"] and stats["mean"] == pytest.approx(
                sum(finished) / len(finished))
    # the revisions that trained each run: arm b's killed start and its start again
    assert [r["event"] for r in saved["arms"]["a"]["seeds"][0]["trained_by"]] == ["start"]
    assert [r["event"] for r in saved["arms"]["b"]["seeds"][0]["trained_by"]] == ["start", "start"]


def test_training_revisions_are_found_for_a_run_of_one_seed_and_of_several(tmp_path):
    """A run of several seeds keeps its revisions beside its seed directories; a run of one seed
    (the runner's odd seed) is its seed's directory and keeps them inside it."""
    from bipedjax.experiments.store import REVISIONS, training_revisions

    line = lambda commit: json.dumps({"event": "start", "commit": commit, "dirty": False}) + "\n"  # noqa: E731
    several, one = tmp_path / "s0-2", tmp_path / "s4-1"
    (several / "seed_0").mkdir(parents=True)
    one.mkdir()
    (several / REVISIONS).write_text(line("a" * 40))
    (one / REVISIONS).write_text(line("b" * 40) + line("c" * 40))
    assert [r["commit"][0] for r in training_revisions(several / "seed_0")] == ["a"]
    assert [r["commit"][0] for r in training_revisions(one)] == ["b", "c"]
    assert training_revisions(tmp_path / "s6-1") == []


@pytest.mark.e2e
def test_report_has_intervals_pairs_and_figures(tiny_run, tmp_path):
    _, _, results, _ = tiny_run
    written = experiment_report.write(results, tmp_path)
    text = (tmp_path / "report.md").read_text()
    assert "95% CI" in text and "IQM" in text and "| b | a |" in text and "friction x0.5" in text
    assert "### episodes without a fall (best checkpoint, MJX)" in text
    assert f"(collected); trained by git {results['git']['commit'][:12]}" in text
    for name in ("curves_steps.png", "curves_wall.png", "training_reward.png", "final_metrics.png",
                 "perturbations.png"):
        assert (tmp_path / name).stat().st_size > 5_000, name
    assert len(written) == 6
    assert "the paper |" not in text
    # each seed's critic loss at the end of training (median of its last five logs) beside its least
    losses = [r["critic_loss"] for r in results["arms"]["a"]["seeds"][0]["train"]]
    row = next(line for line in text.splitlines() if line.startswith("| a | 0 |"))
    assert f"| {float(np.median(losses[-5:])):.3g} ({min(losses):.2g}) |" in row
    # the paper's value of a metric stands beside the arm it belongs to
    experiment_report.write({**results, "paper": {"b": {"train_reward_mean": 16.03}}}, tmp_path)
    table = (tmp_path / "report.md").read_text().split("### training episode reward mean")[1].split("###")[0]
    assert "| the paper |" in table and table.count("16.03") == 1
    assert [row.split("|")[-2].strip() for row in table.splitlines() if row.startswith(("| a ", "| b "))] == ["–", "16.03"]


@pytest.mark.e2e
def test_evaluations_are_read_back_and_a_changed_arm_is_another_arm(tiny_run):
    exp, root, _, _ = tiny_run
    runs = []
    original = trainer.run
    trainer.run = lambda config, **kw: runs.append(config) or original(config, **kw)
    try:
        again = run(exp, root, say=lambda msg: None)
    finally:
        trainer.run = original
    assert runs == []  # every arm finished: nothing trains
    assert again["arms"]["a"]["seeds"][0]["evaluations"] == tiny_run[2]["arms"]["a"]["seeds"][0]["evaluations"]
    # an arm whose config changed (here its budget) is another arm: not found trained
    with pytest.raises(ExperimentError, match="seeds \\[0, 1\\] are not trained"):
        run(_spec(total_steps=20), root, say=lambda msg: None, train=False)
    with pytest.raises(ExperimentError, match="unknown config key"):
        run(_spec(name="bad", arms=(Arm("x", {"agent.nope": 1}),), pairs=()), root, say=lambda msg: None)


@pytest.mark.e2e
def test_the_protocol_tests_every_arm_on_the_same_physics(tiny_run):
    exp, root, results, _ = tiny_run
    key = arm_key(arm_config(exp, exp.arms[0]))
    # an override that is the arm's own training noise changes nothing: the same evaluations, read back
    same = run(_spec(name="tiny-same", arms=exp.arms[:1], pairs=(),
                     protocol=dataclasses.replace(exp.protocol, overrides=(f"randomize.stds={OWN_NOISE}",))),
               root, say=lambda msg: None)
    assert same["arms"]["a"]["seeds"][0]["evaluations"] == results["arms"]["a"]["seeds"][0]["evaluations"]
    before = sorted(p.name for p in (root / "store" / key / "evals" / "seed0").iterdir())
    # one that changes it is applied to every evaluation, perturbations included, under its own names
    off = run(_spec(name="tiny-off", arms=exp.arms[:1], pairs=(),
                    protocol=dataclasses.replace(exp.protocol, overrides=("randomize.stds={}",))),
              root, say=lambda msg: None)
    after = sorted(p.name for p in (root / "store" / key / "evals" / "seed0").iterdir())
    assert len(after) == 2 * len(before) and set(before) < set(after)
    for name in set(after) - set(before):
        report = json.loads((root / "store" / key / "evals" / "seed0" / name / "report.json").read_text())
        assert report["param_noise"] is False and report["overrides"]["randomize.stds"] == {}
    assert set(off["arms"]["a"]["seeds"][0]["perturbations"]) == {"friction x0.5"}
    with pytest.raises(ExperimentError, match="bad evaluation override"):
        _spec(protocol=Protocol(episodes=2, overrides=("randomize.nope=1",))).validate()


OWN_NOISE = json.dumps(Config().randomize.stds)


@pytest.mark.e2e
def test_an_evaluation_of_another_checkpoint_of_the_same_step_is_redone(tiny_run):
    from bipedjax.runs.checkpoint import commit_stamp
    from bipedjax.experiments.runner import _eval_name

    exp, root, results, _ = tiny_run
    key = arm_key(arm_config(exp, exp.arms[0]))
    evals = root / "store" / key / "evals" / "seed0"
    nominal = evals / _eval_name("best", "mjx", exp.protocol) / "report.json"
    perturbed = evals / _eval_name("best", "mjx", exp.protocol, exp.protocol.perturbations[0]) / "report.json"
    saved = {path: json.loads(path.read_text()) for path in (nominal, perturbed)}
    seed_dir = next(d for d in (root / "store" / key).glob("s*/seed_0"))
    assert saved[nominal]["checkpoint_commit_ns"] == commit_stamp(seed_dir / "best", saved[nominal]["checkpoint_step"])
    # as if seed 0 had been trained again in place: the nominal report is of an older checkpoint of
    # the same step; the perturbed one is of this checkpoint (its numbers marked to see it read back)
    nominal.write_text(json.dumps({**saved[nominal], "falls": 99, "checkpoint_commit_ns": saved[nominal]["checkpoint_commit_ns"] - 1}))
    perturbed.write_text(json.dumps({**saved[perturbed], "falls": 98}))
    try:
        again = run(exp, root, say=lambda msg: None, train=False)
    finally:
        perturbed.write_text(json.dumps(saved[perturbed]))
    seed0 = again["arms"]["a"]["seeds"][0]
    assert seed0["evaluations"]["best-mjx"] == results["arms"]["a"]["seeds"][0]["evaluations"]["best-mjx"]
    assert json.loads(nominal.read_text())["checkpoint_commit_ns"] == saved[nominal]["checkpoint_commit_ns"]
    assert seed0["perturbations"]["friction x0.5"]["falls"] == 98


def test_unfinished_runs_of_one_seed_and_of_several_resume_where_they_stopped(tmp_path, monkeypatch):
    """A one-seed run's directory is its root (no seed_<k>/): a run stopped part-way resumes
    from its root, as a several-seed run does, and a finished run trains no more."""
    exp = _spec(seeds=(0, 1, 2, 3))
    stored = StoredArm(tmp_path / arm_key(arm_config(exp, exp.arms[0])), arm_config(exp, exp.arms[0]))
    (stored.run_root(0, 1) / "20").mkdir(parents=True)  # one seed, stopped at 20 of 30
    for k, step in enumerate((20, 30)):  # two seeds in one program, stopped at 20
        (stored.run_root(1, 2) / f"seed_{k}" / str(step)).mkdir(parents=True)
    (stored.run_root(3, 1) / "30").mkdir(parents=True)  # finished
    calls = []
    monkeypatch.setattr(trainer, "run", lambda config, **kw: calls.append(config.train))
    train_arm(exp, exp.arms[0], tmp_path, say=lambda msg: None)
    assert [(t.seed, t.num_seeds, t.resume) for t in calls] == [
        (0, 1, str(stored.run_root(0, 1))), (1, 2, str(stored.run_root(1, 2)))]


def test_command_line_lists_and_refuses_in_one_line(capsys):
    import experiment

    assert experiment.main(["--list"]) == 0
    out = capsys.readouterr().out
    for name in ("recipe", "c1-rewards", "c2-agents", "c3-noise", "c4-stats"):
        assert name in out
    assert experiment.main(["nope"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown experiment 'nope'" in err[0]


def test_the_built_in_experiments_are_valid():
    from bipedjax.experiments.builtin import EXPERIMENTS

    for exp in EXPERIMENTS.values():
        exp.validate()
        assert len(exp.seeds) >= (5 if exp.name == "recipe" else 3)  # the seed counts
        assert exp.protocol.episodes >= 50


def test_a_whole_number_in_a_spec_is_the_same_arm_as_its_float():
    exp = _spec()
    as_int, as_float = (Arm("x", {"reward.scales": {"alive": a}}) for a in (2, 2.0))
    assert arm_config(exp, as_int).reward.scales == {"alive": 2.0}
    assert isinstance(arm_config(exp, as_int).reward.scales["alive"], float)
    assert arm_key(arm_config(exp, as_int)) == arm_key(arm_config(exp, as_float))
    assert arm_key(arm_config(exp, Arm("x", {"reward.scales.alive": 3}))) != arm_key(arm_config(exp, as_float))


def test_the_store_key_is_the_whole_config_but_the_runs_own_fields():
    exp = _spec()
    base = arm_config(exp, Arm("x"))
    key = lambda overrides: arm_key(arm_config(exp, Arm("x", overrides)))  # noqa: E731
    # where and how a run goes: not the arm
    assert key({"train.seed": 5, "train.ckpt_dir": "/elsewhere", "train.log_interval": 7, "train.tensorboard": False,
                "train.num_seeds": 2, "train.devices": 2, "train.parallel": "seeds"}) == arm_key(base)
    # what it learns, to the last field: the arm (a bound or an anneal that would not act included)
    for overrides in ({"agent.tau": 0.01}, {"reward.scales.yaw_sq": -1.0}, {"train.updates_per_step": 2},
                      {"agent.critic_target_range": ()}, {"train.lr_anneal_to": 1.0}, {"randomize.stds.mass": 0.1}):
        assert key(overrides) != arm_key(base), overrides
    # a layout that changes what a seed computes is part of the arm
    assert key({"train.devices": 2, "train.parallel": "data"}) != arm_key(base)
    assert key({"train.devices": 2, "train.parallel": "pipeline"}) != key({"train.devices": 2, "train.parallel": "data"})
    # the model named relative to the checkout: a checkout elsewhere has the same keys
    assert to_dict(base)["env"]["model_path"] == "models/biped.xml"


def test_a_store_of_the_older_config_format_is_refused_in_one_line(tmp_path):
    from bipedjax.config.io import FORMAT_1_COMMIT

    old = tmp_path / "store" / "0123456789ab"
    old.mkdir(parents=True)
    saved = to_dict(Config())
    del saved["format"]
    (old / "config.json").write_text(json.dumps(saved))
    with pytest.raises(ExperimentError, match=f"format 1 .*check out commit {FORMAT_1_COMMIT}.*migrate_store") as err:
        run(_spec(), tmp_path, say=lambda msg: None, train=False)
    assert "\n" not in str(err.value)


def test_robustness_is_one_number_a_seed_over_the_perturbation_set():
    metric = experiment_report.METRIC_BY_KEY["up_perturbed_best_mjx"]
    seed = {"perturbations": {"friction x0.5": {"up_rate": 0.5}, "link masses x1.25": {"up_rate": 1.0},
                              "contact stiffness x2": {"up_rate": 0.0}}}
    assert metric.value(seed) == pytest.approx(0.5)
    assert metric.value({"perturbations": {}}) is None  # no perturbation set: no score, not 0
    assert "up_perturbed_best_mjx" in experiment_report.PAIR_METRICS


def test_an_arm_trained_in_several_programs_reports_each_programs_wall_clock():
    seed = lambda k, run, wall, sps: {"seed": k, "run_dir": run, "wall_seconds": wall, "agent_sps": sps}  # noqa: E731
    two = [seed(0, "/s/k/s0-2/seed_0", 600.0, 3000.0), seed(1, "/s/k/s0-2/seed_1", 600.0, 3000.0),
           seed(2, "/s/k/s2-1", 300.0, 2000.0)]
    assert experiment_report._program_figures(two) == ("10.0 min (seeds 0–1); 5.0 min (seed 2)",
                                                       "3,000 (seeds 0–1); 2,000 (seed 2)")
    assert experiment_report._program_figures(two[:2]) == ("10.0 min", "3,000")  # one program: no labels
