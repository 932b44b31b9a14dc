"""The product benchmarks (benchmarks/): `run.py --quick` in a child process, and in process what
needs no compile of its own (the training part's program, traced; the replay's bytes; the peers'
C-engine evaluator; the tables and plots of each script on a synthetic result).

The child runs run.py's physics and compile parts, as a user runs them, with the suite's XLA
flags (conftest.py: the lowest backend optimization, which more than halves these compiles; a
smoke run's timings are not figures). Its figures are checked against what they come from (the
raw seconds of each timed call, the model's clock), not against each other. The training part
compiles a program as large as the physics part's two and the memory part's train.py and the
brax SAC peer compile programs of their own, which would take this file past a minute and a half
on a 2-core machine: they are left to a full run, and checked here without compiling (the
training program traced and its figures read off raw seconds; what the memory child runs against
the training part's config). The studies (studies/) are not tested: they are reproduced by their
commits.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
BENCH = REPO / "benchmarks"
sys.path.insert(0, str(BENCH))

PHYSICS_ROW_FIELDS = (
    # the names of issue 2 (env_sps.py --json) and of issue 6 (run.py)
    "num_envs", "bare_mjx_physics_sps", "env_physics_sps", "env_agent_sps", "mujoco_c_physics_sps",
    "mujoco_c_1thread_physics_sps", "env_over_bare_time", "bare_mjx_over_mujoco_c", "env_over_mujoco_c",
    "env_over_mujoco_c_1thread", "bare_mjx_over_mujoco_c_1thread", "env_compile_s",
)


def _positive(x) -> bool:
    return isinstance(x, (int, float)) and np.isfinite(x) and x > 0


def _median(xs) -> float:
    return float(np.median(xs))


def _physics_steps_per_agent_step() -> int:
    """Physics steps per agent step by the model's own clock: the control period over the
    timestep of the model the env steps."""
    from bipedjax.config import Config
    from bipedjax.envs.task import Task

    config = Config()
    steps = config.env.control_dt / float(Task(config).mj_model.opt.timestep)
    assert steps == pytest.approx(round(steps), abs=1e-6), steps
    return int(round(steps))


@pytest.mark.e2e
def test_run_quick_measures_physics_and_compile(tmp_path):
    """`run.py --quick --parts physics compile` in a child process: every line of the physics
    part, its figures from their raw seconds, the compile figures, the table and the plot."""
    import common

    from bipedjax.config import Config

    out_json = tmp_path / "bench.json"
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    p = subprocess.run([sys.executable, str(BENCH / "run.py"), "--quick", "--parts", "physics", "compile",
                        "--json", str(out_json), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    result = json.loads(out_json.read_text())

    assert result["errors"] == {}, result["errors"]
    assert result["quick"] is True and set(result["part_seconds"]) == set(result["parts"]) == {"physics", "compile"}
    assert not {"memory", "training", "peers"} & set(result)
    assert result["machine"]["cores"] >= 1 and result["machine"]["cpu"]
    for pkg in ("jax", "mujoco", "mujoco-mjx"):
        assert result["versions"][pkg]
    s = result["settings"]
    assert s["solver_iterations"] >= 1 and s["steps_per_call"] == common.QUICK_STEPS_PER_CALL
    assert s["randomize_stds"] == Config().randomize.stds

    # physics: every line; each figure is the steps of a timed call over the median of its raw
    # seconds (rounded to the microsecond in the JSON); physics steps are agent steps times what
    # one env step advances the env's clock by
    (row,) = result["physics"]
    assert row["num_envs"] == common.QUICK_NUM_ENVS[0] == s["num_envs"][0]
    for field in PHYSICS_ROW_FIELDS:
        assert _positive(row[field]), (field, row.get(field))
    for line in ("bare_mjx", "env", "mujoco_c", "mujoco_c_1thread"):
        assert len(row[f"{line}_seconds"]) == s["repeats"] >= 3, line
    agent_steps = s["num_envs"][0] * s["steps_per_call"]
    physics_per_agent = _physics_steps_per_agent_step()
    assert s["substeps"] == physics_per_agent == Config().env.substeps
    assert row["env_agent_sps"] == pytest.approx(agent_steps / _median(row["env_seconds"]), rel=1e-3)
    for line in ("bare_mjx", "env", "mujoco_c"):
        assert row[f"{line}_physics_sps"] == pytest.approx(
            agent_steps * physics_per_agent / _median(row[f"{line}_seconds"]), rel=1e-3), line
    # MuJoCo C runs the same physics steps: the ratio is one of the two lines' median seconds
    assert row["env_over_mujoco_c"] == pytest.approx(
        _median(row["mujoco_c_seconds"]) / _median(row["env_seconds"]), rel=1e-3)

    # compile: --quick takes the physics part's compile instead of compiling again
    c = result["compile"]
    assert c["env_step_s"] == row["env_compile_s"] and c["num_envs"] == row["num_envs"]
    assert c["training_chunk"].startswith("skipped")

    table = (tmp_path / "benchmark.md").read_text()
    assert "## Physics steps/s" in table and "## Compile" in table and "training chunk: skipped" in table
    assert f"| {row['num_envs']} |" in table and "| num_envs |" in p.stdout  # printed too
    assert result["plots"] == [str(tmp_path / "physics_scaling.png")]
    assert (tmp_path / "physics_scaling.png").stat().st_size > 10_000


@pytest.mark.e2e  # traces the default training program: the slow tier
def test_training_part_traces_the_default_program_and_reads_its_figures_off_raw_seconds():
    """The training part's program is the default's but for the batch, the chunk and the warm-up
    (traced, `jax.eval_shape`: compiled by a full run); each figure is a timed call's agent steps
    or updates over the median of the raw seconds."""
    import common
    import jax
    import train_sps

    from bipedjax.config import Config
    from bipedjax.training import program

    defaults = Config()
    cfg = train_sps.config(common.QUICK_NUM_ENVS[0], None, common.QUICK_STEPS_PER_CALL, quick=True)
    assert cfg.agent == defaults.agent and cfg.env == defaults.env and cfg.reward == defaults.reward
    assert cfg.train.updates_per_step == defaults.train.updates_per_step and cfg.train.warmup_steps == 0
    fns = program.make_train(cfg)
    state = jax.eval_shape(fns.init, program.seed_keys(cfg))
    after, metrics = jax.eval_shape(fns.chunk, state)
    assert jax.tree.structure(after) == jax.tree.structure(state)
    assert metrics.learning.shape == (cfg.train.chunk_iterations,)

    env_s, train_s = [0.2, 0.1, 0.3], [1.0, 2.0, 0.5]
    row = train_sps.figures(cfg, env_s, train_s, env_compile_s=3.0, train_compile_s=4.0)
    steps = cfg.train.chunk_iterations * cfg.train.num_envs
    assert row["env_sps"] == pytest.approx(steps / 0.2) and row["train_sps"] == pytest.approx(steps / 1.0)
    assert row["updates_per_s"] == pytest.approx(cfg.train.chunk_iterations * cfg.train.updates_per_step / 1.0)
    assert row["ratio"] == pytest.approx(0.2) and row["algo"] == defaults.agent.algo
    assert row["train_seconds"] == train_s and row["repeats"] == 3 and row["train_compile_s"] == 4.0


def test_replay_figures_are_the_default_training_programs_buffer():
    """The memory part's replay bytes: the arrays the default training program's replay buffer
    allocates (`jax.eval_shape` of its init: nothing is allocated), times the seeds."""
    import jax

    import run
    from bipedjax.config import Config
    from bipedjax.training import program

    cfg = Config()
    data = jax.eval_shape(program.make_train(cfg).buffer.init).data  # the transitions, without the counters
    leaves = jax.tree.leaves(data)
    assert {x.shape[0] for x in leaves} == {cfg.train.replay_capacity}
    figures = run.replay_figures()
    assert figures["replay_capacity"] == cfg.train.replay_capacity
    assert figures["replay_bytes"] == sum(int(np.prod(x.shape)) * x.dtype.itemsize for x in leaves) * cfg.train.num_seeds
    assert figures["replay_bytes_per_transition"] * figures["replay_capacity"] == figures["replay_bytes"]


def test_quick_memory_child_trains_the_training_parts_program():
    """run.py --quick's memory child: train.py's command line (`short_training_args`) gives the
    training part's config (`common.QUICK_TRAINING`) but for the host's fields, two chunks of it."""
    import common
    import run
    import train

    from bipedjax.config import HOST_FIELDS
    from bipedjax.config.io import to_dict

    def program_fields(config):
        data = to_dict(config)
        for name in HOST_FIELDS:
            data["train"].pop(name)
        return data

    child = train.parse_config(run.short_training_args(quick=True))
    quick = common.bench_config(common.QUICK_TRAINING)
    assert program_fields(child) == program_fields(quick)
    assert child.train.total_steps == 2 * quick.train.num_envs * quick.train.chunk_iterations


def test_peers_evaluate_in_the_c_engine_and_skip_sb3_with_a_message():
    import peers

    e = peers.evaluate_policy(lambda obs: np.zeros(6, np.float32), episodes=1)
    assert e["episodes"] == 1 and 0 <= e["falls"] <= 1 and e["episode_seconds"] > 0
    assert np.isfinite(e["forward_speed_mps"]) and np.isfinite(e["episode_reward"])
    assert peers.OURS == "bipedjax_td3" and peers.OURS in peers.PEERS
    if peers.sb3_available() is None:
        return  # stable-baselines3 is installed here: its peers train (run.py's full run)
    out = peers.run(quick=True, which=("sb3_ddpg", "sb3_td3"))
    assert "not installed" in out["sb3_ddpg"]["skipped"] and "peers" in out["sb3_td3"]["skipped"]
    assert "| sb3_ddpg |" in out["markdown"]


def _physics_row(n: int, bare: float) -> dict:
    env = 0.95 * bare
    return {"num_envs": n, "bare_mjx_physics_sps": bare, "env_physics_sps": env, "env_agent_sps": env / 5,
            "mujoco_c_1thread_physics_sps": 6e4, "mujoco_c_physics_sps": 1.2e5, "mujoco_c_threads": 2,
            "env_over_bare_time": 1 / 0.95, "env_over_bare_time_paired": 1.05, "env_over_bare_time_min": 1.04,
            "bare_mjx_over_mujoco_c": bare / 1.2e5, "env_over_mujoco_c": env / 1.2e5,
            "env_over_mujoco_c_1thread": env / 6e4, "bare_mjx_over_mujoco_c_1thread": bare / 6e4}


def test_run_and_env_sps_tables_and_plots_from_a_result(tmp_path):
    import env_sps
    import run

    rows = [_physics_row(n, bare) for n, bare in ((1, 2e3), (16, 2e4), (256, 4e4))]
    training = {"default_algo": "td3", "rows": [
        {"num_envs": n, "updates_per_step": 4, "iterations": 20, "env_sps": 5e3, "train_sps": 1e3 * (i + 1),
         "updates_per_s": 60.0, "ratio": 0.2 * (i + 1), "train_compile_s": 40.0} for i, n in enumerate((64, 256))]}
    result = {"machine": {"cpu": "test cpu", "usable_cores": 2, "memory_gib": 1.0, "system": "test",
                          "load_average_at_start": [0, 0, 0]},
              "versions": {"jax": "x", "mujoco": "y"}, "physics": rows,
              "compile": {"num_envs": 16, "repeats": 1, "env_step_s": 12.0, **run.training_compile({"training": training})},
              "memory": {"peak_rss": "skipped: test", "replay_bytes": 2**20, "replay_bytes_per_transition": 264},
              "training": training, "errors": {"peers": "RuntimeError: test"}}
    text = run.markdown(result)
    assert "## Training (TD3, default config)" in text and "| 256 | 4 |" in text
    assert "training chunk (20 iterations; num_envs 64, 256): 40.0 s (median; each 40, 40 s)" in text
    assert "peak RSS: skipped: test" in text and "- peers: RuntimeError: test" in text
    paths = run.plot(result, tmp_path)
    assert [Path(p).name for p in paths] == ["physics_scaling.png", "training_scaling.png"]
    assert all(Path(p).stat().st_size > 10_000 for p in paths)

    profile = [{"variant": v, "physics_sps": 1e4, "time_over_bare": 1.0, "time_over_bare_paired": 1.0,
                "flops": 7e7, "compile_s": 15.0} for v in ("bare_mjx", "env")]
    stages = {"num_envs": 256, "seconds_per_physics_step": 0.029,
              "stages": [{"stage": "solver (Newton)", "seconds_per_step": 0.019, "share": 0.67}]}
    text = env_sps.markdown({"rows": rows, "profile": profile, "stages": stages})
    assert text.count("target <= 1.10x holds") == len(rows) and "| bare_mjx |" in text
    assert "mjx.step stages at num_envs 256 (one physics step 29.00 ms" in text


def test_modes_summary_and_tables_from_a_result():
    """modes.py's targets are ratios of its own rows, and its tables hold every row."""
    import modes

    def training_row(mode: str, n: int, sps: float) -> dict:
        devices, _, seeds = modes.MODES[mode]
        return {"mode": mode, "num_envs": n, "devices": devices, "num_seeds": seeds, "seed_steps_per_s": sps,
                "agent_sps_per_seed": sps / seeds, "physics_sps": 5 * sps, "updates_per_s": sps / 16,
                "cores_busy": 1.5, "compile_s": 30.0}

    physics = {"devices": 2, "settings": {"steps_per_call": 8, "repeats": 5}, "rows": [
        {"num_envs": 64, "bare_1dev_physics_sps": 2e4, "bare_sharded_physics_sps": 3e4, "bare_sharded_speedup": 1.5,
         "env_1dev_physics_sps": 2e4, "env_sharded_physics_sps": 2.8e4, "env_sharded_speedup": 1.4,
         "mujoco_c_physics_sps": 1e5, "env_sharded_over_mujoco_c": 0.28, "bare_1dev_cores_busy": 1.3,
         "bare_sharded_cores_busy": 1.9, "mujoco_c_cores_busy": 2.0}]}
    machine = {"load_average_at_start": [1, 1, 1]}
    result = {"settings": {"num_envs": [64], "iterations": 20, "repeats": 5, "default_num_envs": 64}, "workers": [
        {"devices": 1, "one_thread_per_program": False, "machine": machine,
         "training": [training_row("single", 64, 1000.0), training_row("vmap2", 64, 1500.0)]},
        {"devices": 2, "one_thread_per_program": False, "machine": machine, "physics": physics,
         "training": [training_row(m, 64, sps) for m, sps in
                      (("single", 900.0), ("vmap2", 1400.0), ("data", 1200.0), ("seeds", 2100.0), ("pipeline", 1300.0))]},
        {"devices": 2, "one_thread_per_program": True, "machine": machine,
         "training": [training_row("single", 64, 800.0), training_row("pipeline", 64, 1100.0)]}]}
    result["summary"] = summary = modes.summary(result)
    assert summary["physics_speedup_2_devices"] == {64: 1.5}
    assert summary["seeds_on_mesh_over_vmap2"][64] == pytest.approx(2100 / 1400)
    assert summary["data_over_single"][64] == pytest.approx(1200 / 900)
    assert summary["pipeline_over_single"][64] == pytest.approx(1300 / 900)
    assert summary["fastest_one_seed"][64] == {"mode": "pipeline", "devices": 2, "over_today": pytest.approx(1.3)}
    text = modes.markdown(result)
    assert text.count("| 64 | ") == 2 + 5 + 2 + 1  # every training row, and the physics row
    assert "## Physics: one XLA host device against the env batch sharded over 2" in text
    assert "fastest one-seed layout over today's single-device process: 64 envs pipeline 1.30x" in text


def test_gpu_refuses_a_cpu_only_jax(capsys):
    import gpu

    with pytest.raises(SystemExit) as exit_info:
        gpu.main(["--quick"])
    assert exit_info.value.code == 2 and "no accelerator" in capsys.readouterr().err


def test_readme_lists_every_script_and_each_results_folder_is_a_scripts():
    readme = (BENCH / "README.md").read_text()
    scripts = sorted(p.stem for p in BENCH.glob("*.py") if p.name != "common.py")
    assert {"run", "env_sps", "train_sps", "peers", "modes", "gpu"} <= set(scripts)
    for name in scripts:
        assert f"| `{name}.py` |" in readme, name
    for folder in (BENCH / "results").iterdir():
        assert folder.is_dir() and folder.name in scripts, folder.name
