"""train.py and evaluate.py end to end: one tiny train.py run in a child process (the one every
test here reads), loaded back, evaluated on MJX and on MuJoCo C, best and latest; the error cases."""

import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bipedjax import load_policy

pytestmark = pytest.mark.e2e  # a train.py run in a child process, evaluated by evaluate.py

ROOT = Path(__file__).resolve().parent.parent
TRAIN_ARGS = ["--num-envs", "4", "--total-steps", "160", "--warmup-steps", "80", "--chunk-iterations", "20",
              "--env.episode-seconds", "0.5", "--batch-size", "16", "--replay-capacity", "1000",
              "--actor-hidden", "32", "32", "--critic-hidden", "32", "32", "--log-interval", "80",
              "--checkpoint-interval", "80", "--eval-interval", "80", "--eval-episodes", "2", "--no-progress",
              "--no-tensorboard", "--devices", "1", "--seed", "4", "--reward", "r1"]
FIGURES = ("fig05_training_reward.png", "fig06_reward_q0.png", "fig07_joint_torques.png", "fig08_torque_energy.png",
           "fig09_translations.png", "fig13_orientation.png", "gait_contacts.png", "fig11_reward_by_gait.png")
REQUIRED = ("episode_reward", "episodes", "falls", "forward_distance_mean", "forward_speed_mean",
            "lateral_drift_mean", "gait_counts", "gait_per_episode", "torque", "backend", "checkpoint_step",
            "overrides")
EPISODES = 3


def _run(*args, timeout=300, **env):
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), **env}
    return subprocess.run([sys.executable, *map(str, args)], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=timeout)


def _can_render() -> bool:
    """Whether MuJoCo can make an offscreen renderer here (asked in a child process, as evaluate.py
    would, with the same MUJOCO_GL)."""
    code = ("import bipedjax, mujoco; m = mujoco.MjModel.from_xml_string('<mujoco><worldbody/></mujoco>'); "
            "mujoco.Renderer(m, 16, 16)")
    return _run("-c", code, timeout=120).returncode == 0


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    d = tmp_path_factory.mktemp("train") / "ckpt"
    proc = _run("train.py", *TRAIN_ARGS, "--ckpt-dir", d)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return d, proc


@pytest.fixture(scope="module")
def run_dir(trained):
    return trained[0]


def test_train_py_trains_checkpoints_and_its_policy_loads(trained):
    run_dir, proc = trained
    assert "bytes/transition" in proc.stderr and "first chunk" in proc.stderr
    policy, config = load_policy(run_dir, step="latest")
    assert (config.train.seed, config.reward.name, config.train.num_envs, policy.step) == (4, "r1", 4, 160)
    action = np.asarray(policy(np.zeros((3, 29), np.float32)))
    assert action.shape == (3, 6) and np.all(np.abs(action) <= 1)
    assert (run_dir / "metrics.jsonl").is_file() and sorted(p.name for p in run_dir.iterdir() if p.name.isdigit()) == \
        ["160", "80"]
    evals = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines() if '"eval"' in line]
    best = max(evals, key=lambda r: r["eval/score"])  # the first of equal scores
    best_policy, _ = load_policy(run_dir)  # the best by default
    assert (best_policy.which, best_policy.step) == ("best", best["step"])


