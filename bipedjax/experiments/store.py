"""The store of trained arms: `<root>/store/<key>/`, one folder per arm, where `key` hashes the
arm's whole config (`arm_key`), so an arm that two experiments share (the default is the
control arm of several) is trained once, and an experiment asking for fewer seeds of a stored
arm takes the ones it has.

A stored arm holds its config (config.json, with its format version), its train.py run
directories (`s<first>-<count>/seed_<i>`, a `--num-seeds count` run from seed `first`, each with
the revisions that started and resumed it, `revisions.jsonl`) and the evaluations of their
checkpoints (`evals/`). `train_arm` trains the seeds an experiment asks for and resumes an
unfinished run from its latest checkpoints (they hold the replay buffer: the resumed run is the
run that was killed). A store written by another config format is refused in one line
(`check_format`).
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Sequence, Tuple

from bipedjax.config import Config
from bipedjax.config.io import FORMAT, older_format_message, replace_path, replace_paths, to_dict
from bipedjax.config.run import RUN_ONLY_FIELDS
from bipedjax.evaluation.report import json_safe
from bipedjax.experiments.spec import Arm, Experiment, ExperimentError, arm_config
from bipedjax.runs.checkpoint import latest_step, run_dirs

REPO = Path(__file__).resolve().parents[2]

PER_SEED_LAYOUTS = ("auto", "seeds")
"""train.parallel values under which every seed computes its one-device program (seeds on the mesh:
each device the seed vmap of its share): the runner lays an arm's seeds over its devices itself,
and the layout is no part of the arm. Data-parallel and pipelined arms compute other runs."""


def key_data(config: Config) -> Dict[str, Any]:
    """What an arm's store key hashes: its whole config but `RUN_ONLY_FIELDS` (the layout stays where
    it changes what a seed computes)."""
    data = json_safe(to_dict(config))
    keep_layout = config.train.parallel not in PER_SEED_LAYOUTS
    for name in RUN_ONLY_FIELDS:
        if not (keep_layout and name in ("devices", "parallel")):
            data["train"].pop(name)
    return data


def arm_key(config: Config) -> str:
    """The store key of an arm: 12 hex digits of the SHA-1 of `key_data`."""
    return hashlib.sha1(json.dumps(key_data(config), sort_keys=True).encode()).hexdigest()[:12]


def check_format(store: Path) -> None:
    """Refuse a store holding arms of another config format (ExperimentError, one line)."""
    old = [d.name for d in sorted(store.glob("*")) if (d / "config.json").is_file()
           and json.loads((d / "config.json").read_text()).get("format", 1) != FORMAT]
    if old:
        raise ExperimentError(older_format_message(f"the experiment store {store} ({len(old)} arms, e.g. {old[0]})"))


def seed_layout(config: Config, count: int, devices: int) -> Dict[str, Any]:
    """The layout overrides of a run of `count` seeds when the runner has `devices` devices:
    the seeds on the mesh when they fill the devices evenly, else one device; an arm that sets
    its own layout (data-parallel, pipeline) keeps it."""
    if config.train.parallel not in PER_SEED_LAYOUTS:
        return {}
    if devices > 1 and count % devices == 0:
        return {"train.devices": devices, "train.parallel": "seeds"}
    return {"train.devices": 1, "train.parallel": "auto"}


@dataclass
class StoredArm:
    """One arm in the store: its directory and its runs by seed."""

    root: Path
    config: Config

    @classmethod
    def of(cls, store: Path, config: Config) -> "StoredArm":
        return cls(Path(store) / arm_key(config), config)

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


def blocks(seeds: Sequence[int], devices: int = 1) -> List[Tuple[int, int]]:
    """Consecutive runs (first, count) covering sorted `seeds`; with several devices a run of
    consecutive seeds is cut into one of a multiple of the devices (laid on the mesh) and the
    rest (on one device)."""
    found: List[Tuple[int, int]] = []
    for s in sorted(seeds):
        if found and found[-1][0] + found[-1][1] == s:
            found[-1] = (found[-1][0], found[-1][1] + 1)
        else:
            found.append((s, 1))
    if devices <= 1:
        return found
    cut = []
    for first, count in found:
        even = count - count % devices
        cut += [b for b in ((first, even), (first + even, count - even)) if b[1] > 0]
    return cut


def train_arm(exp: Experiment, arm: Arm, store: Path, say: Callable[[str], None], devices: int = 1) -> StoredArm:
    """Train (or resume) the arm's seeds in the store, each run's seeds laid over `devices`
    devices where they divide (`seed_layout`); returns the stored arm."""
    from bipedjax.training import trainer  # jax's compile only when something trains

    config = arm_config(exp, arm)
    stored = StoredArm.of(store, config)
    # with the replay buffer in every checkpoint, a killed run resumes as the run it was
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
        run = {"train.seed": first, "train.num_seeds": count, "train.ckpt_dir": str(run_root),
               **seed_layout(config, count, devices)}
        if latest_step(dirs[0]) is None:  # killed before its first checkpoint: start it again
            say(f"[{exp.name}] arm {arm.name}: seeds {first}..{first + count - 1} restart (no checkpoint yet)")
        else:
            say(f"[{exp.name}] arm {arm.name}: resuming seeds {first}..{first + count - 1} from step "
                f"{latest_step(dirs[0]):,}")
            run["train.resume"] = str(run_root)
        record_revision(run_root, "resume")
        trainer.run(replace_paths(config, run))
    missing = [s for s in exp.seeds if s not in stored.seed_dirs]
    # only seeds laid on the mesh are cut to multiples of the devices; an arm's own layout takes them all
    for first, count in blocks(missing, devices if config.train.parallel in PER_SEED_LAYOUTS else 1):
        layout = seed_layout(config, count, devices)
        on = f", {count // layout['train.devices']} per device" if layout.get("train.devices", 1) > 1 else ""
        say(f"[{exp.name}] arm {arm.name}: training seeds {first}..{first + count - 1} "
            f"({count} in one program{on}, {total:,} agent steps each) into {stored.run_root(first, count)}")
        record_revision(stored.run_root(first, count), "start")
        trainer.run(replace_paths(config, {"train.seed": first, "train.num_seeds": count,
                                           "train.ckpt_dir": str(stored.run_root(first, count)), **layout}))
    return stored


REVISIONS = "revisions.jsonl"
"""In each stored run's root: one line per start or resume of its training, with the code's git
revision (results.json's `git` is the revision that collected the results)."""


def git_revision() -> Dict[str, Any]:
    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, timeout=30).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    return {"commit": git("rev-parse", "HEAD"), "dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}


def record_revision(run_root: Path, what: str) -> None:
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
