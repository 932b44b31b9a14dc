"""Experiments over seeds: arms x seeds, trained, evaluated with one protocol, and collected.

An `Experiment` is a named set of `Arm`s (each a set of config overrides on the defaults or on a
preset), a list of seeds, a budget in agent steps, and an evaluation `Protocol` (episodes per
checkpoint, fixed episode keys, the checkpoints and engines evaluated, a perturbation set, and
optionally the physics every arm is tested on).
`run(experiment, root)`:

  1. trains each arm's seeds, all of one arm in one compiled program (`--num-seeds`), arms one
     after another, with the in-training evaluation on (its best checkpoint is the "best" below);
  2. evaluates every seed's best and latest checkpoint on MJX and in MuJoCo's C engine, and the
     best on MJX under each perturbation, through `bipedjax.eval_report.evaluate_run` (the
     machinery of evaluate.py, not a copy of it), on the protocol's fixed episode keys;
  3. writes `<root>/<name>/results.json`: the spec, every seed's raw numbers and curves, the
     code's git revision and the machine; `bipedjax.experiment_report` turns it into report.md
     and the figures.

Where the runs live: trained arms are kept by the hash of their whole config (seed, seed count
and run directory aside) in `<root>/store/<hash>/`, so an arm that two experiments share (the
default recipe is the control arm of several) is trained once, and an experiment asking for
fewer seeds of a stored arm takes the ones it has. Each stored arm holds its train.py run
directories (`s<first>-<count>/seed_<i>`, a `--num-seeds count` run from seed `first`) and the
evaluations of their checkpoints (`evals/`), each a report.json of evaluate.py.

Resuming: the same command continues a killed experiment. A finished arm (every seed's latest
checkpoint at the budget) is not trained again, and an unfinished one resumes from its latest
checkpoints as `train.py --resume` does. The runner's checkpoints hold the replay buffer
(`train.save_replay`: 264 MB per seed and checkpoint at the default capacity), so the resumed run
is the run that was killed; a resume that refills the buffer instead sets a walking policy back
(one recipe seed went from 2 falls in 20 to 12 in the evaluation after it). Finished evaluations are read
back when their checkpoint step still matches. `<root>/<name>/spec.json` holds the spec and every
arm's resolved config: a run with another spec, or with defaults that changed under it, is
refused in one line instead of mixing results.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from bipedjax.checkpoint import BEST, best_step, commit_stamp, latest_step, run_dirs
from bipedjax.config import HOST_FIELDS, LAYOUT_FIELDS, SCHEDULE_FIELDS, Config, ConfigError
from bipedjax.config_io import from_dict, replace_path, replace_paths, to_dict
from bipedjax.eval_report import EvalError, EvalOptions, apply_overrides, evaluate_run, json_safe, write_json
from bipedjax.gait import GaitConfig
from bipedjax.learners import bounds_td_target
from bipedjax.presets import preset
from bipedjax.rewards import R3_UNTUNED, reward_scales, unaliased
from bipedjax.eval_stats import summary as reward_summary
from bipedjax.runlog import read_records, read_training_log

REPO = Path(__file__).resolve().parent.parent


class ExperimentError(Exception):
    """A problem with an experiment, reported in one line."""


@dataclass(frozen=True)
class Arm:
    """One arm: config overrides ({dotted path: value}) on `Config()` or on a preset."""

    name: str
    overrides: Dict[str, Any] = field(default_factory=dict)
    preset: Optional[str] = None
    description: str = ""


@dataclass(frozen=True)
class Perturbation:
    """Evaluation under changed physics: evaluate.py --override items, with the family and size
    it is plotted at (falls against perturbation size)."""

    name: str
    family: str
    size: float
    overrides: Tuple[str, ...]
    baseline_size: Optional[float] = None
    """The size at which the unperturbed evaluation stands on the family's axis (1 for a factor)."""
    unit: str = "factor on the drawn value"


