"""Physics throughput: bare batched `mjx.step`, the full env step, and MuJoCo C, in one run.

    python benchmarks/env_sps.py                      # num_envs 64 256 1024 4096: results/env_sps/env_sps.*
    python benchmarks/env_sps.py --num-envs 1024 --profile   # + where the env's extra time goes: env_profile_1024.*
    python benchmarks/env_sps.py --quick --json /tmp/env_sps.json   # --quick writes only what it is told to

Lines (same model, same solver settings, same random actions, same standing start states):
  bare_mjx   `jax.vmap` of `substeps` x `mjx.step(model, data)` on the nominal model, nothing else.
  env        `jax.vmap(env.step)`: the same physics under each env's own randomized model fields,
             plus observations, reward terms, termination, the blow-up check and auto-reset.
  mujoco_c   MuJoCo's C engine via `mujoco.rollout` on all cores (one MjData per thread), the
             same MjModel (float64), the same actions held for `substeps` physics steps.
  mj_step    (run.py) one MjData stepped from Python with `mj_step(m, d, nstep=substeps)` per
             agent step, single-threaded: how a Gymnasium env steps MuJoCo.

How it is timed. Each timed call runs `--steps-per-call` agent steps (a `lax.scan` inside one
jitted program for MJX, one `rollout` call for C) from the same batch of standing states drawn
by `env.reset` (knees bent, feet flat, each env with its own sampled physics), with uniform
random actions in [-1, 1]. Restarting every call from standing states keeps the robots on their
feet or falling, never lying still on the floor (random actions topple the robot in well under
a second), and gives both MJX lines the same physics to do. The scan keeps Python dispatch out
of the figure, as in a training chunk. The lines are timed in interleaved rounds after a warm-up
compile, each call ended by `block_until_ready`; figures are medians of `--repeats` rounds.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from typing import Callable, Dict, List, NamedTuple, Optional, Sequence

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import common  # noqa: E402  (imports bipedjax quietly before mujoco.mjx)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import mjx, rollout  # noqa: E402

import bipedjax  # noqa: E402
from bipedjax.envs.randomize import apply_params  # noqa: E402
from bipedjax.envs.robot import ACTION_SIZE  # noqa: E402

DEFAULT_NUM_ENVS = (64, 256, 1024, 4096)


# ---------------------------------------------------------------------------------------------
# Inputs
# ---------------------------------------------------------------------------------------------
def standing_states(env: bipedjax.BipedEnv, num_envs: int, seed: int = 0):
    """A batch of env states fresh from `env.reset`: standing, each with its own physics."""
    keys = jax.random.split(jax.random.PRNGKey(seed), num_envs)
    return jax.block_until_ready(jax.jit(jax.vmap(env.reset))(keys))


def random_actions(num_envs: int, steps: int, seed: int = 1) -> jax.Array:
    """Uniform random normalized torques. Returns (steps, num_envs, 6)."""
    return jax.random.uniform(jax.random.PRNGKey(seed), (steps, num_envs, ACTION_SIZE),
                              jnp.float32, -1.0, 1.0)


# ---------------------------------------------------------------------------------------------
# MJX programs
# ---------------------------------------------------------------------------------------------
def make_bare_chunk(mjx_model: mjx.Model, substeps: int, per_env_model: Optional[Callable] = None):
    """jit fn(data, actions (steps, num_envs, nu)) -> data: `substeps` mjx.steps per action.

    With `per_env_model(params) -> model` (and `params` passed as a third argument) each env
    steps its own model, as the env does; without it every env steps the one nominal model.
    """

    def agent_step(d, u, params=None):
        m = mjx_model if per_env_model is None else per_env_model(params)
        return jax.lax.fori_loop(0, substeps, lambda _, x: mjx.step(m, x), d.replace(ctrl=u))

    def chunk(data, actions, params=None):
        def body(d, u):
            if params is None:
                return jax.vmap(agent_step)(d, u), None
            return jax.vmap(agent_step)(d, u, params), None

        return jax.lax.scan(body, data, actions)[0]

    return jax.jit(chunk)


def make_env_chunk(env: bipedjax.BipedEnv):
    """jit fn(state, actions (steps, num_envs, 6)) -> state: `jax.vmap(env.step)` per action."""
    step = jax.vmap(env.step)

    def chunk(state, actions):
        return jax.lax.scan(lambda s, u: (step(s, u), None), state, actions)[0]

    return jax.jit(chunk)


# ---------------------------------------------------------------------------------------------
# MuJoCo C
# ---------------------------------------------------------------------------------------------
STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


def c_initial_states(mj_model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """Full physics states (num_envs, nstate) of MjData at these qpos, at rest."""
    d = mujoco.MjData(mj_model)
    size = mujoco.mj_stateSize(mj_model, STATE_SPEC)
    out = np.empty((len(qpos), size))
    for i, q in enumerate(qpos):
        mujoco.mj_resetData(mj_model, d)
        d.qpos[:] = q
        mujoco.mj_forward(mj_model, d)
        mujoco.mj_getState(mj_model, d, out[i], STATE_SPEC)
    return out


class quiet_mujoco_warnings:
    """Count MuJoCo's warnings instead of printing them (and appending to MUJOCO_LOG.TXT): random
    actions at a weak solver setting make MuJoCo C warn about, and reset, unstable envs."""

    def __init__(self):
        self.count = 0

    def _warn(self, message):
        self.count += 1

    def __enter__(self):
        self._previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(self._warn)
        return self

    def __exit__(self, *exc):
        mujoco.set_mju_user_warning(self._previous)
        return False


class CRollout:
    """`mujoco.rollout` of a batch on `nthread` threads with preallocated inputs and outputs."""

    def __init__(self, mj_model: mujoco.MjModel, qpos: np.ndarray, actions: np.ndarray, substeps: int,
                 nthread: Optional[int] = None):
        self.model = mj_model
        self.nthread = nthread or os.cpu_count() or 1
        self.pool = rollout.Rollout(nthread=self.nthread)
        self.datas = [mujoco.MjData(mj_model) for _ in range(self.nthread)]
        self.initial_state = c_initial_states(mj_model, qpos)
        # (steps, num_envs, nu) agent actions -> (num_envs, steps * substeps, nu) physics controls
        self.control = np.ascontiguousarray(np.repeat(np.swapaxes(actions, 0, 1), substeps, axis=1), np.float64)
        self.nstep = self.control.shape[1]
        self.state = np.empty((len(qpos), self.nstep, self.initial_state.shape[1]))
        self.physics_steps = len(qpos) * self.nstep
        self.warnings = 0  # MuJoCo's instability warnings (it resets such an env) over all calls

    def __call__(self):
        with quiet_mujoco_warnings() as w:
            self.pool.rollout(self.model, self.datas, self.initial_state, self.control, nstep=self.nstep,
                              state=self.state)
        self.warnings += w.count
        return None

    def close(self):
        self.pool.close()


class CStepLoop:
    """Single-threaded MuJoCo C from Python: `mj_step(m, d, nstep=substeps)` per agent step, env
    after env (at most `max_envs` of the batch, to bound the time)."""

    def __init__(self, mj_model: mujoco.MjModel, qpos: np.ndarray, actions: np.ndarray, substeps: int,
                 max_envs: int = 8):
        self.model = mj_model
        self.data = mujoco.MjData(mj_model)
        self.qpos = np.asarray(qpos[:max_envs], np.float64)
        self.actions = np.asarray(actions[:, :max_envs], np.float64)  # (steps, envs, nu)
        self.substeps = substeps
        self.physics_steps = self.actions.shape[0] * self.actions.shape[1] * substeps

    def __call__(self):
        m, d = self.model, self.data
        for i, q in enumerate(self.qpos):
            mujoco.mj_resetData(m, d)
            d.qpos[:] = q
            for u in self.actions[:, i]:
                d.ctrl[:] = u
                mujoco.mj_step(m, d, nstep=self.substeps)
        return None


# ---------------------------------------------------------------------------------------------
# The measurement
# ---------------------------------------------------------------------------------------------
class EnvProgram(NamedTuple):
    """The env line's compiled program and the arguments it was timed on, for a caller that
    times the same program again (run.py --quick's training part)."""

    program: object  # jax.stages.Compiled: (states, actions) -> states
    states: object  # the batch of standing env states
    actions: jax.Array  # (steps_per_call, num_envs, 6)
    compile_s: float


class Batch(NamedTuple):
    """What `measure_batch` returns: the row of figures (JSON data) and the env line's program
    (None without the env line)."""

    row: Dict[str, object]
    env_program: Optional[EnvProgram]


@dataclasses.dataclass
class Lines:
    """Which lines to time."""

    bare_mjx: bool = True
    env: bool = True
    mujoco_c: bool = True
    mj_step: bool = False


def measure_batch(env: bipedjax.BipedEnv, num_envs: int, steps_per_call: int, repeats: int,
                  lines: Lines = Lines(), nthread: Optional[int] = None, seed: int = 0) -> Batch:
    """One row: physics and agent steps/s of each line at this batch, timed interleaved, with
    each line's raw seconds per timed call (`<line>_seconds`); and the env line's program."""
    substeps = env.config.env.substeps
    states = standing_states(env, num_envs, seed)
    actions = random_actions(num_envs, steps_per_call, seed + 1)
    row: Dict[str, object] = {"num_envs": num_envs, "steps_per_call": steps_per_call, "substeps": substeps}
    thunks: Dict[str, Callable[[], object]] = {}
    physics_steps: Dict[str, int] = {}
    mjx_steps = num_envs * steps_per_call * substeps
    closers = []
    env_program = None

    if lines.bare_mjx:
        bare_c, row["bare_mjx_compile_s"] = common.compile_timed(make_bare_chunk(env.mjx_model, substeps),
                                                                 states.pipeline_state, actions)
        thunks["bare_mjx"] = lambda: bare_c(states.pipeline_state, actions)
        physics_steps["bare_mjx"] = mjx_steps
    if lines.env:
        env_c, row["env_compile_s"] = common.compile_timed(make_env_chunk(env), states, actions)
        thunks["env"] = lambda: env_c(states, actions)
        physics_steps["env"] = mjx_steps
        env_program = EnvProgram(env_c, states, actions, row["env_compile_s"])
    qpos = np.asarray(states.pipeline_state.qpos, np.float64)
    actions_np = np.asarray(actions)
    if lines.mujoco_c:
        c = CRollout(env.task.mj_model, qpos, actions_np, substeps, nthread)
        closers.append(c.close)
        row["mujoco_c_threads"] = c.nthread
        thunks["mujoco_c"] = c
        physics_steps["mujoco_c"] = c.physics_steps
    if lines.mj_step:
        loop = CStepLoop(env.task.mj_model, qpos, actions_np, substeps)
        thunks["mj_step"] = loop
        physics_steps["mj_step"] = loop.physics_steps

    try:
        seconds = common.time_interleaved(thunks, repeats)
    finally:
        for close in closers:
            close()
    if lines.mujoco_c:
        row["mujoco_c_warnings"] = thunks["mujoco_c"].warnings
    for name, secs in seconds.items():
        sps = physics_steps[name] / common.median(secs)
        row[f"{_key(name)}_physics_sps"] = sps
        row[f"{_key(name)}_agent_sps"] = sps / substeps
        row[f"{_key(name)}_spread"] = common.spread(secs)
        row[f"{_key(name)}_seconds"] = [round(x, 6) for x in secs]
    if lines.bare_mjx and lines.env:
        # The cost of everything the env adds, as a ratio of times; also per interleaved round.
        row["env_over_bare_time"] = common.median(seconds["env"]) / common.median(seconds["bare_mjx"])
        row["env_over_bare_time_paired"] = common.median(
            [e / b for e, b in zip(seconds["env"], seconds["bare_mjx"])])
        # fastest rounds: the least disturbed by other jobs on a shared machine
        row["env_over_bare_time_min"] = min(seconds["env"]) / min(seconds["bare_mjx"])
        row["env_over_bare_sps"] = row["env_physics_sps"] / row["bare_mjx_physics_sps"]
    if lines.mujoco_c:
        for name in ("bare_mjx", "env", "mj_step"):
            if name in seconds:
                row[f"{_key(name)}_over_mujoco_c"] = row[f"{_key(name)}_physics_sps"] / row["mujoco_c_physics_sps"]
    return Batch(row, env_program)


def _key(line: str) -> str:
    return {"mj_step": "mujoco_c_1thread"}.get(line, line)


def settings(env: bipedjax.BipedEnv, steps_per_call: int, repeats: int) -> Dict[str, object]:
    m = env.task.mj_model
    return {
        "model": env.config.env.model_path,  # relative to the checkout unless the run named another file
        "physics_dt": float(m.opt.timestep),
        "substeps": env.config.env.substeps,
        "solver": mujoco.mjtSolver(m.opt.solver).name,
        "solver_iterations": int(m.opt.iterations),
        "solver_ls_iterations": int(m.opt.ls_iterations),
        "integrator": mujoco.mjtIntegrator(m.opt.integrator).name,
        "cone": mujoco.mjtCone(m.opt.cone).name,
        "contact_pairs": int(m.npair),
        "randomize_stds": dict(env.config.randomize.stds),
        "steps_per_call": steps_per_call,
        "repeats": repeats,
        "actions": "uniform random in [-1, 1], held for substeps physics steps",
        "start_states": "env.reset (standing), the same batch at every timed call",
        "mjx_dtype": "float32",
        "mujoco_c_dtype": "float64",
        "jax_compilation_cache_dir": jax.config.jax_compilation_cache_dir,
    }


# ---------------------------------------------------------------------------------------------
# Where the env's extra time goes
# ---------------------------------------------------------------------------------------------
def profile_env(env: bipedjax.BipedEnv, num_envs: int, steps_per_call: int, repeats: int, seed: int = 0):
    """Time variants that add the env's parts one by one onto bare mjx.step, interleaved.

    bare_mjx          nominal model, mjx.step only
    bare_per_env      + each env's randomized model fields (`apply_params` inside the vmap)
    env_no_reset      the env step with auto_reset=False (+ obs, rewards, termination, blow-up)
    env               the full env step (+ auto-reset: a fresh reset computed and selected per step)
    env_no_noise      the full env step without parameter noise (randomize.stds {}: factors 1, still per env)
    Also XLA's cost analysis (flops, bytes accessed) of each compiled program.
    """
    substeps = env.config.env.substeps
    states = standing_states(env, num_envs, seed)
    actions = random_actions(num_envs, steps_per_call, seed + 1)
    env_quiet = bipedjax.BipedEnv(common.bench_config({"randomize.stds": {}}, base=env.config))
    states_quiet = standing_states(env_quiet, num_envs, seed)
    programs = {
        "bare_mjx": (make_bare_chunk(env.mjx_model, substeps), (states.pipeline_state, actions)),
        "bare_per_env": (make_bare_chunk(env.mjx_model, substeps,
                                         lambda p: apply_params(env.mjx_model, env.task.nominal, p)),
                         (states.pipeline_state, actions, states.info["params"])),
        "env_no_reset": (make_env_chunk(bipedjax.BipedEnv(env.config, auto_reset=False)), (states, actions)),
        "env": (make_env_chunk(env), (states, actions)),
        "env_no_noise": (make_env_chunk(env_quiet), (states_quiet, actions)),
    }
    compiled, costs = {}, {}
    for name, (fn, args) in programs.items():
        compiled[name], compile_s = common.compile_timed(fn, *args)
        costs[name] = {"compile_s": compile_s, **_cost(compiled[name])}
    thunks = {name: (lambda c=compiled[name], a=args: c(*a)) for name, (_, args) in programs.items()}
    seconds = common.time_interleaved(thunks, repeats)
    base = common.median(seconds["bare_mjx"])
    steps = num_envs * steps_per_call * substeps
    out = []
    for name, secs in seconds.items():
        out.append({"variant": name, "physics_sps": steps / common.median(secs),
                    "time_over_bare": common.median(secs) / base,
                    "time_over_bare_paired": common.median([s / b for s, b in zip(secs, seconds["bare_mjx"])]),
                    **costs[name]})
    return out


def profile_stages(env: bipedjax.BipedEnv, num_envs: int, repeats: int, seed: int = 0):
    """Seconds of one physics step, split by mjx.step's stages (cumulative prefixes, timed
    interleaved on the same standing batch; the shares are differences of prefixes)."""
    from mujoco.mjx._src import forward as fwd
    from mujoco.mjx._src import solver

    m = env.mjx_model
    states = standing_states(env, num_envs, seed)
    data = states.pipeline_state.replace(ctrl=random_actions(num_envs, 1, seed + 1)[0])
    # one step first, so warm starts and contacts are those of a running simulation
    data = jax.jit(jax.vmap(lambda d: mjx.step(m, d)))(data)

    stages = [
        ("position (kinematics, com, crb, factor_m, collision, constraints)", fwd.fwd_position),
        ("velocity (com_vel, passive, rne)", fwd.fwd_velocity),
        ("actuation + acceleration", lambda mm, d: fwd.fwd_acceleration(mm, fwd.fwd_actuation(mm, d))),
        ("solver (Newton)", solver.solve),
        ("integrate (implicitfast)", fwd.implicit),
    ]
    sub = ["kinematics, com, crb, factor_m", "collision", "make_constraint"]

    def prefix(k):
        def f(d):
            for _, stage in stages[:k]:
                d = stage(m, d)
            return d
        return jax.jit(jax.vmap(f))

    fns = {f"upto_{k}": prefix(k) for k in range(1, len(stages) + 1)}
    from mujoco.mjx._src import collision_driver, constraint

    def pos_parts(k):
        def f(d):
            d = _smooth_prefix(m, d)
            if k >= 2:
                d = collision_driver.collision(m, d)
            if k >= 3:
                d = constraint.make_constraint(m, d)
            return d
        return jax.jit(jax.vmap(f))

    for k in range(1, 4):
        fns[f"pos_{k}"] = pos_parts(k)
    thunks = {name: (lambda f=f: f(data)) for name, f in fns.items()}
    seconds = {k: common.median(v) for k, v in common.time_interleaved(thunks, repeats).items()}
    rows, prev = [], 0.0
    total = seconds[f"upto_{len(stages)}"]
    for k, (name, _) in enumerate(stages, 1):
        t = seconds[f"upto_{k}"]
        rows.append({"stage": name, "seconds_per_step": t - prev, "share": (t - prev) / total})
        prev = t
    prev = 0.0
    for k, name in enumerate(sub, 1):
        t = seconds[f"pos_{k}"]
        rows.append({"stage": f"  position: {name}", "seconds_per_step": t - prev, "share": (t - prev) / total})
        prev = t
    return {"num_envs": num_envs, "seconds_per_physics_step": total, "stages": rows}


def _smooth_prefix(m, d):
    from mujoco.mjx._src import smooth

    for f in (smooth.kinematics, smooth.com_pos, smooth.camlight, smooth.tendon, smooth.crb,
              smooth.tendon_armature, smooth.factor_m):
        d = f(m, d)
    return d


def _cost(compiled) -> Dict[str, float]:
    try:
        cost = compiled.cost_analysis()
        if isinstance(cost, (list, tuple)):
            cost = cost[0]
        return {"flops": float(cost.get("flops", float("nan"))),
                "bytes_accessed": float(cost.get("bytes accessed", float("nan")))}
    except Exception:  # cost analysis is best effort: not every backend offers it
        return {}


# ---------------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------------
def table(rows: Sequence[Dict[str, object]]) -> str:
    header = ["num_envs", "bare mjx.step phys/s", "env phys/s", "env agent/s", "env/bare (time)",
              "MuJoCo C rollout phys/s", "bare MJX/C", "env MJX/C"]
    body = [[r["num_envs"], r.get("bare_mjx_physics_sps"), r.get("env_physics_sps"), r.get("env_agent_sps"),
             r.get("env_over_bare_time"), r.get("mujoco_c_physics_sps"), r.get("bare_mjx_over_mujoco_c"),
             r.get("env_over_mujoco_c")] for r in rows]
    return common.markdown_table(header, body)


def verdict(rows: Sequence[Dict[str, object]], target: float = 1.10) -> List[str]:
    out = []
    for r in rows:
        if "env_over_bare_time" in r:
            t = r["env_over_bare_time"]
            out.append(f"num_envs {r['num_envs']}: env step takes {t:.3f}x the time of bare mjx.step "
                       f"(paired rounds {r['env_over_bare_time_paired']:.3f}x, fastest rounds "
                       f"{r['env_over_bare_time_min']:.3f}x): target <= {target:.2f}x "
                       f"{'holds' if t <= target else 'MISSED'}")
    return out


def markdown(result: Dict[str, object]) -> str:
    """The table, the verdict lines and, with --profile, the variants' and stages' tables."""
    out = [table(result["rows"]), "", *verdict(result["rows"])]
    if "profile" in result:
        out += ["", common.markdown_table(
            ["variant", "physics/s", "time / bare", "time / bare (paired)", "GFLOP per call", "compile s"],
            [[v["variant"], v["physics_sps"], v["time_over_bare"], v["time_over_bare_paired"],
              v.get("flops", float("nan")) / 1e9, v["compile_s"]] for v in result["profile"]])]
        st = result["stages"]
        out += ["", f"mjx.step stages at num_envs {st['num_envs']} (one physics step "
                    f"{st['seconds_per_physics_step'] * 1e3:.2f} ms for the batch):",
                common.markdown_table(["stage", "ms per step", "share"],
                                      [[s["stage"], s["seconds_per_step"] * 1e3, s["share"]] for s in st["stages"]])]
    return "\n".join(out)


def main(argv: Optional[Sequence[str]] = None) -> Dict[str, object]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, nargs="+", default=None, help="batch sizes (default 64 256 1024 4096)")
    p.add_argument("--steps-per-call", type=int, default=None, help=f"agent steps per timed call (default 8, quick {common.QUICK_STEPS_PER_CALL})")
    p.add_argument("--repeats", type=int, default=None, help="timed rounds, the median is reported (default 5, quick 3)")
    p.add_argument("--threads", type=int, default=None, help="mujoco.rollout threads (default: all cores)")
    p.add_argument("--model", default=None, help="another MJCF file (env.model_path; its <option> holds the solver's settings)")
    p.add_argument("--profile", action="store_true",
                   help="also time env variants and mjx.step's stages at the largest batch")
    p.add_argument("--quick", action="store_true", help=f"tiny run: num_envs {common.QUICK_NUM_ENVS}, 3 repeats")
    p.add_argument("--json", default=None, help="write the figures as JSON here (default: results/env_sps/env_sps.json, "
                                                "with --profile env_profile_<num_envs>.json; --quick: none)")
    p.add_argument("--md", default=None, help="write the tables here (default: beside the default JSON)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)

    num_envs = args.num_envs or (common.QUICK_NUM_ENVS if args.quick else DEFAULT_NUM_ENVS)
    steps = args.steps_per_call or (common.QUICK_STEPS_PER_CALL if args.quick else 8)
    repeats = args.repeats or (3 if args.quick else 5)
    if not args.quick:
        stem = common.results_dir("env_sps") / (f"env_profile_{max(num_envs)}" if args.profile else "env_sps")
        args.json = args.json or str(stem.with_suffix(".json"))
        args.md = args.md or str(stem.with_suffix(".md"))
    env = bipedjax.BipedEnv(common.bench_config({
        "env.model_path": os.path.abspath(args.model) if args.model is not None else None}))

    machine = common.machine_info()
    rows = []
    for n in num_envs:
        common.log(f"[env_sps] num_envs {n} ...")
        rows.append(measure_batch(env, n, steps, repeats, nthread=args.threads, seed=args.seed).row)
        common.log(f"[env_sps]   bare {rows[-1]['bare_mjx_physics_sps']:,.0f}  env {rows[-1]['env_physics_sps']:,.0f}"
                   f"  C {rows[-1]['mujoco_c_physics_sps']:,.0f} physics steps/s")
    result = {"machine": machine, "versions": common.versions(), "settings": settings(env, steps, repeats),
              "rows": rows}
    if args.profile:
        n = max(num_envs)
        common.log(f"[env_sps] profiling at num_envs {n} ...")
        result["profile"] = profile_env(env, n, steps, repeats, args.seed)
        result["stages"] = profile_stages(env, n, max(repeats, 5), args.seed)
    common.write_outputs("env_sps", result, markdown(result), args.json, args.md)
    return result


if __name__ == "__main__":
    main()
