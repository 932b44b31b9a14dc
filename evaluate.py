"""Evaluate a trained biped policy: rollouts, the paper's statistics and gait classes, torques,
plots and a video.

    python evaluate.py ckpt/                      # the best checkpoint (else the latest), 20 episodes on MJX
    python evaluate.py ckpt/ --step latest        # the last checkpoint instead of the best
    python evaluate.py ckpt/ --step 1024000 --episodes 50 --param-noise off
    python evaluate.py ckpt/ --backend mujoco     # the same policy in MuJoCo's C engine
    python evaluate.py ckpt/ --override randomize.friction_std=0.3 --override env.episode_seconds=10
    python evaluate.py ckpt/ --override physics.friction=0.5   # half the friction: unseen conditions

It loads the checkpoint and the run's config (`bipedjax.load_policy`), runs deterministic
episodes of the full length Tf (`bipedjax.rollout`: batched on MJX, or one by one in the
Gymnasium C-engine env `bipedjax.gym`), and writes into `--out` (default `<ckpt>/eval/`) what
`bipedjax.analysis` (statistics, torques), `bipedjax.gait` (gait classes), `bipedjax.plots` and
`bipedjax.video` make of them:

  report.json                  every number below (schema: `build_report`)
  fig05_training_reward.png    training episode reward and average reward (from metrics.jsonl)
  fig06_reward_q0.png          training episode reward vs the critic's Q0
  fig07_joint_torques.png      joint torques of the right and left leg, one episode
  fig08_torque_energy.png      torque energy and mechanical work per leg over time
  fig09_translations.png       torso X / Y / Z over time (the paper's Figs. 9 and 12)
  fig13_orientation.png        torso roll / pitch / yaw over time
  gait_contacts.png            foot contact timeline (gait diagram)
  eval_curve.png               time to walk: the in-training evaluations against wall-clock time
                               (runs trained with --eval-interval)
  fig11_reward_by_gait.png     evaluation episode rewards by gait class (res1..res4)
  rollout.mp4                  the plotted episode rendered offscreen (skip with --no-video)

The per-episode figures and the video show the episode with the highest reward unless
`--plot-episode` picks one. Episode i of an evaluation uses the i-th of `--episodes` keys split
from `--seed`, on both backends, so it meets the same physics parameters and initial pose.

report.json (units: m, s, rad, N m, J; non-finite numbers are written as null):
  checkpoint, checkpoint_step, checkpoint_which ("best" | "latest" | "step"),
  backend ("mjx" | "mujoco"), episodes, seed, param_noise,
  overrides {key: value}, reward_name, control_dt, episode_seconds,
  episode_reward {mean, median, std, min, max}    sums of the per-step reward, as the paper's
  episode_length {mean, min, max (steps), mean_seconds, full (steps of Tf)}
  falls, fall_rate                                  terminations before Tf (falls, strays, tips,
                                                    blow-ups); nonfinite_episodes: the blow-ups
  forward_distance_mean, forward_distance_std, forward_speed_mean (distance / duration),
  lateral_drift_mean (|y_end - y_start|), lateral_deviation_max_mean (max |y - y_start|),
  abs_roll_mean, abs_pitch_mean, abs_yaw_mean, torso_height_mean
  gait_counts {res1, res2, res3, res4, other}, gait_per_episode [class, ...], gait_classes
  (descriptions), gait_thresholds (bipedjax.config.GaitConfig; the rule: bipedjax.gait)
  torque {joints {right_ankle ...: {rms, peak}}, legs {right, left: {rms, peak, torque_energy,
          torque_energy_per_second, mechanical_work, mechanical_power_mean}}, cost_of_transport
          (null when no episode moved forward 5 cm), units, definitions}
  per_episode [{episode, class, reason, reward, length, seconds, fell, forward_distance,
                forward_speed, lateral_drift, params (physics factors), features (gait rule)}]
  plot_episode, figures, figures_skipped, video, video_note, rollout_seconds, wall_seconds,
  config (the evaluated Config)

A run trained with --num-seeds K > 1 has one run directory per seed (`ckpt/seed_<k>/`);
`evaluate.py ckpt/` then evaluates each seed into `<out>/seed_<k>/` and writes a summary
report.json. Errors (a missing directory, no checkpoint, a corrupt checkpoint, a model the
policy does not fit, a bad option) print one line and exit with status 1.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

# Headless default: MuJoCo's offscreen rendering through EGL unless the user chose a backend.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"


def _import_mujoco() -> Optional[str]:
    """Import mujoco; if its GL backend cannot load, import it with rendering disabled.

    Returns why rendering is unavailable, or None. (mujoco picks its GL backend from MUJOCO_GL
    at import time, and an unusable one makes the import itself fail: so this runs here, before
    bipedjax, which imports mujoco, is imported; the video is then skipped with the reason.)
    """
    try:
        import mujoco  # noqa: F401

        return None
    except Exception as err:  # noqa: BLE001 - any failure of the GL backend's import
        chosen = os.environ.get("MUJOCO_GL", "")
        for name in list(sys.modules):
            if name.split(".")[0] in ("mujoco", "OpenGL"):
                del sys.modules[name]
        os.environ["MUJOCO_GL"] = "disable"
        import mujoco  # noqa: F401

        return f"MUJOCO_GL={chosen!r} could not be loaded ({type(err).__name__}: {str(err)[:120]})"


GL_IMPORT_ERROR = _import_mujoco()

import jax  # noqa: E402
import numpy as np  # noqa: E402

from bipedjax import analysis, gait, plots  # noqa: E402
from bipedjax.checkpoint import CheckpointError, load_policy  # noqa: E402
from bipedjax.config import (DEFAULT_MODEL_PATH, Config, ConfigError, GaitConfig, get_path, parse_like,  # noqa: E402
                             replace_path, to_dict)
from bipedjax.env import BipedEnv  # noqa: E402
from bipedjax.randomize import SCALABLE_KINDS  # noqa: E402
from bipedjax.rollout import Rollout, rollout_mjx, rollout_mujoco  # noqa: E402
from bipedjax.runlog import read_records, read_training_log  # noqa: E402
from bipedjax.video import render_episode  # noqa: E402


class EvalError(Exception):
    """A problem to report in one line (no traceback)."""


# ----------------------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------------------
def parse_args(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="evaluate.py",
        description="Evaluate a bipedjax checkpoint: episode statistics, gait classes (res1..res4), "
                    "torque analysis, the paper's figures and a video.")
    p.add_argument("ckpt", type=Path, help="run directory written by train.py (e.g. ckpt/)")
    p.add_argument("--step", default=None, metavar="best|latest|N",
                   help="checkpoint to load: best (the run's best in-training evaluation, <ckpt>/best/), "
                        "latest, or a step number (default: best when the run has one, else latest)")
    p.add_argument("--episodes", type=int, default=20, help="number of evaluation episodes (default: 20)")
    p.add_argument("--param-noise", choices=("on", "off"), default=None,
                   help="parameter-space noise on the physics: on (the run's noise kinds and scales), "
                        "off (the nominal robot); default: as in training")
    p.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                   help="change a config field for the evaluation (randomize.friction_std=0.3, "
                        "env.episode_seconds=10), a gait threshold (gait.max_froude=0.2), or scale the "
                        "physics: physics.friction=0.5 multiplies every episode's friction by 0.5 (kinds: "
                        f"{', '.join(SCALABLE_KINDS)}); repeatable")
    p.add_argument("--backend", choices=("mjx", "mujoco"), default="mjx",
                   help="mjx: batched on MJX (default); mujoco: MuJoCo's C engine via the Gymnasium env")
    p.add_argument("--out", type=Path, default=None, help="output directory (default: <ckpt>/eval/)")
    p.add_argument("--no-video", action="store_true", help="skip the MP4")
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


def parse_override(item: str) -> Tuple[str, str]:
    key, sep, value = item.partition("=")
    if not sep or not key.strip():
        raise EvalError(f"--override {item!r}: expected KEY=VALUE, e.g. randomize.friction_std=0.3")
    return key.strip(), value.strip()


def _override(target, path: str, key: str, text: str):
    """(target with the field at `path` set from `text`, the value), typed as the field it
    replaces (`config.parse_like`); errors name the option's `key`."""
    try:
        current = get_path(target, path)
    except ConfigError as err:
        raise EvalError(f"--override {key}: {err}") from None
    try:
        value = parse_like(current, text, key)
    except ConfigError as err:
        raise EvalError(f"--override {err}") from None
    return replace_path(target, path, value), value


