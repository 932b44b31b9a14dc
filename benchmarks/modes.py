"""The training program's device layouts side by side (issue 20): physics and training agent
steps/s, updates/s and cores busy of each layout at 1 and 2 devices, at 64, 256 and 1,024 envs,
in one run.

    python benchmarks/modes.py                     # writes benchmarks/results/modes/modes.{json,md}
    python benchmarks/modes.py --json /tmp/modes.json --md /tmp/modes.md
    python benchmarks/modes.py --quick             # a smoke run at tiny sizes, writes nothing (its timings are not figures)

A process sees several XLA host devices only when `--xla_force_host_platform_device_count` is set
before jax starts, so each device count runs in a fresh subprocess of this script:

  1 device   today's program: `single` (one seed, the default run) and `vmap2` (two seeds vmapped
             in one program, what the experiment runner did before the mesh)
  2 devices  the same two on a mesh of the first device (`single`, `vmap2`: the one-device
             programs in a process that has two devices), `data` (one seed data-parallel: the envs,
             the replay and every minibatch split over both, the gradients averaged) and `seeds`
             (two seeds on the mesh, one per device, no collective), `pipeline` (one seed, the
             actor's and the learner's programs on one device each, dispatched at once:
             `bipedjax.training.pipeline`); and the physics rows (`measure_physics`: bare
             `mjx.step` and the env step on device 0 and sharded over both, and MuJoCo C) at
             each --num-envs.
  2 devices, one thread per program   `single` and `pipeline` again in a process with
             `CPU_PIPELINE_FLAGS` (each program's ops on one thread, the usual setting of
             actor/learner designs): does limiting the threads help the pipeline?

Every training row is the training chunk of `bipedjax.training.program.make_train` at the default config
but for num_envs, `--iterations` iterations per call and no warm-up (every timed iteration
learns: `train.updates_per_step` updates of the default minibatch). Within a subprocess all rows
of one num_envs are compiled first (`common.compile_timed`), then timed in interleaved rounds
after a warm-up call (`time_with_cores`: medians of `--repeats`, each call ended by
block_until_ready); "cores busy" is the process's CPU seconds over the wall seconds of a call.
Seed-steps/s are agent steps summed over the seeds (and envs); physics steps/s = that x
`env.substeps`. Ratios are read within one subprocess (interleaved, the same machine load):
`seeds / vmap2` is the runner's gain from the mesh, `data / single` the default run's.

This supersedes the sharding study (studies/sharding/), whose physics rows it keeps.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from typing import Any, Callable, Dict, List, Mapping, NamedTuple, Optional, Sequence

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

NUM_ENVS = (64, 256, 1024)
ITERATIONS = 20
QUICK = {"num_envs": [8], "iterations": 2, "repeats": 3, "steps_per_call": 2}
MODES = {  # name -> (devices, train.parallel, num_seeds)
    "single": (1, "auto", 1),
    "vmap2": (1, "auto", 2),
    "data": (2, "data", 1),
    "seeds": (2, "seeds", 2),
    "pipeline": (2, "pipeline", 1),
}
CPU_PIPELINE_FLAGS = "--xla_cpu_multi_thread_eigen=false"
"""The usual XLA flag to keep each program's ops on one thread (Cleanba's and Stoix's Sebulba
setting, there beside TensorFlow's intra_op_parallelism_threads=1, which XLA_FLAGS refuses)."""
THREADED = ("single", "pipeline")
"""The modes the third subprocess runs: 2 devices with each program's ops on one thread
(`CPU_PIPELINE_FLAGS`): does limiting the threads help the pipeline?"""


# ---------------------------------------------------------------------------------------------
# Timing with the cores busy, and the physics rows (first written for the sharding study)
# ---------------------------------------------------------------------------------------------
class Timed(NamedTuple):
    seconds: List[float]  # wall seconds of each timed call
    cores_busy: float  # median over the calls of CPU seconds / wall seconds


def time_with_cores(thunks: Mapping[str, Callable[[], object]], repeats: int) -> Dict[str, Timed]:
    """`common.time_interleaved` of the thunks (one warm-up call each), with the process's CPU
    time of every timed call."""
    import common
    import jax
    import numpy as np

    cpu: Dict[str, List[float]] = {name: [] for name in thunks}

    def with_cpu(name, fn):
        def run():
            start = time.process_time()
            out = jax.block_until_ready(fn())
            cpu[name].append(time.process_time() - start)
            return out
        return run

    seconds = common.time_interleaved({k: with_cpu(k, f) for k, f in thunks.items()}, repeats)
    # the warm-up call is cpu[name][0]
    return {k: Timed(s, float(np.median(np.array(cpu[k][1:]) / np.array(s)))) for k, s in seconds.items()}