@pytest.fixture(scope="module")
def evaluate_module():
    spec = importlib.util.spec_from_file_location("evaluate", ROOT / "evaluate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def mjx_report(run_dir):
    proc = _run("evaluate.py", run_dir, "--episodes", EPISODES, "--no-video")
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads((run_dir / "eval" / "report.json").read_text()), proc.stdout


def _assert_finite(value, path=""):
    if isinstance(value, dict):
        for k, v in value.items():
            if path + k == "torque.cost_of_transport" and v is None:
                continue  # None when no episode moved forward (documented in the report)
            _assert_finite(v, f"{path}{k}.")
    elif isinstance(value, list):
        for v in value:
            _assert_finite(v, path)
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        assert math.isfinite(value), path
    else:
        assert isinstance(value, (str, bool)), (path, value)


def _check_report(rep, backend, episodes):
    for key in REQUIRED:
        assert key in rep, key
        _assert_finite(rep[key], f"{key}.")
    assert rep["backend"] == backend and rep["episodes"] == episodes
    assert set(rep["episode_reward"]) == {"mean", "median", "std", "min", "max"}
    assert set(rep["gait_counts"]) >= {"res1", "res2", "res3", "res4"}
    assert sum(rep["gait_counts"].values()) == episodes and len(rep["gait_per_episode"]) == episodes
    assert set(rep["torque"]["legs"]) == {"right", "left"} and len(rep["torque"]["joints"]) == 6
    for leg in rep["torque"]["legs"].values():
        assert {"rms", "peak", "torque_energy", "mechanical_work"} <= set(leg)
    assert rep["checkpoint_step"] in (80, 160)
    assert 0 <= rep["falls"] <= episodes
    # every fall is put down to a termination condition held at its last recorded state
    ended = [ep["fall_cause"] for ep in rep["per_episode"]]
    assert [bool(c) for c in ended] == [ep["fell"] for ep in rep["per_episode"]]
    assert not any("unknown" in c for c in ended)
    assert set(rep["fall_causes"]) == {"height", "lateral", "roll", "pitch", "yaw", "blow_up", "unknown"}


def test_mjx_evaluation_writes_the_report_and_every_figure(run_dir, mjx_report):
    rep, stdout = mjx_report
    _check_report(rep, "mjx", EPISODES)
    best, _ = load_policy(run_dir)  # evaluate.py takes the best by default and says so
    assert (rep["checkpoint_which"], rep["checkpoint_step"]) == ("best", best.step)
    assert "eval_curve.png" in rep["figures"] and "best in-training evaluation" in stdout
    assert rep["overrides"] == {} and rep["video"] is None
    for name in FIGURES:
        path = run_dir / "eval" / name
        assert path.is_file() and path.stat().st_size > 10_000, name
    assert "episode reward" in stdout and "gait classes" in stdout


def test_mujoco_backend_with_overrides_noise_off_and_a_video(run_dir, evaluate_module, capsys, tmp_path):
    out = tmp_path / "eval_c"
    code = evaluate_module.main([
        str(run_dir), "--backend", "mujoco", "--episodes", str(EPISODES), "--out", str(out), "--param-noise", "off",
        "--step", "latest", "--override", "reward.scales.alive=2", "--override", "physics.friction=0.5",
        "--override", "gait.max_froude=0.2", "--video-seconds", "0.25"])
    stdout = capsys.readouterr().out
    assert code == 0
    rep = json.loads((out / "report.json").read_text())
    _check_report(rep, "mujoco", EPISODES)
    assert rep["overrides"] == {"reward.scales.alive": 2.0, "physics.friction": 0.5, "gait.max_froude": 0.2}
    assert (rep["checkpoint_which"], rep["checkpoint_step"]) == ("latest", 160)
    assert rep["gait_thresholds"]["max_froude"] == 0.2 and rep["param_noise"] is False
    for ep in rep["per_episode"]:  # noise off: the nominal robot, but with half its friction
        assert ep["params"] == {**{k: 1.0 for k in ep["params"]}, "friction": 0.5}
    for name in FIGURES:
        assert (out / name).stat().st_size > 10_000, name
    if _can_render():  # this machine renders offscreen: the video is there
        assert rep["video"] == "rollout.mp4" and (out / "rollout.mp4").stat().st_size > 1_000
    else:  # a machine without offscreen OpenGL: said clearly, the rest done
        assert rep["video"] is None and "OpenGL" in rep["video_note"] and "video skipped" in stdout


def test_both_backends_agree_and_no_opengl_still_completes(run_dir, mjx_report, tmp_path):
    out = tmp_path / "eval_c_noise"
    # an OpenGL backend that cannot load: the video is skipped with a message, the rest is written
    proc = _run("evaluate.py", run_dir, "--backend", "mujoco", "--episodes", EPISODES, "--out", out,
                MUJOCO_GL="no-such-backend")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "video skipped: no OpenGL backend" in proc.stdout and "no-such-backend" in proc.stdout
    c, mjx = json.loads((out / "report.json").read_text()), mjx_report[0]
    assert c["video"] is None and "OpenGL" in c["video_note"]
    assert all((out / name).stat().st_size > 10_000 for name in FIGURES)
    for a, b in zip(c["per_episode"], mjx["per_episode"]):
        assert a["params"] == pytest.approx(b["params"], rel=1e-6)  # the same physics per episode
    # float64 C against float32 MJX: the same policy gives nearly the same episodes
    assert c["episode_reward"]["mean"] == pytest.approx(mjx["episode_reward"]["mean"], rel=0.25, abs=0.5)


def test_missing_directory_is_one_line_without_traceback(tmp_path):
    proc = _run("evaluate.py", tmp_path / "nope", timeout=120)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert lines[-1].startswith("evaluate.py: error:") and str(tmp_path / "nope") in lines[-1]
    assert "Traceback" not in proc.stderr and len([ln for ln in lines if "error" in ln]) == 1


def test_a_corrupt_checkpoint_is_one_line_without_traceback(run_dir, tmp_path):
    # a truncated array file: orbax fails on one array while its reads of the others go on
    corrupt = _copy_run(run_dir, tmp_path / "truncated")
    shutil.rmtree(corrupt / "best")  # the latest is the one evaluate.py and a resume read
    files = sorted((f for f in (corrupt / "160" / "state").rglob("*") if f.is_file() and f.parent.name == "d"),
                   key=lambda f: f.stat().st_size)
    biggest = files[-1]
    biggest.write_bytes(biggest.read_bytes()[: biggest.stat().st_size // 2])
    for args in (("evaluate.py", corrupt, "--episodes", 1, "--no-video"),
                 ("train.py", *TRAIN_ARGS, "--total-steps", 320, "--resume", corrupt)):
        proc = _run(*args)
        assert proc.returncode != 0
        lines = proc.stderr.strip().splitlines()
        assert "corrupt or unreadable" in lines[-1] and str(corrupt) in lines[-1], lines[-3:]
        assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr, proc.stderr[-3000:]
        assert sum("corrupt or unreadable" in line for line in lines) == 1  # train.py's own progress lines may come before it


def _fails(module, capsys, *args):
    assert module.main([str(a) for a in args] + ["--no-video", "--episodes", "1", "--backend", "mujoco"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("evaluate.py: error:"), err
    return err[0]


def _copy_run(run_dir, dest):
    shutil.copytree(run_dir, dest, ignore=shutil.ignore_patterns("eval"))
    return dest


def _edit_saved_config(run, edit):
    shutil.rmtree(run / "best")  # the latest checkpoint is the one read
    path = run / "160" / "config" / "metadata"  # orbax JsonSave: the config as plain JSON
    cfg = json.loads(path.read_text())
    edit(cfg)
    path.write_text(json.dumps(cfg))


def test_error_cases(run_dir, evaluate_module, capsys, tmp_path):
    ev = evaluate_module
    assert "does not exist" in _fails(ev, capsys, tmp_path / "missing")

    empty = tmp_path / "empty"
    empty.mkdir()
    msg = _fails(ev, capsys, empty)
    assert str(empty) in msg and "no finished checkpoint" in msg

    corrupt = _copy_run(run_dir, tmp_path / "corrupt")
    for f in (corrupt / "160" / "state").rglob("*"):
        if f.is_file() and f.parent.name == "d":
            f.write_bytes(b"garbage")
    msg = _fails(ev, capsys, corrupt, "--step", "latest")
    assert str(corrupt) in msg and "corrupt" in msg

    assert "no step 7" in _fails(ev, capsys, run_dir, "--step", "7")
    no_best = _copy_run(run_dir, tmp_path / "no_best")
    shutil.rmtree(no_best / "best")
    assert "has no best checkpoint" in _fails(ev, capsys, no_best, "--step", "best")
    assert "use best, latest or a step number" in _fails(ev, capsys, run_dir, "--step", "newest")

    # a checkpoint whose saved network does not match its parameters
    other_net = _copy_run(run_dir, tmp_path / "other_net")
    _edit_saved_config(other_net, lambda c: c["agent"].update(actor_hidden=[64, 64]))
    msg = _fails(ev, capsys, other_net)
    assert str(other_net) in msg and "incompatible model" in msg

    # a checkpoint of a robot with other actuators
    five = tmp_path / "five_motors.xml"
    xml = (ROOT / "models" / "biped.xml").read_text()
    five.write_text(xml.replace('<motor name="left_hip" joint="left_hip"/>', ""))
    other_robot = _copy_run(run_dir, tmp_path / "other_robot")
    _edit_saved_config(other_robot, lambda c: c["env"].update(model_path=str(five)))
    msg = _fails(ev, capsys, other_robot)
    assert str(other_robot) in msg and "incompatible model" in msg

    assert "unknown config key" in _fails(ev, capsys, run_dir, "--override", "env.nope=1")
    assert "env.fall_height" in _fails(ev, capsys, run_dir, "--override", "env.fall_height=-1")
    assert "KEY=VALUE" in _fails(ev, capsys, run_dir, "--override", "friction")
    assert "unknown physics parameter" in _fails(ev, capsys, run_dir, "--override", "physics.leg_length=2")


def test_per_seed_run_directories(run_dir, evaluate_module, tmp_path):
    parent = tmp_path / "seeds"
    for k in range(2):
        _copy_run(run_dir, parent / f"seed_{k}")
    out = tmp_path / "seeds_eval"
    assert evaluate_module.main([str(parent), "--backend", "mujoco", "--episodes", "1", "--no-video", "--no-figures",
                                 "--out", str(out)]) == 0
    summary = json.loads((out / "report.json").read_text())
    assert set(summary["seeds"]) == {"seed_0", "seed_1"}
    for k in range(2):
        report = json.loads((out / f"seed_{k}" / "report.json").read_text())
        assert report["episodes"] == 1 and report["figures"] == [] and not list((out / f"seed_{k}").glob("*.png"))


def test_the_fall_line_says_when_a_fall_broke_several_conditions():
    from bipedjax.evaluation.summary import _causes_text

    assert _causes_text({"roll": 0, "pitch": 5}, 5) == " (ended by: pitch 5)"
    assert _causes_text({"roll": 1, "pitch": 5}, 5) == " (ended by: roll 1, pitch 5; some broke more than one)"
    assert _causes_text({"roll": 0, "pitch": 0}, 0) == ""
