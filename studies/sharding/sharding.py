"""Does splitting the work over the CPU's cores pay? MJX physics and a training iteration's two
halves on one XLA host device against several, in one run.

    python studies/sharding/sharding.py             # 1 device and one per core; writes nothing
    python studies/sharding/sharding.py --json studies/sharding/sharding.json --md studies/sharding/sharding.md
    python studies/sharding/sharding.py --devices 1 2 4 --num-envs 1024 --env-sizes 64 256
    python studies/sharding/sharding.py --quick     # a smoke run at tiny sizes

This script merges two earlier ones: `shard_sps.py` (now the physics part) and `shard_probe.py`
(issue 13's probe, now the probe part); their committed results were merged into the one pair
`sharding.{json,md}`, each part keeping the machine and versions of its own run. The product
benchmark `benchmarks/modes.py` supersedes it (the training program's layouts on the mesh) and
keeps its physics rows: the timing with the cores busy and the physics part are modes.py's
(`modes.time_with_cores`, `modes.measure_physics`), imported from there.

XLA:CPU runs one `mjx.step` program mostly on one thread (the process's CPU time is ~1-1.5x its
wall time), while `mujoco.rollout` keeps every core busy. A process sees several XLA host devices
only when `--xla_force_host_platform_device_count` is set before jax starts, so each device count
of `--devices` runs in a fresh subprocess of this script with that flag:

  physics  (in the subprocess with the most devices, when it has more than one) the jitted chunks
           of env_sps.py, bare `mjx.step` and the full env step, on device 0 alone and with the
           env axis sharded over all devices (`NamedSharding`; no communication: every env is
           independent), and MuJoCo C (`mujoco.rollout`, all cores), at each `--num-envs`:
           physics steps/s, all lines timed interleaved.
  probe    (in every subprocess) the two halves of a training iteration under `shard_map` over a
           1-D mesh of the devices:
             env     20 batched `BipedEnv.step`s, the envs split along the mesh (`--env-sizes`)
             update  16 updates of the default minibatch and networks by `--algo`'s learner
                     (DDPG by default, as the committed probe), data-parallel: each device takes
                     batch/devices rows and the gradients are averaged with `lax.pmean` before
                     Adam (parameters replicated), as a sharded trainer would run them
           and the estimate of a training iteration at the defaults: env(first env size) +
           `train.updates_per_step` updates. The learner is the training program's
           (`training_learner(config, grad_axis)`), whose optimizers average the gradients over
           the mesh axis, as in data-parallel training.

Each program is compiled first (`common.compile_timed`), called once untimed, then timed over
`--repeats` calls ended by block_until_ready (medians; raw seconds in the JSON). "Cores busy" is
the process's CPU seconds over the wall seconds of a timed call (median over the calls).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Dict, Optional, Sequence

# the benchmarks' shared pieces (benchmarks/common.py, env_sps.py, modes.py)
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from modes import measure_physics, physics_markdown, time_with_cores  # noqa: E402

PHYSICS_NUM_ENVS = (256, 1024, 4096)
ENV_SIZES = (64, 256, 1024)
ENV_STEPS = 20
UPDATES = 16
QUICK = {"num_envs": [32], "env_sizes": [32], "steps_per_call": 2, "repeats": 3}
"""--quick sizes: a smoke run, its timings are not figures."""


# ---------------------------------------------------------------------------------------------
# Inside a subprocess with `devices` XLA host devices
# ---------------------------------------------------------------------------------------------
def probe(env_sizes: Sequence[int], repeats: int, algo: str) -> Dict[str, Any]:
    """The probe at this process's device count: the env half and the update half under shard_map."""
    import common
    import jax
    import jax.numpy as jnp
    import numpy as np
    from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

    from bipedjax.envs.env import BipedEnv
    from bipedjax.envs.robot import ACTION_SIZE
    from bipedjax.training.program import training_learner

    mesh = Mesh(np.array(jax.devices()), ("d",))
    config = common.bench_config({"agent.algo": algo})
    out: Dict[str, Any] = {"devices": len(jax.devices()), "env": [], "update": {}}

    env = BipedEnv(config)
    for n in env_sizes:
        state = jax.jit(jax.vmap(env.reset), out_shardings=NamedSharding(mesh, P("d")))(
            jax.random.split(jax.random.PRNGKey(0), n))
        actions = jax.device_put(jnp.zeros((ENV_STEPS, n, ACTION_SIZE)), NamedSharding(mesh, P(None, "d")))

        def steps(s, a):
            return jax.lax.scan(lambda s, a_t: (jax.vmap(env.step)(s, a_t), None), s, a)[0]

        f, compile_s = common.compile_timed(
            jax.jit(jax.shard_map(steps, mesh=mesh, in_specs=(P("d"), P(None, "d")), out_specs=P("d"),
                                  check_vma=False)), state, actions)
        t = time_with_cores({"env": lambda: f(state, actions)}, repeats)["env"]
        out["env"].append({"num_envs": n, "env_steps": ENV_STEPS, "agent_sps": ENV_STEPS * n / common.median(t.seconds),
                           "cores_busy": t.cores_busy, "seconds": t.seconds, "compile_s": compile_s})

    learner = training_learner(config, grad_axis="d")  # its optimizers average the gradients over the mesh first
    agent = learner.init(jax.random.PRNGKey(0))
    b = config.agent.batch_size
    batch = jax.device_put(common.random_transitions(b, seed=1), NamedSharding(mesh, P("d")))

    def updates(state, batch):
        return jax.lax.scan(lambda s, _: learner.update(s, batch, jax.random.PRNGKey(0)), state, None, length=UPDATES)

    g, compile_s = common.compile_timed(
        jax.jit(jax.shard_map(updates, mesh=mesh, in_specs=(P(), P("d")), out_specs=(P(), P()), check_vma=False)),
        agent, batch)
    t = time_with_cores({"update": lambda: g(agent, batch)}, repeats)["update"]
    out["update"] = {"algo": algo, "batch_size": b, "updates": UPDATES,
                     "ms_per_update": 1e3 * common.median(t.seconds) / UPDATES, "cores_busy": t.cores_busy,
                     "seconds": t.seconds, "compile_s": compile_s}
    return out