def apply_overrides(config: Config, gait_cfg: GaitConfig, items: Sequence[str]):
    """(config, gait config, physics scales, {key: value}) with the --override items applied.

    KEY is a config field (env.*, reward.*, randomize.*, ...), a gait threshold (gait.*), or
    physics.<kind> for a factor on every episode's drawn physics parameter of that kind (kinds:
    bipedjax.randomize.SCALABLE_KINDS; physics.friction=0.5 halves the friction).
    """
    applied, scale = {}, {}
    for item in items:
        key, text = parse_override(item)
        if key.startswith("physics."):
            kind = key[len("physics."):]
            if kind not in SCALABLE_KINDS:
                raise EvalError(f"--override {key}: unknown physics parameter; choose physics.<kind> with kind in "
                                + ", ".join(SCALABLE_KINDS))
            try:
                value = parse_like(1.0, text, key)
            except ConfigError as err:
                raise EvalError(f"--override {err}") from None
            if not (math.isfinite(value) and value > 0):
                raise EvalError(f"--override {key}={text}: the factor must be a number > 0")
            scale[kind] = value
        elif key.startswith("gait."):
            gait_cfg, value = _override(gait_cfg, key[len("gait."):], key, text)
        else:
            config, value = _override(config, key, key, text)
        applied[key] = value
    return config, gait_cfg, scale, applied


