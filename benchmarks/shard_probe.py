"""What splitting the work over XLA host devices could give training on this CPU (issue 13's probe).

    python benchmarks/shard_probe.py                 # 1 and 2 host devices, writes results/shard_probe.{json,md}
    python benchmarks/shard_probe.py --devices 1 2 4 --json /tmp/p.json

The trainer does not shard yet. Before building it, this measures the two halves of a training
iteration under `shard_map` over a 1-D mesh of host devices (`--xla_force_host_platform_device_count`,
set in a fresh subprocess per device count, before jax initializes):
  env      20 batched `BipedEnv.step`s, the envs split along the mesh (64, 256, 1,024 envs)
  update   16 DDPG updates of the default minibatch (256) and networks, data-parallel: each
           device takes batch/devices rows and the gradients are averaged with `lax.pmean`
           before Adam (parameters replicated), as a sharded trainer would run them
Each is compiled, warmed up once, then timed over `--repeats` calls ended by block_until_ready
(medians); "cores busy" is the process CPU time over the wall time of the timed calls. The
estimate for a training iteration at the defaults (64 envs, 4 updates) is env(64) + 4 updates.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from typing import Any, Dict, List

HERE = os.path.dirname(os.path.abspath(__file__))
ENV_SIZES = (64, 256, 1024)
ENV_STEPS = 20
UPDATES = 16


def _timed(fn, repeats: int):
    """Median wall seconds of fn() and the cores busy over the timed calls."""
    import jax

    jax.block_until_ready(fn())
    walls = []
    cpu_start = time.process_time()
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        walls.append(time.perf_counter() - start)
    return statistics.median(walls), (time.process_time() - cpu_start) / sum(walls)


def worker(devices: int, repeats: int, env_sizes: List[int]) -> Dict[str, Any]:
    """Runs in a subprocess whose XLA_FLAGS give it `devices` host devices."""
    sys.path.insert(0, HERE)
    import common  # (imports bipedjax quietly before mujoco.mjx)

    import jax
    import jax.numpy as jnp
    import numpy as np
    import optax
    from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

    from bipedjax.config import Config
    from bipedjax.ddpg import DDPG
    from bipedjax.env import BipedEnv
    from bipedjax.learner import gradient_step
    from bipedjax.robot import ACTION_SIZE
    from bipedjax.task import OBS_SIZE

    assert len(jax.devices()) == devices, jax.devices()
    mesh = Mesh(np.array(jax.devices()), ("d",))
    config = Config().validate()
    out: Dict[str, Any] = {"devices": devices, "env": [], "update": {}}

    env = BipedEnv(config)
    for n in env_sizes:
        state = jax.jit(jax.vmap(env.reset), out_shardings=NamedSharding(mesh, P("d")))(
            jax.random.split(jax.random.PRNGKey(0), n))
        actions = jax.device_put(jnp.zeros((ENV_STEPS, n, ACTION_SIZE)), NamedSharding(mesh, P(None, "d")))

        def steps(s, a):
            return jax.lax.scan(lambda s, a_t: (jax.vmap(env.step)(s, a_t), None), s, a)[0]

        f = jax.jit(jax.shard_map(steps, mesh=mesh, in_specs=(P("d"), P(None, "d")), out_specs=P("d"),
                                  check_vma=False))
        wall, busy = _timed(lambda: f(state, actions), repeats)
        out["env"].append({"num_envs": n, "agent_sps": ENV_STEPS * n / wall, "cores_busy": busy})

    learner = DDPG(config.agent, OBS_SIZE, ACTION_SIZE)
    # The learner's own gradient step, its optimizers preceded by a gradient average over the mesh.
    average = optax.stateless(lambda grads, params=None: jax.lax.pmean(grads, "d"))
    learner.critic_opt = optax.chain(average, learner.critic_opt)
    learner.actor_opt = optax.chain(average, learner.actor_opt)
    learner.critic_step = gradient_step(learner.critic_loss, learner.critic_opt)
    learner.actor_step = gradient_step(learner.actor_loss, learner.actor_opt)
    agent = learner.init(jax.random.PRNGKey(0))
    b = config.agent.batch_size
    batch = jax.device_put(common.random_transitions(b, seed=1), NamedSharding(mesh, P("d")))

    def updates(state, batch):
        return jax.lax.scan(lambda s, _: learner.update(s, batch, jax.random.PRNGKey(0)), state, None, length=UPDATES)

    g = jax.jit(jax.shard_map(updates, mesh=mesh, in_specs=(P(), P("d")), out_specs=(P(), P()), check_vma=False))
    wall, busy = _timed(lambda: g(agent, batch), repeats)
    out["update"] = {"batch_size": b, "ms_per_update": 1e3 * wall / UPDATES, "cores_busy": busy}
    return out


def run_devices(devices: List[int], repeats: int, env_sizes: List[int]) -> Dict[str, Any]:
    results = []
    for d in devices:
        env = {**os.environ, "JAX_PLATFORMS": "cpu",
               "XLA_FLAGS": f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={d}".strip()}
        proc = subprocess.run([sys.executable, __file__, "--worker", str(d), "--repeats", str(repeats),
                               "--env-sizes", *map(str, env_sizes)],
                              env=env, capture_output=True, text=True, check=True)
        results.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    return {"results": results}


def markdown(result: Dict[str, Any]) -> str:
    base = result["results"][0]
    lines = ["| devices | part | agent steps/s or ms per update | vs 1 device | cores busy |", "|---:|---|---:|---:|---:|"]
    for r in result["results"]:
        for e, e0 in zip(r["env"], base["env"]):
            lines.append(f"| {r['devices']} | env, {e['num_envs']} envs | {e['agent_sps']:,.0f} agent steps/s | "
                         f"{e['agent_sps'] / e0['agent_sps']:.2f}x | {e['cores_busy']:.2f} |")
        u, u0 = r["update"], base["update"]
        lines.append(f"| {r['devices']} | DDPG update, batch {u['batch_size']} data-parallel | {u['ms_per_update']:.2f} ms | "
                     f"{u0['ms_per_update'] / u['ms_per_update']:.2f}x | {u['cores_busy']:.2f} |")
        n = r["env"][0]["num_envs"]
        iteration = n / r["env"][0]["agent_sps"] + 4e-3 * u["ms_per_update"]  # seconds
        iteration0 = n / base["env"][0]["agent_sps"] + 4e-3 * u0["ms_per_update"]
        lines.append(f"| {r['devices']} | estimated training iteration ({n} envs + 4 updates) | "
                     f"{n / iteration:,.0f} agent steps/s | {iteration0 / iteration:.2f}x | |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--devices", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--env-sizes", type=int, nargs="+", default=list(ENV_SIZES),
                        help="env batch sizes; the first is the training estimate's (64 at the defaults)")
    parser.add_argument("--json", default=os.path.join(HERE, "results", "shard_probe.json"))
    parser.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker is not None:
        print(json.dumps(worker(args.worker, args.repeats, args.env_sizes)))
        return 0
    result = run_devices(args.devices, args.repeats, args.env_sizes)
    table = markdown(result)
    print(table)
    sys.path.insert(0, HERE)
    import common

    common.write_json(args.json, {**result, "machine": common.machine_info(), "versions": common.versions()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