@dataclass(frozen=True)
class Protocol:
    """How every seed is evaluated."""

    episodes: int = 50
    """Episodes per checkpoint (20 episodes carry about +-10 points of binomial noise on a fall rate)."""
    seed: int = 0
    """Seed of the episode keys: the same episodes for every arm, seed and checkpoint."""
    checkpoints: Tuple[str, ...] = ("best", "latest")
    backends: Tuple[str, ...] = ("mjx", "mujoco")
    perturbations: Tuple[Perturbation, ...] = ()
    """Evaluated on the best checkpoint, on MJX."""
    overrides: Tuple[str, ...] = ()
    """`evaluate.py --override` items for every evaluation of every arm, before a perturbation's:
    the physics the arms are tested on when they were trained on different ones (c3-noise tests
    every arm under the default recipe's parameter noise, so an arm trained without noise is not
    tested on the nominal robot). By default each arm is tested on its own training noise."""


@dataclass(frozen=True)
class Experiment:
    name: str
    description: str
    arms: Tuple[Arm, ...]
    seeds: Tuple[int, ...]
    total_steps: int
    protocol: Protocol = field(default_factory=Protocol)
    pairs: Tuple[Tuple[str, str], ...] = ()
    """(A, B) arm names: the report gives P(A > B) for each."""
    train: Dict[str, Any] = field(default_factory=dict)
    """Overrides of train.* applied to every arm (e.g. the in-training evaluation's interval)."""

    def validate(self) -> "Experiment":
        names = [a.name for a in self.arms]
        if not names or len(set(names)) != len(names):
            raise ExperimentError(f"experiment {self.name}: arms need distinct names, got {names}")
        seeds = list(self.seeds)
        if not seeds or seeds != list(range(seeds[0], seeds[0] + len(seeds))):
            raise ExperimentError(f"experiment {self.name}: seeds must be consecutive (one --num-seeds program), "
                                  f"got {seeds}")
        for a, b in self.pairs:
            if a not in names or b not in names:
                raise ExperimentError(f"experiment {self.name}: pair ({a}, {b}) names an arm it does not have")
        if self.protocol.episodes < 1 or self.total_steps < 1:
            raise ExperimentError(f"experiment {self.name}: episodes and total_steps must be >= 1")
        try:  # the evaluation overrides are refused now, as the arms' are, not after training
            apply_overrides(Config(), GaitConfig(), self.protocol.overrides)
            for p in self.protocol.perturbations:
                apply_overrides(Config(), GaitConfig(), p.overrides)
        except EvalError as err:
            raise ExperimentError(f"experiment {self.name}: bad evaluation override: {err}") from None
        for arm in self.arms:
            arm_config(self, arm)  # refuses unknown keys and bad values now, before anything trains
        return self


def spec_dict(exp: Experiment) -> Dict[str, Any]:
    return json_safe(dataclasses.asdict(exp))


def experiment_from_dict(data: Dict[str, Any]) -> Experiment:
    """An Experiment from its JSON (`spec_dict`, or a spec file for `experiment.py --spec`)."""
    try:
        protocol = dict(data.get("protocol", {}))
        protocol["perturbations"] = tuple(
            Perturbation(p["name"], p["family"], float(p["size"]), tuple(p["overrides"]), p.get("baseline_size"),
                         p.get("unit", "factor on the drawn value"))
            for p in protocol.get("perturbations", ()))
        for key in ("checkpoints", "backends", "overrides"):
            if key in protocol:
                protocol[key] = tuple(protocol[key])
        return Experiment(
            name=data["name"], description=data.get("description", ""),
            arms=tuple(Arm(a["name"], dict(a.get("overrides", {})), a.get("preset"), a.get("description", ""))
                       for a in data["arms"]),
            seeds=tuple(int(s) for s in data["seeds"]), total_steps=int(data["total_steps"]),
            protocol=Protocol(**protocol), pairs=tuple(tuple(p) for p in data.get("pairs", ())),
            train=dict(data.get("train", {})))
    except (KeyError, TypeError, ValueError) as err:
        raise ExperimentError(f"bad experiment spec: {type(err).__name__}: {err}") from None


# ----------------------------------------------------------------------------------------------
# Arms and the store of trained runs
# ----------------------------------------------------------------------------------------------
KEY_FREE = ("seed", "num_seeds", "ckpt_dir", "resume", "progress", "tensorboard", "log_interval",
            "checkpoint_interval", "max_to_keep", "save_replay")
