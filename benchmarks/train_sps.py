"""Training throughput against env-only throughput of the same batch, in one run.

    python benchmarks/train_sps.py                    # num_envs 64 256 1024, the default config
    python benchmarks/train_sps.py --quick --json /tmp/train_sps.json
    python benchmarks/train_sps.py --num-envs 256 --updates-per-step 1 2 4

For each num_envs and updates-per-step, two jitted programs of `--iterations` iterations each:
  env     env_sps.py's env line: a lax.scan of `jax.vmap(env.step)` (auto-reset on) on uniform
          random actions from standing states, the same env config as training: what the
          simulator alone delivers (run.py --quick times the physics part's compiled program).
  train   the training chunk (`bipedjax.training.program.make_train`) at the default config (the default
          learner, TD3 today: `Config().agent.algo`): act with the actor + the action noise, step,
          insert into the 1e6 replay buffer, `updates_per_step` updates of the default minibatch
          per iteration (warm-up 0, so every timed iteration learns).
Both are compiled first (compile seconds recorded), then timed in interleaved rounds (env,
train, env, train, ...) after a warm-up call, each call ended by block_until_ready; figures are
medians of `--repeats` rounds. Reported: agent steps/s of each, gradient updates/s of training,
the raw seconds of every timed call (`env_seconds`, `train_seconds`: each figure is
iterations x num_envs, or x updates_per_step, over their median), and ratio = train / env agent
steps/s (the issue's target: >= 0.7 at the default
updates-per-step). On a shared machine absolute figures move by the minute; the ratio, taken
from interleaved rounds, is what to read.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any, Dict, List, NamedTuple, Optional, Sequence

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import common  # noqa: E402  (imports bipedjax quietly before mujoco.mjx)
import env_sps  # noqa: E402

import jax  # noqa: E402

from bipedjax.training import program  # noqa: E402
from bipedjax.config import Config  # noqa: E402

DEFAULT_NUM_ENVS = (64, 256, 1024)


class TrainProgram(NamedTuple):
    """A compiled training chunk with its state, for a caller that goes on training with it
    (peers.py's entry for our learner, in run.py --quick)."""

    cfg: Config
    fns: program.TrainFns
    chunk: Any  # jax.stages.Compiled: ts -> (ts, metrics); its argument is donated
    ts: program.TrainState  # the state after the timed calls (the one to pass next)
    compile_s: float


class Row(NamedTuple):
    """What `measure` returns: the row of figures (JSON data) and the row's training program."""

    row: Dict[str, Any]
    train_program: TrainProgram


class Benchmark(NamedTuple):
    """What `benchmark` returns: the result (JSON data: rows and settings) and the last row's
    training program."""

    result: Dict[str, Any]
    train_program: Optional[TrainProgram]


def config(num_envs: int, updates_per_step: Optional[int], iterations: int, quick: bool = False) -> Config:
    """The default config but for the batch, the chunk, no warm-up (every timed iteration learns)
    and `updates_per_step` (None: the default's); `quick`: the --quick training run's buffer
    (`common.QUICK_TRAINING`)."""
    return common.bench_config({**(common.QUICK_TRAINING if quick else {}), "train.num_envs": num_envs,
                                "train.chunk_iterations": iterations, "train.warmup_steps": 0,
                                "train.updates_per_step": updates_per_step})


def measure(num_envs: int, updates_per_step: Optional[int], iterations: int, repeats: int,
            quick: bool = False, env_program: Optional[env_sps.EnvProgram] = None) -> Row:
    """One row and its training program (`config`'s). `env_program`: the env-only program already
    compiled for this batch (env_sps.measure_batch's, its actions shaped (iterations, num_envs,
    6)), timed instead of compiling the same program again."""
    cfg = config(num_envs, updates_per_step, iterations, quick)
    fns = program.make_train(cfg)
    ts = fns.init(program.seed_keys(cfg))

    train_compiled, train_compile_s = common.compile_timed(fns.chunk, ts)
    # The env alone: env_sps's env line (a lax.scan of `jax.vmap(env.step)`, auto-reset on) on
    # `iterations` uniform random actions, from the same standing states at every call.
    if env_program is not None and tuple(env_program.actions.shape[:2]) == (iterations, num_envs):
        env_compiled, states, actions, env_compile_s = env_program
    else:
        states = env_sps.standing_states(fns.env, num_envs, seed=1)
        actions = env_sps.random_actions(num_envs, iterations, seed=2)
        env_compiled, env_compile_s = common.compile_timed(env_sps.make_env_chunk(fns.env), states, actions)

    box = {"ts": ts}

    def run_train():
        box["ts"], metrics = train_compiled(box["ts"])
        return metrics

    def run_env():
        return env_compiled(states, actions)

    seconds = common.time_interleaved({"env": run_env, "train": run_train}, repeats=repeats, warmup=1)
    row = figures(cfg, seconds["env"], seconds["train"], env_compile_s, train_compile_s)
    return Row(row, TrainProgram(cfg, fns, train_compiled, box["ts"], train_compile_s))


def figures(cfg: Config, env_seconds: Sequence[float], train_seconds: Sequence[float], env_compile_s: float,
            train_compile_s: float) -> Dict[str, Any]:
    """A row from the raw seconds of the timed calls of `cfg`'s chunk (and of the env alone): each
    call is chunk_iterations x num_envs agent steps and chunk_iterations x updates_per_step
    updates; each figure is that over the median seconds."""
    t = cfg.train
    steps = t.chunk_iterations * t.num_envs
    env_s, train_s = common.median(env_seconds), common.median(train_seconds)
    return {
        "num_envs": t.num_envs, "updates_per_step": t.updates_per_step, "iterations": t.chunk_iterations,
        "repeats": len(train_seconds), "algo": cfg.agent.algo, "batch_size": cfg.agent.batch_size,
        "replay_capacity": t.replay_capacity,
        "env_sps": steps / env_s, "train_sps": steps / train_s,
        "updates_per_s": t.chunk_iterations * t.updates_per_step / train_s, "ratio": env_s / train_s,
        "env_spread": common.spread(env_seconds), "train_spread": common.spread(train_seconds),
        "env_compile_s": env_compile_s, "train_compile_s": train_compile_s,
        "env_seconds": list(env_seconds), "train_seconds": list(train_seconds),
    }


def benchmark(quick: bool = False, num_envs: Sequence[int] = (), updates_per_step: Sequence[Optional[int]] = (None,),
              iterations: Optional[int] = None, repeats: int = 3,
              env_program: Optional[env_sps.EnvProgram] = None) -> Benchmark:
    """All rows, plus the settings, and the last row's training program; `quick`: small batches,
    short chunks, a small buffer (`common.QUICK_*`). `env_program`: see `measure`."""
    num_envs = tuple(num_envs) or (common.QUICK_NUM_ENVS if quick else DEFAULT_NUM_ENVS)
    iterations = iterations or (common.QUICK_STEPS_PER_CALL if quick else 20)
    rows: List[Dict[str, Any]] = []
    last = None
    for n in num_envs:
        for u in updates_per_step:
            row, last = measure(n, u, iterations, repeats, quick, env_program)
            common.log(_row_line(row))
            rows.append(row)
    defaults = Config()
    return Benchmark({"rows": rows, "default_updates_per_step": defaults.train.updates_per_step,
                      "default_num_envs": defaults.train.num_envs, "default_algo": defaults.agent.algo,
                      "quick": quick, "devices": [str(d) for d in jax.devices()]}, last)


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
                       updates_per_step=args.updates_per_step or (None,), iterations=args.iterations).result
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
