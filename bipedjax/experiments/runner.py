"""Run an experiment over seeds: train its arms (`store.train_arm`), evaluate every seed with one
protocol, and collect results.json.

`run(experiment, root)`:

  1. trains each arm's seeds, all of one arm in one compiled program (`--num-seeds`), arms one
     after another, with the in-training evaluation on (its best checkpoint is the "best" below);
  2. evaluates every seed's best and latest checkpoint on MJX and in MuJoCo's C engine, and the
     best on MJX under each perturbation, through `bipedjax.evaluation.report.evaluate_run` (the
     machinery of evaluate.py), on the protocol's fixed episode keys; a finished evaluation is
     read back while its checkpoint (step and commit stamp) is the same;
  3. writes `<root>/<name>/results.json`: the spec, every arm's full config, every seed's raw
     numbers and curves, the code's git revision and the machine, and spec.json (the spec and
     every arm's resolved config); `bipedjax.experiments.report` turns results.json into
     report.md and the figures.

The same command continues a killed experiment: a finished arm (every seed's latest checkpoint
at the budget) is not trained again, an unfinished one resumes from its latest checkpoints.
"""

from __future__ import annotations

import hashlib
import json
import math
import platform
import sys
import time
from pathlib import Path
from typing import Any, Callable, Dict, Optional, Sequence, Tuple

import numpy as np

from bipedjax.config import Config
from bipedjax.config.io import to_dict
from bipedjax.evaluation.gait import GaitConfig
from bipedjax.evaluation.report import EvalError, EvalOptions, apply_overrides, evaluate_run, write_json
from bipedjax.evaluation.stats import summary as reward_summary
from bipedjax.experiments.spec import Experiment, ExperimentError, Perturbation, Protocol, arm_config, spec_dict
from bipedjax.experiments.store import StoredArm, check_format, git_revision, train_arm, training_revisions
from bipedjax.runs.checkpoint import BEST, best_step, commit_stamp, latest_step
from bipedjax.runs.log import read_records, read_training_log


# ----------------------------------------------------------------------------------------------
# Evaluation
# ----------------------------------------------------------------------------------------------
def summary(report: Dict[str, Any]) -> Dict[str, Any]:
    """The numbers of an evaluate.py report that the experiment compares."""
    episodes = report["episodes"]
    legs = report["torque"]["legs"]
    return {
        "step": report["checkpoint_step"], "episodes": episodes, "falls": report["falls"],
        "up_rate": 1.0 - report["falls"] / episodes,
        "res4_share": report["gait_counts"]["res4"] / episodes,
        "gait_counts": report["gait_counts"],
        "forward_speed": report["forward_speed_mean"], "lateral_drift": report["lateral_drift_mean"],
        "reward": report["episode_reward"],
        "torque_rms": float(np.mean([legs[side]["rms"] for side in ("right", "left")])),
        "cost_of_transport": report["torque"]["cost_of_transport"],
        "nonfinite_episodes": report.get("nonfinite_episodes", 0),
        **{f"{cause}_fall_share": report["fall_causes"][cause] / episodes for cause in ("pitch", "yaw")},
        **{f"walk_{k}": v for k, v in report.get("gait_kinematics", {}).items() if k != "episodes"},
    }


def _digest(items: Sequence[str]) -> str:
    return hashlib.sha1(json.dumps(list(items)).encode()).hexdigest()[:8]


def effective_overrides(config: Config, protocol: Protocol) -> Tuple[str, ...]:
    """The protocol's evaluation overrides where they change this arm's config, else (): an arm
    already trained on the tested physics keeps its evaluations' names (and cached results)."""
    if not protocol.overrides:
        return ()
    changed, gait_cfg, scale, _ = apply_overrides(config, GaitConfig(), protocol.overrides)
    return () if (changed == config and gait_cfg == GaitConfig() and not scale) else tuple(protocol.overrides)


def _eval_name(which: str, backend: str, protocol: Protocol, perturbation: Optional[Perturbation] = None,
               overrides: Sequence[str] = ()) -> str:
    name = f"{which}-{backend}-e{protocol.episodes}-k{protocol.seed}"
    if overrides:
        name += f"-o{_digest(overrides)}"
    if perturbation is not None:
        name += f"-p{_digest(perturbation.overrides)}"
    return name


