"""The benchmark harness: `benchmarks/run.py --quick --json` runs and writes the promised fields.

The whole quick run (every part, about two minutes on a quiet 2-core CPU) runs in a child
process, as a user runs it; its figures are checked against what they come from (the raw seconds
of each timed call, the replay buffer's array shapes, the env's own clock), not against each
other. Also: the sphere-feet model of the solver sweep, the table and plot writers on a synthetic
result, the sharding tables, and that the README lists every script.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

pytestmark = pytest.mark.e2e  # the benchmarks, run as command lines in child processes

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
    """What one env step advances the env's own clock by, in physics steps: pipeline_state.time
    after one `env.step` from a reset, over the model's timestep."""
    import jax

    from bipedjax import BipedEnv
    from bipedjax.config import Config

    env = BipedEnv(Config(), auto_reset=False)
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    after = jax.jit(env.step)(state, np.zeros(env.action_size, np.float32))
    dt = float(after.pipeline_state.time) - float(state.pipeline_state.time)
    steps = dt / float(env.task.mj_model.opt.timestep)
    assert steps == pytest.approx(round(steps), abs=1e-3), steps
    return int(round(steps))


def _replay_array_bytes() -> tuple:
    """(bytes, capacity) of the default training program's replay buffer, from the shapes of
    the arrays its `init()` would allocate (`jax.eval_shape`: nothing is allocated)."""
    import jax

    from bipedjax import program
    from bipedjax.config import Config

    cfg = Config()
    buffer = program.make_train(cfg).buffer
    data = jax.eval_shape(buffer.init).data  # the transitions' arrays, without the two counters
    leaves = jax.tree.leaves(data)
    capacities = {x.shape[0] for x in leaves}
    assert len(capacities) == 1, capacities
    return sum(int(np.prod(x.shape)) * x.dtype.itemsize for x in leaves) * cfg.train.num_seeds, capacities.pop()