def measure_physics(env, num_envs: int, steps: int, repeats: int) -> Dict[str, object]:
    """One row: bare mjx.step and the env step on device 0 and sharded over all devices (the env
    axis split by a `NamedSharding`; no communication: every env is independent), and MuJoCo C
    (`mujoco.rollout`, all cores); physics steps/s, spread, cores busy and raw seconds of each,
    compile seconds."""
    import common
    import env_sps
    import jax
    import numpy as np
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    devices = jax.devices()
    if num_envs % len(devices):
        raise ValueError(f"num_envs {num_envs} must be a multiple of the {len(devices)} devices")
    mesh = Mesh(np.array(devices), ("envs",))

    def sharded(tree, axis: int = 0):
        """Every array with a batch axis (at `axis`) split over the mesh; scalars replicated."""
        def put(x):
            spec = PartitionSpec() if np.ndim(x) <= axis else PartitionSpec(*([None] * axis + ["envs"]))
            return jax.device_put(x, NamedSharding(mesh, spec))
        return jax.tree.map(put, tree)

    def on_device0(tree):
        return jax.tree.map(lambda x: jax.device_put(x, devices[0]), tree)

    substeps = env.config.env.substeps
    states = env_sps.standing_states(env, num_envs)
    actions = env_sps.random_actions(num_envs, steps)
    args = {
        "bare_1dev": (env_sps.make_bare_chunk(env.mjx_model, substeps), on_device0((states.pipeline_state, actions))),
        "bare_sharded": (env_sps.make_bare_chunk(env.mjx_model, substeps),
                         (sharded(states.pipeline_state), sharded(actions, axis=1))),
        "env_1dev": (env_sps.make_env_chunk(env), on_device0((states, actions))),
        "env_sharded": (env_sps.make_env_chunk(env), (sharded(states), sharded(actions, axis=1))),
    }
    compiled = {name: common.compile_timed(fn, *a) for name, (fn, a) in args.items()}
    c = env_sps.CRollout(env.task.mj_model, np.asarray(states.pipeline_state.qpos, np.float64), np.asarray(actions),
                         substeps)
    thunks: Dict[str, Callable[[], object]] = {
        name: (lambda f=compiled[name].program, a=a: f(*a)) for name, (_, a) in args.items()}
    thunks["mujoco_c"] = c
    try:
        timed = time_with_cores(thunks, repeats)
    finally:
        c.close()
    row: Dict[str, object] = {"num_envs": num_envs, "devices": len(devices), "steps_per_call": steps}
    mjx_steps = num_envs * steps * substeps
    for name, t in timed.items():
        n = c.physics_steps if name == "mujoco_c" else mjx_steps
        row[f"{name}_physics_sps"] = n / common.median(t.seconds)
        row[f"{name}_spread"] = common.spread(t.seconds)
        row[f"{name}_cores_busy"] = t.cores_busy
        row[f"{name}_seconds"] = t.seconds
        if name in compiled:
            row[f"{name}_compile_s"] = compiled[name].seconds
    for kind in ("bare", "env"):
        row[f"{kind}_sharded_speedup"] = row[f"{kind}_sharded_physics_sps"] / row[f"{kind}_1dev_physics_sps"]
        row[f"{kind}_sharded_over_mujoco_c"] = row[f"{kind}_sharded_physics_sps"] / row["mujoco_c_physics_sps"]
    return row


