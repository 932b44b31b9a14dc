"""An experiment's report: report.md and the figures (`figures`), from its results.json
(`bipedjax.experiments.runner`), every aggregate over seeds through `seedstats` (rliable).

report.md: the spec, per-seed numbers, one table per metric (each arm's n seeds, mean and IQM
with 95% stratified-bootstrap intervals, the per-seed values), P(A > B) for the pairs the spec
names, and the perturbation table.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from bipedjax.experiments import figures, seedstats
from bipedjax.runs.checkpoint import SEED_PREFIX

class Metric(NamedTuple):
    key: str
    label: str
    higher_is_better: Optional[bool]  # None: descriptive (no "better")
    value: Callable[[Dict[str, Any]], Optional[float]]  # a seed's result -> its score
    percent: bool = False
    digits: int = 3


def _eval(which: str, field: str):
    return lambda seed: (seed["evaluations"].get(which) or {}).get(field)


def _reward(which: str, stat: str):
    return lambda seed: ((seed["evaluations"].get(which) or {}).get("reward") or {}).get(stat)


def _walk_step(seed):
    return None if seed["time_to_walk"] is None else seed["time_to_walk"]["step"]


def _walk_minutes(seed):
    return None if seed["time_to_walk"] is None else seed["time_to_walk"]["wall_seconds"] / 60.0


def _train_reward(stat: str):
    return lambda seed: (seed.get("train_episode_reward") or {}).get(stat)


def _perturbed_up(seed):
    rates = [p["up_rate"] for p in (seed.get("perturbations") or {}).values() if p.get("up_rate") is not None]
    return float(np.mean(rates)) if rates else None


def _final_average(seed):
    values = [r["average_reward"] for r in seed["train"] if r["average_reward"] is not None]
    return values[-1] if values else None


METRICS = (
    Metric("up_best_mjx", "episodes without a fall (best checkpoint, MJX)", True, _eval("best-mjx", "up_rate"), True),
    Metric("up_best_mujoco", "episodes without a fall (best checkpoint, MuJoCo C)", True,
           _eval("best-mujoco", "up_rate"), True),
    Metric("res4_best_mjx", "res4 share (best checkpoint, MJX)", True, _eval("best-mjx", "res4_share"), True),
    Metric("res4_best_mujoco", "res4 share (best checkpoint, MuJoCo C)", True, _eval("best-mujoco", "res4_share"), True),
    Metric("up_latest_mjx", "episodes without a fall (latest checkpoint, MJX)", True,
           _eval("latest-mjx", "up_rate"), True),
    Metric("up_latest_mujoco", "episodes without a fall (latest checkpoint, MuJoCo C)", True,
           _eval("latest-mujoco", "up_rate"), True),
    Metric("res4_latest_mjx", "res4 share (latest checkpoint, MJX)", True, _eval("latest-mjx", "res4_share"), True),
    Metric("pitch_falls_best_mujoco", "episodes ended tipped past max_pitch (best checkpoint, MuJoCo C)", False,
           _eval("best-mujoco", "pitch_fall_share"), True),
    Metric("yaw_falls_best_mujoco", "episodes ended turned past max_yaw (best checkpoint, MuJoCo C)", False,
           _eval("best-mujoco", "yaw_fall_share"), True),
    Metric("up_perturbed_best_mjx", "episodes without a fall, mean over the perturbation set (best, MJX)", True,
           _perturbed_up, True),
    Metric("speed_best_mjx", "forward speed, m/s (best, MJX)", None, _eval("best-mjx", "forward_speed")),
    Metric("drift_best_mjx", "lateral drift, m (best, MJX)", False, _eval("best-mjx", "lateral_drift")),
    Metric("torque_rms_best_mjx", "torque RMS, N m (best, MJX)", False, _eval("best-mjx", "torque_rms")),
    Metric("cot_best_mjx", "cost of transport (best, MJX)", False, _eval("best-mjx", "cost_of_transport"), digits=2),
    Metric("reward_mean_best_mjx", "episode reward mean (best, MJX)", True, _reward("best-mjx", "mean"), digits=2),
    Metric("reward_median_best_mjx", "episode reward median (best, MJX)", None, _reward("best-mjx", "median"), digits=2),
    Metric("reward_std_best_mjx", "episode reward std (best, MJX)", None, _reward("best-mjx", "std"), digits=2),
    Metric("reward_min_best_mjx", "episode reward min (best, MJX)", None, _reward("best-mjx", "min"), digits=2),
    Metric("reward_max_best_mjx", "episode reward max (best, MJX)", None, _reward("best-mjx", "max"), digits=2),
    *(Metric(f"train_reward_{stat}", f"training episode reward {stat} (every training episode, exploration on)",
             True if stat == "mean" else None, _train_reward(stat), digits=2)
      for stat in ("mean", "median", "std", "min", "max")),
    Metric("final_average_reward", "training average reward (last 250 episodes) at the end", True, _final_average,
           digits=2),
    Metric("last5_falls", "falls per in-training evaluation, mean of the last five", False, lambda s: s["last5_falls"],
           digits=2),
    Metric("walk_steps", "agent steps to the first in-training evaluation with <= 2 falls and res4 >= 70%", False,
           _walk_step, digits=0),
    Metric("walk_minutes", "minutes of the training program to that evaluation", False, _walk_minutes, digits=1),
)
METRIC_BY_KEY = {m.key: m for m in METRICS}
PAIR_METRICS = ("up_best_mjx", "res4_best_mjx", "up_best_mujoco", "res4_best_mujoco", "up_latest_mjx",
                "up_perturbed_best_mjx", "final_average_reward", "train_reward_mean")
"""The metrics that P(A > B) is given for, for every pair of the spec (the mean reward of every
training episode is the paper's Fig. 14 and Fig. 5 measure; the mean over the perturbation set is
claim C3's robustness, one number a seed so that the pair is not judged perturbation by
perturbation on 4 seeds)."""
HEADLINE = ("up_best_mjx", "up_best_mujoco", "res4_best_mjx", "up_latest_mjx", "speed_best_mjx", "drift_best_mjx")


def scores(results: Dict[str, Any], arm: str, metric: Metric) -> List[Optional[float]]:
    """Per-seed scores of an arm; a diverged seed's evaluations stay in (they are what it does),
    a missing one (never walked) is None."""
    out = []
    for seed in results["arms"][arm]["seeds"]:
        v = metric.value(seed)
        out.append(None if v is None else float(v))
    return out


def _fmt(v: Optional[float], metric: Metric) -> str:
    if v is None or not math.isfinite(v):
        return "–"
    if metric.percent:
        return f"{100 * v:.0f}%"
    return f"{v:,.{metric.digits}f}"


def _ci(ci, metric: Metric) -> str:
    return f"[{_fmt(ci[0], metric)}, {_fmt(ci[1], metric)}]"


def aggregates(results: Dict[str, Any]) -> Dict[str, Dict[str, seedstats.Aggregate]]:
    """metric key -> arm -> Aggregate."""
    return {m.key: {arm: seedstats.aggregate(scores(results, arm, m)) for arm in results["arms"]} for m in METRICS}


def improvements(results: Dict[str, Any]) -> List[Dict[str, Any]]:
    rows = []
    for a, b in results["experiment"]["pairs"]:
        for key in PAIR_METRICS:
            m = METRIC_BY_KEY[key]
            sa, sb = scores(results, a, m), scores(results, b, m)
            if m.higher_is_better is False:
                sa, sb = [None if v is None else -v for v in sa], [None if v is None else -v for v in sb]
            p = seedstats.improvement(sa, sb)
            rows.append({"metric": key, "a": a, "b": b, "probability": p.probability, "ci": p.ci, "n_a": p.n_x,
                         "n_b": p.n_y, "verdict": seedstats.verdict(p).replace("X", a).replace("Y", b)})
    return rows


def _trained_by(results: Dict[str, Any]) -> str:
    """The revisions that trained the arms' runs (starts and resumes), or that they are not recorded."""
    seen = []
    for arm in results["arms"].values():
        for seed in arm["seeds"]:
            for rev in seed.get("trained_by", []):
                name = rev["commit"][:12] + ("+" if rev["dirty"] else "")
                if name not in seen:
                    seen.append(name)
    return ", ".join(f"git {name}" for name in seen) if seen else "revisions not recorded"