"""train.* fields that do not change what an arm's runs compute (or are set per run here)."""
assert set(KEY_FREE) - {"num_seeds"} <= set(HOST_FIELDS)


def arm_config(exp: Experiment, arm: Arm) -> Config:
    """The arm's config: its base (`Config()` or its preset), its overrides, the experiment's
    train overrides and budget; seed, seed count and run directory are set per run."""
    try:
        base = Config() if arm.preset is None else preset(arm.preset)
        config = replace_paths(base, arm.overrides)
        config = replace_paths(config, {f"train.{k}": v for k, v in exp.train.items()})
        config = replace_paths(config, {"train.total_steps": exp.total_steps, "train.progress": False})
        config = from_dict(to_dict(config))  # tuples from lists, as a saved config reads
        if config.train.eval_interval <= 0:
            raise ConfigError("train.eval_interval must be > 0 in an experiment (its best checkpoint is evaluated)")
        return config.validate()
    except ConfigError as err:
        raise ExperimentError(f"experiment {exp.name}, arm {arm.name}: {err}") from None


KEY_ADDED_OFF = {"agent.policy_average": 0.0, "agent.act_with_average": False,
                 "exploration.env_sigma_range": (), "agent.normalize_observations": False,
                 "agent.actor_mirror_loss": 0.0, "env.foot_contacts": "box", "train.lr_anneal_to": 1.0,
                 "train.lr_anneal_start": 2_000_000, "train.lr_anneal_steps": 1_000_000,
                 "reward.forward_speed_cap": 0.35, "agent.critic_huber_delta": 0.0,
                 "agent.critic_target_range": (), "reward.r3_speed_capped": False,
                 "agent.critic_target_range_from": 0, "reward.r3_feet_air_time": 0.0}
"""Fields added after the store's first arms, with their off value: at it, a field stays out of
the key, so an arm stored before the field existed keeps its key and its runs. A field added
later with an off value that reproduces the old behaviour belongs here."""


KEY_UNREAD_COEFFICIENTS = {
    "r1_forward_velocity": 1.0, "r1_lateral_position": 3.0, "r1_height": 50.0, "r1_alive": 25.0,
    "r1_prev_action": 0.02, "k1": 1.0, "k2": 0.05, "k3": 0.05, "k4": 0.001, "k5": 3.0, "k6": 50.0,
    "k7": 25.0, "k8": 0.02, "k9": 1.0, **R3_UNTUNED}
"""The reward coefficients as the store's first arms were keyed (the defaults of 2026-12-15). A
coefficient the arm's reward does not read (r1 reads no b, r3 no k) cannot change its runs: it is
keyed at this value whatever the config says, so a new default for r3's b1..b9 leaves the r1 and
r2 arms, and the default recipe, at their stored keys. Frozen: never edit these values."""


def _key_reward(config: Config, data: Dict[str, Any]) -> None:
    scales = reward_scales(config.reward)
    for name, keyed in KEY_UNREAD_COEFFICIENTS.items():
        moved = dataclasses.replace(config.reward, **{name: getattr(config.reward, name) + 1.0})
        if reward_scales(moved) == scales:
            data["reward"][name] = keyed


TARGET_RANGE_FIELDS = ("critic_target_range", "critic_target_range_from")
"""AgentConfig fields of the TD target's bound, keyed as off together where it never applies."""


SEED_EXACT_LAYOUTS = ("auto", "seeds")
"""train.parallel values under which every seed runs the one-device program of its seed block
(seeds on the mesh: each device the seed vmap of its share, which differs from a larger vmap
only in float rounding, as `num_seeds` does, also key-free): the layout then is not part of what
an arm is."""


def comparable(data: Dict[str, Any]) -> Dict[str, Any]:
    """A config's dict without the layout fields (train.devices, train.parallel) where they do
    not change what a seed computes (`SEED_EXACT_LAYOUTS`): the runner lays an arm's seeds over
    `--devices` itself, and specs and store keys from before the layout fields existed stay
    valid. A data-parallel or pipelined arm keeps them: it is another run."""
    data = json.loads(json.dumps(data))
    if data.get("train", {}).get("parallel", "auto") in SEED_EXACT_LAYOUTS:
        for name in LAYOUT_FIELDS:
            data["train"].pop(name, None)
    return data


