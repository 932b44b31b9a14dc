"""Peers on the same machine and task, at equal wall-clock: our TD3, brax SAC, SB3 DDPG and TD3.

    python benchmarks/peers.py --wall 150             # each trainer gets 150 s of wall time
    python benchmarks/peers.py --quick

Each trainer trains on the default task (`bipedjax.config.Config()`: reward, parameter noise,
20 s episodes) for the same wall-clock budget, counted from the moment it is asked to train
(compilation included: the user waits for it too; the JAX trainers' compile seconds are
reported separately), then its deterministic policy is evaluated by one evaluator for all:
`bipedjax.evaluation.rollout.rollout_mujoco` (the Gymnasium C-engine env, the same episode keys
for every peer) and `bipedjax.evaluation.stats.episode_stats` (falls, forward speed).

  bipedjax_td3   bipedjax.training.program at the default config (its jitted chunk looped until the budget),
                 i.e. the default learner, `Config().agent.algo` (TD3): the entry is named after
                 it (`OURS`), and its settings record the algo it ran
  brax_sac       brax.training.agents.sac on our MJX `BipedEnv` (brax wraps it with its own episode
                 and auto-reset wrappers); stopped at the first evaluation past the budget, its
                 policy read back from that evaluation's checkpoint
  sb3_ddpg/td3   Stable-Baselines3 on `gymnasium.make("bipedjax/Biped-v0")` (one C-engine env
                 stepped from Python, one update per step, 400/300 networks, OU noise as in the
                 MathWorks example); the `peers` extra, skipped with a message when not installed

Steps/s are agent steps per second of training wall time after the first compile (for SB3,
over the whole budget, learning included). Our trainer's compile seconds are the training
chunk's (`common.compile_timed`), whether it compiles here or gets a compiled program.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any, Callable, Dict, Optional, Sequence

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import common  # noqa: E402

import gymnasium  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import bipedjax.envs.gym  # noqa: E402,F401  (registers bipedjax/Biped-v0 for SB3)
from bipedjax import BipedEnv  # noqa: E402
from bipedjax.config import Config  # noqa: E402
from bipedjax.evaluation import stats as eval_stats  # noqa: E402
from bipedjax.evaluation.rollout import rollout_mujoco  # noqa: E402
from bipedjax.training import program  # noqa: E402


class _StopTraining(Exception):
    """Raised from brax's progress callback once the wall-clock budget is spent."""


# ---------------------------------------------------------------------------------------------
# One evaluator for every peer
# ---------------------------------------------------------------------------------------------
def evaluate_policy(policy: Callable[[np.ndarray], np.ndarray], episodes: int, seed: int = 123) -> Dict[str, Any]:
    """Deterministic episodes in the C-engine Gymnasium env: falls and forward speed."""
    config = common.bench_config()
    env = BipedEnv(config, auto_reset=False)
    keys = jax.random.split(jax.random.PRNGKey(seed), episodes)
    start = time.perf_counter()
    rollout = rollout_mujoco(config, env, policy, keys)  # the physics as drawn, no param_scale
    stats = eval_stats.episode_stats(rollout)
    return {
        "episodes": episodes,
        "falls": int(np.sum(stats["fell"])),
        "fall_fraction": float(np.mean(stats["fell"])),
        "forward_speed_mps": float(np.mean(stats["forward_speed"])),
        "forward_distance_m": float(np.mean(stats["forward_distance"])),
        "episode_seconds": float(np.mean(stats["seconds"])),
        "episode_reward": float(np.mean(stats["reward"])),
        "eval_wall_s": time.perf_counter() - start,
    }


# ---------------------------------------------------------------------------------------------
# Ours: bipedjax at the default config
# ---------------------------------------------------------------------------------------------
OURS = f"bipedjax_{Config().agent.algo}"
"""Our trainer's entry, named after the learner the default config runs (bipedjax_td3)."""


