"""Solver settings and foot collision geometry: MJX speed against physics accuracy, in one run.

    python benchmarks/solver_sweep.py                 # 1024 envs, iterations 1 2 4 x ls 2 4 8
    python benchmarks/solver_sweep.py --quick --json /tmp/sweep.json

Part 1, solver settings. For each (solver_iterations, solver_ls_iterations) the bare batched
`mjx.step` of `env_sps.py` (nominal model, `substeps` steps per agent step, random actions from
standing states) is compiled and all settings are timed in interleaved rounds, so their ratios
come from the same load. MuJoCo C (`mujoco.rollout`, all cores) is timed at the same settings.

Accuracy: the state each MJX setting reaches after the timed chunk (`steps_per_call` agent
steps from standing under random actions) is compared with MuJoCo C in float64 with a converged
solver (100 iterations, 50 line-search iterations, tolerance 1e-12) from the same start and
actions: the median and 90th percentile over envs of the torso position error (mm) and of the
largest joint angle error (degrees). The row for the converged C reference against itself at
the same settings (C at this setting vs converged C) separates what the settings cost from what
float32 MJX costs.

Part 2, foot geometry. The same model with each box foot's box-plane contact (MJX's
plane_convex, 4 manifold points) replaced by 4 small spheres at the sole's corners (sphere-plane
contacts, the same friction and softness: `env.foot_contacts=spheres`); bare mjx.step and the
full env step of both, timed interleaved at the default solver settings, and the spheres'
trajectories against the box feet's (both in converged C) as a measure of how much the change
alters the physics.
"""

from __future__ import annotations

import argparse
import copy
import itertools
import os
import sys
from typing import Dict, List, Optional, Sequence

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import common  # noqa: E402
import env_sps  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import bipedjax  # noqa: E402
from bipedjax.robot import SOLE_SPHERE_RADIUS  # noqa: E402
from bipedjax.config import Config  # noqa: E402

ITERATIONS = (1, 2, 4)
LS_ITERATIONS = (2, 4, 8)


def with_solver(iterations: int, ls_iterations: int) -> Config:
    """The default config at these solver settings."""
    return common.bench_config({"env.solver_iterations": iterations, "env.solver_ls_iterations": ls_iterations})


