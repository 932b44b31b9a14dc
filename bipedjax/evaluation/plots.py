"""The evaluation's figures (PNG, matplotlib's Agg renderer): the paper's Figs. 5-13 and a gait
diagram, from a run's training log (`bipedjax.runs.log.read_training_log`) and recorded rollouts
(`bipedjax.evaluation.rollout.Rollout`). Each `plot_*` function writes one figure to `path` and returns the
path; `evaluation_figures` writes the whole set that evaluate.py makes (`FIGURES`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from bipedjax.evaluation.stats import JOINTS, SIDES, euler_zyx, mechanical_work, running_average, torque_energy
from bipedjax.evaluation.gait import GAIT_CLASSES, OTHER, GaitConfig, foot_contacts, touchdowns
from bipedjax.evaluation.rollout import Rollout
from bipedjax.runs.log import AVERAGE_WINDOW, read_records, read_training_log

CLASS_COLORS = {"res1": "tab:red", "res2": "tab:blue", "res3": "tab:orange", "res4": "tab:green",
                OTHER: "tab:gray"}
SIDE_COLORS = {"right": "tab:blue", "left": "tab:red"}


def _figure(nrows: int = 1, ncols: int = 1, *, figsize, **subplots_kw):
    """(figure, axes) on an Agg canvas of its own: no pyplot, so no global figure state or GUI."""
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **subplots_kw)


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def _legend_right(ax) -> None:
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)


def plot_training_reward(log: Dict[str, np.ndarray], path: Path, window: int = AVERAGE_WINDOW) -> Path:
    """Fig. 5: episode reward and average reward over training episodes."""
    fig, ax = _figure(figsize=(8, 4.5))
    ep, rew = log["episode"], log["episode_reward"]
    avg = log["average_reward"]
    if np.all(np.isnan(avg)):
        avg = running_average(rew, window)
    ax.plot(ep, rew, lw=0.6, alpha=0.6, color="tab:blue", label="episode reward")
    ax.plot(ep, avg, lw=2.0, color="tab:orange", label=f"average reward (last {window} episodes)")
    ax.set_xlabel("training episode")
    ax.set_ylabel("episode reward")
    ax.set_title("Training: episode reward and average reward (cf. paper Fig. 5)")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def plot_reward_vs_q0(log: Dict[str, np.ndarray], path: Path) -> Path:
    """Fig. 6: episode reward and the critic's Q0 (its value of the episode's first state)."""
    fig, ax = _figure(figsize=(8, 4.5))
    ax.plot(log["episode"], log["episode_reward"], lw=0.6, alpha=0.7, color="tab:blue", label="episode reward")
    ax.plot(log["episode"], log["q0"], lw=1.2, color="tab:green", label="Q0 (critic at the episode's first step)")
    ax.set_xlabel("training episode")
    ax.set_ylabel("return")
    ax.set_title("Training: episode reward vs Q0 (cf. paper Fig. 6)")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def plot_joint_torques(r: Rollout, e: int, path: Path, note: str = "") -> Path:
    """Fig. 7: joint torques of the right and left leg over one episode."""
    n = int(r.length[e])
    t = np.arange(1, n + 1) * r.dt
    fig, axes = _figure(2, 1, figsize=(10, 6), sharex=True)
    for i, (side, ax) in enumerate(zip(SIDES, axes)):
        for j, joint in enumerate(JOINTS):
            ax.plot(t, r.torque[e, :n, 3 * i + j], lw=1.0, label=joint)
        ax.set_ylabel(r"torque $\tau$ (N m)")
        ax.set_title(f"{side} leg")
        ax.grid(alpha=0.3)
        _legend_right(ax)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Joint torques, episode {e}{note} (cf. paper Fig. 7)")
    return _save(fig, path)


def plot_torque_energy(r: Rollout, e: int, path: Path, note: str = "") -> Path:
    """Fig. 8: torque energy per leg over one episode (instantaneous and cumulative), with work."""
    n = int(r.length[e])
    t = np.arange(1, n + 1) * r.dt
    energy = torque_energy(r.torque[e, :n], r.dt)  # (n, 2)
    work = mechanical_work(r.torque[e, :n], r.joint_vel[e, :n + 1], r.dt)
    fig, axes = _figure(3, 1, figsize=(10, 8), sharex=True)
    for i, side in enumerate(SIDES):
        c = SIDE_COLORS[side]
        axes[0].plot(t, energy[:, i] / r.dt, lw=1.0, color=c, label=f"{side} leg")
        axes[1].plot(t, np.cumsum(energy[:, i]), lw=1.5, color=c, label=f"{side} leg")
        axes[2].plot(t, np.cumsum(work[:, i]), lw=1.5, color=c, label=f"{side} leg")
    axes[0].set_ylabel(r"$\sum_j \tau_j^2$ (N$^2$ m$^2$)")
    axes[0].set_title("torque energy rate: sum of squared joint torques of the leg")
    axes[1].set_ylabel(r"$\sum_j \int \tau_j^2\,dt$ (N$^2$ m$^2$ s)")
    axes[1].set_title("cumulative torque energy")
    axes[2].set_ylabel(r"$\sum_j \int |\tau_j \omega_j|\,dt$ (J)")
    axes[2].set_title("cumulative mechanical work")
    for ax in axes:
        ax.grid(alpha=0.3)
        _legend_right(ax)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Torque energy per leg, episode {e}{note} (cf. paper Fig. 8)")
    return _save(fig, path)


def plot_translations(r: Rollout, e: int, path: Path, note: str = "") -> Path:
    """Fig. 9 / 12: torso X (forward), Y (lateral) and Z (height) over one episode."""
    n = int(r.length[e])
    t = np.arange(0, n + 1) * r.dt
    fig, axes = _figure(3, 1, figsize=(9, 7), sharex=True)
    labels = ("X, forward (m)", "Y, lateral (m)", "Z, height (m)")
    titles = ("forward motion", "lateral deviation", "vertical motion")
    for k, ax in enumerate(axes):
        ax.plot(t, r.qpos[e, :n + 1, k], lw=1.5, color=("tab:blue", "tab:orange", "tab:green")[k])
        ax.set_ylabel(labels[k])
        ax.set_title(titles[k])
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Torso position, episode {e}{note} (cf. paper Figs. 9 and 12)")
    return _save(fig, path)


def plot_orientation(r: Rollout, e: int, path: Path, note: str = "") -> Path:
    """Fig. 13: roll, pitch and yaw of the torso over one episode."""
    n = int(r.length[e])
    t = np.arange(0, n + 1) * r.dt
    euler = np.degrees(euler_zyx(r.qpos[e, :n + 1, 3:7]))  # yaw, pitch, roll
    fig, axes = _figure(3, 1, figsize=(9, 7), sharex=True)
    for ax, k, name in zip(axes, (2, 1, 0), ("roll (phi)", "pitch (theta)", "yaw (psi)")):
        ax.plot(t, euler[:, k], lw=1.5)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_ylabel(f"{name} (deg)")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Torso orientation, episode {e}{note} (cf. paper Fig. 13)")
    return _save(fig, path)


def plot_contact_timeline(r: Rollout, e: int, cfg: GaitConfig, path: Path, note: str = "") -> Path:
    """Gait diagram: when each foot is on the ground, with touchdowns marked."""
    n = int(r.length[e])
    contact = foot_contacts(r.sole_height[e, :n], cfg)
    fig, axes = _figure(2, 1, figsize=(11, 4.8), sharex=True, gridspec_kw={"height_ratios": [1.2, 1]})
    ax = axes[0]
    for row, (i, side) in enumerate(((1, "left"), (0, "right"))):
        on = contact[:, i]
        starts = np.flatnonzero(on & ~np.concatenate([[False], on[:-1]]))
        ends = np.flatnonzero(on & ~np.concatenate([on[1:], [False]]))
        ax.broken_barh([(s * r.dt, (t1 - s + 1) * r.dt) for s, t1 in zip(starts, ends)], (row - 0.35, 0.7),
                       color=SIDE_COLORS[side])
        td = touchdowns(on, cfg.min_swing_steps)
        ax.plot(td * r.dt, np.full(len(td), row + 0.45), "v", color="k", ms=4)
    ax.set_yticks([0, 1], ["left foot", "right foot"])
    ax.set_ylim(-0.6, 1.7)
    ax.set_title(f"Foot contacts, episode {e}{note}: bars on the ground, triangles touchdowns")
    ax.grid(axis="x", alpha=0.3)
    t = np.arange(1, n + 1) * r.dt
    for i, side in enumerate(SIDES):
        axes[1].plot(t, r.sole_height[e, :n, i] * 1000, lw=1.0, color=SIDE_COLORS[side], label=f"{side} foot")
    axes[1].axhline(cfg.contact_height * 1000, color="k", lw=0.8, ls="--", label="contact threshold")
    axes[1].set_ylabel("sole height (mm)\n(< 0: pressed in)")
    axes[1].set_xlabel("time (s)")
    axes[1].grid(alpha=0.3)
    _legend_right(axes[1])
    return _save(fig, path)


def plot_reward_by_gait(rewards: np.ndarray, labels: Sequence[str], path: Path) -> Path:
    """Fig. 11: evaluation episode rewards grouped by gait class."""
    classes = list(GAIT_CLASSES) + [OTHER]
    rewards = np.asarray(rewards, np.float64)
    labels = np.asarray(labels)
    fig, axes = _figure(1, 2, figsize=(11, 4.5), gridspec_kw={"width_ratios": [1.4, 1]})
    ax = axes[0]
    for c in classes:
        idx = np.flatnonzero(labels == c)
        if idx.size:
            ax.scatter(idx, rewards[idx], color=CLASS_COLORS[c], label=f"{c} ({idx.size})", zorder=3)
    ax.plot(np.arange(len(rewards)), np.cumsum(rewards) / np.arange(1, len(rewards) + 1), color="k",
            lw=1.0, label="running average")
    ax.set_xlabel("evaluation episode")
    ax.set_ylabel("episode reward")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("episode rewards by gait class")
    ax = axes[1]
    rng = np.random.default_rng(0)
    for k, c in enumerate(classes):
        v = rewards[labels == c]
        if v.size:
            ax.boxplot([v], positions=[k], widths=0.5, showfliers=False)
            ax.scatter(k + rng.uniform(-0.15, 0.15, v.size), v, color=CLASS_COLORS[c], s=14, zorder=3)
    ax.set_xticks(range(len(classes)), [f"{c}\nn={int((labels == c).sum())}" for c in classes])
    ax.set_xlim(-0.6, len(classes) - 0.4)
    ax.set_ylabel("episode reward")
    ax.grid(axis="y", alpha=0.3)
    ax.set_title("distribution per class")
    fig.suptitle("Reward per gait class (cf. paper Fig. 11): res1 left hop, res2 right hop, "
                 "res3 too fast, res4 good walk")
    return _save(fig, path)


def plot_eval_curve(evals: Sequence[Dict], path: Path) -> Path:
    """Time to walk: the in-training evaluations (runlog "eval" records) against the run's
    wall-clock time: the res4 share and the share of episodes without a fall, the best marked."""
    minutes = np.asarray([r["wall_seconds"] for r in evals], np.float64) / 60.0
    walk = np.asarray([r["eval/walk_fraction"] for r in evals])
    upright = np.asarray([1.0 - r["eval/falls"] / r["eval/episodes"] for r in evals])
    fig, ax = _figure(figsize=(9, 4.5))
    ax.plot(minutes, walk, "o-", color=CLASS_COLORS["res4"], label="res4 (two legs, straight, no fall)")
    ax.plot(minutes, upright, "s--", color="tab:gray", alpha=0.8, label="without a fall")
    best = [i for i, r in enumerate(evals) if r.get("eval/best")]
    if best:
        i = best[-1]
        ax.axvline(minutes[i], color="k", lw=0.8, ls=":")
        ax.annotate(f"best: step {evals[i]['step']:,}", (minutes[i], walk[i]), textcoords="offset points",
                    xytext=(5, 8))
    ax.set_xlabel("training wall-clock time (min; compiles and evaluations included)")
    ax.set_ylabel("share of evaluation episodes")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title("Evaluation inside training: time to walk")
    return _save(fig, path)


FIGURES = {
    "fig05_training_reward.png": "training episode reward and average reward (from metrics.jsonl)",
    "fig06_reward_q0.png": "training episode reward vs the critic's Q0",
    "fig07_joint_torques.png": "joint torques of the right and left leg, one episode",
    "fig08_torque_energy.png": "torque energy and mechanical work per leg over time",
    "fig09_translations.png": "torso X / Y / Z over time (the paper's Figs. 9 and 12)",
    "fig13_orientation.png": "torso roll / pitch / yaw over time",
    "gait_contacts.png": "foot contact timeline (gait diagram)",
    "eval_curve.png": "time to walk: the in-training evaluations against wall-clock time",
    "fig11_reward_by_gait.png": "evaluation episode rewards by gait class (res1..res4)",
}
"""The figures of an evaluation, by file name."""


def evaluation_figures(r: Rollout, gaits: Sequence[Dict], rewards: np.ndarray, run_dir: Path, out: Path, e: int,
                       gait_cfg: GaitConfig) -> Tuple[List[Path], Dict[str, str]]:
    """Write `FIGURES` to `out`: the training figures from `run_dir`'s log, the per-episode ones
    for episode e of `r`. Returns (written paths, {figure: why it was skipped})."""
    written, skipped = [], {}
    log_path = Path(run_dir) / "metrics.jsonl"
    log = read_training_log(log_path) if log_path.is_file() else None
    if log is None or log["episode"].size == 0:
        why = f"no training episodes in {log_path}" if log is not None else f"no training log at {log_path}"
        skipped["fig05_training_reward.png"] = skipped["fig06_reward_q0.png"] = why
    else:
        written.append(plot_training_reward(log, out / "fig05_training_reward.png"))
        written.append(plot_reward_vs_q0(log, out / "fig06_reward_q0.png"))
    evals = read_records(log_path, "eval") if log_path.is_file() else []
    if evals:
        written.append(plot_eval_curve(evals, out / "eval_curve.png"))
    else:
        skipped["eval_curve.png"] = f"no in-training evaluations in {log_path} (train with --eval-interval)"
    note = f" ({gaits[e]['class']}, reward {rewards[e]:.2f})"
    written.append(plot_joint_torques(r, e, out / "fig07_joint_torques.png", note))
    written.append(plot_torque_energy(r, e, out / "fig08_torque_energy.png", note))
    written.append(plot_translations(r, e, out / "fig09_translations.png", note))
    written.append(plot_orientation(r, e, out / "fig13_orientation.png", note))
    written.append(plot_contact_timeline(r, e, gait_cfg, out / "gait_contacts.png", note))
    written.append(plot_reward_by_gait(rewards, [g["class"] for g in gaits], out / "fig11_reward_by_gait.png"))
    return written, skipped
