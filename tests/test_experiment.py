"""The experiment runner end to end on a tiny spec: 2 arms x 2 seeds, a few dozen steps, 2 episodes
per checkpoint on both engines and one perturbation. results.json has every seed, report.md has
the intervals, a run killed after its first arm resumes without retraining it, a changed spec is
refused, and the command line reports in one line."""

import dataclasses
import json

import numpy as np
import pytest

from bipedjax import experiment_report, trainer
from bipedjax.experiment import (Arm, Experiment, ExperimentError, Perturbation, Protocol, StoredArm, arm_key,
                                 arm_config, run, train_arm)

TINY = {"env.episode_seconds": 0.25, "agent.actor_hidden": (32, 32), "agent.critic_hidden": (32, 32),
        "agent.batch_size": 16}
TRAIN = {"num_envs": 2, "chunk_iterations": 5, "warmup_steps": 8, "replay_capacity": 64, "log_interval": 10,
         "checkpoint_interval": 10, "eval_interval": 10, "eval_episodes": 2, "tensorboard": False}


def _spec(**changes):
    spec = dict(
        name="tiny", description="a tiny experiment for the tests",
        # the arms differ in the in-training evaluation's episode keys only, a setting outside the
        # compiled program: one training program and one rollout program serve both (compile time)
        arms=(Arm("a", dict(TINY)), Arm("b", {**TINY, "train.eval_seed": 7})),
        seeds=(0, 1), total_steps=30, pairs=(("b", "a"),), train=dict(TRAIN),
        protocol=Protocol(episodes=2, perturbations=(
            Perturbation("friction x0.5", "friction", 0.5, ("physics.friction=0.5",), baseline_size=1.0),)))
    spec.update(changes)
    return Experiment(**spec)


class Killed(Exception):
    pass


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """The experiment killed as its second arm starts training, then the same command again."""
    root = tmp_path_factory.mktemp("experiments")
    exp = _spec()
    runs = []
    original = trainer.run

    def counting(config, **kw):
        runs.append(config.train.eval_seed)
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
    assert runs == [1000, 7, 7]  # arm a trained once; arm b killed as it started, then trained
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
            assert [e["step"] for e in s["eval"]] == [10, 20, 30] and s["train"]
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
    from bipedjax.experiment import REVISIONS, training_revisions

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
def test_evaluations_are_read_back_and_a_changed_spec_is_refused(tiny_run):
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
    with pytest.raises(ExperimentError, match="differs from the one in"):
        run(_spec(seeds=(0, 1, 2)), root, say=lambda msg: None)
    with pytest.raises(ExperimentError, match="unknown config key"):
        run(_spec(name="bad", arms=(Arm("x", {"agent.nope": 1}),), pairs=()), root, say=lambda msg: None)


@pytest.mark.e2e
def test_the_protocol_tests_every_arm_on_the_same_physics(tiny_run):
    exp, root, results, _ = tiny_run
    key = arm_key(arm_config(exp, exp.arms[0]))
    # an override that is the arm's own training noise changes nothing: the same evaluations, read back
    same = run(_spec(name="tiny-same", arms=exp.arms[:1], pairs=(),
                     protocol=dataclasses.replace(exp.protocol, overrides=("randomize.enabled=true",))),
               root, say=lambda msg: None)
    assert same["arms"]["a"]["seeds"][0]["evaluations"] == results["arms"]["a"]["seeds"][0]["evaluations"]
    before = sorted(p.name for p in (root / "store" / key / "evals" / "seed0").iterdir())
    # one that changes it is applied to every evaluation, perturbations included, under its own names
    off = run(_spec(name="tiny-off", arms=exp.arms[:1], pairs=(),
                    protocol=dataclasses.replace(exp.protocol, overrides=("randomize.enabled=false",))),
              root, say=lambda msg: None)
    after = sorted(p.name for p in (root / "store" / key / "evals" / "seed0").iterdir())
    assert len(after) == 2 * len(before) and set(before) < set(after)
    for name in set(after) - set(before):
        report = json.loads((root / "store" / key / "evals" / "seed0" / name / "report.json").read_text())
        assert report["param_noise"] is False and report["overrides"]["randomize.enabled"] is False
    assert set(off["arms"]["a"]["seeds"][0]["perturbations"]) == {"friction x0.5"}
    with pytest.raises(ExperimentError, match="bad evaluation override"):
        _spec(protocol=Protocol(episodes=2, overrides=("randomize.nope=1",))).validate()


@pytest.mark.e2e
def test_an_evaluation_of_another_checkpoint_of_the_same_step_is_redone(tiny_run):
    from bipedjax.checkpoint import commit_stamp
    from bipedjax.experiment import _eval_name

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
    from bipedjax.experiments import EXPERIMENTS

    for exp in EXPERIMENTS.values():
        exp.validate()
        assert len(exp.seeds) >= (5 if exp.name == "recipe" else 3)  # the seed counts
        assert exp.protocol.episodes >= 50