def _spec_config(config: Config) -> Dict[str, Any]:
    """An arm's config as spec.json is compared and as its store key starts: `comparable`, and
    the reward coefficients its reward does not read at their keyed values (a new r3 default must
    not refuse a saved r1 arm's spec, whose runs it cannot change)."""
    # r1-capped keys as r1 with its changed scales: its runs stored before the name are its runs
    config = dataclasses.replace(config, reward=unaliased(config.reward))
    data = comparable(json_safe(to_dict(config)))
    _key_reward(config, data)
    if config.train.lr_anneal_to >= 1.0 or config.train.lr_anneal_start >= config.train.total_steps:
        # constant rates, or a schedule that starts at or past the budget, leave the run as it is, bit
        # for bit (tested): as if off, so arms stored before it existed keep their keys and specs
        data["train"].update({name: json_safe(KEY_ADDED_OFF[f"train.{name}"]) for name in SCHEDULE_FIELDS})
    if not bounds_td_target(config):
        # a bound that never applies within the budget (or that the learner ignores) builds the unbounded
        # program itself (`DDPG.bound_target`): as if off, so the default's arms keep their keys
        data["agent"].update({name: json_safe(KEY_ADDED_OFF[f"agent.{name}"]) for name in TARGET_RANGE_FIELDS})
    return data


def arm_key(config: Config) -> str:
    """The store key of an arm: a hash of its config but for `KEY_FREE`, the layout fields where
    they are `comparable`'s to drop, the `KEY_ADDED_OFF` fields at their off value and the reward
    coefficients its reward does not read (`KEY_UNREAD_COEFFICIENTS`)."""
    data = _spec_config(config)
    for name in KEY_FREE:
        data["train"].pop(name, None)
    for path, off in KEY_ADDED_OFF.items():
        section, name = path.split(".")
        if data[section].get(name) == json_safe(off):
            del data[section][name]
    return hashlib.sha1(json.dumps(data, sort_keys=True).encode()).hexdigest()[:12]


def seed_layout(config: Config, count: int, devices: int) -> Dict[str, Any]:
    """The layout overrides of a run of `count` seeds when the runner has `devices` devices:
    the seeds on the mesh when they fill the devices evenly, else one device; an arm that sets
    its own layout (data-parallel, pipeline) keeps it."""
    if config.train.parallel not in SEED_EXACT_LAYOUTS:
        return {}
    if devices > 1 and count % devices == 0:
        return {"train.devices": devices, "train.parallel": "seeds"}
    return {"train.devices": 1, "train.parallel": "auto"}


@dataclass
class StoredArm:
    """One arm in the store: its directory and its runs by seed."""

    root: Path
    config: Config

    @property
    def runs(self) -> List[Tuple[int, int, Path]]:
        """(first seed, seed count, run root) of every `s<first>-<count>` run of the arm."""
        found = []
        for run in sorted(self.root.glob("s*-*")):
            first, _, count = run.name[1:].partition("-")
            if first.isdigit() and count.isdigit():
                found.append((int(first), int(count), run))
        return found

    @property
    def seed_dirs(self) -> Dict[int, Path]:
        """seed -> its run directory, over every run of the arm."""
        return {first + i: d for first, count, run in self.runs
                for i, d in enumerate(run_dirs(run, count)) if d.is_dir()}

    def run_root(self, first: int, count: int) -> Path:
        return self.root / f"s{first}-{count}"


def _finished(run_dir: Path, total_steps: int) -> bool:
    step = latest_step(run_dir)
    return step is not None and step >= total_steps


def _blocks(seeds: Sequence[int], devices: int = 1) -> List[Tuple[int, int]]:
    """Consecutive runs (first, count) covering sorted `seeds`; with several devices a run of
    consecutive seeds is cut into one of a multiple of the devices (laid on the mesh) and the
    rest (on one device)."""
    blocks: List[Tuple[int, int]] = []
    for s in sorted(seeds):
        if blocks and blocks[-1][0] + blocks[-1][1] == s:
            blocks[-1] = (blocks[-1][0], blocks[-1][1] + 1)
        else:
            blocks.append((s, 1))
    if devices <= 1:
        return blocks
    cut = []
    for first, count in blocks:
        even = count - count % devices
        cut += [b for b in ((first, even), (first + even, count - even)) if b[1] > 0]
    return cut


