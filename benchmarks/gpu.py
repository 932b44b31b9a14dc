"""The device check for a machine with accelerators: the same code as on the CPU, on its GPUs.

    pip install -e . "jax[cuda12]==0.9.2"          # the jax this project pins, with its CUDA plugin
    python benchmarks/gpu.py                         # about 10 minutes on one H100: benchmarks/results/gpu/
    python benchmarks/gpu.py --quick --out /tmp/gpu  # --quick writes only where it is told to

Runs, on whatever accelerator jax sees (it refuses to run on a CPU-only jax, where modes.py is the
benchmark), and writes `<out>/gpu.json` and `<out>/gpu.md`:

  physics   the env step (env_sps's env line: a lax.scan of `jax.vmap(env.step)` on uniform random
            actions) at each --num-envs on one GPU: agent and physics steps/s
  training  modes.py's training rows at each --num-envs: `single`, `vmap2` and, with two GPUs or
            more, `data`, `seeds` and `pipeline` (one seed data-parallel, two seeds on the mesh,
            the actor/learner pipeline)
  run       a short training run of the default config at --train-envs envs and --train-steps
            agent steps through the trainer (evaluation, logs and checkpoints on), its agent
            steps/s and its last in-training evaluation

The project never needs a GPU: everything here is what the CPU tests and modes.py check, at sizes
a GPU is for.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from typing import Any, Dict, Optional, Sequence

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import common  # noqa: E402  (imports bipedjax quietly before mujoco.mjx)
import env_sps  # noqa: E402
import modes  # noqa: E402

import jax  # noqa: E402

NUM_ENVS = (1024, 4096, 16384)
QUICK = {"num_envs": [256], "iterations": 2, "repeats": 3, "train_steps": 20_000}


def physics(num_envs: int, steps: int, repeats: int) -> Dict[str, Any]:
    import bipedjax

    env = bipedjax.BipedEnv(common.bench_config({"train.num_envs": num_envs}))
    states = env_sps.standing_states(env, num_envs)
    actions = env_sps.random_actions(num_envs, steps)
    compiled = common.compile_timed(env_sps.make_env_chunk(env), states, actions)
    seconds = common.time_interleaved({"env": lambda: compiled.program(states, actions)}, repeats)["env"]
    agent_sps = num_envs * steps / common.median(seconds)
    return {"num_envs": num_envs, "agent_sps": agent_sps, "physics_sps": agent_sps * env.config.env.substeps,
            "compile_s": compiled.seconds, "seconds": seconds}


def short_run(num_envs: int, total_steps: int) -> Dict[str, Any]:
    from bipedjax.training import trainer

    with tempfile.TemporaryDirectory() as run_dir:
        cfg = common.bench_config({"train.num_envs": num_envs, "train.total_steps": total_steps,
                                   "train.ckpt_dir": run_dir, "train.progress": False,
                                   "train.eval_interval": max(total_steps // 2, num_envs)})
        start = time.perf_counter()
        result = trainer.run(cfg, verbose=True)
        wall = time.perf_counter() - start
    last = next((r for r in reversed(result.records[0]) if r.get("sps/agent")), {})
    return {"num_envs": num_envs, "total_steps": result.steps, "wall_s": wall, "compile_s": result.compile_seconds,
            "agent_sps_logged": last.get("sps/agent"), "updates_per_s_logged": last.get("sps/updates"),
            "agent_sps_overall": result.steps / wall}


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=None, help="folder for gpu.json and gpu.md (default benchmarks/results/gpu; "
                                               "--quick: none)")
    p.add_argument("--num-envs", type=int, nargs="+", default=None)
    p.add_argument("--iterations", type=int, default=None, help="training iterations per timed call (default 20)")
    p.add_argument("--repeats", type=int, default=None)
    p.add_argument("--train-envs", type=int, default=1024, help="envs of the short training run (default 1024)")
    p.add_argument("--train-steps", type=int, default=None, help="agent steps of the short run (default 2,000,000)")
    p.add_argument("--quick", action="store_true")
    args = p.parse_args(argv)
    q = QUICK if args.quick else {}
    num_envs = args.num_envs or q.get("num_envs", list(NUM_ENVS))
    iterations = args.iterations or q.get("iterations", modes.ITERATIONS)
    repeats = args.repeats or q.get("repeats", 5)
    train_steps = args.train_steps or q.get("train_steps", 2_000_000)
    platform = jax.devices()[0].platform
    if platform == "cpu":
        p.error("no accelerator: jax sees only the CPU (install jax's CUDA plugin; on a CPU host run modes.py)")
    count = jax.device_count()
    names = [m for m in modes.MODES if modes.MODES[m][0] <= count]
    result: Dict[str, Any] = {"machine": common.machine_info(), "versions": common.versions(),
                              "devices": [str(d) for d in jax.devices()], "physics": [], "training": []}
    for n in num_envs:
        common.log(f"[gpu] physics, {n} envs ...")
        result["physics"].append(physics(n, 20, repeats))
        common.log(f"[gpu] training modes {names}, {n} envs ...")
        result["training"] += modes.measure_training(names, n, iterations, repeats, quick=False)
    common.log(f"[gpu] short run: {train_steps:,} agent steps at {args.train_envs} envs ...")
    result["run"] = short_run(args.train_envs, train_steps)
    text = "\n".join([
        f"# The device check on {result['devices'][0]} ({count} device(s))", "",
        common.markdown_table(["num_envs", "env agent steps/s", "physics steps/s", "compile s"],
                              [[r["num_envs"], r["agent_sps"], r["physics_sps"], r["compile_s"]]
                               for r in result["physics"]]), "",
        common.markdown_table(["num_envs", "mode", "devices", "seeds", "seed-steps/s", "updates/s", "compile s"],
                              [[r["num_envs"], r["mode"], r["devices"], r["num_seeds"], r["seed_steps_per_s"],
                                r["updates_per_s"], r["compile_s"]] for r in result["training"]]), "",
        f"Short run: {result['run']['total_steps']:,} agent steps at {args.train_envs} envs in "
        f"{result['run']['wall_s']:.0f} s ({result['run']['agent_sps_overall']:,.0f} agent steps/s overall, "
        f"compile {result['run']['compile_s']:.0f} s)."])
    out = args.out or (None if args.quick else str(common.results_dir("gpu")))
    common.write_outputs("gpu", result, text, out and os.path.join(out, "gpu.json"), out and os.path.join(out, "gpu.md"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
