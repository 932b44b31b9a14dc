"""The host loop of training: the Python side between jitted chunks.

`run(config)` builds (or reuses) the compiled program of `program` (`pipeline` for the pipeline
layout), then loops over its chunks: progress bar, the run log (`bipedjax.runs.log`),
checkpoints (`bipedjax.runs.checkpoint`), the in-training evaluation
(`bipedjax.evaluation.score`) and resume (`resume`). It compiles the chunk once; every later chunk reuses it
(tests/test_trainer.py counts). `get_train(config)` memoizes the program over the fields that
shape it, so repeated runs in one process (a resume, tests, sweeps over seeds) share it.

Run directory (`train.ckpt_dir`; with --num-seeds K > 1 one per seed, `<ckpt_dir>/seed_<k>/`):
  <step>/              orbax checkpoints (`bipedjax.runs.checkpoint`)
  metrics.jsonl, tb/   the run log (`bipedjax.runs.log`)
"""

from __future__ import annotations

import collections
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, NamedTuple

import jax
import numpy as np
from tqdm import tqdm

from bipedjax.config import HOST_FIELDS, Config
from bipedjax.config.io import to_dict
from bipedjax.evaluation.rollout import MjxRollout
from bipedjax.evaluation.score import Evaluator, evaluation_rollout
from bipedjax.runs import checkpoint
from bipedjax.runs.checkpoint import run_dirs
from bipedjax.runs.log import RunLog
from bipedjax.training import devices, resume
from bipedjax.training.pipeline import make_pipeline
from bipedjax.training.program import TrainFns, TrainState, make_train, replay_shards, seed_keys

_PROGRAMS: "collections.OrderedDict[str, TrainFns]" = collections.OrderedDict()
# The in-training evaluation's rollout of each kept program, compiled at its first evaluation.
# jax.jit caches per function and a rollout is a new function, so without this every run of a
# program (the experiment runner's arms and seeds in one process) would trace and compile it again.
_EVAL_ROLLOUTS: Dict[str, MjxRollout] = {}


def _program_key(config: Config) -> str:
    data = to_dict(config)
    for name in HOST_FIELDS:
        data["train"].pop(name)
    return json.dumps(data, sort_keys=True)


def get_train(config: Config) -> TrainFns:
    """`make_train(config)` (`make_pipeline` for the pipeline layout), memoized over the fields
    that shape the program (all but `config.HOST_FIELDS`); the four most recent programs are kept
    (a resume onto another device count, and back, reuses them)."""
    key = _program_key(config)
    if key not in _PROGRAMS:
        layout = devices.layout(config)
        _PROGRAMS[key] = (make_pipeline if layout.mode == "pipeline" else make_train)(config, layout=layout)
        while len(_PROGRAMS) > 4:
            _EVAL_ROLLOUTS.pop(_PROGRAMS.popitem(last=False)[0], None)
    _PROGRAMS.move_to_end(key)
    return _PROGRAMS[key]


def get_evaluator(config: Config, fns: TrainFns) -> Evaluator:
    """The in-training Evaluator of `config`, whose program is `fns` (`get_train(config)`): its
    compiled rollout is shared by every run of that program."""
    key = _program_key(config)
    if _PROGRAMS.get(key) is not fns:  # a program built outside get_train: its own rollout
        return Evaluator(config, fns.learner)
    if key not in _EVAL_ROLLOUTS:
        _EVAL_ROLLOUTS[key] = evaluation_rollout(config, fns.learner)
    return Evaluator(config, fns.learner, _EVAL_ROLLOUTS[key])


def seed_slice(tree, k: int):
    """Seed k's part of a seed-batched pytree."""
    return jax.tree.map(lambda x: x[k], tree)


def _chunk_arrays(metrics, k: int) -> Dict[str, Any]:
    """Seed k's metrics as host numpy arrays with leading axis = iteration."""
    out = jax.tree.map(lambda x: np.asarray(x)[:, k], metrics.replace(learning=None))
    return {**vars(out), "learning": np.asarray(metrics.learning)}


class RunResult(NamedTuple):
    fns: TrainFns  # the compiled program (fns.chunk._cache_size() counts its compiles)
    state: TrainState  # final state (seed axis first)
    steps: int  # agent steps done (summed over envs, per seed)
    records: List[List[Dict[str, Any]]]  # per seed, the "log" records written by this call
    compile_seconds: float