def physics_markdown(physics: Dict[str, Any]) -> str:
    """The physics rows' table (`measure_physics`' rows of one process)."""
    import common

    rows, d = physics["rows"], physics["devices"]
    return "\n".join([
        f"## Physics: one XLA host device against the env batch sharded over {d}", "",
        f"Physics steps/s, {physics['settings']['steps_per_call']} agent steps per call, median of "
        f"{physics['settings']['repeats']} interleaved rounds.", "",
        common.markdown_table(
            ["num_envs", "bare 1 device", f"bare sharded ({d} dev)", "speedup", "env 1 device",
             "env sharded", "speedup", "MuJoCo C rollout", "env sharded / C",
             "cores busy (bare 1 dev / sharded / C)"],
            [[r["num_envs"], r["bare_1dev_physics_sps"], r["bare_sharded_physics_sps"], r["bare_sharded_speedup"],
              r["env_1dev_physics_sps"], r["env_sharded_physics_sps"], r["env_sharded_speedup"],
              r["mujoco_c_physics_sps"], r["env_sharded_over_mujoco_c"],
              f"{r['bare_1dev_cores_busy']:.2f} / {r['bare_sharded_cores_busy']:.2f} / "
              f"{r['mujoco_c_cores_busy']:.2f}"] for r in rows]), ""])


def _config(mode: str, num_envs: int, iterations: int, quick: bool):
    import common

    devices, parallel, seeds = MODES[mode]
    settings = {**(common.QUICK_TRAINING if quick else {}), "train.num_envs": num_envs,
                "train.chunk_iterations": iterations, "train.warmup_steps": 0, "train.num_seeds": seeds,
                "train.devices": devices, "train.parallel": parallel}
    return common.bench_config(settings)


def measure_training(modes: Sequence[str], num_envs: int, iterations: int, repeats: int, quick: bool) -> List[Dict]:
    """One row per mode at `num_envs`: every program compiled, then all timed interleaved."""
    import common

    import jax

    from bipedjax.training import pipeline, program

    states, compiled, configs = {}, {}, {}
    for mode in modes:
        cfg = configs[mode] = _config(mode, num_envs, iterations, quick)
        if MODES[mode][1] == "pipeline":
            # two programs dispatched from Python: compiled by their first calls (the learner's in the second)
            fns = pipeline.make_pipeline(cfg)
            states[mode] = fns.carry_of(fns.init(program.seed_keys(cfg)))
            start = time.perf_counter()
            for _ in range(2):
                states[mode] = jax.block_until_ready(fns.chunk(states[mode]))[0]
            compiled[mode] = common.Compiled(fns.chunk, time.perf_counter() - start)
        else:
            fns = program.make_train(cfg)
            states[mode] = fns.init(program.seed_keys(cfg))
            compiled[mode] = common.compile_timed(fns.chunk, states[mode])
        common.log(f"[modes] {num_envs} envs, {mode}: compiled in {compiled[mode].seconds:.0f} s "
                   f"({fns.layout.size} device(s), layout {fns.layout.mode})")

    def thunk(mode):
        def run():
            states[mode], metrics = compiled[mode].program(states[mode])  # the state is donated
            return metrics, states[mode]  # the pipeline's learner ends with the carry, not the metrics
        return run

    timed = time_with_cores({m: thunk(m) for m in modes}, repeats)
    rows = []
    for mode in modes:
        cfg, t = configs[mode], timed[mode]
        seconds = common.median(t.seconds)
        seed_steps = iterations * num_envs * cfg.train.num_seeds
        rows.append({
            "mode": mode, "num_envs": num_envs, "devices": MODES[mode][0], "num_seeds": cfg.train.num_seeds,
            "iterations": iterations, "updates_per_step": cfg.train.updates_per_step,
            "batch_size": cfg.agent.batch_size, "algo": cfg.agent.algo,
            "seed_steps_per_s": seed_steps / seconds, "agent_sps_per_seed": seed_steps / cfg.train.num_seeds / seconds,
            "physics_sps": seed_steps * cfg.env.substeps / seconds,
            "updates_per_s": iterations * cfg.train.updates_per_step * cfg.train.num_seeds / seconds,
            "cores_busy": t.cores_busy, "spread": common.spread(t.seconds), "seconds": t.seconds,
            "compile_s": compiled[mode].seconds,
        })
        common.log(f"[modes] {num_envs} envs, {mode}: {rows[-1]['seed_steps_per_s']:,.0f} seed-steps/s, "
                   f"{rows[-1]['updates_per_s']:,.0f} updates/s, cores busy {t.cores_busy:.2f}")
    return rows


