"""evaluate.py's printed summary of a report (report.json's main numbers, one line each)."""

from __future__ import annotations

from typing import Any, Dict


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
                           f"falls {rep['falls']} of {rep['episodes']}" + _causes_text(rep["fall_causes"], rep["falls"])),
        ("forward", f"distance {rep['forward_distance_mean']:.3f} m, speed {rep['forward_speed_mean']:.3f} m/s"),
        ("lateral drift", f"{rep['lateral_drift_mean']:.3f} m "
                          f"(max deviation {rep['lateral_deviation_max_mean']:.3f} m)"),
        ("mean |roll| |pitch| |yaw|",
         f"{rep['abs_roll_mean']:.3f} {rep['abs_pitch_mean']:.3f} {rep['abs_yaw_mean']:.3f} rad"),
        ("gait classes", "  ".join(f"{k} {v}" for k, v in rep["gait_counts"].items())),
        ("walking (res4) gait", _kinematics_line(rep["gait_kinematics"])),
        ("torque RMS", per_leg("rms", "N m")),
        ("torque peak", per_leg("peak", "N m")),
        ("int tau^2 dt per episode", per_leg("torque_energy", "N^2 m^2 s")),
        ("work int |tau w| dt", per_leg("mechanical_work", "J per episode")),
        ("cost of transport", "n/a (no episode moved forward)" if cot is None else f"{cot:.2f}"),
    ]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"  {k:<{width}}  {v}")


def _causes_text(counts: Dict[str, int], falls: int) -> str:
    held = [f"{name} {n}" for name, n in counts.items() if n]
    # a fall's last state may break two conditions at once (pitched and too low): counted under each
    several = "; some broke more than one" if sum(counts.values()) > falls else ""
    return f" (ended by: {', '.join(held)}{several})" if held else ""


def _kinematics_line(k: Dict[str, Any]) -> str:
    if not k["episodes"]:
        return "n/a (no res4 episode)"
    def fmt(value, spec):
        return "n/a" if value is None else format(value, spec)

    return (f"{k['episodes']} episodes: cadence {fmt(k['cadence'], '.2f')} steps/s, step length "
            f"{fmt(k['step_length'], '.3f')} m, foot clearance {fmt(k['foot_clearance'], '.4f')} m, "
            f"|pitch| {fmt(k['abs_pitch'], '.3f')} rad")