def train_arm(exp: Experiment, arm: Arm, store: Path, say: Callable[[str], None], devices: int = 1) -> StoredArm:
    """Train (or resume) the arm's seeds in the store, each run's seeds laid over `devices`
    devices where they divide (`seed_layout`); returns the stored arm."""
    from bipedjax import trainer  # the trainer (and jax's compile) only when something trains

    config = arm_config(exp, arm)
    stored = StoredArm(store / arm_key(config), config)
    # with the replay buffer in every checkpoint, a killed run resumes as the run it was (see above)
    config = replace_path(config, "train.save_replay", True)
    stored.root.mkdir(parents=True, exist_ok=True)
    (stored.root / "config.json").write_text(json.dumps(to_dict(config), indent=2) + "\n")
    total = config.train.total_steps
    # unfinished runs that hold wanted seeds continue where they stopped (a one-seed run's
    # directory is its root, so runs are found by name, not as their seeds' parents)
    pending = [(first, count, run_root) for first, count, run_root in stored.runs
               if any(first + i in exp.seeds and d.is_dir() and not _finished(d, total)
                      for i, d in enumerate(run_dirs(run_root, count)))]
    for first, count, run_root in pending:
        dirs = run_dirs(run_root, count)
        if latest_step(dirs[0]) is None:  # killed before its first checkpoint: start it again
            say(f"[{exp.name}] arm {arm.name}: seeds {first}..{first + count - 1} restart (no checkpoint yet)")
            config_k = replace_paths(config, {"train.seed": first, "train.num_seeds": count,
                                              "train.ckpt_dir": str(run_root), **seed_layout(config, count, devices)})
        else:
            say(f"[{exp.name}] arm {arm.name}: resuming seeds {first}..{first + count - 1} from step "
                f"{latest_step(dirs[0]):,}")
            config_k = replace_paths(config, {"train.seed": first, "train.num_seeds": count,
                                              "train.ckpt_dir": str(run_root), "train.resume": str(run_root),
                                              **seed_layout(config, count, devices)})
        _record_revision(run_root, "resume")
        trainer.run(config_k)
    missing = [s for s in exp.seeds if s not in stored.seed_dirs]
    # only seeds laid on the mesh are cut to multiples of the devices; an arm's own layout takes them all
    for first, count in _blocks(missing, devices if config.train.parallel in SEED_EXACT_LAYOUTS else 1):
        layout = seed_layout(config, count, devices)
        on = f", {count // layout['train.devices']} per device" if layout.get("train.devices", 1) > 1 else ""
        say(f"[{exp.name}] arm {arm.name}: training seeds {first}..{first + count - 1} "
            f"({count} in one program{on}, {total:,} agent steps each) into {stored.run_root(first, count)}")
        _record_revision(stored.run_root(first, count), "start")
        trainer.run(replace_paths(config, {"train.seed": first, "train.num_seeds": count,
                                           "train.ckpt_dir": str(stored.run_root(first, count)), **layout}))
    return stored


REVISIONS = "revisions.jsonl"
"""In each stored run's root: one line per start or resume of its training, with the code's git
revision (results.json's `git` is the revision that collected the results)."""


def _record_revision(run_root: Path, what: str) -> None:
    run_root.mkdir(parents=True, exist_ok=True)
    with open(run_root / REVISIONS, "a") as f:
        f.write(json.dumps({"event": what, "time": time.strftime("%Y-%m-%d %H:%M:%S"), **git_revision()}) + "\n")