# ----------------------------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------------------------
def load(ckpt: Path, step: Optional[str]):
    """(policy, config) or an EvalError naming the directory and the problem."""
    try:
        return load_policy(ckpt, step)
    except (CheckpointError, ConfigError) as err:
        raise EvalError(str(err)) from None
    except Exception as err:  # noqa: BLE001 - anything else from a broken checkpoint, in one line
        raise EvalError(f"checkpoint {ckpt} could not be loaded: {type(err).__name__}: {_first_line(err)}") from None


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0][:300] if text else type(err).__name__


def resolve_model_path(config: Config, where: Path) -> Config:
    """The run's model file; a run copied from elsewhere falls back to this checkout's model."""
    path = Path(config.env.model_path)
    if path.is_file():
        return config
    if path.name == Path(DEFAULT_MODEL_PATH).name and Path(DEFAULT_MODEL_PATH).is_file():
        print(f"note: the run's model {path} does not exist here; using {DEFAULT_MODEL_PATH}")
        return replace_path(config, "env.model_path", DEFAULT_MODEL_PATH)
    raise EvalError(f"checkpoint {where}: its model file {path} does not exist "
                    "(pass --override env.model_path=PATH)")


def check_compatible(policy, config: Config, where: Path) -> BipedEnv:
    """The evaluation env, after checking that the policy fits its observations and actions."""
    try:
        env = BipedEnv(config, auto_reset=False)
    except ConfigError as err:
        raise EvalError(f"bad evaluation config: {err}") from None
    except ValueError as err:
        raise EvalError(f"checkpoint {where} is from an incompatible model: {_first_line(err)}") from None
    try:
        action = np.asarray(policy(np.zeros((2, env.observation_size), np.float32)))
    except Exception as err:  # noqa: BLE001 - flax shape errors and the like
        raise EvalError(f"checkpoint {where} is from an incompatible model: its actor cannot act on the env's "
                        f"{env.observation_size} observations with the saved network "
                        f"({type(err).__name__}: {_first_line(err)[:200]})") from None
    if action.shape != (2, env.action_size):
        raise EvalError(f"checkpoint {where} is from an incompatible model: its actor gives actions of shape "
                        f"{action.shape[1:]}, the env takes ({env.action_size},)")
    return env


def _which(policy) -> str:
    return {"best": "the best in-training evaluation's checkpoint", "latest": "the latest checkpoint",
            "step": "the checkpoint asked for"}[policy.which]


