"""The figures of an experiment's report (PNG), from its results.json:

  curves_steps.png       in-training evaluations (falls of 20, res4 share, return) against agent steps,
                         each arm's mean over seeds with a 95% bootstrap band
  curves_wall.png        the same against the training program's wall-clock time
  training_reward.png    the training episodes' 250-episode average reward against agent steps
  final_metrics.png      the headline metrics: each arm's IQM with its 95% interval, and every seed
  perturbations.png      episodes without a fall against perturbation size, per family, with bands
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Optional, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from bipedjax.experiments import seedstats


def _figure(nrows, ncols, figsize):
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).reshape(nrows, ncols)


def _band(ax, x, per_seed: np.ndarray, label: str, color):
    """Mean over seeds (rows of per_seed) with a 95% bootstrap band, point by point."""
    mean, low, high = seedstats.mean_band(per_seed)
    ax.plot(x, mean, color=color, label=f"{label} (n={per_seed.shape[0]})")
    ax.fill_between(x, low, high, color=color, alpha=0.2, linewidth=0)


CURVES = (("falls", "falls (of the evaluation's episodes)"), ("walk_fraction", "res4 share"), ("return", "return"))


def _eval_grid(seeds, along: str, points: int = 40):
    """The seeds' in-training evaluations on a common grid along `along` (step or wall_seconds):
    (x, {field: (n_seeds, points)})."""
    ends = [s["eval"][-1][along] for s in seeds if s["eval"]]
    if not ends:
        return None, {}
    x = np.linspace(0.0, min(ends), points)
    out = {}
    for field, _ in CURVES:
        rows = []
        for s in seeds:
            xs = np.asarray([e[along] for e in s["eval"]], np.float64)
            ys = np.asarray([e[field] for e in s["eval"]], np.float64)
            rows.append(np.interp(x, xs, ys, left=np.nan))
        out[field] = np.asarray(rows)
    return x, out


def plot_curves(results: Dict[str, Any], along: str, path: Path) -> Path:
    fig, axes = _figure(1, len(CURVES), (15, 4.2))
    for i, (arm, data) in enumerate(results["arms"].items()):
        x, grid = _eval_grid(data["seeds"], along)
        if x is None:
            continue
        x = x / 1e6 if along == "step" else x / 60.0
        for ax, (field, _) in zip(axes[0], CURVES):
            _band(ax, x, grid[field], arm, f"C{i}")
    for ax, (_, label) in zip(axes[0], CURVES):
        ax.set_xlabel("agent steps per seed (millions)" if along == "step" else "training program wall-clock (min)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{results['experiment']['name']}: in-training evaluations, mean over seeds with 95% bootstrap bands")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


def plot_training_reward(results: Dict[str, Any], path: Path) -> Path:
    fig, axes = _figure(1, 1, (8, 4.5))
    ax = axes[0][0]
    for i, (arm, data) in enumerate(results["arms"].items()):
        seeds = [s for s in data["seeds"] if s["train"]]
        if not seeds:
            continue
        end = min(s["train"][-1]["step"] for s in seeds)
        x = np.linspace(0, end, 40)
        rows = []
        for s in seeds:
            pts = [(r["step"], r["average_reward"]) for r in s["train"] if r["average_reward"] is not None]
            xs, ys = (np.asarray(v, np.float64) for v in zip(*pts)) if pts else (np.zeros(1), np.full(1, np.nan))
            rows.append(np.interp(x, xs, ys, left=np.nan))
        _band(ax, x / 1e6, np.asarray(rows), arm, f"C{i}")
    ax.set_xlabel("agent steps per seed (millions)")
    ax.set_ylabel("average training episode reward (last 250)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{results['experiment']['name']}: training reward, mean over seeds with 95% bands")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


def plot_final(results: Dict[str, Any], aggs, metrics: Sequence, path: Path) -> Path:
    """Each of `metrics` (the report's headline `Metric`s; `aggs`: metric key -> arm -> Aggregate)."""
    shown = [m for m in metrics if any(a.n for a in aggs[m.key].values())]
    fig, axes = _figure(1, len(shown), (3.2 * len(shown), 0.6 * len(results["arms"]) + 2.2))
    arms = list(results["arms"])
    for ax, m in zip(axes[0], shown):
        key = m.key
        scale = 100.0 if m.percent else 1.0
        for y, arm in enumerate(arms):
            a = aggs[key][arm]
            if a.n:
                ax.errorbar([a.iqm * scale], [y], xerr=[[(a.iqm - a.iqm_ci[0]) * scale], [(a.iqm_ci[1] - a.iqm) * scale]],
                            fmt="o", color=f"C{y}", capsize=4)
                ax.plot(np.asarray(a.values) * scale, [y] * len(a.values), "x", color="k", alpha=0.5, markersize=5)
        ax.set_yticks(range(len(arms)))
        ax.set_yticklabels(arms if ax is axes[0][0] else [""] * len(arms))
        ax.set_ylim(-0.6, len(arms) - 0.4)
        ax.set_title(m.label.replace(" (", "\n("), fontsize=8)
        ax.grid(axis="x", alpha=0.3)
    fig.suptitle("IQM with 95% stratified-bootstrap interval (o), every seed (x)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


def plot_perturbations(results: Dict[str, Any], path: Path) -> Optional[Path]:
    perturbations = results["experiment"]["protocol"]["perturbations"]
    families = list(dict.fromkeys(p["family"] for p in perturbations))
    if not families:
        return None
    fig, axes = _figure(1, len(families), (3.6 * len(families), 3.8))
    for ax, family in zip(axes[0], families):
        members = sorted((p for p in perturbations if p["family"] == family), key=lambda p: p["size"])
        baseline = members[0].get("baseline_size")
        for i, (arm, data) in enumerate(results["arms"].items()):
            points = [(p["size"], [s["perturbations"][p["name"]]["up_rate"] for s in data["seeds"]]) for p in members]
            if baseline is not None:
                points.append((baseline, [s["evaluations"]["best-mjx"]["up_rate"] for s in data["seeds"]]))
            points.sort(key=lambda p: p[0])
            x = np.asarray([p[0] for p in points])
            _band(ax, x, 100.0 * np.asarray([p[1] for p in points]).T, arm, f"C{i}")
            ax.plot(x, [100.0 * np.mean(p[1]) for p in points], "o", color=f"C{i}", markersize=4)
        ax.set_title(family)
        ax.set_xlabel(members[0].get("unit", "size"))
        ax.set_ylabel("episodes without a fall, %")
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Falls against perturbation size (best checkpoint, MJX): mean over seeds, 95% bands")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path