def test_a_whole_number_in_a_spec_is_the_same_arm_as_its_float():
    exp = _spec()
    as_int, as_float = (Arm("x", {"reward.name": "r3", "reward.b1": b1}) for b1 in (2, 2.0))
    assert arm_config(exp, as_int).reward.b1 == 2.0 and isinstance(arm_config(exp, as_int).reward.b1, float)
    assert arm_key(arm_config(exp, as_int)) == arm_key(arm_config(exp, as_float))
    three = Arm("x", {"reward.name": "r3", "reward.b1": 3})
    assert arm_key(arm_config(exp, three)) != arm_key(arm_config(exp, as_float))


def test_a_coefficient_the_reward_does_not_read_leaves_the_key():
    exp = _spec()
    key = lambda overrides: arm_key(arm_config(exp, Arm("x", overrides)))  # noqa: E731
    assert key({"reward.name": "r1", "reward.b1": 7.0}) == key({"reward.name": "r1"})  # r1 reads no b
    assert key({"reward.name": "r3", "reward.b1": 7.0}) != key({"reward.name": "r3"})
    assert key({"reward.name": "r3", "reward.k5": 7.0}) == key({"reward.name": "r3"})  # nor r3 a k
    assert key({"reward.name": "r3-untuned", "reward.b1": 7.0}) == key({"reward.name": "r3-untuned"})
    # the learning-rate annealing, added after the store's first arms: off, or starting at or past
    # the budget (30 steps here), it leaves the key; starting within it, it is in the key
    off, past = {"train.lr_anneal_to": 1.0}, {"train.lr_anneal_to": 0.1, "train.lr_anneal_start": 30}
    within = {"train.lr_anneal_to": 0.1, "train.lr_anneal_start": 10}
    assert key(off) == key(past) == key({}) != key(within) != key({**within, "train.lr_anneal_to": 0.5})
    # constant rates leave the schedule's start and length unread: an arm that pins them off keeps
    # its key whatever the default's start is
    assert key({**within, "train.lr_anneal_to": 1.0}) == key(off)
    # the speed cap of the capped speed term, added later: moved from its default, in the key
    assert key({"reward.forward_speed_cap": 0.5}) != key({})


def test_r1_capped_keys_as_r1_with_its_speed_term_swapped_by_extra_scales():
    """r1-capped's name came after its runs (stored as r1 with extra scales): both are one arm,
    and r1-capped with more scales is r1 with all of them."""
    exp = _spec()
    key = lambda overrides: arm_key(arm_config(exp, Arm("x", overrides)))  # noqa: E731
    swapped = {"forward_velocity": 0.0, "forward_velocity_capped": 1.0}
    assert key({"reward.name": "r1-capped"}) == key({"reward.name": "r1", "reward.extra_scales": swapped})
    assert key({"reward.name": "r1-capped", "reward.extra_scales": {"step_length": 5.0}}) == \
        key({"reward.name": "r1", "reward.extra_scales": {**swapped, "step_length": 5.0}})
    assert key({"reward.name": "r1-capped", "reward.r1_forward_velocity": 2.0}) == \
        key({"reward.name": "r1", "reward.extra_scales": {**swapped, "forward_velocity_capped": 2.0}})
    assert key({"reward.name": "r1-capped"}) != key({"reward.name": "r1"})
    assert key({"reward.name": "r1-capped", "reward.forward_speed_cap": 0.5}) != key({"reward.name": "r1-capped"})
    # r1-swing, the default after r1-capped, keys as r1-capped with the swing-phase term: the
    # feet-air-time experiments' stored runs are the default's
    swing = {"reward.name": "r1-capped", "reward.extra_scales": {"feet_air_time": 5.0}}
    assert key({}) == key({"reward.name": "r1-swing"}) == key(swing) != key({"reward.name": "r1-capped"})


def test_r3_keys_as_its_capped_and_swing_runs_and_r3_uncapped_as_its_printed_runs():
    """r3 with b1 on the capped speed and the swing term at 10 (the default since 2026-12-21) was
    stored as r3 with both in extra_scales (r3-swing): one arm; without the swing term it is r3-n4's
    arm (r3 with the swap in extra_scales, r3-capped*). r3 as printed, stored as plain r3 before
    the fields, keys as r3-uncapped does; the fields leave the other rewards' keys."""
    exp = _spec()
    key = lambda overrides: arm_key(arm_config(exp, Arm("x", overrides)))  # noqa: E731
    swapped = {"forward_velocity": 0.0, "forward_velocity_capped": 2.0}
    before = {"reward.name": "r3", "reward.r3_speed_capped": False, "reward.r3_feet_air_time": 0.0}
    swing_before = {**before, "reward.extra_scales": {**swapped, "feet_air_time": 10.0}}
    assert key({"reward.name": "r3"}) == key(swing_before) == \
        key({"reward.name": "r3", "reward.r3_feet_air_time": 0.0, "reward.extra_scales": {"feet_air_time": 10.0}})
    capped_before = {**before, "reward.extra_scales": swapped}
    assert key({"reward.name": "r3", "reward.r3_feet_air_time": 0.0}) == key(capped_before) != key({"reward.name": "r3"})
    assert key(before) == key({"reward.name": "r3-uncapped"}) == \
        key({"reward.name": "r3-uncapped", "reward.r3_feet_air_time": 3.0})  # r3 as printed ignores the fields
    assert key({"reward.name": "r3", "reward.b1": 3.0}) != key({"reward.name": "r3"})  # b1 is read, capped
    assert key({"reward.name": "r3", "reward.r3_feet_air_time": 5.0}) != key({"reward.name": "r3"})
    for name in ("r1", "r2", "r1-swing"):
        assert key({"reward.name": name, "reward.r3_speed_capped": False, "reward.r3_feet_air_time": 0.0}) == \
            key({"reward.name": name})


