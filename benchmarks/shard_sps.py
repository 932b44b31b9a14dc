"""Does splitting the env batch over the CPU's cores pay? MJX on one XLA host device vs sharded.

    python benchmarks/shard_sps.py                      # num_envs 256 1024 4096, one device per core
    python benchmarks/shard_sps.py --devices 2 --num-envs 1024 --json /tmp/shard.json

XLA:CPU runs one `mjx.step` program mostly on one thread (the process's CPU time is ~1-1.5x its
wall time), while `mujoco.rollout` keeps every core busy. Here the process exposes one XLA host
device per core (`--xla_force_host_platform_device_count`), and the same jitted chunks as
env_sps.py run either on device 0 alone or with the env axis sharded over all devices
(`NamedSharding`; no communication: every env is independent). All lines are timed interleaved
in one process, after a warm-up compile, with `block_until_ready`, medians of `--repeats`.
"""

from __future__ import annotations

import os
import sys


def _devices_from_argv(argv) -> int:
    for i, a in enumerate(argv):
        if a == "--devices" and i + 1 < len(argv):
            return int(argv[i + 1])
        if a.startswith("--devices="):
            return int(a.split("=", 1)[1])
    return os.cpu_count() or 1


# The host device count must be set before JAX starts.
_DEVICES = _devices_from_argv(sys.argv)
if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={_DEVICES}").strip()

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import argparse  # noqa: E402
import time  # noqa: E402
from typing import Dict, Optional, Sequence  # noqa: E402

import common  # noqa: E402
import env_sps  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402
from jax.sharding import Mesh, NamedSharding, PartitionSpec  # noqa: E402

import bipedjax  # noqa: E402


def shard_batch(tree, mesh: Mesh, axis: int = 0):
    """Put every array with a batch axis (at `axis`) split over the mesh; scalars replicated."""

    def put(x):
        if np.ndim(x) <= axis:
            return jax.device_put(x, NamedSharding(mesh, PartitionSpec()))
        return jax.device_put(x, NamedSharding(mesh, PartitionSpec(*([None] * axis + ["envs"]))))

    return jax.tree.map(put, tree)


def on_device0(tree):
    d0 = jax.devices()[0]
    return jax.tree.map(lambda x: jax.device_put(x, d0), tree)


def measure(env: bipedjax.BipedEnv, num_envs: int, steps: int, repeats: int) -> Dict[str, object]:
    devices = jax.devices()
    if num_envs % len(devices):
        raise ValueError(f"num_envs {num_envs} must be a multiple of the {len(devices)} devices")
    mesh = Mesh(np.array(devices), ("envs",))
    substeps = env.config.env.substeps
    states = env_sps.standing_states(env, num_envs)
    actions = env_sps.random_actions(num_envs, steps)
    args = {
        "bare_1dev": (env_sps.make_bare_chunk(env.mjx_model, substeps), on_device0((states.pipeline_state, actions))),
        "bare_sharded": (env_sps.make_bare_chunk(env.mjx_model, substeps),
                         (shard_batch(states.pipeline_state, mesh), shard_batch(actions, mesh, axis=1))),
        "env_1dev": (env_sps.make_env_chunk(env), on_device0((states, actions))),
        "env_sharded": (env_sps.make_env_chunk(env), (shard_batch(states, mesh), shard_batch(actions, mesh, axis=1))),
    }
    compiled, compile_s = {}, {}
    for name, (fn, a) in args.items():
        compiled[name], compile_s[name] = env_sps.compile_timed(fn, *a)
    c = env_sps.CRollout(env.task.mj_model, np.asarray(states.pipeline_state.qpos, np.float64), np.asarray(actions), substeps)
    thunks = {name: (lambda f=compiled[name], a=a: f(*a)) for name, (_, a) in args.items()}
    thunks["mujoco_c"] = c
    cpu = {}

    def timed(name, fn):
        def run():
            start = time.process_time()
            out = jax.block_until_ready(fn())
            cpu.setdefault(name, []).append(time.process_time() - start)
            return out
        return run

    try:
        seconds = common.time_interleaved({k: timed(k, f) for k, f in thunks.items()}, repeats)
    finally:
        c.close()
    row: Dict[str, object] = {"num_envs": num_envs, "devices": len(devices), "steps_per_call": steps}
    mjx_steps = num_envs * steps * substeps
    for name, secs in seconds.items():
        n = c.physics_steps if name == "mujoco_c" else mjx_steps
        row[f"{name}_physics_sps"] = n / common.median(secs)
        row[f"{name}_spread"] = common.spread(secs)
        # CPU seconds per wall second over the timed rounds (the warm-up call excluded)
        row[f"{name}_cores_busy"] = float(np.median(np.array(cpu[name][1:]) / np.array(secs)))
        if name in compile_s:
            row[f"{name}_compile_s"] = compile_s[name]
    for kind in ("bare", "env"):
        row[f"{kind}_sharded_speedup"] = row[f"{kind}_sharded_physics_sps"] / row[f"{kind}_1dev_physics_sps"]
        row[f"{kind}_sharded_over_mujoco_c"] = row[f"{kind}_sharded_physics_sps"] / row["mujoco_c_physics_sps"]
    return row


def main(argv: Optional[Sequence[str]] = None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--devices", type=int, default=None, help="XLA host devices (default: one per core)")
    p.add_argument("--num-envs", type=int, nargs="+", default=[256, 1024, 4096])
    p.add_argument("--steps-per-call", type=int, default=8)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    env = bipedjax.BipedEnv()
    rows = []
    for n in args.num_envs:
        common.log(f"[shard] num_envs {n} on {len(jax.devices())} devices ...")
        rows.append(measure(env, n, args.steps_per_call, args.repeats))
    print(common.markdown_table(
        ["num_envs", "bare 1 device", f"bare sharded ({len(jax.devices())} dev)", "speedup", "env 1 device",
         "env sharded", "speedup", "MuJoCo C rollout", "env sharded / C", "cores busy (bare 1 dev / sharded / C)"],
        [[r["num_envs"], r["bare_1dev_physics_sps"], r["bare_sharded_physics_sps"], r["bare_sharded_speedup"],
          r["env_1dev_physics_sps"], r["env_sharded_physics_sps"], r["env_sharded_speedup"],
          r["mujoco_c_physics_sps"], r["env_sharded_over_mujoco_c"],
          f"{r['bare_1dev_cores_busy']:.2f} / {r['bare_sharded_cores_busy']:.2f} / {r['mujoco_c_cores_busy']:.2f}"]
         for r in rows]))
    if args.json:
        common.write_json(args.json, {"machine": common.machine_info(), "versions": common.versions(),
                                      "settings": env_sps.settings(env, args.steps_per_call, args.repeats),
                                      "rows": rows})


if __name__ == "__main__":
    main()
