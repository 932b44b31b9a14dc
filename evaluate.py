"""Evaluate a trained biped policy: rollouts, the paper's statistics and gait classes, torques,
plots and a video.

    python evaluate.py ckpt/                      # the best checkpoint (else the latest), 20 episodes on MJX
    python evaluate.py ckpt/ --step latest        # the last checkpoint instead of the best
    python evaluate.py ckpt/ --step 1024000 --episodes 50 --param-noise off
    python evaluate.py ckpt/ --backend mujoco     # the same policy in MuJoCo's C engine
    python evaluate.py ckpt/ --override randomize.stds.friction=0.3 --override env.episode_seconds=10
    python evaluate.py ckpt/ --override physics.friction=0.5   # half the friction: unseen conditions

It writes into `--out` (default `<ckpt>/eval/`) report.json (its schema:
`bipedjax.evaluation.report`), the figures of `bipedjax.evaluation.plots.FIGURES` and rollout.mp4. A run trained with --num-seeds K > 1 has
one run directory per seed (`ckpt/seed_<k>/`): `evaluate.py ckpt/` then evaluates each seed into
`<out>/seed_<k>/` and writes a summary report.json. Errors (a missing directory, no checkpoint, a
corrupt checkpoint, a model the policy does not fit, a bad option) print one line and exit with
status 1. This file is the command line only; the evaluation is `bipedjax.evaluation.report`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional, Sequence

import bipedjax  # noqa: F401  (chooses mujoco's GL backend before anything imports mujoco)
from bipedjax.envs.randomize import SCALABLE_KINDS
from bipedjax.evaluation.plots import FIGURES
from bipedjax.evaluation.report import EvalError, EvalOptions, evaluate


def parse_args(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    figures = "\n".join(f"  {name:<27} {what}" for name, what in FIGURES.items())
    p = argparse.ArgumentParser(
        prog="evaluate.py", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Evaluate a bipedjax checkpoint: episode statistics, gait classes (res1..res4), "
                    "torque analysis, the paper's figures and a video.",
        epilog=f"figures written to --out:\n{figures}\n  {'rollout.mp4':<27} the plotted episode (skip with --no-video)")
    p.add_argument("ckpt", type=Path, help="run directory written by train.py (e.g. ckpt/)")
    p.add_argument("--step", default=None, metavar="best|latest|N",
                   help="checkpoint to load: best (the run's best in-training evaluation, <ckpt>/best/), "
                        "latest, or a step number (default: best when the run has one, else latest)")
    p.add_argument("--episodes", type=int, default=20, help="number of evaluation episodes (default: 20)")
    p.add_argument("--param-noise", choices=("on", "off"), default=None,
                   help="parameter-space noise on the physics: on (the run's noise stds; the paper's for a run "
                        "trained without any), off (the nominal robot); default: as in training")
    p.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                   help="change a config field for the evaluation (randomize.stds.friction=0.3, "
                        "env.episode_seconds=10), a gait threshold (gait.max_froude=0.2), or scale the "
                        "physics: physics.friction=0.5 multiplies every episode's friction by 0.5 (kinds: "
                        f"{', '.join(SCALABLE_KINDS)}); repeatable")
    p.add_argument("--backend", choices=("mjx", "mujoco"), default="mjx",
                   help="mjx: batched on MJX (default); mujoco: MuJoCo's C engine via the Gymnasium env")
    p.add_argument("--out", type=Path, default=None, help="output directory (default: <ckpt>/eval/)")
    p.add_argument("--no-video", action="store_true", help="skip the MP4")
    p.add_argument("--no-figures", action="store_true",
                   help="skip the figures (report.json alone, as the experiment runner writes it)")
    p.add_argument("--video-seconds", type=float, default=10.0, help="length of the video in seconds (default 10)")
    p.add_argument("--video-fps", type=int, default=20, help="video frame rate (default 20)")
    p.add_argument("--plot-episode", type=int, default=None,
                   help="episode shown in the per-episode figures and the video (default: the best)")
    p.add_argument("--seed", type=int, default=0, help="seed of the episodes' keys (default 0)")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.video_seconds <= 0 or args.video_fps < 1:
        p.error("--video-seconds must be > 0 and --video-fps >= 1")
    return args


def options_of(args: argparse.Namespace) -> EvalOptions:
    return EvalOptions(
        step=args.step, episodes=args.episodes,
        param_noise=None if args.param_noise is None else args.param_noise == "on",
        overrides=tuple(args.override), backend=args.backend, seed=args.seed, figures=not args.no_figures,
        video=not args.no_video, video_seconds=args.video_seconds, video_fps=args.video_fps,
        plot_episode=args.plot_episode)


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = parse_args(argv)
    try:
        evaluate(options_of(args), args.ckpt, args.out if args.out is not None else args.ckpt / "eval")
        return 0
    except EvalError as err:
        print(f"evaluate.py: error: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    code = main()
    from bipedjax.runs.checkpoint import exit_process  # imported by main already

    exit_process(code)