def test_run_quick_writes_every_part_to_json_table_and_plots(tmp_path):
    """`run.py --quick` as a user runs it: every part, small, in a child process. Its peers part
    is also the check that brax's own SAC trainer trains on `BipedEnv` (brax's Env interface)
    and that its policy runs in the C-engine evaluator."""
    import common
    import peers

    from bipedjax.config import Config

    out_json = tmp_path / "bench.json"
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    p = subprocess.run([sys.executable, str(BENCH / "run.py"), "--quick", "--json", str(out_json), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=900, cwd=tmp_path, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    result = json.loads(out_json.read_text())

    for key in ("machine", "versions", "settings", "physics", "compile", "memory", "training", "peers", "errors",
                "part_seconds", "total_seconds"):
        assert key in result, key
    assert result["errors"] == {}, result["errors"]
    assert result["quick"] is True and set(result["part_seconds"]) == set(result["parts"])
    assert result["machine"]["cores"] >= 1 and result["machine"]["cpu"]
    for pkg in ("jax", "mujoco", "mujoco-mjx"):
        assert result["versions"][pkg]
    s = result["settings"]
    assert s["substeps"] == 5 and s["solver_iterations"] >= 1 and s["steps_per_call"] == common.QUICK_STEPS_PER_CALL

    # physics: every line; each figure is the steps of a timed call over the median of its raw
    # seconds (rounded to the microsecond in the JSON), physics steps are agent steps times what
    # one env step advances the env's clock by
    (row,) = result["physics"]
    assert row["num_envs"] == common.QUICK_NUM_ENVS[0] == s["num_envs"][0]
    for field in PHYSICS_ROW_FIELDS:
        assert field in row, field
        assert _positive(row[field]), (field, row[field])
    for line in ("bare_mjx", "env", "mujoco_c", "mujoco_c_1thread"):
        assert len(row[f"{line}_seconds"]) == s["repeats"] >= 3, line
    agent_steps = s["num_envs"][0] * s["steps_per_call"]
    physics_per_agent = _physics_steps_per_agent_step()
    assert s["substeps"] == physics_per_agent == 5
    assert row["env_agent_sps"] == pytest.approx(agent_steps / _median(row["env_seconds"]), rel=1e-3)
    for line in ("bare_mjx", "env", "mujoco_c"):
        assert row[f"{line}_physics_sps"] == pytest.approx(
            agent_steps * physics_per_agent / _median(row[f"{line}_seconds"]), rel=1e-3), line
    # MuJoCo C runs the same physics steps: the ratio is one of the two lines' median seconds
    assert row["env_over_mujoco_c"] == pytest.approx(
        _median(row["mujoco_c_seconds"]) / _median(row["env_seconds"]), rel=1e-3)

    # compile, memory, training
    c = result["compile"]
    assert _positive(c["env_step_s"]) and _positive(c["training_chunk_s"])
    m = result["memory"]
    assert _positive(m["peak_rss_bytes"]) and m["replay_capacity"] == Config().train.replay_capacity
    replay_bytes, replay_capacity = _replay_array_bytes()
    assert m["replay_bytes"] == replay_bytes and m["replay_capacity"] == replay_capacity
    (t,) = result["training"]["rows"]
    for field in ("env_sps", "train_sps", "updates_per_s", "ratio", "train_compile_s"):
        assert _positive(t[field]), (field, t[field])
    # each figure from the raw seconds of the timed calls: a chunk of steps_per_call iterations
    # of num_envs agent steps, updates_per_step (the default's) updates per iteration
    assert t["updates_per_step"] == result["training"]["default_updates_per_step"] == Config().train.updates_per_step
    assert t["iterations"] == s["steps_per_call"] and t["num_envs"] == s["num_envs"][0]
    assert len(t["env_seconds"]) == len(t["train_seconds"]) == s["repeats"]
    train_s, env_s = _median(t["train_seconds"]), _median(t["env_seconds"])
    assert t["train_sps"] == pytest.approx(agent_steps / train_s)
    assert t["env_sps"] == pytest.approx(agent_steps / env_s)
    assert t["updates_per_s"] == pytest.approx(s["steps_per_call"] * Config().train.updates_per_step / train_s)
    assert t["ratio"] == pytest.approx(env_s / train_s)
    assert t["algo"] == result["training"]["default_algo"] == Config().agent.algo
    assert t["env_compile_s"] == row["env_compile_s"]  # the physics part's env program, not compiled again

    # peers: ours (named after the learner it ran: the default) and brax SAC trained and were
    # evaluated; SB3 ran or says why not
    out = result["peers"]
    for name in peers.PEERS:
        assert name in out, name
    assert out[peers.OURS]["settings"]["algo"] == Config().agent.algo  # the learner it trained
    assert peers.OURS == "bipedjax_" + out[peers.OURS]["settings"]["algo"]
    for name in (peers.OURS, "brax_sac"):
        r = out[name]
        assert "eval" in r, (name, r)
        assert r["agent_steps"] > 0 and _positive(r["agent_sps"]) and r["wall_s"] >= out["wall_budget_s"]
        e = r["eval"]
        assert e["episodes"] == out["eval_episodes"] and 0 <= e["falls"] <= e["episodes"]
        assert np.isfinite(e["forward_speed_mps"]) and np.isfinite(e["episode_reward"])
    for name in ("sb3_ddpg", "sb3_td3"):
        r = out[name]
        assert "eval" in r or "not installed" in r.get("skipped", ""), (name, r)

    table = (tmp_path / "benchmark.md").read_text()
    for heading in ("Physics steps/s", "Compile", "Memory", "Training", "Peers"):
        assert f"## {heading}" in table, heading
    assert "| brax_sac |" in table and f"| {peers.OURS} |" in table and "| num_envs |" in p.stdout  # printed too
    assert f"## Training ({Config().agent.algo.upper()}, default config)" in table
    for png in ("physics_scaling.png", "training_scaling.png"):
        assert (tmp_path / png).stat().st_size > 10_000, png


def test_sphere_feet_model_puts_four_spheres_on_each_sole():
    from bipedjax.robot import corner_sphere_feet_xml

    xml = (REPO / "models" / "biped.xml").read_text()
    box = mujoco.MjModel.from_xml_string(xml)
    spheres = mujoco.MjModel.from_xml_string(corner_sphere_feet_xml(xml, radius=0.003))
    assert box.npair == 2 and spheres.npair == 8
    np.testing.assert_allclose(spheres.body_mass, box.body_mass)  # the spheres weigh nothing
    np.testing.assert_array_equal(spheres.pair_solref, np.repeat(box.pair_solref, 4, axis=0))
    np.testing.assert_array_equal(spheres.pair_friction, np.repeat(box.pair_friction, 4, axis=0))

    # standing on the floor: every sphere's bottom at the box sole's height
    d_box, d_sph = mujoco.MjData(box), mujoco.MjData(spheres)
    for m, d in ((box, d_box), (spheres, d_sph)):
        mujoco.mj_forward(m, d)
    foot = mujoco.mj_name2id(box, mujoco.mjtObj.mjOBJ_GEOM, "right_foot")
    sole = d_box.geom_xpos[foot, 2] - box.geom_size[foot, 2]  # the foot box is level at qpos0
    for i in range(4):
        g = mujoco.mj_name2id(spheres, mujoco.mjtObj.mjOBJ_GEOM, f"right_sole{i}")
        assert d_sph.geom_xpos[g, 2] - spheres.geom_size[g, 0] == pytest.approx(sole, abs=1e-9)


def test_markdown_and_plots_from_a_result(tmp_path):
    import run

    rows = []
    for n, bare in ((1, 2e3), (16, 2e4), (256, 4e4)):
        env_sps = 0.95 * bare
        rows.append({"num_envs": n, "bare_mjx_physics_sps": bare, "env_physics_sps": env_sps,
                     "env_agent_sps": env_sps / 5, "mujoco_c_1thread_physics_sps": 6e4, "mujoco_c_physics_sps": 1.2e5,
                     "mujoco_c_threads": 2, "env_over_bare_time": 1 / 0.95, "bare_mjx_over_mujoco_c": bare / 1.2e5,
                     "env_over_mujoco_c": env_sps / 1.2e5, "env_over_mujoco_c_1thread": env_sps / 6e4,
                     "bare_mjx_over_mujoco_c_1thread": bare / 6e4})
    result = {"machine": {"cpu": "test cpu", "usable_cores": 2, "memory_gib": 1.0, "system": "test",
                          "load_average_at_start": [0, 0, 0]},
              "versions": {"jax": "x", "mujoco": "y"}, "physics": rows,
              "compile": {"num_envs": 16, "repeats": 1, "env_step_s": 12.0, "training_chunk": "skipped: test"},
              "memory": {"peak_rss": "skipped: test", "replay": "skipped: test"},
              "training": {"skipped": "not there"}, "errors": {}}
    text = run.markdown(result)
    assert text.count("\n| ") >= 4 and "skipped: test" in text
    paths = run.plot(result, tmp_path)
    assert [Path(p).name for p in paths] == ["physics_scaling.png"]
    assert Path(paths[0]).stat().st_size > 10_000


def test_peers_skip_sb3_with_a_message_when_it_is_not_installed():
    import peers

    missing = peers.sb3_available()
    if missing is None:
        pytest.skip("stable-baselines3 is installed here")
    out = peers.run(quick=True, which=("sb3_ddpg", "sb3_td3"))
    assert "not installed" in out["sb3_ddpg"]["skipped"] and "peers" in out["sb3_td3"]["skipped"]
    assert "sb3_ddpg" in out["markdown"]


def test_sharding_tables_from_the_committed_result():
    """The merged sharding script's tables, from its committed JSON (both former scripts' runs)."""
    import sharding

    result = json.loads((BENCH / "results" / "sharding.json").read_text())
    text = sharding.markdown(result)
    assert "## Physics" in text and "## Probe" in text
    assert text.count("estimated training iteration") == len(result["probe"]["results"]) == 2
    # the committed Markdown holds the same tables
    committed = (BENCH / "results" / "sharding.md").read_text()
    for line in text.splitlines():
        if line.startswith("| ") and line[2:3].isdigit():
            assert line in committed, line


def test_modes_tables_and_targets_from_the_committed_result():
    """modes.py's tables and target lines, from its committed JSON: the same as its committed
    Markdown, and the summary's ratios the rows' own."""
    import modes

    result = json.loads((BENCH / "results" / "modes.json").read_text())
    summary = json.loads(json.dumps(modes.summary(result)))  # JSON's string keys
    assert summary == result["summary"]
    two = next(w for w in result["workers"] if w["devices"] == 2 and not w["one_thread_per_program"])
    rows = {(r["mode"], r["num_envs"]): r for r in two["training"]}
    assert summary["seeds_on_mesh_over_vmap2"]["64"] == pytest.approx(
        rows["seeds", 64]["seed_steps_per_s"] / rows["vmap2", 64]["seed_steps_per_s"])
    text = modes.markdown(result)
    committed = (BENCH / "results" / "modes.md").read_text()
    assert text.strip() == committed.strip()


def test_readme_lists_every_script():
    readme = (BENCH / "README.md").read_text()
    scripts = sorted(p.name for p in BENCH.glob("*.py") if p.name != "common.py")
    assert scripts and "sharding.py" in scripts and "shard_sps.py" not in scripts
    for name in scripts:
        assert f"| `{name}` |" in readme, name


def test_tilted_soles_corner_spheres_agree_across_engines_and_box_feet_agree_in_a_shallow_stance():
    """contact_tilt.py's measurement on two tilts: the corner spheres' contacts and twist response
    are the C engine's on MJX at every depth; the box feet's at 0.3 mm (every corner within MJX's
    1 mm skin), and at 3 mm MJX keeps fewer corners at a 0.03 rad pitch (plane_convex's skin)."""
    import contact_tilt

    qpos, models = contact_tilt.standing_models()
    rows = {}
    for feet, model in models.items():
        standing = contact_tilt._standing(model, qpos)
        for depth in (0.0003, 0.003):
            for r in contact_tilt.measure(model, standing, depth, tilts=(0.0, 0.03)):
                rows[feet, depth, r["axis"], r["angle"]] = r
    for (feet, depth, axis, angle), r in rows.items():
        if feet == "4 corner spheres" or depth == 0.0003:
            assert r["contacts_c"] == r["contacts_mjx"] > 0, (feet, depth, axis, angle)
            assert r["yaw_acc_mjx"] == pytest.approx(r["yaw_acc_c"], rel=1e-2), (feet, depth, axis, angle)
    deep = rows["box", 0.003, "pitch", 0.03]
    assert deep["contacts_mjx"] < deep["contacts_c"]