def worker(devices: int, args, threaded: bool = False) -> Dict[str, Any]:
    """Runs in a subprocess whose XLA_FLAGS give it `devices` host devices."""
    import common
    import env_sps
    import jax

    import bipedjax

    assert len(jax.devices()) == devices, jax.devices()
    modes = [m for m in MODES if MODES[m][0] <= devices and (not threaded or m in THREADED)]
    out: Dict[str, Any] = {"devices": devices, "one_thread_per_program": threaded, "machine": common.machine_info(),
                           "versions": common.versions(), "training": []}
    for n in args.num_envs:
        out["training"] += measure_training(modes, n, args.iterations, args.repeats, args.quick)
    if devices > 1 and not threaded:
        env = bipedjax.BipedEnv(common.bench_config())
        rows = []
        for n in args.num_envs:
            common.log(f"[modes] physics, num_envs {n} on {devices} devices ...")
            rows.append(measure_physics(env, n, args.steps_per_call, args.repeats))
        out["physics"] = {"devices": devices, "settings": env_sps.settings(env, args.steps_per_call, args.repeats),
                          "rows": rows}
    return out


def run_worker(devices: int, args, threaded: bool = False) -> Dict[str, Any]:
    flags = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split()
                     if not f.startswith("--xla_force_host_platform_device_count"))
    flags += f" --xla_force_host_platform_device_count={devices}" + (f" {CPU_PIPELINE_FLAGS}" if threaded else "")
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "XLA_FLAGS": flags.strip()}
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", str(devices), "--num-envs", *map(str, args.num_envs),
           "--iterations", str(args.iterations), "--repeats", str(args.repeats),
           "--steps-per-call", str(args.steps_per_call)] + (["--quick"] if args.quick else []) + (
           ["--threaded"] if threaded else [])
    proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, text=True)  # its log on our stderr
    if proc.returncode != 0:
        raise RuntimeError(f"the {devices}-device subprocess exited with {proc.returncode}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _ratio(rows: List[Dict], num_envs: int, over: str, under: str) -> Optional[float]:
    by = {r["mode"]: r for r in rows if r["num_envs"] == num_envs}
    if over not in by or under not in by:
        return None
    return by[over]["seed_steps_per_s"] / by[under]["seed_steps_per_s"]


def _label(worker: Dict[str, Any], row: Dict[str, Any]) -> str:
    return row["mode"] + (" (1 thread per program)" if worker.get("one_thread_per_program") else "")


def summary(result: Dict[str, Any]) -> Dict[str, Any]:
    """The issue's targets, read off the rows (None where a row is missing)."""
    one = next(w for w in result["workers"] if w["devices"] == 1)["training"]
    two = next(w for w in result["workers"] if w["devices"] == 2 and not w.get("one_thread_per_program"))
    physics = {r["num_envs"]: r["bare_sharded_speedup"] for r in two.get("physics", {}).get("rows", [])}
    train_two = two["training"]
    fastest = {}
    for n in result["settings"]["num_envs"]:
        today = next((r for r in one if r["num_envs"] == n and r["mode"] == "single"), None)
        single_seed = [(_label(w, r), r) for w in result["workers"] for r in w["training"]
                       if r["num_envs"] == n and r["num_seeds"] == 1]
        if today and single_seed:
            label, best = max(single_seed, key=lambda lr: lr[1]["agent_sps_per_seed"])
            fastest[n] = {"mode": label, "devices": best["devices"],
                          "over_today": best["agent_sps_per_seed"] / today["agent_sps_per_seed"]}
    return {
        "physics_speedup_2_devices": physics,
        "seeds_on_mesh_over_vmap2": {n: _ratio(train_two, n, "seeds", "vmap2") for n in result["settings"]["num_envs"]},
        "data_over_single": {n: _ratio(train_two, n, "data", "single") for n in result["settings"]["num_envs"]},
        "pipeline_over_single": {n: _ratio(train_two, n, "pipeline", "single") for n in result["settings"]["num_envs"]},
        "fastest_one_seed": fastest,
        "default_num_envs": result["settings"]["default_num_envs"],
        "cores_busy": {f"{_label(w, r)}@{r['num_envs']}": r["cores_busy"] for w in result["workers"]
                       for r in w["training"] if w["devices"] == 2},
    }


def markdown(result: Dict[str, Any]) -> str:
    import common

    out = []
    today = {r["num_envs"]: r for w in result["workers"] if w["devices"] == 1 for r in w["training"]
             if r["mode"] == "single"}
    for w in result["workers"]:
        threads = ", each program on one thread (CPU_PIPELINE_FLAGS)" if w.get("one_thread_per_program") else ""
        out += [f"## Training, a process with {w['devices']} XLA host device(s){threads}", "",
                f"{result['settings']['iterations']} iterations per call, medians of {result['settings']['repeats']} "
                f"interleaved rounds; load average at start {w['machine']['load_average_at_start']}.", "",
                common.markdown_table(
                    ["num_envs", "mode", "devices", "seeds", "seed-steps/s", "per seed", "physics steps/s",
                     "updates/s", "cores busy", "per seed vs today's single", "compile s"],
                    [[r["num_envs"], r["mode"], r["devices"], r["num_seeds"], r["seed_steps_per_s"],
                      r["agent_sps_per_seed"], r["physics_sps"], r["updates_per_s"], r["cores_busy"],
                      r["agent_sps_per_seed"] / today[r["num_envs"]]["agent_sps_per_seed"]
                      if r["num_envs"] in today else None, r["compile_s"]] for r in w["training"]]), ""]
        if "physics" in w:
            out += [physics_markdown(w["physics"]), ""]
    s = result["summary"]
    out += ["## Against the targets", "",
            "- physics on 2 devices over 1 (bare mjx.step): "
            + ", ".join(f"{n} envs {v:.2f}x" for n, v in s["physics_speedup_2_devices"].items()),
            "- 2 seeds on 2 devices over 2 seeds vmapped on 1 (seed-steps/s): "
            + ", ".join(f"{n} envs {v:.2f}x" for n, v in s["seeds_on_mesh_over_vmap2"].items() if v),
            "- one seed data-parallel on 2 devices over 1 device: "
            + ", ".join(f"{n} envs {v:.2f}x" for n, v in s["data_over_single"].items() if v),
            "- one seed pipelined (actor and learner on 2 devices) over 1 device: "
            + ", ".join(f"{n} envs {v:.2f}x" for n, v in s["pipeline_over_single"].items() if v),
            "- fastest one-seed layout over today's single-device process: "
            + ", ".join(f"{n} envs {v['mode']} {v['over_today']:.2f}x" for n, v in s["fastest_one_seed"].items()),
            ""]
    return "\n".join(out)


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, nargs="+", default=None,
                   help=f"batch sizes (default {' '.join(map(str, NUM_ENVS))}; even)")
    p.add_argument("--iterations", type=int, default=None, help=f"training iterations per call (default {ITERATIONS})")
    p.add_argument("--steps-per-call", type=int, default=None, help="physics agent steps per call (default 8)")
    p.add_argument("--repeats", type=int, default=None, help="timed calls, the median is reported (default 5)")
    p.add_argument("--quick", action="store_true", help="a smoke run at tiny sizes")
    p.add_argument("--json", default=None, help="write the results as JSON here (default results/modes/modes.json; "
                                                "--quick: none)")
    p.add_argument("--md", default=None, help="write the Markdown tables here (default results/modes/modes.md; --quick: none)")
    p.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--threaded", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    q = QUICK if args.quick else {}
    args.num_envs = args.num_envs or q.get("num_envs", list(NUM_ENVS))
    args.iterations = args.iterations or q.get("iterations", ITERATIONS)
    args.steps_per_call = args.steps_per_call or q.get("steps_per_call", 8)
    args.repeats = args.repeats or q.get("repeats", 5)
    if any(n % 2 for n in args.num_envs):
        p.error("--num-envs must be even (the 2-device layouts split them)")
    if args.worker is not None:
        print(json.dumps(worker(args.worker, args, args.threaded)))
        return 0

    import common
    from bipedjax.config import Config

    if not args.quick:
        args.json = args.json or str(common.results_dir("modes") / "modes.json")
        args.md = args.md or str(common.results_dir("modes") / "modes.md")
    result: Dict[str, Any] = {
        "machine": common.machine_info(), "versions": common.versions(),
        "settings": {"num_envs": list(args.num_envs), "iterations": args.iterations, "repeats": args.repeats,
                     "steps_per_call": args.steps_per_call, "quick": bool(args.quick),
                     "default_num_envs": Config().train.num_envs, "modes": MODES},
        "workers": [run_worker(1, args), run_worker(2, args), run_worker(2, args, threaded=True)],
    }
    result["summary"] = summary(result)
    text = markdown(result)
    common.write_outputs("modes", result, text, args.json, args.md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