def bipedjax_default(wall_s: float, quick: bool, prepared=None) -> Dict[str, Any]:
    """Our trainer at the default config (--quick: `common.QUICK_TRAINING`). `prepared`: an
    already compiled training program (a `train_sps.TrainProgram`: cfg, fns, chunk, ts,
    compile_s) to train on instead of compiling one: run.py --quick hands over the training
    part's, so that its two-minute budget does not pay the same compile twice. Its compile
    seconds count against the wall budget as usual."""
    if prepared is not None:
        cfg, fns, chunk, ts, compile_s = prepared
        start = time.perf_counter() - compile_s
    else:
        cfg = common.bench_config(common.QUICK_TRAINING if quick else {})
        start = time.perf_counter()
        fns = program.make_train(cfg)
        ts = fns.init(program.seed_keys(cfg))
        chunk, compile_s = common.compile_timed(fns.chunk, ts)
    per_chunk = cfg.train.num_envs * cfg.train.chunk_iterations
    steps, train_start = 0, time.perf_counter()
    while True:
        ts, _ = chunk(ts)
        jax.block_until_ready(ts.iteration)
        steps += per_chunk
        if time.perf_counter() - start >= wall_s:
            break
    train_s = time.perf_counter() - train_start
    actor = jax.tree.map(lambda x: x[0], fns.learner.policy_params(ts.agent))  # seed 0
    act = jax.jit(fns.learner.policy)
    return {
        "settings": {"algo": cfg.agent.algo, "num_envs": cfg.train.num_envs,
                     "updates_per_step": cfg.train.updates_per_step,
                     "batch_size": cfg.agent.batch_size, "warmup_steps": cfg.train.warmup_steps,
                     "hidden": list(cfg.agent.actor_hidden)},
        "compile_s": compile_s, "wall_s": time.perf_counter() - start, "agent_steps": steps,
        "agent_sps": steps / train_s,
        "updates": int(max(0, steps - cfg.train.warmup_steps) // cfg.train.num_envs * cfg.train.updates_per_step),
        "policy": lambda obs: np.asarray(act(actor, jnp.asarray(obs, jnp.float32))),
    }


# ---------------------------------------------------------------------------------------------
# brax SAC
# ---------------------------------------------------------------------------------------------
def brax_sac(wall_s: float, quick: bool) -> Dict[str, Any]:
    # brax's SAC trainer is imported only when this peer runs (it pulls in brax's training stack).
    from brax.training.agents.sac import checkpoint as sac_checkpoint
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as sac

    cfg = common.bench_config()
    env = BipedEnv(cfg, auto_reset=False)  # brax adds its own episode and auto-reset wrappers
    if quick:
        settings = dict(num_envs=8, batch_size=32, min_replay_size=64, max_replay_size=4096,
                        grad_updates_per_step=1, num_eval_envs=2, hidden=(32, 32), episode_length=40,
                        epoch_steps=512, max_sps=4000)
    else:
        settings = dict(num_envs=128, batch_size=256, min_replay_size=8192, max_replay_size=1_000_000,
                        grad_updates_per_step=8, num_eval_envs=2, hidden=(256, 256),
                        episode_length=cfg.env.episode_steps, epoch_steps=16_384, max_sps=20_000)
    # brax counts in steps, not seconds: plan more steps than the budget can take (max_sps), in
    # epochs of `epoch_steps` each followed by an evaluation and a checkpoint, and stop at the
    # first evaluation past the budget. --quick (a smoke run, whose budget the compile alone
    # passes): one epoch and one evaluation, with no evaluation before training, since brax
    # compiles its evaluator anew after the first epoch (about 10 s here).
    if quick:
        num_timesteps, num_evals = settings["min_replay_size"] + settings["epoch_steps"], 1
    else:
        num_timesteps = int(settings["max_sps"] * wall_s) + settings["min_replay_size"]
        num_evals = max(2, num_timesteps // settings["epoch_steps"])
    progress = []
    start = time.perf_counter()

    def on_progress(step, metrics):
        progress.append({"step": int(step), "wall_s": time.perf_counter() - start,
                         "eval_episode_reward": float(metrics.get("eval/episode_reward", np.nan)),
                         "training_sps": float(metrics.get("training/sps", np.nan))})
        if step > 0 and time.perf_counter() - start >= wall_s:
            raise _StopTraining

    network_factory = functools.partial(sac_networks.make_sac_networks, hidden_layer_sizes=settings["hidden"])
    with tempfile.TemporaryDirectory() as ckpt:
        try:
            sac.train(environment=env, num_timesteps=num_timesteps, episode_length=settings["episode_length"],
                      num_envs=settings["num_envs"], num_eval_envs=settings["num_eval_envs"],
                      batch_size=settings["batch_size"], min_replay_size=settings["min_replay_size"],
                      max_replay_size=settings["max_replay_size"],
                      grad_updates_per_step=settings["grad_updates_per_step"], num_evals=num_evals,
                      learning_rate=3e-4, discounting=0.99, seed=0, network_factory=network_factory,
                      deterministic_eval=True, progress_fn=on_progress, checkpoint_logdir=ckpt)
        except _StopTraining:
            pass
        wall = time.perf_counter() - start
        latest = max((p for p in Path(ckpt).iterdir() if p.name.isdigit()), key=lambda p: int(p.name))  # <step:012d>/
        inference = sac_checkpoint.load_policy(latest, network_factory=network_factory)
    act = jax.jit(lambda obs: inference(obs, jax.random.PRNGKey(0))[0])
    trained = [p for p in progress if p["step"] > 0]
    first = progress[0] if progress and progress[0]["step"] == 0 else {"wall_s": 0.0}
    if len(trained) >= 2:  # steps per wall second between evaluations after the first epoch
        # (whose time holds the training program's compile), evaluations included
        sps = (trained[-1]["step"] - trained[0]["step"]) / (trained[-1]["wall_s"] - trained[0]["wall_s"])
    else:
        sps = trained[0]["training_sps"] if trained else float("nan")
    return {
        "settings": {k: v for k, v in settings.items() if k != "max_sps"} | {"hidden": list(settings["hidden"])},
        # to the first (untrained) evaluation: prefill, evaluator and init; the training epoch
        # compiles inside the first epoch, estimated as that epoch's time beyond the later speed
        "compile_s": first["wall_s"] + (max(0.0, trained[0]["wall_s"] - first["wall_s"] - trained[0]["step"] / sps)
                                        if trained and np.isfinite(sps) and sps > 0 else 0.0),
        "wall_s": wall, "agent_steps": trained[-1]["step"] if trained else 0, "agent_sps": sps,
        "progress": progress,
        "policy": lambda obs: np.asarray(act(jnp.asarray(obs, jnp.float32))),
    }


# ---------------------------------------------------------------------------------------------
# Stable-Baselines3
# ---------------------------------------------------------------------------------------------
def sb3_available() -> Optional[str]:
    """None when SB3 and torch import, else why not."""
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as err:
        return f"{err.name or err} is not installed (pip install -e '.[peers]')"
    return None


def sb3(algo: str, wall_s: float, quick: bool) -> Dict[str, Any]:
    # the `peers` extra (sb3_available says whether it is installed)
    import stable_baselines3 as sb
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import OrnsteinUhlenbeckActionNoise

    # One torch thread: on this 2-core machine, shared with JAX's threads and other jobs, torch's
    # default of one thread per core made a 400/300 batch-256 update 35x slower (542 vs 15 ms).
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    env = gymnasium.make("bipedjax/Biped-v0")
    dt = Config().env.control_dt
    # The MathWorks OU noise (mean attraction 1, std 0.1 per sqrt(s)) in SB3's discretization.
    noise = OrnsteinUhlenbeckActionNoise(mean=np.zeros(6), sigma=0.1 * np.ones(6), theta=1.0, dt=dt)
    hidden = [32, 32] if quick else [400, 300]
    kwargs = dict(policy_kwargs=dict(net_arch=hidden), learning_rate=1e-3, buffer_size=1_000_000,
                  learning_starts=100 if quick else 1000, batch_size=32 if quick else 256, tau=5e-3,
                  gamma=0.99, train_freq=1, gradient_steps=1, action_noise=noise, seed=0, verbose=0,
                  device="cpu")
    model = {"ddpg": sb.DDPG, "td3": sb.TD3}[algo]("MlpPolicy", env, **kwargs)

    class WallClock(BaseCallback):
        def __init__(self):
            super().__init__()
            self.start = time.perf_counter()

        def _on_step(self) -> bool:
            return time.perf_counter() - self.start < wall_s

    cb = WallClock()
    try:
        model.learn(total_timesteps=10**9, callback=cb)
    finally:
        torch.set_num_threads(threads)
    wall = time.perf_counter() - cb.start
    steps = int(model.num_timesteps)
    env.close()
    return {
        "settings": {"num_envs": 1, "hidden": hidden, "batch_size": kwargs["batch_size"], "torch_threads": 1,
                     "learning_starts": kwargs["learning_starts"], "updates_per_step": 1},
        "compile_s": 0.0, "wall_s": wall, "agent_steps": steps, "agent_sps": steps / wall,
        "updates": max(0, steps - kwargs["learning_starts"]),
        "policy": lambda obs: model.predict(obs, deterministic=True)[0],
    }


# ---------------------------------------------------------------------------------------------
PEERS = (OURS, "brax_sac", "sb3_ddpg", "sb3_td3")


def run(quick: bool = False, wall_s: Optional[float] = None, episodes: Optional[int] = None,
        which: Sequence[str] = PEERS, prepared=None) -> Dict[str, Any]:
    """Train and evaluate each peer in `which`; `prepared`: see `bipedjax_default`."""
    wall_s = wall_s if wall_s is not None else (2.0 if quick else 150.0)
    episodes = episodes or (1 if quick else 8)
    out: Dict[str, Any] = {"wall_budget_s": wall_s, "eval_episodes": episodes,
                           "evaluator": "bipedjax.evaluation.rollout.rollout_mujoco (C engine), Config() task, deterministic policy"}
    missing = sb3_available()
    runners = {OURS: lambda: bipedjax_default(wall_s, quick, prepared), "brax_sac": lambda: brax_sac(wall_s, quick),
               "sb3_ddpg": lambda: sb3("ddpg", wall_s, quick), "sb3_td3": lambda: sb3("td3", wall_s, quick)}
    for name in which:
        if name.startswith("sb3") and missing:
            out[name] = {"skipped": missing}
            common.log(f"[peers] {name} skipped: {missing}")
            continue
        common.log(f"[peers] {name}: training for {wall_s:.0f} s ...")
        try:
            r = runners[name]()
            policy = r.pop("policy")
            r["eval"] = evaluate_policy(policy, episodes)
            out[name] = r
            common.log(f"[peers]   {r['agent_steps']:,} agent steps, {r['agent_sps']:,.0f} steps/s; eval falls "
                       f"{r['eval']['falls']}/{episodes}, forward {r['eval']['forward_speed_mps']:.3f} m/s")
        except Exception as err:
            out[name] = {"failed": f"{type(err).__name__}: {err}"}
            common.log(traceback.format_exc())
    out["markdown"] = markdown(out)
    return out


def markdown(out: Dict[str, Any]) -> str:
    rows = []
    for name in PEERS:
        r = out.get(name)
        if r is None:
            continue
        if "eval" not in r:
            rows.append([name, r.get("skipped") or r.get("failed"), None, None, None, None, None, None])
            continue
        e = r["eval"]
        rows.append([name, r["settings"].get("num_envs"), r["agent_sps"], r["agent_steps"], r["compile_s"],
                     r["wall_s"], f"{e['falls']}/{e['episodes']}", e["forward_speed_mps"]])
    head = (f"Each trainer trained for {out['wall_budget_s']:.0f} s of wall time (compile included), then "
            f"{out['eval_episodes']} deterministic evaluation episodes in the C-engine env.\n\n")
    return head + common.markdown_table(
        ["trainer", "num_envs", "agent steps/s", "agent steps done", "compile s", "wall s", "eval falls",
         "eval forward m/s"], rows)


def main(argv: Optional[Sequence[str]] = None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--wall", type=float, default=None, help="wall-clock seconds per trainer (default 150, quick 2)")
    p.add_argument("--episodes", type=int, default=None, help="evaluation episodes (default 8, quick 1)")
    p.add_argument("--only", nargs="+", default=None, choices=list(PEERS))
    p.add_argument("--quick", action="store_true")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    kwargs = {"which": args.only} if args.only else {}
    out = run(args.quick, args.wall, args.episodes, **kwargs)
    print(out["markdown"])
    if args.json:
        common.write_json(args.json, {"machine": common.machine_info(), "versions": common.versions(), "peers": out})


if __name__ == "__main__":
    main()
