"""Training throughput against env-only throughput of the same batch, in one run.

    python benchmarks/train_sps.py                    # num_envs 64 256 1024, the default config
    python benchmarks/train_sps.py --quick --json /tmp/train_sps.json
    python benchmarks/train_sps.py --num-envs 256 --updates-per-step 1 2 4

For each num_envs and updates-per-step, two jitted programs of `--iterations` iterations each:
  env     env_sps.py's env line: a lax.scan of `jax.vmap(env.step)` (auto-reset on) on uniform
          random actions from standing states, the same env config as training: what the
          simulator alone delivers (run.py --quick times the physics part's compiled program).
  train   the training chunk (`bipedjax.program.make_train`) at the default config: act with the
          actor + OU noise, step, insert into the 1e6 replay buffer, `updates_per_step` DDPG
          updates of minibatch 256 per iteration (warm-up 0, so every timed iteration learns).
Both are compiled first (compile seconds recorded), then timed in interleaved rounds (env,
train, env, train, ...) after a warm-up call, each call ended by block_until_ready; figures are
medians of `--repeats` rounds. Reported: agent steps/s of each, gradient updates/s of training,
and ratio = train / env agent steps/s (the issue's target: >= 0.7 at the default
updates-per-step). On a shared machine absolute figures move by the minute; the ratio, taken
from interleaved rounds, is what to read.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any, Dict, List, Optional, Sequence

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import common  # noqa: E402  (imports bipedjax quietly before mujoco.mjx)
import env_sps  # noqa: E402

import jax  # noqa: E402

from bipedjax import program  # noqa: E402
from bipedjax.config import Config, replace_path  # noqa: E402

DEFAULT_NUM_ENVS = (64, 256, 1024)
QUICK_CAPACITY = 4096  # --quick: replay capacity (batches and chunk length: common.QUICK_*)


def bench_config(num_envs: int, updates_per_step: Optional[int], iterations: int, capacity: Optional[int]) -> Config:
    cfg = Config()
    cfg = replace_path(cfg, "train.num_envs", num_envs)
    cfg = replace_path(cfg, "train.chunk_iterations", iterations)
    cfg = replace_path(cfg, "train.warmup_steps", 0)
    if updates_per_step is not None:
        cfg = replace_path(cfg, "train.updates_per_step", updates_per_step)
    if capacity is not None:
        cfg = replace_path(cfg, "train.replay_capacity", capacity)
    return cfg.validate()


def measure(num_envs: int, updates_per_step: Optional[int], iterations: int, repeats: int,
            capacity: Optional[int] = None, keep: Optional[Dict[str, Any]] = None,
            env_program: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
    """One row. `keep`, when given, receives the compiled training program and its state
    (`cfg`, `fns`, `chunk`, `ts`, `compile_s`), for a caller that goes on training with it.
    `env_program`: the env-only program already compiled for this batch (what
    env_sps.measure_batch's `keep` gives: `program`, `states`, `actions` of shape
    (iterations, num_envs, 6)), timed instead of compiling the same program again."""
    cfg = bench_config(num_envs, updates_per_step, iterations, capacity)
    fns = program.make_train(cfg)
    ts = fns.init(program.seed_keys(cfg))

    start = time.perf_counter()
    train_compiled = fns.chunk.lower(ts).compile()
    train_compile_s = time.perf_counter() - start
    # The env alone: env_sps's env line (a lax.scan of `jax.vmap(env.step)`, auto-reset on) on
    # `iterations` uniform random actions, from the same standing states at every call.
    if env_program is not None and tuple(env_program["actions"].shape[:2]) == (iterations, num_envs):
        env_compiled, states, actions = (env_program[k] for k in ("program", "states", "actions"))
        env_compile_s = env_program["compile_s"]
    else:
        states = env_sps.standing_states(fns.env, num_envs, seed=1)
        actions = env_sps.random_actions(num_envs, iterations, seed=2)
        env_compiled, env_compile_s = env_sps.compile_timed(env_sps.make_env_chunk(fns.env), states, actions)

    box = {"ts": ts}

    def run_train():
        box["ts"], metrics = train_compiled(box["ts"])
        return metrics

    def run_env():
        return env_compiled(states, actions)

    seconds = common.time_interleaved({"env": run_env, "train": run_train}, repeats=repeats, warmup=1)
    steps = iterations * num_envs
    env_s, train_s = common.median(seconds["env"]), common.median(seconds["train"])
    u = cfg.train.updates_per_step
    if keep is not None:
        keep.update(cfg=cfg, fns=fns, chunk=train_compiled, ts=box["ts"], compile_s=train_compile_s)
    return {
        "num_envs": num_envs, "updates_per_step": u, "iterations": iterations, "repeats": repeats,
        "batch_size": cfg.agent.batch_size, "replay_capacity": cfg.train.replay_capacity,
        "env_sps": steps / env_s, "train_sps": steps / train_s, "updates_per_s": iterations * u / train_s,
        "ratio": env_s / train_s,
        "env_spread": common.spread(seconds["env"]), "train_spread": common.spread(seconds["train"]),
        "env_compile_s": env_compile_s, "train_compile_s": train_compile_s,
        "env_seconds": seconds["env"], "train_seconds": seconds["train"],
    }


def benchmark(quick: bool = False, num_envs: Sequence[int] = (), updates_per_step: Sequence[Optional[int]] = (None,),
              iterations: Optional[int] = None, repeats: int = 3, keep: Optional[Dict[str, Any]] = None,
              env_program: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
    """All rows, plus the settings; `quick`: small batches, short chunks, a small buffer.
    `keep`, `env_program`: see `measure` (`keep` gets the last row's program)."""
    num_envs = tuple(num_envs) or (common.QUICK_NUM_ENVS if quick else DEFAULT_NUM_ENVS)
    iterations = iterations or (common.QUICK_STEPS_PER_CALL if quick else 20)
    capacity = QUICK_CAPACITY if quick else None
    rows: List[Dict[str, Any]] = []
    for n in num_envs:
        for u in updates_per_step:
            row = measure(n, u, iterations, repeats, capacity, keep, env_program)
            common.log(_row_line(row))
            rows.append(row)
    defaults = Config()
    return {"rows": rows, "default_updates_per_step": defaults.train.updates_per_step,
            "default_num_envs": defaults.train.num_envs, "quick": quick,
            "devices": [str(d) for d in jax.devices()]}


def _row_line(r: Dict[str, Any]) -> str:
    return (f"num_envs {r['num_envs']:5d}  U {r['updates_per_step']}  env {r['env_sps']:9,.0f} steps/s  "
            f"train {r['train_sps']:9,.0f} steps/s  {r['updates_per_s']:7,.0f} updates/s  ratio {r['ratio']:.2f}  "
            f"(spread env {r['env_spread']:.2f} train {r['train_spread']:.2f}; compile env {r['env_compile_s']:.0f} s "
            f"train {r['train_compile_s']:.0f} s)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, nargs="+", default=None)
    parser.add_argument("--updates-per-step", type=int, nargs="+", default=None,
                        help="updates per iteration to measure (default: the config's)")
    parser.add_argument("--iterations", type=int, default=None, help=f"iterations per timed call (default 20; quick {common.QUICK_STEPS_PER_CALL})")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="small batches, short chunks, a small buffer")
    parser.add_argument("--json", default=None, help="write the results here")
    args = parser.parse_args(argv)
    if args.repeats < 3 and not args.quick:
        parser.error("--repeats must be >= 3 (medians of at least 3)")
    result = benchmark(quick=args.quick, num_envs=args.num_envs or (), repeats=args.repeats,
                       updates_per_step=args.updates_per_step or (None,), iterations=args.iterations)
    print(f"{'num_envs':>8} {'U':>3} {'env steps/s':>12} {'train steps/s':>14} {'updates/s':>10} {'ratio':>6}")
    for r in result["rows"]:
        print(f"{r['num_envs']:8d} {r['updates_per_step']:3d} {r['env_sps']:12,.0f} {r['train_sps']:14,.0f} "
              f"{r['updates_per_s']:10,.0f} {r['ratio']:6.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