# ---------------------------------------------------------------------------------------------
# Accuracy against converged MuJoCo C
# ---------------------------------------------------------------------------------------------
def converged(mj_model: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of the model with a converged solver: the float64 reference."""
    m = copy.copy(mj_model)
    m.opt.iterations, m.opt.ls_iterations, m.opt.tolerance, m.opt.ls_tolerance = 100, 50, 1e-12, 1e-6
    return m


def c_final_qpos(mj_model: mujoco.MjModel, qpos0: np.ndarray, actions: np.ndarray, substeps: int) -> np.ndarray:
    """qpos after rolling out `actions` (steps, num_envs, nu) from `qpos0` in MuJoCo C."""
    runner = env_sps.CRollout(mj_model, qpos0, actions, substeps)
    try:
        with env_sps.quiet_mujoco_warnings():
            runner()
        final = runner.state[:, -1]
    finally:
        runner.close()
    # full-physics state layout: time, qpos, qvel, act, ...
    return np.array(final[:, 1:1 + mj_model.nq])


def c_blowup_fraction(mj_model: mujoco.MjModel, qpos0: np.ndarray, actions: np.ndarray, substeps: int,
                      max_qvel: float) -> float:
    """Fraction of envs whose MuJoCo C rollout blew up: non-finite or |qvel| > max_qvel, or reset
    by MuJoCo itself (it resets the data, time included, on a huge acceleration)."""
    runner = env_sps.CRollout(mj_model, qpos0, actions, substeps)
    try:
        with env_sps.quiet_mujoco_warnings():
            runner()
        states = runner.state  # (num_envs, nstep, nstate): time, qpos, qvel, ...
    finally:
        runner.close()
    nq, nv = mj_model.nq, mj_model.nv
    time_ = states[:, :, 0]
    qvel = states[:, :, 1 + nq:1 + nq + nv]
    reset = (np.diff(time_, axis=1) < 0).any(1)
    bad = ~np.isfinite(states).all((1, 2)) | (np.nan_to_num(np.abs(qvel), nan=np.inf).max((1, 2)) > max_qvel)
    return float((reset | bad).mean())


def qpos_errors(qpos: np.ndarray, reference: np.ndarray) -> Dict[str, float]:
    """Torso position error (mm) and largest hinge angle error (deg) per env: median and p90."""
    torso = np.linalg.norm(qpos[:, 0:3] - reference[:, 0:3], axis=1) * 1e3
    joints = np.degrees(np.max(np.abs(qpos[:, 7:13] - reference[:, 7:13]), axis=1))
    return {"torso_err_mm_median": float(np.median(torso)), "torso_err_mm_p90": float(np.percentile(torso, 90)),
            "joint_err_deg_median": float(np.median(joints)), "joint_err_deg_p90": float(np.percentile(joints, 90))}


# ---------------------------------------------------------------------------------------------
# Part 1
# ---------------------------------------------------------------------------------------------
def sweep_solver(num_envs: int, steps: int, repeats: int, iterations: Sequence[int], ls_iterations: Sequence[int],
                 seed: int = 0, stability_chunks: int = 10) -> List[Dict[str, object]]:
    base = bipedjax.BipedEnv(common.bench_config())
    substeps = base.config.env.substeps
    states = env_sps.standing_states(base, num_envs, seed)
    actions = env_sps.random_actions(num_envs, steps, seed + 1)
    data = states.pipeline_state
    qpos0 = np.asarray(data.qpos, np.float64)
    actions_np = np.asarray(actions)

    settings = list(itertools.product(iterations, ls_iterations))
    default = (base.config.env.solver_iterations, base.config.env.solver_ls_iterations)
    if default not in settings:  # the current default as the reference row
        settings.append(default)
    envs = {s: bipedjax.BipedEnv(with_solver(*s)) for s in settings}
    compiled, compile_s, mjx_final = {}, {}, {}
    for s, env in envs.items():
        common.log(f"[sweep] compiling iterations {s[0]} ls {s[1]} ...")
        compiled[s], compile_s[s] = common.compile_timed(env_sps.make_bare_chunk(env.mjx_model, substeps),
                                                         data, actions)
        mjx_final[s] = np.asarray(compiled[s](data, actions).qpos, np.float64)
    mjx_seconds = common.time_interleaved({s: (lambda c=compiled[s]: c(data, actions)) for s in settings}, repeats)

    c_runners = {s: env_sps.CRollout(envs[s].task.mj_model, qpos0, actions_np, substeps) for s in settings}
    try:
        c_seconds = common.time_interleaved(c_runners, repeats)
    finally:
        for r in c_runners.values():
            r.close()
    reference = c_final_qpos(converged(base.task.mj_model), qpos0, actions_np, substeps)

    # Stability: random actions for `stability_chunks` chunks in a row (2 s at the defaults) from
    # standing, no resets: robots fall and kick on the floor, the case that blows up a weak solver.
    max_qvel = base.config.env.max_qvel
    blown_mjx, blown_c = {}, {}
    chunk_actions = [env_sps.random_actions(num_envs, steps, seed + 10 + i) for i in range(stability_chunks)]
    long_actions = np.concatenate([np.asarray(a) for a in chunk_actions])  # (chunks * steps, num_envs, nu)
    for s in settings:
        common.log(f"[sweep] stability iterations {s[0]} ls {s[1]} ...")
        d, ever = data, np.zeros(num_envs, bool)
        for a in chunk_actions:
            d = compiled[s](d, a)
            q, v = np.asarray(d.qpos), np.asarray(d.qvel)
            ever |= ~np.isfinite(q).all(1) | ~np.isfinite(v).all(1) | (np.nan_to_num(np.abs(v), nan=np.inf).max(1) > max_qvel)
        blown_mjx[s] = float(ever.mean())
        blown_c[s] = c_blowup_fraction(envs[s].task.mj_model, qpos0, long_actions, substeps, max_qvel)

    mjx_steps = num_envs * steps * substeps
    rows = []
    for s in settings:
        c_at_setting = c_final_qpos(envs[s].task.mj_model, qpos0, actions_np, substeps)
        mjx_sps = mjx_steps / common.median(mjx_seconds[s])
        c_sps = c_runners[s].physics_steps / common.median(c_seconds[s])
        rows.append({
            "solver_iterations": s[0], "solver_ls_iterations": s[1], "num_envs": num_envs,
            "mjx_physics_sps": mjx_sps, "mjx_spread": common.spread(mjx_seconds[s]),
            "mujoco_c_physics_sps": c_sps, "mjx_over_mujoco_c": mjx_sps / c_sps,
            "compile_s": compile_s[s],
            "stability_seconds": stability_chunks * steps * base.config.env.control_dt,
            "mjx_blowup_fraction": blown_mjx[s], "c_blowup_fraction": blown_c[s],
            **{f"mjx_{k}": v for k, v in qpos_errors(mjx_final[s], reference).items()},
            **{f"c_{k}": v for k, v in qpos_errors(c_at_setting, reference).items()},
        })
    if default in mjx_seconds:
        t0 = common.median(mjx_seconds[default])
        for row, s in zip(rows, settings):
            row["speed_over_default"] = t0 / common.median(mjx_seconds[s])
    return rows


# ---------------------------------------------------------------------------------------------
# Part 2
# ---------------------------------------------------------------------------------------------
def compare_sphere_feet(num_envs: int, steps: int, repeats: int, seed: int = 0) -> Dict[str, object]:
    box = bipedjax.BipedEnv(common.bench_config())
    sphere = bipedjax.BipedEnv(common.bench_config({"env.foot_contacts": "spheres"}))
    substeps = box.config.env.substeps
    actions = env_sps.random_actions(num_envs, steps, seed + 1)
    programs, args = {}, {}
    for name, env in (("box", box), ("spheres", sphere)):
        states = env_sps.standing_states(env, num_envs, seed)
        common.log(f"[sweep] compiling {name} feet ...")
        programs[f"{name}_bare"], _ = common.compile_timed(env_sps.make_bare_chunk(env.mjx_model, substeps),
                                                           states.pipeline_state, actions)
        args[f"{name}_bare"] = (states.pipeline_state, actions)
        programs[f"{name}_env"], _ = common.compile_timed(env_sps.make_env_chunk(env), states, actions)
        args[f"{name}_env"] = (states, actions)
    seconds = common.time_interleaved({k: (lambda c=c, a=args[k]: c(*a)) for k, c in programs.items()}, repeats)
    mjx_steps = num_envs * steps * substeps
    sps = {k: mjx_steps / common.median(v) for k, v in seconds.items()}

    # physics change: converged C, spheres vs box, same starts and actions (both stand at the same z)
    qpos0 = np.asarray(env_sps.standing_states(box, num_envs, seed).pipeline_state.qpos, np.float64)
    actions_np = np.asarray(actions)
    ref_box = c_final_qpos(converged(box.task.mj_model), qpos0, actions_np, substeps)
    ref_sph = c_final_qpos(converged(sphere.task.mj_model), qpos0, actions_np, substeps)
    mjx_box = np.asarray(programs["box_bare"](*args["box_bare"]).qpos, np.float64)
    rest = standing_rest_height(box.task.mj_model, qpos0[0]), standing_rest_height(sphere.task.mj_model, qpos0[0])
    return {
        "num_envs": num_envs, "foot_contacts": "spheres", "sphere_radius": SOLE_SPHERE_RADIUS,
        "contacts": {"box": int(box.task.mj_model.npair) * 4, "spheres": int(sphere.task.mj_model.npair)},
        **{f"{k}_physics_sps": v for k, v in sps.items()},
        "bare_speedup": sps["spheres_bare"] / sps["box_bare"],
        "env_speedup": sps["spheres_env"] / sps["box_env"],
        "spread": {k: common.spread(v) for k, v in seconds.items()},
        "spheres_vs_box_converged_c": qpos_errors(ref_sph, ref_box),
        "for_scale_box_mjx_default_vs_converged_c": qpos_errors(mjx_box, ref_box),
        "rest_torso_height_m": {"box": rest[0], "spheres": rest[1]},
    }


def standing_rest_height(mj_model: mujoco.MjModel, qpos: np.ndarray, seconds: float = 0.5) -> float:
    """Torso height after settling passively for `seconds` from the standing pose (MuJoCo C)."""
    d = mujoco.MjData(mj_model)
    d.qpos[:] = qpos
    mujoco.mj_step(mj_model, d, nstep=int(round(seconds / mj_model.opt.timestep)))
    return float(d.qpos[2])


# ---------------------------------------------------------------------------------------------
def main(argv: Optional[Sequence[str]] = None) -> Dict[str, object]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, default=None, help="batch (default 1024, quick 32)")
    p.add_argument("--steps-per-call", type=int, default=8)
    p.add_argument("--repeats", type=int, default=None, help="default 5, quick 3")
    p.add_argument("--iterations", type=int, nargs="+", default=None)
    p.add_argument("--ls-iterations", type=int, nargs="+", default=None)
    p.add_argument("--skip-feet", action="store_true", help="only the solver sweep")
    p.add_argument("--skip-solver", action="store_true", help="only the foot geometry comparison")
    p.add_argument("--quick", action="store_true", help="tiny: 32 envs, iterations 1 2 x ls 4")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    n = args.num_envs or (32 if args.quick else 1024)
    repeats = args.repeats or (3 if args.quick else 5)
    its = args.iterations or ((1, 2) if args.quick else ITERATIONS)
    ls = args.ls_iterations or ((4,) if args.quick else LS_ITERATIONS)
    result = {"machine": common.machine_info(), "versions": common.versions(),
              "settings": {"num_envs": n, "steps_per_call": args.steps_per_call, "repeats": repeats,
                           "default_solver": [Config().env.solver_iterations, Config().env.solver_ls_iterations]}}
    if not args.skip_solver:
        rows = sweep_solver(n, args.steps_per_call, repeats, its, ls)
        result["solver"] = rows
        print(f"MJX physics steps/s at {n} envs (bare mjx.step), MuJoCo C rollout on all cores, and the state error "
              f"after {args.steps_per_call} agent steps of random actions against converged float64 MuJoCo C:")
        print(common.markdown_table(
            ["iterations", "ls_iterations", "MJX phys/s", "vs default", "C phys/s", "MJX/C",
             "MJX torso err mm (med/p90)", "MJX joint err deg (med/p90)", "C torso err mm (med/p90)",
             "blown up MJX / C"],
            [[r["solver_iterations"], r["solver_ls_iterations"], r["mjx_physics_sps"], r.get("speed_over_default"),
              r["mujoco_c_physics_sps"], r["mjx_over_mujoco_c"],
              f"{r['mjx_torso_err_mm_median']:.2f} / {r['mjx_torso_err_mm_p90']:.2f}",
              f"{r['mjx_joint_err_deg_median']:.2f} / {r['mjx_joint_err_deg_p90']:.2f}",
              f"{r['c_torso_err_mm_median']:.2f} / {r['c_torso_err_mm_p90']:.2f}",
              f"{r['mjx_blowup_fraction']:.3f} / {r['c_blowup_fraction']:.3f}"] for r in rows]))
        print(f"(blown up: fraction of envs that went non-finite, past |qvel| {Config().env.max_qvel}, or were reset "
              f"by MuJoCo, in {rows[0]['stability_seconds']:.1f} s of random actions from standing without resets)")
        print()
    if not args.skip_feet:
        feet = compare_sphere_feet(n, args.steps_per_call, repeats)
        result["feet"] = feet
        e = feet["spheres_vs_box_converged_c"]
        s = feet["for_scale_box_mjx_default_vs_converged_c"]
        print(f"Foot collision geometry at {n} envs (default solver settings):")
        print(common.markdown_table(
            ["feet", "contacts", "bare mjx.step phys/s", "env step phys/s"],
            [["box (plane_convex)", feet["contacts"]["box"], feet["box_bare_physics_sps"], feet["box_env_physics_sps"]],
             ["4 corner spheres", feet["contacts"]["spheres"], feet["spheres_bare_physics_sps"],
              feet["spheres_env_physics_sps"]]]))
        print(f"spheres/box speed: bare {feet['bare_speedup']:.3f}x, env {feet['env_speedup']:.3f}x; "
              f"spheres vs box (converged C) after {args.steps_per_call} agent steps: torso {e['torso_err_mm_median']:.2f} mm "
              f"median / {e['torso_err_mm_p90']:.2f} p90, joints {e['joint_err_deg_median']:.2f} deg / "
              f"{e['joint_err_deg_p90']:.2f}; for scale, box MJX default vs converged C: torso "
              f"{s['torso_err_mm_median']:.2f} / {s['torso_err_mm_p90']:.2f} mm; rest torso height "
              f"box {feet['rest_torso_height_m']['box']:.4f} m, spheres {feet['rest_torso_height_m']['spheres']:.4f} m")
    if args.json:
        common.write_json(args.json, result)
        common.log(f"[sweep] wrote {args.json}")
    return result


if __name__ == "__main__":
    main()