def training_revisions(run_dir: Path) -> List[Dict[str, Any]]:
    """The starts and resumes of the run holding `run_dir` (a seed's directory), oldest first.
    A run of one seed has no seed directories: its seed's directory is the run's root."""
    run_dir = Path(run_dir)
    path = next((d / REVISIONS for d in (run_dir, run_dir.parent) if (d / REVISIONS).is_file()), None)
    if path is None:
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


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
        # reports from before the fall causes were recorded have none (None, not zeros)
        **{f"{cause}_fall_share": (report["fall_causes"][cause] / episodes if "fall_causes" in report else None)
           for cause in ("pitch", "yaw")},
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
            # checkpoint: its commit stamp tells (a report from before the stamps matches on the step)
            if report["checkpoint_step"] != steps[which] or report.get("checkpoint_commit_ns", stamps[which]) != stamps[which]:
                report = None
        if report is None:
            options = EvalOptions(step=which, episodes=protocol.episodes, backend=backend, seed=protocol.seed,
                                  overrides=tested_on + (perturbation.overrides if perturbation else ()),
                                  figures=False,
                                  video=False)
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
              "critic_loss": _finite_or_none(r.get("losses/critic")) if r.get("losses/critic") is not None else None,
              "q": _finite_or_none(r.get("q/mean")) if r.get("q/mean") is not None else None,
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
def git_revision() -> Dict[str, Any]:
    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, timeout=30).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    return {"commit": git("rev-parse", "HEAD"), "dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}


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


def check_spec(exp: Experiment, folder: Path) -> Dict[str, Any]:
    """The spec (with every arm's resolved config) written to, or checked against, spec.json.
    Written in full; compared as `_spec_config` has the configs."""
    configs = {arm.name: arm_config(exp, arm) for arm in exp.arms}
    spec = {"experiment": spec_dict(exp),
            "configs": {name: comparable(to_dict(config)) for name, config in configs.items()}}
    path = folder / "spec.json"
    if path.is_file():
        saved = json.loads(path.read_text())
        compared = {**spec, "configs": {name: _spec_config(config) for name, config in configs.items()}}
        try:  # a config saved before a field existed reads as that field's legacy value
            saved["configs"] = {name: _spec_config(from_dict(c)) for name, c in saved.get("configs", {}).items()}
        except (ConfigError, TypeError):
            pass  # unreadable as a config: it differs
        try:  # and a spec saved before a protocol field existed, as that field's default
            saved["experiment"] = spec_dict(experiment_from_dict(saved["experiment"]))
        except (ExperimentError, KeyError, TypeError):
            pass
        if json_safe(saved) != json_safe(compared):
            what = "the experiment" if saved.get("experiment") != spec_dict(exp) else "an arm's resolved config (the defaults changed)"
            raise ExperimentError(f"experiment {exp.name}: {what} differs from the one in {path}; "
                                  "pass another --root or remove that folder to start over")
    else:
        folder.mkdir(parents=True, exist_ok=True)
        write_json(path, spec)
    return spec


def run(exp: Experiment, root: Path, say: Callable[[str], None] = print, train: bool = True,
        devices: int = 1, paper: Optional[Dict[str, Dict[str, float]]] = None) -> Dict[str, Any]:
    """Train, evaluate and collect an experiment; returns (and writes) results.json's content.
    `train=False` collects what is trained already and fails on a missing arm. `devices`: each
    run's seeds laid over that many devices where they divide (`seed_layout`; this process must
    have them: experiment.py --devices). `paper`: the paper's value of a metric for an arm
    ({arm: {metric key: value}}), kept in results.json for the report to set beside ours."""
    exp.validate()
    root = Path(root)
    folder = root / exp.name
    check_spec(exp, folder)
    started = time.time()
    store = root / "store"
    arms = {}
    for arm in exp.arms:
        stored = train_arm(exp, arm, store, say, devices) if train else StoredArm(store / arm_key(arm_config(exp, arm)),
                                                                           arm_config(exp, arm))
        missing = [s for s in exp.seeds if s not in stored.seed_dirs]
        if missing:
            raise ExperimentError(f"experiment {exp.name}, arm {arm.name}: seeds {missing} are not trained")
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
                          **curves(run_dir),
                          **evaluate_seed(stored, seed, exp.protocol, programs, say)})
        results_arms[arm.name] = {"description": arm.description, "preset": arm.preset, "overrides": arm.overrides,
                                  "store": str(stored.root), "config": to_dict(stored.config), "seeds": seeds}
    results = {
        "experiment": spec_dict(exp), "arms": results_arms, "git": git_revision(), "machine": machine(),
        "command": " ".join(sys.argv), "collected": time.strftime("%Y-%m-%d %H:%M:%S"),
        "collect_seconds": time.time() - started, "paper": dict(paper or {}),
    }
    write_json(folder / "results.json", results)
    return results
