"""Run an experiment over seeds and report it with confidence intervals.

    python experiment.py --list                        # the built-in experiments
    python experiment.py recipe                        # the default run over seeds 0-4
    python experiment.py c1-rewards --report-dir experiments/claims/c1-rewards
    python experiment.py --spec my_experiment.json     # an experiment of your own (JSON, see below)
    python experiment.py --spec experiments/levers/td3c51/spec.json   # a results folder's spec, again
    python experiment.py recipe --no-train             # report what is trained already
    python experiment.py recipe --devices 1            # every run on one device (default auto: one per core)

An experiment is arms (a preset and config overrides) x seeds, a budget and an evaluation
protocol (`bipedjax.experiments.spec`); the built-in ones are `bipedjax.experiments.builtin`. The
runner trains each arm's seeds in one compiled program, evaluates every seed's best and latest
checkpoint on MJX and in MuJoCo's C engine and under a perturbation set with evaluate.py's
machinery, and writes results.json (every seed's numbers and curves, the spec, the git revision,
the machine), report.md (mean, IQM and 95% stratified-bootstrap intervals over seeds, from
rliable; P(A > B) for the spec's pairs) and figures. Run again, the same command continues where
it stopped. Runs are stored by the hash of their whole config: an arm whose config changed (a new
default under it) is another arm, trained anew.

Files: the trained runs and their evaluations in `<root>/store/` (default root: runs/experiments,
ignored by git), the experiment's spec.json and results.json in `<root>/<name>/`, and report.md,
results.json and the figures also in --report-dir (default: `<root>/<name>/`; the committed ones
are under experiments/claims/<name>/ and experiments/levers/<name>/).

A spec file is the JSON of `bipedjax.experiments.spec.Experiment`: {"name", "description", "arms":
[{"name", "preset": "default", "overrides": {"reward.name": "r2", "reward.scales.yaw_sq": -1}}],
"seeds": [0, 1], "total_steps", "protocol": {"episodes", "seed", "checkpoints", "backends",
"perturbations": [{"name", "family", "size", "overrides": ["physics.friction=0.5"]}],
"overrides": ["randomize.stds.mass=0.1"]}, "pairs": [["a", "b"]], "train": {"eval_interval": ...}}.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import List, Optional

import bipedjax  # noqa: F401  (chooses mujoco's GL backend before anything imports mujoco)
from bipedjax.experiments import report as experiment_report
from bipedjax.experiments.builtin import EXPERIMENTS, PAPER_VALUES
from bipedjax.experiments.runner import run
from bipedjax.experiments.spec import ExperimentError, experiment_from_dict
from bipedjax.training import devices


def parse_args(argv: Optional[List[str]]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="experiment.py", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n", 1)[1])
    p.add_argument("name", nargs="?", help=f"a built-in experiment: {', '.join(EXPERIMENTS)}")
    p.add_argument("--spec", type=Path, help="a JSON experiment spec instead of a built-in one")
    p.add_argument("--root", type=Path, default=Path("runs/experiments"),
                   help="where trained runs, evaluations and results live (default runs/experiments)")
    p.add_argument("--report-dir", type=Path, default=None,
                   help="also write report.md, results.json and the figures here (default: <root>/<name>)")
    p.add_argument("--no-train", action="store_true", help="only evaluate and report what is trained already")
    p.add_argument("--list", action="store_true", help="list the built-in experiments and exit")
    # auto, as train.py's default: on a 2-core CPU, 4 seeds on 2 host devices train at about 2.5x
    # the agent steps/s of the one-device program; the layout is not in a store key
    p.add_argument("--devices", default="auto",
                   help="devices to lay each run's seeds over, N or auto (one per physical core on a CPU host: XLA "
                        "host devices; every GPU), where the seeds divide; default auto")
    args = p.parse_args(argv)
    if not args.list and (args.name is None) == (args.spec is None):
        p.error("give one built-in experiment name or --spec FILE (see --list)")
    if not (args.devices == "auto" or (args.devices.isdigit() and int(args.devices) >= 1)):
        p.error(f"--devices must be a positive integer or auto, got {args.devices!r}")
    return args


def main(argv: Optional[List[str]] = None) -> int:
    args = parse_args(argv)
    count = devices.host_device_count(args.devices if args.devices == "auto" else int(args.devices))
    if count > 1 and not devices.backend_started():  # before anything starts jax's backend
        devices.set_host_devices(count)
    if args.list:
        for name, exp in EXPERIMENTS.items():
            arms = ", ".join(a.name for a in exp.arms)
            print(f"{name:<12} {len(exp.arms)} arm(s) x {len(exp.seeds)} seeds, {exp.total_steps:,} steps: {arms}\n"
                  f"{'':<12} {exp.description}")
        return 0
    try:
        if args.spec is not None:
            try:
                data = json.loads(args.spec.read_text())
            except (OSError, json.JSONDecodeError) as err:
                raise ExperimentError(f"cannot read the spec {args.spec}: {err}") from None
            # a results folder's spec.json (the runner's record: the spec and its arms' configs) runs as its spec
            exp = experiment_from_dict(data.get("experiment", data) if isinstance(data, dict) else data)
        elif args.name in EXPERIMENTS:
            exp = EXPERIMENTS[args.name]
        else:
            raise ExperimentError(f"unknown experiment {args.name!r}; choose one of {', '.join(EXPERIMENTS)}")
        say = lambda msg: print(msg, flush=True)  # noqa: E731
        if count > 1:
            import jax

            count = min(count, jax.device_count())  # a GPU host: its GPUs
        results = run(exp, args.root, say, train=not args.no_train, devices=count,
                      paper=PAPER_VALUES.get(exp.name) if args.spec is None else None)
        folder = args.root / exp.name
        written = experiment_report.write(results, folder)
        if args.report_dir is not None and args.report_dir.resolve() != folder.resolve():
            args.report_dir.mkdir(parents=True, exist_ok=True)
            for path in [folder / "results.json", folder / "spec.json", *written]:
                shutil.copy2(path, args.report_dir / path.name)
            folder = args.report_dir
        print(f"wrote {folder / 'report.md'}, results.json and {len(written) - 1} figures to {folder}/")
        return 0
    except ExperimentError as err:
        print(f"experiment.py: error: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    code = main()
    from bipedjax.runs.checkpoint import exit_process  # imported by main already

    exit_process(code)
