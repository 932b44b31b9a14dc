"""The training program's device layouts side by side (issue 20): physics and training agent
steps/s, updates/s and cores busy of each layout at 1 and 2 devices, at 64, 256 and 1,024 envs,
in one run.

    python benchmarks/modes.py                     # writes nothing
    python benchmarks/modes.py --json benchmarks/results/modes.json --md benchmarks/results/modes.md
    python benchmarks/modes.py --quick             # a smoke run at tiny sizes (its timings are not figures)

A process sees several XLA host devices only when `--xla_force_host_platform_device_count` is set
before jax starts, so each device count runs in a fresh subprocess of this script:

  1 device   today's program: `single` (one seed, the default run) and `vmap2` (two seeds vmapped
             in one program, what the experiment runner did before the mesh)
  2 devices  the same two on a mesh of the first device (`single`, `vmap2`: the one-device
             programs in a process that has two devices), `data` (one seed data-parallel: the envs,
             the replay and every minibatch split over both, the gradients averaged) and `seeds`
             (two seeds on the mesh, one per device, no collective), `pipeline` (one seed, the
             actor's and the learner's programs on one device each, dispatched at once:
             `bipedjax.pipeline`); and the physics rows of
             `sharding.py` (bare `mjx.step` and the env step on device 0 and sharded over both,
             and MuJoCo C) at each --num-envs.
  2 devices, one thread per program   `single` and `pipeline` again in a process with
             `CPU_PIPELINE_FLAGS` (each program's ops on one thread, the usual setting of
             actor/learner designs): does limiting the threads help the pipeline?

Every training row is the training chunk of `bipedjax.program.make_train` at the default config
but for num_envs, `--iterations` iterations per call and no warm-up (every timed iteration
learns: `train.updates_per_step` updates of the default minibatch). Within a subprocess all rows
of one num_envs are compiled first (`common.compile_timed`), then timed in interleaved rounds
after a warm-up call (`sharding.time_with_cores`: medians of `--repeats`, each call ended by
block_until_ready); "cores busy" is the process's CPU seconds over the wall seconds of a call.
Seed-steps/s are agent steps summed over the seeds (and envs); physics steps/s = that x
`env.substeps`. Ratios are read within one subprocess (interleaved, the same machine load):
`seeds / vmap2` is the runner's gain from the mesh, `data / single` the default run's.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from typing import Any, Dict, List, Optional, Sequence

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
    import sharding

    import jax

    from bipedjax import pipeline, program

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

    timed = sharding.time_with_cores({m: thunk(m) for m in modes}, repeats)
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
    import sharding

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
            rows.append(sharding.measure_physics(env, n, args.steps_per_call, args.repeats))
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
    import sharding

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
            out += [sharding.markdown({"physics": w["physics"]}), ""]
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
    p.add_argument("--json", default=None, help="write the results as JSON here")
    p.add_argument("--md", default=None, help="write the Markdown tables here")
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