# ----------------------------------------------------------------------------------------------
# Report
# ----------------------------------------------------------------------------------------------
def build_report(r: Rollout, gaits: List[Dict[str, Any]], torque: Dict[str, Any], *, backend: str,
                 step: int, which: str, ckpt: Path, overrides: Dict[str, Any], config: Config, gait_cfg: GaitConfig,
                 param_noise: bool, seed: int, plot_episode: int) -> Dict[str, Any]:
    """report.json: every number of the evaluation (units: m, s, rad, N m, J)."""
    s = analysis.episode_stats(r)
    labels = [g["class"] for g in gaits]
    per_episode = []
    for e in range(r.num_episodes):
        per_episode.append({
            "episode": e, "class": labels[e], "reason": gaits[e]["reason"], "reward": s["reward"][e],
            "length": int(s["length"][e]), "seconds": s["seconds"][e], "fell": bool(s["fell"][e]),
            "forward_distance": s["forward_distance"][e], "forward_speed": s["forward_speed"][e],
            "lateral_drift": s["lateral_drift"][e], "params": r.params[e], "features": gaits[e]["features"]})
    return {
        "checkpoint": str(ckpt),
        "checkpoint_step": int(step),
        "checkpoint_which": which,
        "backend": backend,
        "episodes": r.num_episodes,
        "seed": seed,
        "param_noise": param_noise,
        "overrides": overrides,
        "reward_name": config.reward.name,
        "control_dt": r.dt,
        "episode_seconds": config.env.episode_seconds,
        "episode_reward": analysis.summary(s["reward"]),
        "episode_length": {"mean": float(s["length"].mean()), "min": int(s["length"].min()),
                           "max": int(s["length"].max()), "mean_seconds": float(s["seconds"].mean()),
                           "full": r.episode_steps},
        "falls": int(s["fell"].sum()),
        "fall_rate": float(s["fell"].mean()),
        "nonfinite_episodes": int(s["nonfinite"].sum()),
        "forward_distance_mean": float(s["forward_distance"].mean()),
        "forward_distance_std": float(s["forward_distance"].std()),
        "forward_speed_mean": float(s["forward_speed"].mean()),
        "lateral_drift_mean": float(s["lateral_drift"].mean()),
        "lateral_deviation_max_mean": float(s["lateral_deviation_max"].mean()),
        "abs_roll_mean": float(s["abs_roll_mean"].mean()),
        "abs_pitch_mean": float(s["abs_pitch_mean"].mean()),
        "abs_yaw_mean": float(s["abs_yaw_mean"].mean()),
        "torso_height_mean": float(s["height_mean"].mean()),
        "gait_counts": gait.gait_counts(labels),
        "gait_per_episode": labels,
        "gait_classes": gait.GAIT_DESCRIPTIONS,
        "gait_thresholds": dataclasses.asdict(gait_cfg),
        "torque": torque,
        "per_episode": per_episode,
        "plot_episode": plot_episode,
        "units": {"distance": "m", "speed": "m/s", "angles": "rad", "time": "s", "torque": "N m"},
        "config": to_dict(config),
    }


def _clean(x):
    """JSON-safe: numpy to Python, non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    return x


def print_table(rep: Dict[str, Any]) -> None:
    """The report's main numbers, one line each."""
    er, legs, cot = rep["episode_reward"], rep["torque"]["legs"], rep["torque"]["cost_of_transport"]

    def per_leg(field, unit):
        return f"right {legs['right'][field]:.3f}, left {legs['left'][field]:.3f} {unit}"

    rows = [
        ("checkpoint", f"{rep['checkpoint']} (step {rep['checkpoint_step']})"),
        ("backend / episodes", f"{rep['backend']} / {rep['episodes']} x {rep['episode_seconds']:g} s, "
                               f"param noise {'on' if rep['param_noise'] else 'off'}"),
        ("episode reward", f"mean {er['mean']:.2f}  median {er['median']:.2f}  std {er['std']:.2f}  "
                           f"min {er['min']:.2f}  max {er['max']:.2f}"),
        ("episode length", f"mean {rep['episode_length']['mean_seconds']:.2f} s, "
                           f"falls {rep['falls']} of {rep['episodes']}"),
        ("forward", f"distance {rep['forward_distance_mean']:.3f} m, speed {rep['forward_speed_mean']:.3f} m/s"),
        ("lateral drift", f"{rep['lateral_drift_mean']:.3f} m "
                          f"(max deviation {rep['lateral_deviation_max_mean']:.3f} m)"),
        ("mean |roll| |pitch| |yaw|",
         f"{rep['abs_roll_mean']:.3f} {rep['abs_pitch_mean']:.3f} {rep['abs_yaw_mean']:.3f} rad"),
        ("gait classes", "  ".join(f"{k} {v}" for k, v in rep["gait_counts"].items())),
        ("torque RMS", per_leg("rms", "N m")),
        ("torque peak", per_leg("peak", "N m")),
        ("int tau^2 dt per episode", per_leg("torque_energy", "N^2 m^2 s")),
        ("work int |tau w| dt", per_leg("mechanical_work", "J per episode")),
        ("cost of transport", "n/a (no episode moved forward)" if cot is None else f"{cot:.2f}"),
    ]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")