def worker(devices: int, parts: Sequence[str], args) -> Dict[str, Any]:
    """Runs in a subprocess whose XLA_FLAGS give it `devices` host devices."""
    import common
    import env_sps
    import jax

    import bipedjax

    assert len(jax.devices()) == devices, jax.devices()
    out: Dict[str, Any] = {"devices": devices, "machine": common.machine_info()}
    if "physics" in parts:
        env = bipedjax.BipedEnv(common.bench_config())
        rows = []
        for n in args.num_envs:
            common.log(f"[sharding] physics, num_envs {n} on {devices} devices ...")
            rows.append(measure_physics(env, n, args.steps_per_call, args.repeats))
        out["physics"] = {"devices": devices, "machine": out["machine"], "versions": common.versions(),
                          "settings": env_sps.settings(env, args.steps_per_call, args.repeats), "rows": rows}
    if "probe" in parts:
        common.log(f"[sharding] probe on {devices} devices ...")
        out["probe"] = {**probe(args.env_sizes, args.repeats, args.algo), "machine": out["machine"],
                        "versions": common.versions()}
    return out


# ---------------------------------------------------------------------------------------------
# The parent: one subprocess per device count
# ---------------------------------------------------------------------------------------------
def run_worker(devices: int, parts: Sequence[str], args) -> Dict[str, Any]:
    env = {**os.environ, "JAX_PLATFORMS": "cpu",
           "XLA_FLAGS": f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}".strip()}
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", str(devices), "--parts", *parts,
           "--num-envs", *map(str, args.num_envs), "--env-sizes", *map(str, args.env_sizes),
           "--steps-per-call", str(args.steps_per_call), "--repeats", str(args.repeats), "--algo", args.algo]
    proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, text=True)  # its log on our stderr
    if proc.returncode != 0:
        raise RuntimeError(f"the {devices}-device subprocess exited with {proc.returncode}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run(args) -> Dict[str, Any]:
    import common
    from bipedjax.config import Config

    devices = sorted(set(args.devices))
    physics_at = max(devices) if max(devices) > 1 else None
    defaults = Config().train
    result: Dict[str, Any] = {
        "machine": common.machine_info(), "versions": common.versions(),
        "settings": {"devices": devices, "physics_devices": physics_at, "num_envs": list(args.num_envs),
                     "steps_per_call": args.steps_per_call, "env_sizes": list(args.env_sizes),
                     "probe_env_steps": ENV_STEPS, "probe_updates": UPDATES, "algo": args.algo,
                     "repeats": args.repeats, "estimate_updates_per_step": defaults.updates_per_step,
                     "quick": bool(args.quick)},
        "probe": {"results": []},
    }
    if physics_at is None:
        result["physics"] = {"skipped": "one device only: nothing to shard over (--devices with a count > 1)"}
    for d in devices:
        parts = ["probe"] + (["physics"] if d == physics_at else [])
        out = run_worker(d, parts, args)
        result["probe"]["results"].append(out["probe"])
        if "physics" in out:
            result["physics"] = out["physics"]
    return result


def markdown(result: Dict[str, Any]) -> str:
    """Both parts' tables (Markdown)."""
    out = []
    ph = result.get("physics", {})
    if "rows" in ph:
        out += [physics_markdown(ph), ""]
    else:
        out += ["## Physics", "", f"- {ph.get('skipped', 'not run')}", ""]
    results = result.get("probe", {}).get("results", [])
    if results:
        u_per_step = result.get("settings", {}).get("estimate_updates_per_step", 4)
        base = results[0]
        lines = ["| devices | part | agent steps/s or ms per update | vs 1 device | cores busy |",
                 "|---:|---|---:|---:|---:|"]
        for r in results:
            for e, e0 in zip(r["env"], base["env"]):
                lines.append(f"| {r['devices']} | env, {e['num_envs']} envs | {e['agent_sps']:,.0f} agent steps/s | "
                             f"{e['agent_sps'] / e0['agent_sps']:.2f}x | {e['cores_busy']:.2f} |")
            u, u0 = r["update"], base["update"]
            algo = u.get("algo", "ddpg").upper()
            lines.append(f"| {r['devices']} | {algo} update, batch {u['batch_size']} data-parallel | "
                         f"{u['ms_per_update']:.2f} ms | {u0['ms_per_update'] / u['ms_per_update']:.2f}x | "
                         f"{u['cores_busy']:.2f} |")
            n = r["env"][0]["num_envs"]
            iteration = n / r["env"][0]["agent_sps"] + u_per_step * 1e-3 * u["ms_per_update"]  # seconds
            iteration0 = n / base["env"][0]["agent_sps"] + u_per_step * 1e-3 * u0["ms_per_update"]
            lines.append(f"| {r['devices']} | estimated training iteration ({n} envs + {u_per_step} updates) | "
                         f"{n / iteration:,.0f} agent steps/s | {iteration0 / iteration:.2f}x | |")
        out += ["## Probe: a training iteration's two halves under shard_map (issue 13)", "", "\n".join(lines), ""]
    return "\n".join(out)


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--devices", type=int, nargs="+", default=None,
                   help="XLA host device counts, one subprocess each (default: 1 and one per core)")
    p.add_argument("--num-envs", type=int, nargs="+", default=None,
                   help=f"physics batch sizes (default {' '.join(map(str, PHYSICS_NUM_ENVS))}; multiples of the devices)")
    p.add_argument("--steps-per-call", type=int, default=None, help="physics agent steps per timed call (default 8)")
    p.add_argument("--env-sizes", type=int, nargs="+", default=None,
                   help=f"probe env batch sizes (default {' '.join(map(str, ENV_SIZES))}); the first is the training "
                        "estimate's (64 at the defaults)")
    p.add_argument("--algo", default="ddpg", help="the probe's learner for the update half (default ddpg)")
    p.add_argument("--repeats", type=int, default=None, help="timed calls, the median is reported (default 5, quick 3)")
    p.add_argument("--quick", action="store_true",
                   help=f"a smoke run: physics and probe at {QUICK['num_envs'][0]} envs, {QUICK['steps_per_call']} "
                        "steps per call, 3 repeats")
    p.add_argument("--json", default=None, help="write the results as JSON here")
    p.add_argument("--md", default=None, help="write the Markdown tables here")
    p.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--parts", nargs="+", default=("physics", "probe"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    q = QUICK if args.quick else {}
    args.num_envs = args.num_envs or q.get("num_envs", list(PHYSICS_NUM_ENVS))
    args.env_sizes = args.env_sizes or q.get("env_sizes", list(ENV_SIZES))
    args.steps_per_call = args.steps_per_call or q.get("steps_per_call", 8)
    args.repeats = args.repeats or q.get("repeats", 5)
    args.devices = args.devices or [1, os.cpu_count() or 1]
    if args.worker is not None:
        print(json.dumps(worker(args.worker, args.parts, args)))
        return 0

    import common
    from bipedjax.config import ALGOS

    if args.algo not in ALGOS:
        p.error(f"--algo: choose one of {', '.join(ALGOS)}")
    physics_at = max(args.devices)
    if physics_at > 1 and any(n % physics_at for n in args.num_envs):
        p.error(f"--num-envs must be multiples of the largest device count {physics_at}")
    if any(n % d for n in args.env_sizes for d in args.devices):
        p.error("--env-sizes must be multiples of every device count")
    result = run(args)
    text = markdown(result)
    common.write_outputs("sharding", result, text, args.json, args.md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