def markdown(results: Dict[str, Any], figures: Sequence[str] = (), aggs=None) -> str:
    """report.md's text; `aggs`: `aggregates(results)` where the caller has them already."""
    exp = results["experiment"]
    protocol = exp["protocol"]
    aggs = aggregates(results) if aggs is None else aggs
    lines = [f"# Experiment `{exp['name']}`", "", exp["description"], "",
             f"- Command: `{results['command']}`; collected {results['collected']}",
             f"- Code: git {results['git']['commit'][:12]}" + (" (with uncommitted changes)" if results["git"]["dirty"] else "")
             + " (collected); trained by " + _trained_by(results),
             f"- Machine: {results['machine']['cpu']}, {results['machine']['cores']} cores, jax {results['machine']['jax']}",
             f"- Seeds {exp['seeds'][0]}–{exp['seeds'][-1]} ({len(exp['seeds'])} per arm, all of an arm in one "
             f"`--num-seeds` program), {exp['total_steps']:,} agent steps per seed",
             f"- Evaluation: {protocol['episodes']} deterministic episodes per checkpoint on fixed keys (seed "
             f"{protocol['seed']}), "
             + ("parameter noise as in training" if not protocol.get("overrides") else
                "every arm under the protocol's overrides (" + ", ".join(f"`{o}`" for o in protocol["overrides"]) + ")")
             + f", checkpoints {', '.join(protocol['checkpoints'])} "
             f"on {', '.join(protocol['backends'])}; perturbations on the best checkpoint, MJX",
             "- Intervals: 95% stratified bootstrap over seeds (rliable), IQM = interquartile mean; with 3 seeds or "
             "fewer the IQM is the mean, and an interval says how far the few seeds spread, not more.", "",
             "## Arms", "", "| arm | preset | overrides | training wall-clock (program) | agent steps/s (program) |",
             "|---|---|---|---:|---:|"]
    for name, arm in results["arms"].items():
        overrides = ", ".join(f"`{k}={v}`" for k, v in arm["overrides"].items()) or "–"
        walls, sps = _program_figures(arm["seeds"])
        lines.append(f"| {name} | {arm['preset'] or 'default'} | {overrides} | {walls} | {sps} |")
    lines += ["", "## Per seed", "",
              "| arm | seed | best step | up MJX | res4 MJX | up C | res4 C | latest step | latest up MJX | latest up C | "
              "last-5 falls (of 20) | walks from | critic loss at the end (least) | diverged |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    pct = METRIC_BY_KEY["up_best_mjx"]
    for name, arm in results["arms"].items():
        for s in arm["seeds"]:
            ev = s["evaluations"]
            g = lambda k, f: (ev.get(k) or {}).get(f)  # noqa: E731
            walk = "never" if s["time_to_walk"] is None else f"{s['time_to_walk']['step']:,}"
            last5 = "–" if s["last5_falls"] is None else f"{s['last5_falls']:.1f}"
            lines.append(
                f"| {name} | {s['seed']} | {g('best-mjx', 'step') or 0:,} | {_fmt(g('best-mjx', 'up_rate'), pct)} | "
                f"{_fmt(g('best-mjx', 'res4_share'), pct)} | {_fmt(g('best-mujoco', 'up_rate'), pct)} | "
                f"{_fmt(g('best-mujoco', 'res4_share'), pct)} | {g('latest-mjx', 'step') or 0:,} | "
                f"{_fmt(g('latest-mjx', 'up_rate'), pct)} | {_fmt(g('latest-mujoco', 'up_rate'), pct)} | "
                f"{last5} | "
                f"{walk} | {_critic_loss_growth(s.get('train') or [])} | {'yes' if s['diverged'] else 'no'} |")
    lines += ["", "## Metrics over seeds", ""]
    for m in METRICS:
        rows = aggs[m.key]
        if all(a.n == 0 for a in rows.values()):
            continue
        better = "" if m.higher_is_better is None else (" (higher is better)" if m.higher_is_better else " (lower is better)")
        paper = {arm: values[m.key] for arm, values in results.get("paper", {}).items() if m.key in values}
        lines += [f"### {m.label}{better}", "", "| arm | n | mean | 95% CI | IQM | 95% CI | per seed |"
                  + (" the paper |" if paper else ""), "|---|---:|---:|---|---:|---|---|" + ("---:|" if paper else "")]
        for arm, a in rows.items():
            n = f"{a.n}" + (f" (+{a.n_nonfinite} without a value)" if a.n_nonfinite else "")
            per_seed = ", ".join(_fmt(v, m) for v in scores(results, arm, m))
            lines.append(f"| {arm} | {n} | {_fmt(a.mean, m)} | {_ci(a.mean_ci, m)} | {_fmt(a.iqm, m)} | "
                         f"{_ci(a.iqm_ci, m)} | {per_seed} |" + (f" {_fmt(paper.get(arm), m)} |" if paper else ""))
        lines.append("")
    pairs = improvements(results)
    if pairs:
        lines += ["## Probability of improvement", "",
                  "P(A > B): the chance that a seed of arm A scores better than a seed of arm B (ties count one "
                  "half; for lower-is-better metrics, lower), with its 95% bootstrap interval. An interval that "
                  "holds 0.5 means: cannot tell at this n.", "",
                  "| metric | A | B | P(A > B) | 95% CI | n A, n B | verdict |", "|---|---|---|---:|---|---|---|"]
        for r in pairs:
            lines.append(f"| {r['metric']} | {r['a']} | {r['b']} | {r['probability']:.2f} | "
                         f"[{r['ci'][0]:.2f}, {r['ci'][1]:.2f}] | {r['n_a']}, {r['n_b']} | {r['verdict']} |")
        lines.append("")
    perturbation_names = list(dict.fromkeys(p["name"] for p in protocol["perturbations"]))
    if perturbation_names:
        arms = list(results["arms"])
        lines += ["## Perturbations (best checkpoint, MJX): episodes without a fall, mean [95% CI] over seeds", "",
                  "| perturbation | " + " | ".join(arms) + " |", "|---|" + "---|" * len(arms)]
        up = METRIC_BY_KEY["up_best_mjx"]
        for p in ["none"] + perturbation_names:
            cells = []
            for arm in arms:
                values = [(s["evaluations"]["best-mjx"] if p == "none" else s["perturbations"][p])["up_rate"]
                          for s in results["arms"][arm]["seeds"]]
                a = seedstats.aggregate(values)
                cells.append(f"{_fmt(a.mean, up)} {_ci(a.mean_ci, up)}")
            lines.append(f"| {p} | " + " | ".join(cells) + " |")
        lines.append("")
    if figures:
        lines += ["## Figures", ""] + [f"![{Path(f).stem}]({Path(f).name})" for f in figures] + [""]
    return "\n".join(lines)


def _program_figures(seeds) -> Tuple[str, str]:
    """An arm's training wall-clock and agent steps/s, one figure per program its seeds ran in
    (the runner may train an arm's seeds in several: seeds stored earlier, or one left over for a
    device), each labelled with its seeds where there are several."""
    programs: Dict[str, list] = {}
    for s in seeds:
        run = Path(s["run_dir"])
        programs.setdefault(str(run.parent if run.name.startswith(SEED_PREFIX) else run), []).append(s)
    walls, rates = [], []
    for members in programs.values():
        label = "" if len(programs) == 1 else f" ({_seed_range([m['seed'] for m in members])})"
        wall = [m["wall_seconds"] for m in members if m["wall_seconds"]]
        sps = [m["agent_sps"] for m in members if m["agent_sps"]]
        walls.append(f"{max(wall) / 60 if wall else float('nan'):.1f} min{label}")
        rates.append(f"{np.median(sps) if sps else float('nan'):,.0f}{label}")
    return "; ".join(walls), "; ".join(rates)


def _seed_range(seeds) -> str:
    seeds = sorted(seeds)
    return f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {seeds[0]}–{seeds[-1]}"


def _critic_loss_growth(train: Sequence[Dict[str, Any]]) -> str:
    """The logged critic loss at the end of training (median of the last five logs) and its least
    value over the run: a critic whose loss grows by orders of magnitude while the mean Q holds
    is diverging in a corner of its inputs (`studies/critic_td/td_errors.py`), which `diverged` does not see."""
    losses = [r["critic_loss"] for r in train if r.get("critic_loss") is not None]
    if not losses:
        return "–"
    return f"{float(np.median(losses[-5:])):.3g} ({min(losses):.2g})"


def write(results: Dict[str, Any], folder: Path) -> List[Path]:
    """report.md and the figures into `folder`; returns the paths written."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    aggs = aggregates(results)
    written = [figures.plot_curves(results, "step", folder / "curves_steps.png"),
               figures.plot_curves(results, "wall_seconds", folder / "curves_wall.png"),
               figures.plot_training_reward(results, folder / "training_reward.png"),
               figures.plot_final(results, aggs, [METRIC_BY_KEY[k] for k in HEADLINE], folder / "final_metrics.png")]
    perturbed = figures.plot_perturbations(results, folder / "perturbations.png")
    written += [perturbed] if perturbed else []
    (folder / "report.md").write_text(markdown(results, [p.name for p in written], aggs) + "\n")
    return [folder / "report.md", *written]