def evaluate_seed(stored: StoredArm, seed: int, protocol: Protocol, programs: Dict, say) -> Dict[str, Any]:
    """Every evaluation of one seed's checkpoints (read back when done before for the same checkpoint:
    its step and `commit_stamp`)."""
    run_dir = stored.seed_dirs[seed]
    evals_dir = stored.root / "evals" / f"seed{seed}"
    steps = {"best": best_step(run_dir), "latest": latest_step(run_dir)}
    stamps = {which: None if step is None else commit_stamp(run_dir / BEST if which == "best" else run_dir, step)
              for which, step in steps.items()}
    jobs = [(which, backend, None) for which in protocol.checkpoints for backend in protocol.backends]
    jobs += [("best", "mjx", p) for p in protocol.perturbations]
    tested_on = effective_overrides(stored.config, protocol)
    out: Dict[str, Any] = {"evaluations": {}, "perturbations": {}}
    # the same checkpoint on the same keys gives the same episodes: where best is latest, it is
    # evaluated once (under best's folder)
    by_step: Dict[Tuple[int, str, Optional[str]], Dict[str, Any]] = {}
    for which, backend, perturbation in jobs:
        if steps[which] is None:
            raise ExperimentError(f"{run_dir} has no {which} checkpoint to evaluate")
        where = evals_dir / _eval_name(which, backend, protocol, perturbation, tested_on)
        report_path = where / "report.json"
        same = (steps[which], backend, perturbation.name if perturbation else None)
        report = by_step.get(same)
        if report is None and report_path.is_file():
            report = json.loads(report_path.read_text())
            # the same step of another training of this seed (a run retrained in place) is another
            # checkpoint: its commit stamp tells; a report of an older evaluation lacks some numbers
            if (report["checkpoint_step"] != steps[which] or report.get("checkpoint_commit_ns") != stamps[which]
                    or "fall_causes" not in report):
                report = None
        if report is None:
            options = EvalOptions(step=which, episodes=protocol.episodes, backend=backend, seed=protocol.seed,
                                  overrides=tested_on + (perturbation.overrides if perturbation else ()),
                                  figures=False, video=False)
            started = time.time()
            try:
                report = evaluate_run(options, run_dir, where, programs, verbose=False)
            except EvalError as err:
                raise ExperimentError(f"evaluating {run_dir}: {err}") from None
            say(f"    seed {seed} {which} ({steps[which]:,}) on {backend}"
                + (f" under {perturbation.name}" if perturbation else "")
                + f": {report['falls']} of {report['episodes']} fell, res4 {report['gait_counts']['res4']} "
                  f"({time.time() - started:.0f} s)")
        by_step[same] = report
        if perturbation is None:
            out["evaluations"][f"{which}-{backend}"] = summary(report)
        else:
            out["perturbations"][perturbation.name] = {"family": perturbation.family, "size": perturbation.size,
                                                       **summary(report)}
    return out


# ----------------------------------------------------------------------------------------------
# Curves from the run log
# ----------------------------------------------------------------------------------------------
WALK_FALLS = 2
"""Time to walk: the first in-training evaluation with at most this many falls ..."""
WALK_SHARE = 0.7
"""... and at least this share of res4 episodes (14 of 20)."""


def _finite_or_none(x):
    return float(x) if x is not None and math.isfinite(float(x)) else None


def curves(run_dir: Path) -> Dict[str, Any]:
    """The seed's in-training evaluations and training log as lists, and what is read off them."""
    log = run_dir / "metrics.jsonl"
    evals = [{"step": r["step"], "wall_seconds": r["wall_seconds"], "falls": r["eval/falls"],
              "episodes": r["eval/episodes"], "walk_fraction": r["eval/walk_fraction"], "return": r["eval/return"],
              "score": r["eval/score"]} for r in read_records(log, "eval")]
    logs = read_records(log, "log")
    train = [{"step": r["step"], "average_reward": _finite_or_none(r.get("episodes/average_reward")),
              "episode_length": _finite_or_none(r.get("episodes/length")),
              "critic_loss": _finite_or_none(r.get("losses/critic")), "q": _finite_or_none(r.get("q/mean")),
              "agent_sps": r.get("sps/agent")} for r in logs]
    walk = next((e for e in evals if e["falls"] <= WALK_FALLS and e["walk_fraction"] >= WALK_SHARE), None)
    last = evals[-5:]
    # diverged: the learner's numbers left the finite range, or the critic's Q blew far past any return
    diverged = any((r.get("losses/critic") is not None and not math.isfinite(r["losses/critic"]))
                   or (r.get("q/mean") is not None and (not math.isfinite(r["q/mean"]) or abs(r["q/mean"]) > 1e4))
                   for r in logs)
    sps = [r["agent_sps"] for r in train if r["agent_sps"]]
    # every training episode's reward (exploration on), the distribution the paper's Fig. 5 summarizes
    episode_rewards = read_training_log(log)["episode_reward"]
    episode_rewards = episode_rewards[np.isfinite(episode_rewards)]
    return {
        "eval": evals, "train": train,
        "train_episode_reward": ({**reward_summary(episode_rewards), "episodes": int(episode_rewards.size)}
                                 if episode_rewards.size else None),
        "time_to_walk": None if walk is None else {"step": walk["step"], "wall_seconds": walk["wall_seconds"]},
        "last5_falls": float(np.mean([e["falls"] for e in last])) if last else None,
        "last5_episodes": last[0]["episodes"] if last else None,
        "wall_seconds": evals[-1]["wall_seconds"] if evals else None,
        "agent_sps": float(np.median(sps)) if sps else None,
        "diverged": bool(diverged),
    }


