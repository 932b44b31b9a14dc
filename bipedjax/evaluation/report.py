"""The evaluation report of a checkpoint: what `evaluate.py` runs and writes, as library code
(the experiment runner calls the same `evaluate_run`).

`evaluate_run(options, run_dir, out)` loads the checkpoint and the run's config
(`bipedjax.load_policy`), runs deterministic episodes of the full length Tf (`rollout`: batched
on MJX, or one by one in the Gymnasium C-engine env `bipedjax.envs.gym`), and writes into `out`
what `stats` (statistics, torques), `gait` (gait classes), `plots` (`plots.FIGURES`) and
`video` make of them: report.json, `summary`'s printed table and, unless switched off, the
figures and an MP4 of one rollout. Episode i of an evaluation uses the i-th of
`episodes` keys split from `seed`, on both backends, so it meets the same physics parameters and
initial pose. The per-episode figures and the video show the episode with the highest reward
unless `plot_episode` picks one.

report.json (units: m, s, rad, N m, J; non-finite numbers are written as null):
  checkpoint, checkpoint_step, checkpoint_which ("best" | "latest" | "step"),
  checkpoint_commit_ns (when orbax committed that checkpoint: tells it from a later run's
    checkpoint of the same step in the same directory),
  backend ("mjx" | "mujoco"), episodes, seed, param_noise,
  overrides {key: value}, reward_name, control_dt, episode_seconds,
  episode_reward {mean, median, std, min, max}    sums of the per-step reward, as the paper's
  episode_length {mean, min, max (steps), mean_seconds, full (steps of Tf)}
  falls, fall_rate                                  terminations before Tf (falls, strays, tips,
                                                    blow-ups); nonfinite_episodes: the blow-ups
  fall_causes {height, lateral, roll, pitch, yaw, blow_up, unknown}: episodes whose last state
              breaks each termination condition (bipedjax.stats.fall_causes)
  forward_distance_mean, forward_distance_std, forward_speed_mean (distance / duration),
  lateral_drift_mean (|y_end - y_start|), lateral_deviation_max_mean (max |y - y_start|),
  abs_roll_mean, abs_pitch_mean, abs_yaw_mean, torso_height_mean
  gait_counts {res1, res2, res3, res4, other}, gait_per_episode [class, ...], gait_classes
  gait_kinematics {episodes, cadence (steps/s), step_length, foot_clearance, abs_pitch}: the
                  means over the res4 episodes (None without one)
  (descriptions), gait_thresholds (bipedjax.evaluation.gait.GaitConfig; the rule: bipedjax.evaluation.gait)
  torque {joints {right_ankle ...: {rms, peak}}, legs {right, left: {rms, peak, torque_energy,
          torque_energy_per_second, mechanical_work, mechanical_power_mean}}, cost_of_transport
          (null when no episode moved forward 5 cm), units, definitions}
  per_episode [{episode, class, reason, reward, length, seconds, fell, fall_cause [conditions],
               forward_distance,
                forward_speed, lateral_drift, params (physics factors), features (gait rule)}]
  plot_episode, figures, figures_skipped, video, video_note, rollout_seconds, wall_seconds,
  config (the evaluated Config)

`evaluate(options, ckpt, out)` also takes the parent of a --num-seeds K > 1 run: it evaluates
each seed into `<out>/seed_<k>/` and writes a summary report.json (`SEED_SUMMARY` of each).
Problems (a missing directory, no checkpoint, a corrupt checkpoint, a model the policy does not
fit, a bad option) raise `EvalError` with a one-line message.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import jax
import numpy as np

from bipedjax import GL_IMPORT_ERROR
from bipedjax.config import Config, ConfigError
from bipedjax.config.env import PAPER_NOISE
from bipedjax.config.io import override, parse_like, replace_path, to_dict
from bipedjax.envs.env import BipedEnv
from bipedjax.envs.randomize import SCALABLE_KINDS
from bipedjax.evaluation import gait, stats, summary
from bipedjax.evaluation.gait import GaitConfig
from bipedjax.evaluation.plots import evaluation_figures
from bipedjax.evaluation.rollout import MjxRollout, Rollout, rollout_mujoco
from bipedjax.evaluation.video import render_episode
from bipedjax.runs.checkpoint import CheckpointError, Policy, load_policy, seed_dirs


class EvalError(Exception):
    """A problem to report in one line (no traceback)."""


@dataclass(frozen=True)
class EvalOptions:
    """How to evaluate a checkpoint (evaluate.py's options)."""

    step: Optional[str] = None
    """best | latest | a step number; None: best when the run has one, else latest."""
    episodes: int = 20
    """Deterministic episodes of the full length Tf."""
    param_noise: Optional[bool] = None
    """Parameter-space noise on (the run's kinds and stds; the paper's for a run trained without
    any) or off (the nominal robot); None: as in training."""
    overrides: Tuple[str, ...] = ()
    """KEY=VALUE items: a config field, gait.<threshold>, or physics.<kind>=<factor> (`apply_overrides`)."""
    backend: str = "mjx"
    """mjx (batched) or mujoco (MuJoCo's C engine through the Gymnasium env)."""
    seed: int = 0
    """Seed of the episodes' keys."""
    figures: bool = True
    """Write the figures of `plots.FIGURES`."""
    video: bool = True
    """Write the MP4 of the plotted episode."""
    video_seconds: float = 10.0
    video_fps: int = 20
    plot_episode: Optional[int] = None
    """The episode of the per-episode figures and the video (None: the best)."""


def apply_overrides(config: Config, gait_cfg: GaitConfig, items: Sequence[str]):
    """(config, gait config, physics scales, {key: value}) with the KEY=VALUE items applied.

    KEY is a config field (env.*, reward.*, randomize.stds.<kind>, ...), a gait threshold (gait.*), or
    physics.<kind> for a factor on every episode's drawn physics parameter of that kind (kinds:
    bipedjax.envs.randomize.SCALABLE_KINDS; physics.friction=0.5 halves the friction).
    """
    applied, scale = {}, {}
    for item in items:
        key, sep, text = (part.strip() for part in item.partition("="))
        if not sep or not key:
            raise EvalError(f"--override {item!r}: expected KEY=VALUE, e.g. randomize.stds.friction=0.3")
        try:
            if key.startswith("physics."):
                kind = key[len("physics."):]
                if kind not in SCALABLE_KINDS:
                    raise ConfigError(f"{key}: unknown physics parameter; choose physics.<kind> with kind in "
                                      + ", ".join(SCALABLE_KINDS))
                value = parse_like(1.0, text, key)
                if not (math.isfinite(value) and value > 0):
                    raise ConfigError(f"{key}={text}: the factor must be a number > 0")
                scale[kind] = value
            elif key.startswith("gait."):
                gait_cfg, value = override(gait_cfg, key[len("gait."):], text, key)
            else:
                config, value = override(config, key, text)
        except ConfigError as err:
            raise EvalError(f"--override {err}") from None
        applied[key] = value
    return config, gait_cfg, scale, applied


def build_report(r: Rollout, gaits: List[Dict[str, Any]], torque: Dict[str, Any], *, backend: str,
                 step: int, which: str, ckpt: Path, committed_ns: Optional[int] = None, overrides: Dict[str, Any], config: Config, gait_cfg: GaitConfig,
                 param_noise: bool, seed: int, plot_episode: int) -> Dict[str, Any]:
    """report.json: every number of the evaluation (units: m, s, rad, N m, J)."""
    s = stats.episode_stats(r)
    causes = stats.fall_causes(r, config.env)
    labels = [g["class"] for g in gaits]
    per_episode = []
    for e in range(r.num_episodes):
        per_episode.append({
            "episode": e, "class": labels[e], "reason": gaits[e]["reason"], "reward": s["reward"][e],
            "length": int(s["length"][e]), "seconds": s["seconds"][e], "fell": bool(s["fell"][e]),
            "fall_cause": causes[e],
            "forward_distance": s["forward_distance"][e], "forward_speed": s["forward_speed"][e],
            "lateral_drift": s["lateral_drift"][e], "params": r.params[e], "features": gaits[e]["features"]})
    return {
        "checkpoint": str(ckpt),
        "checkpoint_step": int(step),
        "checkpoint_which": which,
        "checkpoint_commit_ns": committed_ns,
        "backend": backend,
        "episodes": r.num_episodes,
        "seed": seed,
        "param_noise": param_noise,
        "overrides": overrides,
        "reward_name": config.reward.name,
        "control_dt": r.dt,
        "episode_seconds": config.env.episode_seconds,
        "episode_reward": stats.summary(s["reward"]),
        "episode_length": {"mean": float(s["length"].mean()), "min": int(s["length"].min()),
                           "max": int(s["length"].max()), "mean_seconds": float(s["seconds"].mean()),
                           "full": r.episode_steps},
        "falls": int(s["fell"].sum()),
        "fall_rate": float(s["fell"].mean()),
        "nonfinite_episodes": int(s["nonfinite"].sum()),
        "fall_causes": stats.fall_cause_counts(causes),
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
        "gait_kinematics": gait_kinematics(gaits, s["abs_pitch_mean"]),
        "gait_per_episode": labels,
        "gait_classes": gait.GAIT_DESCRIPTIONS,
        "gait_thresholds": dataclasses.asdict(gait_cfg),
        "torque": torque,
        "per_episode": per_episode,
        "plot_episode": plot_episode,
        "units": {"distance": "m", "speed": "m/s", "angles": "rad", "time": "s", "torque": "N m"},
        "config": to_dict(config),
    }


def gait_kinematics(gaits: List[Dict[str, Any]], abs_pitch: np.ndarray) -> Dict[str, Any]:
    """What the walk looks like: means over the res4 (walking) episodes of their cadence, step
    length, foot clearance (`bipedjax.evaluation.gait.gait_features`) and mean |torso pitch|; None without
    a res4 episode."""
    walking = [e for e, g in enumerate(gaits) if g["class"] == "res4"]

    def mean(values):
        values = [v for v in values if v is not None and math.isfinite(v)]
        return float(np.mean(values)) if values else None

    return {"episodes": len(walking),
            **{name: mean([gaits[e]["features"][name] for e in walking])
               for name in ("cadence", "step_length", "foot_clearance")},
            "abs_pitch": mean([float(abs_pitch[e]) for e in walking])}


def json_safe(x):
    """JSON-safe: numpy to Python, non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    return x


def write_json(path: Path, data: Any) -> None:
    Path(path).write_text(json.dumps(json_safe(data), indent=2) + "\n")


def _which(which: str) -> str:
    return {"best": "the best in-training evaluation's checkpoint", "latest": "the latest checkpoint",
            "step": "the checkpoint asked for"}[which]


def load(run_dir: Path, options: EvalOptions):
    """(policy, evaluation config, gait config, physics scales, applied overrides, env), or an
    EvalError naming the directory and the problem."""
    try:
        policy, config = load_policy(run_dir, options.step)
    except (CheckpointError, ConfigError) as err:
        raise EvalError(str(err)) from None
    except Exception as err:  # noqa: BLE001 - anything else from a broken checkpoint, in one line
        text = str(err).strip().splitlines()[0][:300] if str(err).strip() else type(err).__name__
        raise EvalError(f"checkpoint {run_dir} could not be loaded: {type(err).__name__}: {text}") from None
    try:
        if options.param_noise is not None:
            config = replace_path(config, "randomize.stds", with_param_noise(config, options.param_noise))
        config, gait_cfg, scale, applied = apply_overrides(config, GaitConfig(), options.overrides)
        config = config.validate()
        gait_cfg = gait_cfg.validate()
        env = policy_env(policy, config, run_dir)
    except ConfigError as err:
        raise EvalError(f"bad evaluation config: {err}") from None
    except CheckpointError as err:
        raise EvalError(str(err)) from None
    return policy, config, gait_cfg, scale, applied, env


def policy_env(policy: Policy, config: Config, where: Path) -> BipedEnv:
    """The evaluation env of `config` (no auto-reset), after checking that the checkpoint's
    policy acts on its observations with actions it takes (CheckpointError otherwise)."""
    try:
        env = BipedEnv(config, auto_reset=False)
    except ConfigError:
        raise
    except ValueError as err:
        raise CheckpointError(f"checkpoint {where} is from an incompatible model: {_first_line(err)}") from None
    try:
        action = np.asarray(policy(np.zeros((2, env.observation_size), np.float32)))
    except Exception as err:  # noqa: BLE001 - flax shape errors and the like
        raise CheckpointError(f"checkpoint {where} is from an incompatible model: its actor cannot act on the env's "
                              f"{env.observation_size} observations with the saved network "
                              f"({type(err).__name__}: {_first_line(err)[:200]})") from None
    if action.shape != (2, env.action_size):
        raise CheckpointError(f"checkpoint {where} is from an incompatible model: its actor gives actions of shape "
                              f"{action.shape[1:]}, the env takes ({env.action_size},)")
    return env


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0][:300] if text else type(err).__name__


def has_param_noise(config: Config) -> bool:
    return any(std > 0 for std in config.randomize.stds.values())


def with_param_noise(config: Config, on: bool) -> Dict[str, float]:
    """The noise stds of `--param-noise on|off`: off, none; on, the run's own, or the paper's for a
    run trained without any."""
    if not on:
        return {}
    return dict(config.randomize.stds) if has_param_noise(config) else dict(PAPER_NOISE)


def rollout(options: EvalOptions, config: Config, env: BipedEnv, policy, keys, scale,
            programs: Optional[Dict[str, MjxRollout]] = None) -> Rollout:
    """The evaluation's episodes. `programs` memoizes the compiled MJX rollouts by the evaluated
    config (the physics scales are the program's input), so that evaluations of many checkpoints
    and scales of one config compile once."""
    if options.backend == "mujoco":
        return rollout_mujoco(config, env, policy, keys, scale)
    memo = {} if programs is None else programs
    traced = {k: v for k, v in to_dict(config).items() if k != "train"}  # what the compiled rollout depends on
    key = json.dumps([traced, keys.shape[0]], sort_keys=True, default=str)
    if key not in memo:
        memo[key] = MjxRollout(env, policy.apply)
    return memo[key](policy.params, keys, scale)


def evaluate_run(options: EvalOptions, run_dir: Path, out: Path, programs: Optional[Dict[str, MjxRollout]] = None,
                 verbose: bool = True) -> Dict[str, Any]:
    """Evaluate one run directory into `out` (report.json, figures, video); returns the report."""
    say = print if verbose else (lambda *a, **k: None)
    started = time.time()
    policy, config, gait_cfg, scale, overrides, env = load(run_dir, options)
    param_noise = has_param_noise(config)
    step = int(policy.step)
    say(f"evaluating {run_dir} step {step} ({_which(policy.which)}): {options.episodes} episodes of "
        f"{config.env.episode_seconds:g} s on {options.backend}, parameter noise {'on' if param_noise else 'off'}"
        + (f", overrides {overrides}" if overrides else ""))
    keys = jax.random.split(jax.random.PRNGKey(options.seed), options.episodes)
    t0 = time.time()
    r = rollout(options, config, env, policy, keys, scale, programs)
    rollout_seconds = time.time() - t0

    gaits = gait.classify_rollout(r, gait_cfg)
    rewards = stats.episode_stats(r)["reward"]
    e = int(np.argmax(rewards)) if options.plot_episode is None else options.plot_episode
    if not 0 <= e < r.num_episodes:
        raise EvalError(f"--plot-episode {e} is out of range (0..{r.num_episodes - 1})")
    out.mkdir(parents=True, exist_ok=True)
    report = build_report(r, gaits, stats.torque_report(r), backend=options.backend, step=step,
                          which=policy.which, ckpt=run_dir, committed_ns=policy.committed_ns, overrides=overrides, config=config, gait_cfg=gait_cfg,
                          param_noise=param_noise, seed=options.seed, plot_episode=e)
    figures, skipped = evaluation_figures(r, gaits, rewards, policy.run_dir, out, e, gait_cfg) if options.figures \
        else ([], {"all": "skipped (figures off)"})
    video, video_note = None, "skipped (--no-video)"
    if options.video:
        if GL_IMPORT_ERROR:
            video_note = f"no OpenGL backend for offscreen rendering: {GL_IMPORT_ERROR}"
        else:
            video, video_note = render_episode(env.task, r, e, out / "rollout.mp4", options.video_seconds,
                                               options.video_fps)
        if video is None:
            say(f"video skipped: {video_note}; the evaluation goes on without it")
    report.update(figures=[p.name for p in figures], figures_skipped=skipped, video=video.name if video else None,
                  video_note=video_note, rollout_seconds=rollout_seconds, wall_seconds=time.time() - started)
    write_json(out / "report.json", report)
    if verbose:
        summary.print_table(report)
        for name, why in skipped.items():
            print(f"  skipped {name}: {why}")
        print(f"wrote {out / 'report.json'}, {len(figures)} figures" + (f" and {video.name}" if video else "")
              + f" to {out}/")
    return report


SEED_SUMMARY = ("checkpoint_step", "checkpoint_which", "episode_reward", "falls", "forward_distance_mean",
                "forward_speed_mean", "lateral_drift_mean", "gait_counts")
"""The fields of each seed's report that the summary report.json of a per-seed run repeats."""


def evaluate(options: EvalOptions, ckpt: Path, out: Path) -> Dict[str, Any]:
    """Evaluate a run directory, or each seed of a per-seed run (then a summary report.json)."""
    if not ckpt.exists():
        raise EvalError(f"checkpoint directory {ckpt} does not exist")
    seeds = seed_dirs(ckpt)
    if not seeds:
        return evaluate_run(options, ckpt, out)
    programs: Dict[str, MjxRollout] = {}
    summary = {d.name: {k: v for k, v in evaluate_run(options, d, out / d.name, programs).items() if k in SEED_SUMMARY}
               for d in seeds}
    summary_report = {"backend": options.backend, "episodes": options.episodes, "seeds": summary}
    write_json(out / "report.json", summary_report)
    print(f"wrote the per-seed summary {out / 'report.json'}")
    return summary_report
