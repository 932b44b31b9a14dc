"""TD3 (the default learner) beside DDPG and the distributional TD3: what an update and a training
iteration cost, at the same batch and networks, in one run.

    python studies/learner_speed/learner_sps.py               # 400-300 and 256-256 nets, 1 and 2 seeds
    python studies/learner_speed/learner_sps.py --quick --json /tmp/learner_sps.json

For each network size and seed count, six training chunks (`bipedjax.training.program.make_train` at the
default config but for the algorithm and the networks; warm-up 0, so every timed iteration
learns `updates_per_step` updates of the default minibatch):
  ddpg        DDPG
  td3         TD3 as the trainer runs it: its `learn` scans groups of policy_delay critic updates
              followed by one actor and target update
  td3_const   TD3 at constant learning rates (`--lr-anneal-to 1`): the default anneals them
              (`bipedjax.agents.optimizers.scheduled`, one multiply of every Adam step by the scheduled
              fraction), and this line, against `td3`, is what that costs
  td3_plain   TD3 without observation normalization and the actor mirror loss (the default
              before 2026-12-21): against `td3`, what the two cost (the statistics' update and
              the normalization of every minibatch, the actor's second pass on mirrored states)
  td3_cond    TD3 through `update` called in a plain scan: the delay is a `lax.cond` on the
              update count, which under the seed vmap (a batched count) becomes a select that
              computes the actor update at every critic update; the baseline that shows the
              grouped scan makes the delay real
  td3c51      TD3 with the distributional C51 critic (`--algo td3c51`, its default support
              `agent.num_atoms`, `agent.v_min`, `agent.v_max`: a 101-logit critic head and the
              categorical projection)
They are compiled first (`compile_s`: the chunk's, `update_compile_s`: the update-only
program's, both by `common.compile_timed`), then timed in interleaved rounds after a warm-up call, each call ended by
block_until_ready; figures are medians of `--repeats` rounds. Reported per line: agent steps/s,
updates/s (critic updates for TD3) and the cost of one iteration relative to DDPG's in the same
run. The same three learners are also timed alone (`learn`: updates_per_step updates on
minibatches drawn from a fixed random replay, vmapped over the seeds, no env step), which gives the
cost of the updates themselves relative to DDPG's. On a shared machine absolute figures move by
the minute; read the ratios.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Dict, List, Sequence

# the benchmarks' shared timing and config pieces (benchmarks/common.py)
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import common  # noqa: E402  (imports bipedjax quietly before mujoco.mjx)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from bipedjax.agents.learner import Learner, update_key  # noqa: E402
from bipedjax.config import Config  # noqa: E402
from bipedjax.training import program  # noqa: E402

NETWORKS = ((400, 300), (256, 256))
UPDATE_REPLAY_ROWS = 65536  # the fixed random replay the update-only timing samples from
VARIANTS = (("ddpg", "ddpg", {}), ("td3", "td3", {}),
            ("td3_const", "td3", {"train.lr_anneal_to": 1.0}),  # no scheduled Adam
            ("td3_plain", "td3", {"agent.normalize_observations": False, "agent.actor_mirror_loss": 0.0}),
            ("td3_cond", "td3", {}), ("td3c51", "td3c51", {}))
"""(line, algorithm, settings over the default config) of every timed learner."""


def with_cond(learner: Learner) -> Learner:
    """The learner with a `learn` that calls `update` in a plain scan (the delay as the
    update's lax.cond): the baseline."""

    def learn(state, sample, keys):
        def one(state, key):
            return learner.update(state, sample(key), update_key(key))

        state, metrics = jax.lax.scan(one, state, keys)
        return state, jax.tree.map(jnp.mean, metrics)

    return learner._replace(learn=learn)


def _config(algo: str, hidden: Sequence[int], num_seeds: int, iterations: int, quick: bool,
            extra: Dict[str, Any]) -> Config:
    """The default config but for the algorithm, the networks, the seeds, the chunk (warm-up 0)
    and `extra`; --quick: `common.QUICK_TRAINING`'s batch and buffer."""
    return common.bench_config({**(common.QUICK_TRAINING if quick else {}), **extra, "agent.algo": algo,
                                "agent.actor_hidden": tuple(hidden), "agent.critic_hidden": tuple(hidden),
                                "train.num_seeds": num_seeds, "train.chunk_iterations": iterations,
                                "train.warmup_steps": 0})


def _update_only(learner, cfg: Config):
    """A jitted `learn` alone, as many updates as a timed chunk learns: (state, key) -> state, over
    the seed axis, no env step."""
    n, batch = cfg.train.updates_per_step * cfg.train.chunk_iterations, cfg.agent.batch_size
    data = common.random_transitions(UPDATE_REPLAY_ROWS)

    def sample(key):
        idx = jax.random.randint(key, (batch,), 0, UPDATE_REPLAY_ROWS)
        return jax.tree.map(lambda a: jnp.take(a, idx, axis=0), data)

    def learn(state, key):
        return learner.learn(state, sample, jax.random.split(key, n))[0]

    return jax.jit(jax.vmap(learn))


def measure(hidden: Sequence[int], num_seeds: int, iterations: int, repeats: int, quick: bool) -> List[Dict[str, Any]]:
    """One line per variant for one network size and seed count, timed interleaved."""
    variants = {}
    for name, algo, settings in VARIANTS:
        cfg = _config(algo, hidden, num_seeds, iterations, quick, settings)
        learner = program.training_learner(cfg)
        learner = with_cond(learner) if name == "td3_cond" else learner
        fns = program.make_train(cfg, learner)
        ts = fns.init(program.seed_keys(cfg))
        compiled, compile_s = common.compile_timed(fns.chunk, ts)
        keys = jax.random.split(jax.random.PRNGKey(1), num_seeds)
        agent = jax.vmap(learner.init)(keys)
        update_fn, update_compile_s = common.compile_timed(_update_only(learner, cfg), agent, keys)
        variants[name] = {"cfg": cfg, "chunk": compiled, "ts": ts, "compile_s": compile_s,
                          "update_fn": update_fn, "update_compile_s": update_compile_s, "agent": agent, "keys": keys}

    def runner(v):
        def run():
            v["ts"], metrics = v["chunk"](v["ts"])
            return metrics
        return run

    def update_runner(v):
        def run():
            v["agent"] = v["update_fn"](v["agent"], v["keys"])
            return v["agent"]
        return run

    seconds = common.time_interleaved({k: runner(v) for k, v in variants.items()}, repeats=repeats, warmup=1)
    ddpg_s = common.median(seconds["ddpg"])
    update_seconds = common.time_interleaved({k: update_runner(v) for k, v in variants.items()},
                                             repeats=repeats, warmup=1)
    ddpg_update_s = common.median(update_seconds["ddpg"])
    rows = []
    for name, v in variants.items():
        s = common.median(seconds[name])
        t = v["cfg"].train
        rows.append({
            "variant": name, "hidden": list(hidden), "num_seeds": num_seeds, "num_envs": t.num_envs,
            "updates_per_step": t.updates_per_step, "batch_size": v["cfg"].agent.batch_size,
            "iterations": iterations, "agent_sps": iterations * t.num_envs * num_seeds / s,
            "updates_per_s": iterations * t.updates_per_step * num_seeds / s,
            "cost_vs_ddpg": s / ddpg_s, "spread": common.spread(seconds[name]), "compile_s": v["compile_s"],
            "update_compile_s": v["update_compile_s"],
            "seconds": seconds[name],
            "update_only_ms": 1e3 * common.median(update_seconds[name]) / (t.updates_per_step * iterations),
            "update_cost_vs_ddpg": common.median(update_seconds[name]) / ddpg_update_s,
            "update_seconds": update_seconds[name],
        })
        common.log(_line(rows[-1]))
    return rows


def _line(r: Dict[str, Any]) -> str:
    return (f"{r['variant']:9s} nets {'-'.join(map(str, r['hidden'])):8s} seeds {r['num_seeds']}  "
            f"{r['agent_sps']:8,.0f} agent steps/s  {r['updates_per_s']:6,.0f} updates/s  "
            f"x{r['cost_vs_ddpg']:.2f} of ddpg (spread {r['spread']:.2f}, compile {r['compile_s']:.0f} s); "
            f"updates alone {r['update_only_ms']:.2f} ms per update (all seeds), x{r['update_cost_vs_ddpg']:.2f} of ddpg")


def benchmark(quick: bool = False, repeats: int = 3) -> Dict[str, Any]:
    iterations = common.QUICK_STEPS_PER_CALL if quick else 20
    networks = NETWORKS[:1] if quick else NETWORKS
    seeds = (1,) if quick else (1, 2)
    rows = [row for hidden in networks for n in seeds for row in measure(hidden, n, iterations, repeats, quick)]
    return {"rows": rows, "quick": quick, "devices": [str(d) for d in jax.devices()]}


def markdown(result: Dict[str, Any]) -> str:
    header = ("variant", "networks", "seeds", "agent steps/s", "updates/s", "iteration cost vs DDPG",
              "ms per update, all seeds (alone)", "update cost vs DDPG")
    rows = [[r["variant"], "-".join(map(str, r["hidden"])), r["num_seeds"], round(r["agent_sps"]),
             round(r["updates_per_s"]), f"{r['cost_vs_ddpg']:.2f}", f"{r['update_only_ms']:.2f}",
             f"{r['update_cost_vs_ddpg']:.2f}"] for r in result["rows"]]
    return common.markdown_table(header, rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="one network size, one seed, a small batch")
    parser.add_argument("--json", default=None, help="write the results here")
    args = parser.parse_args(argv)
    result = benchmark(quick=args.quick, repeats=args.repeats)
    print(markdown(result))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({**result, "machine": common.machine_info(), "versions": common.versions()}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
