"""The benchmark harness: `benchmarks/run.py --quick --json` runs and writes the promised fields.

The whole quick run (every part, about two minutes on a quiet 2-core CPU) runs in a child
process, as a user runs it. Also: the sphere-feet model of the solver sweep, and the table and
plot writers on a synthetic result.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import mujoco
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

    # physics: every line, and the ratios are ratios of the row's own figures
    (row,) = result["physics"]
    assert row["num_envs"] == common.QUICK_NUM_ENVS[0]
    for field in PHYSICS_ROW_FIELDS:
        assert field in row, field
        assert _positive(row[field]), (field, row[field])
    assert row["env_agent_sps"] == pytest.approx(row["env_physics_sps"] / s["substeps"])
    assert row["env_over_mujoco_c"] == pytest.approx(row["env_physics_sps"] / row["mujoco_c_physics_sps"])
    assert len(row["env_seconds"]) == s["repeats"] >= 3

    # compile, memory, training
    c = result["compile"]
    assert _positive(c["env_step_s"]) and _positive(c["training_chunk_s"])
    m = result["memory"]
    assert _positive(m["peak_rss_bytes"]) and m["replay_capacity"] == Config().train.replay_capacity
    assert m["replay_bytes"] == m["replay_bytes_per_transition"] * m["replay_capacity"]
    (t,) = result["training"]["rows"]
    for field in ("env_sps", "train_sps", "updates_per_s", "ratio", "train_compile_s"):
        assert _positive(t[field]), (field, t[field])
    assert t["ratio"] == pytest.approx(t["train_sps"] / t["env_sps"])
    assert t["updates_per_step"] == result["training"]["default_updates_per_step"]
    assert t["env_compile_s"] == row["env_compile_s"]  # the physics part's env program, not compiled again

    # peers: ours and brax SAC trained and were evaluated; SB3 ran or says why not
    out = result["peers"]
    for name in peers.PEERS:
        assert name in out, name
    for name in ("bipedjax_ddpg", "brax_sac"):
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
    assert "| brax_sac |" in table and "| num_envs |" in p.stdout  # the table is printed too
    for png in ("physics_scaling.png", "training_scaling.png"):
        assert (tmp_path / png).stat().st_size > 10_000, png


def test_sphere_feet_model_puts_four_spheres_on_each_sole():
    import solver_sweep

    xml = (REPO / "models" / "biped.xml").read_text()
    box = mujoco.MjModel.from_xml_string(xml)
    spheres = mujoco.MjModel.from_xml_string(solver_sweep.sphere_feet_xml(xml, radius=0.003))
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