def _print(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run(config: Config, *, verbose: bool = True) -> RunResult:
    """Train per `config`: the Python loop over jitted chunks, with logs and checkpoints."""
    wall = time.perf_counter()  # training wall time counts from here (setup and compiles included)
    config = config.validate()
    t = config.train
    dirs = run_dirs(t.ckpt_dir, t.num_seeds)
    found = resume.check(config) if t.resume is not None else None  # before any compile
    fns = get_train(config)
    primary = devices.is_primary()  # process 0 of a distributed run writes logs and evaluations
    say = _print if verbose and primary else (lambda msg: None)
    buf = fns.buffer
    say(f"replay buffer: {buf.bytes_per_transition} bytes/transition x {buf.capacity:,} = "
        f"{buf.nbytes / 2**20:,.1f} MiB per seed ({t.num_seeds} seed{'s' if t.num_seeds > 1 else ''})")
    say(f"devices: {devices.describe(fns.layout, config)}")
    layout = {"devices": fns.layout.size, "parallel": fns.layout.mode, "replay_shards": replay_shards(fns.layout)}

    iters_per_chunk = t.chunk_iterations
    steps_per_iteration = t.num_envs
    total_iterations = math.ceil(t.total_steps / (steps_per_iteration * iters_per_chunk)) * iters_per_chunk
    say(f"training {total_iterations * steps_per_iteration:,} agent steps per seed: "
        f"{total_iterations // iters_per_chunk} chunks of {iters_per_chunk} iterations x {t.num_envs} envs, "
        f"{t.updates_per_step} update(s) of {config.agent.batch_size} per iteration; run dir "
        f"{dirs[0] if len(dirs) == 1 else Path(t.ckpt_dir) / 'seed_<k>'}")
    if t.lr_anneal_to < 1.0 and t.lr_anneal_start < t.total_steps:
        say(f"learning rates annealed linearly to {t.lr_anneal_to:g}x from {t.lr_anneal_start:,} to "
            f"{t.lr_anneal_start + t.lr_anneal_steps:,} agent steps")
    if config.agent.critic_target_range and config.agent.algo != "td3c51" \
            and config.agent.critic_target_range_from < t.total_steps:
        low, high = config.agent.critic_target_range
        say(f"TD target clipped to [{low:g}, {high:g}] from {config.agent.critic_target_range_from:,} agent steps")

    resume_step, host_states = None, [{} for _ in dirs]
    if found is not None:
        state, host_states, note = resume.restore(config, fns, found)
        resume_step = found.step
        ts = fns.carry_of(state)
        iteration = resume_step // steps_per_iteration
        say(f"resumed {t.resume} at step {resume_step:,}{note}")
    else:
        ts = fns.carry_of(fns.init(devices.replicated(seed_keys(config), fns.layout)))
        iteration = 0
    logs = [RunLog(d, t.tensorboard, host=h, resume_step=resume_step, write=primary)
            for d, h in zip(dirs, host_states)]
    if resume_step is None:
        for log in logs:
            log.write({"kind": "start", "step": 0, "time": time.time(), "config": to_dict(config),
                       "replay_bytes": buf.nbytes, "bytes_per_transition": buf.bytes_per_transition})
    managers = [checkpoint.manager(d, t.max_to_keep) for d in dirs]
    evaluator = get_evaluator(config, fns) if t.eval_interval else None
    best_managers = [checkpoint.best_manager(d) for d in dirs] if evaluator else []

    progress = None
    if t.progress:
        progress = tqdm(total=total_iterations * steps_per_iteration, initial=iteration * steps_per_iteration,
                        unit="step", unit_scale=True, dynamic_ncols=True, desc="train", file=sys.stderr)
    records: List[List[Dict[str, Any]]] = [[] for _ in dirs]
    compile_seconds = 0.0
    interval_time, interval_iterations, first_chunk = 0.0, 0, True
    last_log = iteration * steps_per_iteration // t.log_interval
    last_ckpt = iteration * steps_per_iteration // t.checkpoint_interval if t.checkpoint_interval else 0
    last_eval = iteration * steps_per_iteration // t.eval_interval if t.eval_interval else 0
    saved_step = resume_step
    try:
        while iteration < total_iterations:
            start = time.perf_counter()
            ts, metrics = fns.chunk(ts)
            metrics = devices.to_host(metrics)
            elapsed = time.perf_counter() - start
            if first_chunk:
                compile_seconds, first_chunk = elapsed, False
                say(f"first chunk (compile + {iters_per_chunk} iterations): {elapsed:.1f} s")
            else:
                interval_time += elapsed
                interval_iterations += iters_per_chunk
            first_iteration, iteration = iteration, iteration + iters_per_chunk
            step = iteration * steps_per_iteration
            for k, log in enumerate(logs):
                log.add_chunk(_chunk_arrays(metrics, k), first_iteration, steps_per_iteration)
            if progress is not None:
                progress.update(iters_per_chunk * steps_per_iteration)
                if logs[0].average_reward is not None:
                    progress.set_postfix(avg_reward=f"{logs[0].average_reward:.2f}", refresh=False)
            done = iteration >= total_iterations
            if step // t.log_interval > last_log or done:
                last_log = step // t.log_interval
                rates = _rates(interval_iterations, interval_time, config, bool(metrics.learning[-1]))
                interval_time, interval_iterations = 0.0, 0
                for k, log in enumerate(logs):
                    records[k].append(log.log(step, iteration, rates))
                line = _log_line(records[0][-1], t.num_seeds)
                (progress.write(line, file=sys.stderr) if progress is not None else say(line))
            evaluate_now = evaluator is not None and (step // t.eval_interval > last_eval or done)
            save_now = bool(t.checkpoint_interval and step // t.checkpoint_interval > last_ckpt) or done
            # the checkpointable TrainState (the pipeline stores its pending transitions), once per chunk
            state = fns.state_of(ts) if evaluate_now or save_now else None
            if evaluate_now:
                last_eval = step // t.eval_interval
                wall = _add_wall_time(logs, wall)
                for k, log in enumerate(logs):
                    seed_state = seed_slice(state, k)
                    params = devices.local_copy(fns.learner.policy_params(seed_state.agent))  # every process
                    # process 0 evaluates; every process saves a new best (orbax's multi-host save)
                    m = evaluator(params) if primary else None
                    if devices.agree(primary and log.log_eval(step, m)):
                        checkpoint.save_best(best_managers[k], step, seed_state, config, log.host_state(), layout)
                    if k == 0 and primary:
                        line = _eval_line(step, m, log, t.num_seeds)
                        (progress.write(line, file=sys.stderr) if progress is not None else say(line))
            if save_now:
                last_ckpt = step // t.checkpoint_interval if t.checkpoint_interval else 0
                wall = _add_wall_time(logs, wall)
                for k, (mgr, log) in enumerate(zip(managers, logs)):
                    checkpoint.save(mgr, step, seed_slice(state, k), config, log.host_state(), t.save_replay, layout)
                saved_step = step
    finally:
        if progress is not None:
            progress.close()
        for log in logs:
            log.close()
        for mgr in managers + best_managers:
            mgr.wait_until_finished()
            mgr.close()
    if saved_step is not None:
        say(f"checkpoint: {dirs[0] if len(dirs) == 1 else Path(t.ckpt_dir)} (step {saved_step:,})")
    return RunResult(fns=fns, state=fns.state_of(ts), steps=iteration * steps_per_iteration, records=records,
                     compile_seconds=compile_seconds)


def _rates(iterations: int, seconds: float, config: Config, learning: bool) -> Dict[str, Any]:
    if iterations == 0 or seconds <= 0:
        return {"sps/agent": None, "sps/physics": None, "sps/updates": None}
    t = config.train
    agent_sps = iterations * t.num_envs * t.num_seeds / seconds
    updates = iterations * t.updates_per_step * t.num_seeds / seconds if learning else 0.0
    return {"sps/agent": agent_sps, "sps/physics": agent_sps * config.env.substeps, "sps/updates": updates}


def _add_wall_time(logs: List[RunLog], since: float) -> float:
    """Add the wall time since `since` to every seed's training time; returns now."""
    now = time.perf_counter()
    for log in logs:
        log.wall_seconds += now - since
    return now


def _eval_line(step: int, m: Dict[str, float], log: RunLog, num_seeds: int) -> str:
    seeds = f" (seed 0 of {num_seeds})" if num_seeds > 1 else ""
    return (f"eval at step {step:,}{seeds}: falls {m['eval/falls']}, walk {m['eval/walk_fraction']:.2f}, "
            f"speed {m['eval/forward_speed']:.3f} m/s, drift {m['eval/lateral_drift']:.3f} m, "
            f"return {m['eval/return']:.1f}, score {m['eval/score']:.3f} (best {log.best_score:.3f} at "
            f"{log.best_step:,}), wall {log.wall_seconds:.0f} s")


def _log_line(r: Dict[str, Any], num_seeds: int) -> str:
    def f(key, fmt="{:.3g}"):
        v = r.get(key)
        return "-" if v is None else fmt.format(v)

    seeds = f" (seed 0 of {num_seeds})" if num_seeds > 1 else ""
    sigma = (f"{f('noise/env_sigma_low')}-{f('noise/env_sigma_high')} over the envs" if "noise/env_sigma_low" in r
             else f('noise/sigma'))
    return (f"step {r['step']:,}{seeds}: episodes {r['episodes/count']}, episode reward {f('episodes/reward')}, "
            f"average {f('episodes/average_reward')}, Q0 {f('episodes/q0')}, "
            f"length {f('episodes/length', '{:.0f}')}, critic {f('losses/critic')}, actor {f('losses/actor')}, "
            f"Q {f('q/mean')}, sigma {sigma}, {f('sps/agent', '{:,.0f}')} agent steps/s, "
            f"{f('sps/updates', '{:,.0f}')} updates/s, nonfinite {r['env/nonfinite_resets']}, "
            f"rss {f('sys/rss_mb', '{:,.0f}')} MiB")