# ----------------------------------------------------------------------------------------------
# Figures and video
# ----------------------------------------------------------------------------------------------
def make_figures(r: Rollout, gaits, rewards, run_dir: Path, out: Path, e: int, gait_cfg: GaitConfig):
    """The PNGs; returns (written paths, {figure: why skipped})."""
    written, skipped = [], {}
    log_path = Path(run_dir) / "metrics.jsonl"
    log = read_training_log(log_path) if log_path.is_file() else None
    if log is None or log["episode"].size == 0:
        why = f"no training episodes in {log_path}" if log is not None else f"no training log at {log_path}"
        skipped["fig05_training_reward.png"] = skipped["fig06_reward_q0.png"] = why
    else:
        written.append(plots.plot_training_reward(log, out / "fig05_training_reward.png"))
        written.append(plots.plot_reward_vs_q0(log, out / "fig06_reward_q0.png"))
    evals = read_records(log_path, "eval") if log_path.is_file() else []
    if evals:
        written.append(plots.plot_eval_curve(evals, out / "eval_curve.png"))
    else:
        skipped["eval_curve.png"] = f"no in-training evaluations in {log_path} (train with --eval-interval)"
    note = f" ({gaits[e]['class']}, reward {rewards[e]:.2f})"
    written.append(plots.plot_joint_torques(r, e, out / "fig07_joint_torques.png", note))
    written.append(plots.plot_torque_energy(r, e, out / "fig08_torque_energy.png", note))
    written.append(plots.plot_translations(r, e, out / "fig09_translations.png", note))
    written.append(plots.plot_orientation(r, e, out / "fig13_orientation.png", note))
    written.append(plots.plot_contact_timeline(r, e, gait_cfg, out / "gait_contacts.png", note))
    labels = [g["class"] for g in gaits]
    written.append(plots.plot_reward_by_gait(rewards, labels, out / "fig11_reward_by_gait.png"))
    return written, skipped


def make_video(env: BipedEnv, r: Rollout, e: int, path: Path, seconds: float,
               fps: int) -> Tuple[Optional[Path], Optional[str]]:
    """The MP4 of episode e (`bipedjax.video`), or (None, why) without an OpenGL backend."""
    if GL_IMPORT_ERROR:
        return None, f"no OpenGL backend for offscreen rendering: {GL_IMPORT_ERROR}"
    return render_episode(env.task, r, e, path, seconds, fps)