def test_a_saved_spec_differing_in_an_unread_coefficient_is_the_same_spec(tmp_path):
    from bipedjax.experiment import check_spec

    exp = _spec(arms=(Arm("a", {**TINY, "reward.name": "r1"}),), pairs=())
    check_spec(exp, tmp_path)
    saved = json.loads((tmp_path / "spec.json").read_text())
    assert saved["configs"]["a"]["reward"]["b1"] == arm_config(exp, exp.arms[0]).reward.b1  # written in full
    saved["configs"]["a"]["reward"]["b1"] += 7.0  # a spec saved when r3's default b1 was another
    (tmp_path / "spec.json").write_text(json.dumps(saved))
    check_spec(exp, tmp_path)  # r1 reads no b: its runs are the same
    saved["configs"]["a"]["reward"]["r1_height"] += 7.0  # one r1 reads
    (tmp_path / "spec.json").write_text(json.dumps(saved))
    with pytest.raises(ExperimentError, match="resolved config"):
        check_spec(exp, tmp_path)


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


def test_a_spec_saved_before_the_annealing_existed_is_the_same_spec(tmp_path):
    from bipedjax.experiment import check_spec

    exp = _spec(arms=(Arm("a", dict(TINY)),), pairs=())
    check_spec(exp, tmp_path)
    saved = json.loads((tmp_path / "spec.json").read_text())
    for name in ("lr_anneal_to", "lr_anneal_start", "lr_anneal_steps"):
        del saved["configs"]["a"]["train"][name]  # read as constant learning rates (the legacy value)
    (tmp_path / "spec.json").write_text(json.dumps(saved))
    check_spec(exp, tmp_path)  # today's annealing starts past this budget: the same runs
    saved["configs"]["a"]["train"].update(lr_anneal_to=0.1, lr_anneal_start=10)  # annealed within it
    (tmp_path / "spec.json").write_text(json.dumps(saved))
    with pytest.raises(ExperimentError, match="resolved config"):
        check_spec(exp, tmp_path)


def test_every_committed_arm_keeps_the_store_key_it_was_recorded_under():
    """A field added to the config (`KEY_ADDED_OFF`, `KEY_UNREAD_COEFFICIENTS`, the schedule's
    normalization) must leave the key of every config saved before it, so the committed reports'
    runs stay where the store holds them."""
    from pathlib import Path

    from bipedjax.config_io import from_dict

    results = sorted((Path(__file__).parent.parent / "benchmarks" / "results").glob("*/results.json"))
    assert results
    for path in results:
        for name, arm in json.loads(path.read_text())["arms"].items():
            assert arm_key(from_dict(arm["config"])) == Path(arm["store"]).name, f"{path.parent.name}: arm {name}"


def test_every_committed_spec_keys_its_arms_as_its_report_recorded():
    """A spec file under benchmarks/experiments/ is relative to the defaults: when a default
    changes, the specs measured before it must pin the old value (as those of 2026-12-21 pin
    reward r1, raw observations and no actor mirror loss), or a rerun trains other arms than its
    report's. Keyed with the report's model path: the key holds it, and a checkout elsewhere has
    another."""
    from pathlib import Path

    from bipedjax.config_io import replace_path
    from bipedjax.experiment import experiment_from_dict

    root = Path(__file__).parent.parent / "benchmarks"
    checked = 0
    for spec_path in sorted((root / "experiments").glob("*.json")):
        spec = json.loads(spec_path.read_text())
        results = root / "results" / spec["name"] / "results.json"
        if not results.is_file():  # not collected yet
            continue
        exp, recorded = experiment_from_dict(spec), json.loads(results.read_text())["arms"]
        for arm in exp.arms:
            stored = recorded[arm.name]
            config = replace_path(arm_config(exp, arm), "env.model_path", stored["config"]["env"]["model_path"])
            assert arm_key(config) == Path(stored["store"]).name, f"{spec_path.name}: arm {arm.name}"
            checked += 1
    assert checked >= 30
