"""An experiment's spec: arms x seeds, a budget and an evaluation protocol, as frozen dataclasses
and as the JSON of `experiment.py --spec`.

An `Arm` names a preset (`bipedjax.config.presets`: default, paper, or a frozen past default)
and overrides ({dotted path: value}, a path may end in a table's key: "reward.scales.yaw_sq",
"randomize.stds.mass"); its config is that preset, the overrides, the experiment's train
overrides and its budget (`arm_config`). A result is reproduced by its commit and the full config
stored with it (results.json); a spec is run on the code it is read by.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Tuple

from bipedjax.config import Config, ConfigError
from bipedjax.config.io import from_dict, replace_paths, to_dict
from bipedjax.config.presets import preset
from bipedjax.evaluation.gait import GaitConfig
from bipedjax.evaluation.report import EvalError, apply_overrides, json_safe


class ExperimentError(Exception):
    """A problem with an experiment, reported in one line."""


@dataclass(frozen=True)
class Arm:
    """One arm: a preset and config overrides ({dotted path: value}) on it."""

    name: str
    overrides: Dict[str, Any] = field(default_factory=dict)
    preset: str = "default"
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
    every arm under the default's parameter noise, so an arm trained without noise is not tested
    on the nominal robot). By default each arm is tested on its own training noise."""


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


def arm_config(exp: Experiment, arm: Arm) -> Config:
    """The arm's config: its preset, its overrides, the experiment's train overrides and budget;
    seed, seed count and run directory are set per run."""
    try:
        config = replace_paths(preset(arm.preset), arm.overrides)
        config = replace_paths(config, {f"train.{k}": v for k, v in exp.train.items()})
        config = replace_paths(config, {"train.total_steps": exp.total_steps, "train.progress": False})
        if config.train.eval_interval <= 0:
            raise ConfigError("train.eval_interval must be > 0 in an experiment (its best checkpoint is evaluated)")
        return _typed(config).validate()
    except ConfigError as err:
        raise ExperimentError(f"experiment {exp.name}, arm {arm.name}: {err}") from None


def _typed(config: Config) -> Config:
    """The config with JSON's lists as tuples and its integer floats as floats, as a saved config
    reads: an arm written either way is one config (and one store key)."""
    return from_dict(json_safe(to_dict(config)))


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
            arms=tuple(Arm(a["name"], dict(a.get("overrides", {})), a.get("preset") or "default",
                           a.get("description", "")) for a in data["arms"]),
            seeds=tuple(int(s) for s in data["seeds"]), total_steps=int(data["total_steps"]),
            protocol=Protocol(**protocol), pairs=tuple(tuple(p) for p in data.get("pairs", ())),
            train=dict(data.get("train", {})))
    except (KeyError, TypeError, ValueError) as err:
        raise ExperimentError(f"bad experiment spec: {type(err).__name__}: {err}") from None