# ----------------------------------------------------------------------------------------------
# Main
# ----------------------------------------------------------------------------------------------
def evaluate_run(args: argparse.Namespace, run_dir: Path, out: Path) -> Dict[str, Any]:
    """Evaluate one run directory into `out`; returns the report."""
    started = time.time()
    policy, config = load(run_dir, args.step)
    step = int(policy.step)
    gait_cfg = GaitConfig()
    try:
        if args.param_noise is not None:
            config = replace_path(config, "randomize.enabled", args.param_noise == "on")
        config, gait_cfg, param_scale, overrides = apply_overrides(config, gait_cfg, args.override)
        config = resolve_model_path(config, run_dir).validate()
        gait_cfg = gait_cfg.validate()
    except ConfigError as err:
        raise EvalError(f"bad evaluation config: {err}") from None
    env = check_compatible(policy, config, run_dir)
    param_noise = bool(config.randomize.enabled)

    print(f"evaluating {run_dir} step {step} ({_which(policy)}): {args.episodes} episodes of {config.env.episode_seconds:g} s "
          f"on {args.backend}, parameter noise {'on' if param_noise else 'off'}"
          + (f", overrides {overrides}" if overrides else ""))
    keys = jax.random.split(jax.random.PRNGKey(args.seed), args.episodes)
    t0 = time.time()
    if args.backend == "mjx":
        rollout = rollout_mjx(env, policy, keys, param_scale)
    else:
        rollout = rollout_mujoco(config, env, policy, keys, param_scale)
    rollout_seconds = time.time() - t0

    gaits = gait.classify_rollout(rollout, gait_cfg)
    torque = analysis.torque_report(rollout)
    rewards = analysis.episode_stats(rollout)["reward"]
    e = int(np.argmax(rewards)) if args.plot_episode is None else args.plot_episode
    if not 0 <= e < rollout.num_episodes:
        raise EvalError(f"--plot-episode {e} is out of range (0..{rollout.num_episodes - 1})")

    out.mkdir(parents=True, exist_ok=True)
    report = build_report(rollout, gaits, torque, backend=args.backend, step=step, which=policy.which, ckpt=run_dir,
                          overrides=overrides, config=config, gait_cfg=gait_cfg, param_noise=param_noise,
                          seed=args.seed, plot_episode=e)
    figures, skipped = make_figures(rollout, gaits, rewards, getattr(policy, "run_dir", run_dir), out, e, gait_cfg)
    video, video_note = None, "skipped (--no-video)"
    if not args.no_video:
        video, video_note = make_video(env, rollout, e, out / "rollout.mp4", args.video_seconds, args.video_fps)
        if video is None:
            print(f"video skipped: {video_note}; the evaluation goes on without it")
    report["figures"] = [p.name for p in figures]
    report["figures_skipped"] = skipped
    report["video"] = video.name if video else None
    report["video_note"] = video_note
    report["rollout_seconds"] = rollout_seconds
    report["wall_seconds"] = time.time() - started
    (out / "report.json").write_text(json.dumps(_clean(report), indent=2) + "\n")

    print_table(report)
    for name, why in skipped.items():
        print(f"  skipped {name}: {why}")
    print(f"wrote {out / 'report.json'}, {len(figures)} figures" + (f" and {video.name}" if video else "")
          + f" to {out}/")
    return report


SEED_SUMMARY = ("checkpoint_step", "checkpoint_which", "episode_reward", "falls", "forward_distance_mean",
                "forward_speed_mean", "lateral_drift_mean", "gait_counts")
"""The fields of each seed's report that the summary report.json of a per-seed run repeats."""


def seed_run_dirs(ckpt: Path) -> List[Path]:
    """The per-seed run directories of a --num-seeds K > 1 run (empty for a single run)."""
    if not ckpt.is_dir() or any(p.is_dir() and p.name.isdigit() for p in ckpt.iterdir()):
        return []
    return sorted((p for p in ckpt.glob("seed_*") if p.is_dir() and p.name[5:].isdigit()),
                  key=lambda p: int(p.name[5:]))


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = parse_args(argv)
    ckpt = args.ckpt
    out = args.out if args.out is not None else ckpt / "eval"
    try:
        if not ckpt.exists():
            raise EvalError(f"checkpoint directory {ckpt} does not exist")
        seeds = seed_run_dirs(ckpt)
        if not seeds:
            evaluate_run(args, ckpt, out)
            return 0
        summary = {}
        for d in seeds:
            rep = evaluate_run(args, d, out / d.name)
            summary[d.name] = {k: rep[k] for k in SEED_SUMMARY}
        summary_report = {"backend": args.backend, "episodes": args.episodes, "seeds": summary}
        (out / "report.json").write_text(json.dumps(_clean(summary_report), indent=2) + "\n")
        print(f"wrote the per-seed summary {out / 'report.json'}")
        return 0
    except EvalError as err:
        print(f"evaluate.py: error: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