# ----------------------------------------------------------------------------------------------
# The run
# ----------------------------------------------------------------------------------------------
def machine() -> Dict[str, Any]:
    import os

    import jax

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            first_cpu = f.read().split("\n\n")[0].splitlines()
        fields = {k.strip(): v.strip() for k, v in (line.split(":", 1) for line in first_cpu if ":" in line)}
        # hosts of one model name ("AMD EPYC") differ in speed and in the code XLA compiles for them
        vector = next((v for v in ("avx512f", "avx2") if v in fields.get("flags", "").split()), None)
        detail = ", ".join(x for x in (f"family {fields['cpu family']}" if "cpu family" in fields else None,
                                       f"model {fields['model']}" if "model" in fields else None, vector) if x)
        cpu = fields.get("model name", cpu) + (f" ({detail})" if detail else "")
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(), "python": sys.version.split()[0],
            "jax": jax.__version__, "devices": [str(d) for d in jax.devices()]}


def run(exp: Experiment, root: Path, say: Callable[[str], None] = print, train: bool = True,
        devices: int = 1, paper: Optional[Dict[str, Dict[str, float]]] = None) -> Dict[str, Any]:
    """Train, evaluate and collect an experiment; returns (and writes) results.json's content.
    `train=False` collects what is trained already and fails on a missing arm. `devices`: each
    run's seeds laid over that many devices where they divide (`store.seed_layout`; this process
    must have them: experiment.py --devices). `paper`: the paper's value of a metric for an arm
    ({arm: {metric key: value}}), kept in results.json for the report to set beside ours."""
    exp.validate()
    root = Path(root)
    folder = root / exp.name
    store = root / "store"
    check_format(store)
    configs = {arm.name: arm_config(exp, arm) for arm in exp.arms}
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / "spec.json", {"experiment": spec_dict(exp),
                                      "configs": {name: to_dict(c) for name, c in configs.items()}})
    started = time.time()
    arms = {}
    for arm in exp.arms:
        stored = train_arm(exp, arm, store, say, devices) if train else StoredArm.of(store, configs[arm.name])
        missing = [s for s in exp.seeds if s not in stored.seed_dirs]
        if missing:
            raise ExperimentError(f"experiment {exp.name}, arm {arm.name}: seeds {missing} are not trained "
                                  f"(no runs under {stored.root})")
        arms[arm.name] = stored
    programs: Dict = {}
    results_arms = {}
    for arm in exp.arms:
        stored = arms[arm.name]
        say(f"[{exp.name}] evaluating arm {arm.name} ({len(exp.seeds)} seeds, {exp.protocol.episodes} episodes "
            f"per checkpoint) from {stored.root}")
        seeds = []
        for seed in exp.seeds:
            run_dir = stored.seed_dirs[seed]
            seeds.append({"seed": seed, "run_dir": str(run_dir), "trained_by": training_revisions(run_dir),
                          **curves(run_dir), **evaluate_seed(stored, seed, exp.protocol, programs, say)})
        results_arms[arm.name] = {"description": arm.description, "preset": arm.preset, "overrides": arm.overrides,
                                  "store": str(stored.root), "config": to_dict(stored.config), "seeds": seeds}
    results = {
        "experiment": spec_dict(exp), "arms": results_arms, "git": git_revision(), "machine": machine(),
        "command": " ".join(sys.argv), "collected": time.strftime("%Y-%m-%d %H:%M:%S"),
        "collect_seconds": time.time() - started, "paper": dict(paper or {}),
    }
    write_json(folder / "results.json", results)
    return results
