"""The massively parallel DDPG training loop: jitted chunks of act, step, store and learn.

`make_train(config)` does the static work (env, networks, optimizers, buffer) in Python and returns
`TrainFns(init, chunk)`:

  init(keys)  keys (num_seeds, 2) uint32 -> TrainState, every leaf with a leading seed axis
  chunk(ts)   -> (ts, ChunkMetrics): a lax.scan over `train.chunk_iterations` iterations of
              1. act in all envs: mu(obs) + exploration noise (OU reset at each episode start), or
                 uniform random actions while the buffer holds fewer than `warmup_steps`,
              2. step all envs (auto-reset),
              3. insert the num_envs transitions (next_obs = the true final obs; done =
                 termination only, so time-limit truncations are bootstrapped),
              4. `updates_per_step` DDPG updates on uniform minibatches (skipped in warm-up).
              The seeds are vmapped inside the scan (PureJaxRL's seed vmap, one program for all);
              the carry is donated, so the replay buffer is updated in place.

`run(config)` is the Python loop between chunks: logs, progress bar, checkpoints, resume. It
compiles the chunk once; every later chunk reuses it (tests/test_trainer.py counts).

Run directory (`train.ckpt_dir`; with --num-seeds K > 1 one per seed, `<ckpt_dir>/seed_<k>/`):
  <step>/              orbax checkpoints (see bipedjax/checkpoint.py)
  metrics.jsonl        the log, one JSON object per line (below)
  tb/                  TensorBoard event files (tensorboardX), the same scalars as the "log" lines

metrics.jsonl: every line has "kind" and "step" (agent steps summed over all envs when it was
written). Two kinds:
  {"kind": "episode", "step", "episode", "env", "reward", "average_reward", "q0", "length",
   "terminated"}
      one per finished training episode, in order of completion: "episode" counts from 1 over
      the run (resumes continue the count), "env" is the env index, "reward" the undiscounted
      episode return, "average_reward" the mean of the last 250 episode rewards including this
      one (MATLAB's training-monitor average; fewer at the start), "q0" the critic's estimate
      Q(s0, mu(s0)) at the episode's first observation, taken when that step was acted on,
      "length" in agent steps, "terminated" true for a fall (false: time limit reached).
      This is what Fig. 5 (episode reward vs average reward) and Fig. 6 (reward vs Q0) plot.
  {"kind": "log", "step", "time", "iteration", "episodes", "episode_reward", "average_reward",
   "q0", "episode_length", "reward", "reward/<term>"..., "losses/critic", "losses/actor",
   "q_mean", "target_mean", "noise_sigma", "learning", "env/nonfinite_resets", "sps/agent",
   "sps/physics", "sps/updates", "sys/rss_mb"}
      one per log interval: episode_* are means over the episodes finished in the interval
      (null when none), average_reward the last-250 average, "reward" and "reward/<term>" the
      per-step means over all envs and steps of the interval (terms raw, unscaled), losses and
      q_mean/target_mean means over the interval's updates (null in warm-up; "losses/critic" is
      the TD loss, "losses/actor" -mean Q, L2 terms excluded), env/nonfinite_resets the count
      in the interval, sps/* agent steps, physics steps and gradient updates per second of
      wall time over the interval (summed over seeds; the first chunk's compile excluded),
      sys/rss_mb the process's resident memory. A "start" line (kind "start") records the config and the replay size.
On resume, lines with a step beyond the restored checkpoint's (written after it, before the
run stopped) are dropped, so the log continues without duplicates.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from bipedjax.config import Config
from bipedjax.ddpg import DDPG, AgentState
from bipedjax.env import BipedEnv, State
from bipedjax.noise import ActionNoise
from bipedjax.replay import ReplayBuffer, ReplayState, Transition

AVERAGE_WINDOW = 250
"""Episodes in the average reward (MATLAB's ScoreAveragingWindowLength in the example)."""


@struct.dataclass
class TrainState:
    """One agent's whole training carry (a leading seed axis on every leaf inside `chunk`)."""

    agent: AgentState
    env_state: State  # batched over envs: obs (num_envs, obs_dim), ...
    noise: jax.Array  # (num_envs, action_dim) OU state
    replay: ReplayState
    episode_return: jax.Array  # (num_envs,) return so far of each env's current episode
    episode_q0: jax.Array  # (num_envs,) Q(s0, mu(s0)) of each env's current episode
    iteration: jax.Array  # () int32, iterations done (agent steps per env)
    rng: jax.Array  # (2,) uint32


@struct.dataclass
class ChunkMetrics:
    """What a chunk reports, stacked over iterations: leading axes (iterations, seeds)."""

    finished: jax.Array  # (K, S, num_envs) bool, an episode ended at this iteration
    episode_return: jax.Array  # (K, S, num_envs) its return (valid where finished)
    episode_q0: jax.Array  # (K, S, num_envs)
    episode_length: jax.Array  # (K, S, num_envs) int32
    terminated: jax.Array  # (K, S, num_envs) bool, a fall rather than the time limit
    reward: jax.Array  # (K, S) mean step reward over envs
    terms: Dict[str, jax.Array]  # reward/<term>: (K, S) means over envs
    nonfinite_resets: jax.Array  # (K, S) count over envs
    critic_loss: jax.Array  # (K, S) mean over the iteration's updates (0 in warm-up)
    actor_loss: jax.Array  # (K, S)
    q_mean: jax.Array  # (K, S)
    target_mean: jax.Array  # (K, S)
    sigma: jax.Array  # (K, S) exploration sigma
    learning: jax.Array  # (K,) bool, updates ran


class TrainFns(NamedTuple):
    init: Callable[[jax.Array], TrainState]
    chunk: Callable[[TrainState], Any]
    env: BipedEnv
    learner: DDPG
    buffer: ReplayBuffer
    noise: ActionNoise


def seed_keys(config: Config) -> jax.Array:
    """(num_seeds, 2) keys: seed k of the run uses PRNGKey(train.seed + k)."""
    t = config.train
    return jnp.stack([jax.random.PRNGKey(t.seed + k) for k in range(t.num_seeds)])


def make_train(config: Config) -> TrainFns:
    """Build the static parts once and return the jitted, seed-vmapped init and chunk."""
    config = config.validate()
    cfg_t, cfg_a = config.train, config.agent
    env = BipedEnv(config)
    num_envs = cfg_t.num_envs
    obs_size, action_size = env.observation_size, env.action_size
    learner = DDPG(cfg_a, obs_size, action_size)
    noise = ActionNoise(config.exploration, env.dt, action_size)
    example = Transition(
        obs=jnp.zeros(obs_size, jnp.float32), action=jnp.zeros(action_size, jnp.float32),
        reward=jnp.zeros((), jnp.float32), next_obs=jnp.zeros(obs_size, jnp.float32),
        done=jnp.zeros((), jnp.float32))
    buffer = ReplayBuffer(cfg_t.replay_capacity, example)
    warmup = min(cfg_t.warmup_steps, cfg_t.replay_capacity)
    batch_size = cfg_a.batch_size
    step_envs = jax.vmap(env.step)

    def init_one(key: jax.Array) -> TrainState:
        key_agent, key_env, key_run = jax.random.split(key, 3)
        zeros = jnp.zeros(num_envs, jnp.float32)
        return TrainState(
            agent=learner.init(key_agent),
            env_state=jax.vmap(env.reset)(jax.random.split(key_env, num_envs)),
            noise=noise.init(num_envs),
            replay=buffer.init(),
            episode_return=zeros,
            episode_q0=zeros,
            iteration=jnp.zeros((), jnp.int32),
            rng=key_run,
        )

    def learn(agent: AgentState, replay: ReplayState, key: jax.Array):
        """`updates_per_step` DDPG updates; returns the agent and the mean update metrics."""

        def update_once(agent, key):
            batch = buffer.sample(replay, key, batch_size)
            return learner.update(agent, batch)

        agent, metrics = jax.lax.scan(update_once, agent, jax.random.split(key, cfg_t.updates_per_step))
        return agent, jax.tree.map(jnp.mean, metrics)

    def skip_learning(agent: AgentState, replay: ReplayState, key: jax.Array):
        zero = jnp.zeros((), jnp.float32)
        return agent, {"critic_loss": zero, "q_mean": zero, "target_mean": zero, "actor_loss": zero}

    def iterate(ts: TrainState, learning: jax.Array):
        """One iteration for one seed: act, step all envs, store, learn."""
        rng, key_noise, key_random, key_learn = jax.random.split(ts.rng, 4)
        env_state = ts.env_state
        obs = env_state.obs  # (num_envs, obs_dim)
        first = env_state.info["step"] == 0  # (num_envs,) an episode starts with this obs

        mu = learner.policy(ts.agent.actor_params, obs)  # (num_envs, action_dim)
        sigma = noise.sigma(ts.iteration)
        noise_state, eps = noise.sample(noise.reset(ts.noise, first), key_noise, sigma)
        random_action = jax.random.uniform(key_random, mu.shape, jnp.float32, -1.0, 1.0)
        action = jnp.where(learning, jnp.clip(mu + eps, -1.0, 1.0), random_action)
        q_now = learner.q_value(ts.agent.critic_params, obs, mu)  # (num_envs,)
        episode_q0 = jnp.where(first, q_now, ts.episode_q0)

        next_state = step_envs(env_state, action)
        transition = Transition(obs=obs, action=action, reward=next_state.reward,
                                next_obs=next_state.info["final_obs"], done=next_state.done)
        replay = buffer.insert(ts.replay, transition)
        if cfg_t.updates_per_step > 0:
            agent, update_metrics = jax.lax.cond(learning, learn, skip_learning, ts.agent, replay, key_learn)
        else:
            agent, update_metrics = skip_learning(ts.agent, replay, key_learn)

        finished = (next_state.done + next_state.truncation) > 0  # (num_envs,)
        episode_return = ts.episode_return + next_state.reward
        metrics = dict(
            finished=finished,
            episode_return=episode_return,
            episode_q0=episode_q0,
            episode_length=env_state.info["step"] + 1,
            terminated=next_state.done > 0,
            reward=jnp.mean(next_state.reward),
            terms={k: jnp.mean(v) for k, v in next_state.metrics.items() if k.startswith("reward/")},
            nonfinite_resets=jnp.sum(next_state.metrics["env/nonfinite_resets"]),
            sigma=sigma,
            **update_metrics,
        )
        ts = TrainState(
            agent=agent, env_state=next_state, noise=noise_state, replay=replay,
            episode_return=jnp.where(finished, 0.0, episode_return), episode_q0=episode_q0,
            iteration=ts.iteration + 1, rng=rng)
        return ts, metrics

    def chunk(ts: TrainState):
        def iteration(ts, _):
            # All seeds insert the same number of transitions, so seed 0's buffer size decides
            # the warm-up for all; an unbatched predicate keeps lax.cond a real branch under vmap.
            learning = ts.replay.size[0] >= warmup
            ts, metrics = jax.vmap(lambda t: iterate(t, learning))(ts)
            return ts, ChunkMetrics(learning=learning, **metrics)

        return jax.lax.scan(iteration, ts, None, length=cfg_t.chunk_iterations)

    return TrainFns(
        init=jax.jit(jax.vmap(init_one)),
        chunk=jax.jit(chunk, donate_argnums=0),
        env=env, learner=learner, buffer=buffer, noise=noise)


PROGRAM_FREE_FIELDS = ("total_steps", "seed", "ckpt_dir", "resume", "log_interval", "checkpoint_interval",
                       "max_to_keep", "save_replay", "progress", "tensorboard")
"""TrainConfig fields that do not enter the compiled program (runs differing only in them share it)."""
_PROGRAMS: "collections.OrderedDict[str, TrainFns]" = collections.OrderedDict()


def get_train(config: Config) -> TrainFns:
    """`make_train(config)`, memoized over the fields that shape the program, so that repeated runs
    in one process (a resume, tests, sweeps over seeds) reuse the compiled chunk."""
    from bipedjax.config import to_dict

    data = to_dict(config)
    for name in PROGRAM_FREE_FIELDS:
        data["train"].pop(name)
    key = json.dumps(data, sort_keys=True)
    if key not in _PROGRAMS:
        _PROGRAMS[key] = make_train(config)
        while len(_PROGRAMS) > 2:
            _PROGRAMS.popitem(last=False)
    _PROGRAMS.move_to_end(key)
    return _PROGRAMS[key]


def seed_slice(tree, k: int):
    """Seed k's part of a seed-batched pytree."""
    return jax.tree.map(lambda x: x[k], tree)


def stack_seeds(trees: List[Any]):
    """Stack per-seed pytrees along a new leading axis, as host-made (uncommitted) arrays: arrays
    restored by orbax are committed to a device, and jit would compile the chunk again for them."""
    return jax.tree.map(lambda *xs: jnp.asarray(np.stack([np.asarray(x) for x in xs])), *trees)


def run_dirs(config: Config) -> List[Path]:
    """Where seed k logs and checkpoints: ckpt_dir itself for one seed, else ckpt_dir/seed_<k>."""
    root = Path(config.train.ckpt_dir)
    if config.train.num_seeds == 1:
        return [root]
    return [root / f"seed_{k}" for k in range(config.train.num_seeds)]


def rss_mb() -> float:
    try:
        import psutil

        return psutil.Process(os.getpid()).memory_info().rss / 2**20
    except Exception:  # psutil missing: report nothing rather than fail
        return float("nan")


def _mean_or_none(values) -> Optional[float]:
    return float(np.mean(values)) if len(values) else None


class RunLog:
    """One seed's metrics.jsonl, TensorBoard writer and episode bookkeeping (host side)."""

    def __init__(self, run_dir: Path, tensorboard: bool, episodes: int = 0, recent: Optional[List[float]] = None,
                 resume_step: Optional[int] = None):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.run_dir / "metrics.jsonl"
        if resume_step is not None and self.path.exists():
            _truncate_log(self.path, resume_step)
        self.file = open(self.path, "a", buffering=1)
        self.writer = None
        if tensorboard:
            from tensorboardX import SummaryWriter

            self.writer = SummaryWriter(str(self.run_dir / "tb"))
        self.episodes = episodes
        self.recent = collections.deque(recent or [], maxlen=AVERAGE_WINDOW)
        self._reset_interval()

    def _reset_interval(self):
        self.interval_returns, self.interval_q0, self.interval_lengths = [], [], []
        self.interval_steps: List[Dict[str, np.ndarray]] = []

    @property
    def average_reward(self) -> Optional[float]:
        return _mean_or_none(self.recent)

    def write(self, record: Dict[str, Any]) -> None:
        self.file.write(json.dumps(record) + "\n")

    def add_chunk(self, m: Dict[str, np.ndarray], first_iteration: int, num_envs: int) -> None:
        """Record a chunk's metrics for this seed (arrays with the seed axis removed)."""
        its, envs = np.nonzero(m["finished"])  # row-major: by iteration, then env
        for i, e in zip(its, envs):
            reward = float(m["episode_return"][i, e])
            q0 = float(m["episode_q0"][i, e])
            self.episodes += 1
            self.recent.append(reward)
            self.interval_returns.append(reward)
            self.interval_q0.append(q0)
            self.interval_lengths.append(int(m["episode_length"][i, e]))
            self.write({"kind": "episode", "step": (first_iteration + int(i) + 1) * num_envs,
                        "episode": self.episodes, "env": int(e), "reward": reward,
                        "average_reward": self.average_reward, "q0": q0,
                        "length": int(m["episode_length"][i, e]), "terminated": bool(m["terminated"][i, e])})
            if self.writer is not None:
                self.writer.add_scalar("episode/reward", reward, self.episodes)
                self.writer.add_scalar("episode/average_reward", self.average_reward, self.episodes)
                self.writer.add_scalar("episode/q0", q0, self.episodes)
        self.interval_steps.append({k: m[k] for k in ("reward", "terms", "nonfinite_resets", "critic_loss",
                                                      "actor_loss", "q_mean", "target_mean", "sigma", "learning")})

    def log(self, step: int, iteration: int, rates: Dict[str, float]) -> Dict[str, Any]:
        """Write the interval's "log" record (and TensorBoard scalars); returns it."""
        chunks = self.interval_steps
        learning = np.concatenate([c["learning"] for c in chunks]) if chunks else np.zeros(0, bool)

        def cat(key):
            return np.concatenate([c[key] for c in chunks]) if chunks else np.zeros(0)

        def learned_mean(key):
            values = cat(key)[learning]
            return float(np.mean(values)) if values.size else None

        record: Dict[str, Any] = {
            "kind": "log", "step": step, "time": time.time(), "iteration": iteration,
            "episodes": self.episodes,
            "episode_reward": _mean_or_none(self.interval_returns),
            "average_reward": self.average_reward,
            "q0": _mean_or_none(self.interval_q0),
            "episode_length": _mean_or_none(self.interval_lengths),
            "reward": _mean_or_none(cat("reward")),
        }
        if chunks:
            for term in chunks[0]["terms"]:
                record[term] = float(np.mean(np.concatenate([c["terms"][term] for c in chunks])))
        record.update({
            "losses/critic": learned_mean("critic_loss"),
            "losses/actor": learned_mean("actor_loss"),
            "q_mean": learned_mean("q_mean"),
            "target_mean": learned_mean("target_mean"),
            "noise_sigma": float(cat("sigma")[-1]) if chunks else None,
            "learning": bool(learning[-1]) if learning.size else False,
            "env/nonfinite_resets": int(np.sum(cat("nonfinite_resets"))),
            **rates,
            "sys/rss_mb": rss_mb(),
        })
        self.write(record)
        if self.writer is not None:
            for key, value in record.items():
                if key not in ("kind", "step", "time") and isinstance(value, (int, float)) and not isinstance(value, bool):
                    self.writer.add_scalar(key, value, step)
            self.writer.flush()
        self._reset_interval()
        return record

    def host_state(self) -> Dict[str, Any]:
        """What a checkpoint keeps of the host-side bookkeeping (to continue counts on resume)."""
        return {"episodes": self.episodes, "recent_rewards": list(self.recent)}

    def close(self):
        self.file.close()
        if self.writer is not None:
            self.writer.close()


def _truncate_log(path: Path, step: int) -> None:
    """Drop the lines written after checkpoint `step` (a crashed run's tail) before resuming."""
    kept = []
    for line in path.read_text().splitlines():
        try:
            if json.loads(line).get("step", 0) > step:
                continue
        except json.JSONDecodeError:
            continue  # a line cut by a crash
        kept.append(line)
    path.write_text("".join(line + "\n" for line in kept))


def _chunk_arrays(metrics: ChunkMetrics, k: int) -> Dict[str, Any]:
    """Seed k's metrics as host numpy arrays with leading axis = iteration."""
    m = {f.name: getattr(metrics, f.name) for f in dataclasses.fields(metrics)}
    out = {}
    for key, value in m.items():
        if key == "terms":
            out[key] = {t: np.asarray(v)[:, k] for t, v in value.items()}
        elif key == "learning":
            out[key] = np.asarray(value)
        else:
            out[key] = np.asarray(value)[:, k]
    return out


class RunResult(NamedTuple):
    fns: TrainFns  # the compiled program (fns.chunk._cache_size() counts its compiles)
    state: TrainState  # final state (seed axis first)
    steps: int  # agent steps done (summed over envs, per seed)
    records: List[List[Dict[str, Any]]]  # per seed, the "log" records written by this call
    compile_seconds: float


def _print(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run(config: Config, *, verbose: bool = True) -> RunResult:
    """Train per `config`: the Python loop over jitted chunks, with logs and checkpoints."""
    from bipedjax import checkpoint  # the only orbax importer

    config = config.validate()
    t = config.train
    dirs = run_dirs(config)
    if t.resume is not None:
        checkpoint.check_resume(config, Path(t.resume))  # before any compile
    fns = get_train(config)
    say = _print if verbose else (lambda msg: None)
    buf = fns.buffer
    say(f"replay buffer: {buf.bytes_per_transition} bytes/transition x {buf.capacity:,} = "
        f"{buf.nbytes / 2**20:,.1f} MiB per seed ({t.num_seeds} seed{'s' if t.num_seeds > 1 else ''})")

    iters_per_chunk = t.chunk_iterations
    steps_per_iteration = t.num_envs
    total_iterations = math.ceil(t.total_steps / (steps_per_iteration * iters_per_chunk)) * iters_per_chunk
    say(f"training {total_iterations * steps_per_iteration:,} agent steps per seed: "
        f"{total_iterations // iters_per_chunk} chunks of {iters_per_chunk} iterations x {t.num_envs} envs, "
        f"{t.updates_per_step} update(s) of {config.agent.batch_size} per iteration; run dir "
        f"{dirs[0] if len(dirs) == 1 else Path(t.ckpt_dir) / 'seed_<k>'}")

    resume_step, host_states = None, [{} for _ in dirs]
    if t.resume is not None:
        ts, resume_step, host_states = checkpoint.restore_run(config, Path(t.resume), fns)
        iteration = resume_step // steps_per_iteration
        say(f"resumed {t.resume} at step {resume_step:,}"
            + ("" if checkpoint.has_replay(Path(t.resume), config) else
               " (replay buffer not saved: refilling it with warm-up steps)"))
    else:
        ts = fns.init(seed_keys(config))
        iteration = 0
    logs = [RunLog(d, t.tensorboard, episodes=h.get("episodes", 0), recent=h.get("recent_rewards"),
                   resume_step=resume_step) for d, h in zip(dirs, host_states)]
    if resume_step is None:
        for log in logs:
            log.write({"kind": "start", "step": 0, "time": time.time(), "config": _config_dict(config),
                       "replay_bytes": buf.nbytes, "bytes_per_transition": buf.bytes_per_transition})
    managers = [checkpoint.manager(d, t.max_to_keep) for d in dirs]

    progress = None
    if t.progress:
        from tqdm import tqdm

        progress = tqdm(total=total_iterations * steps_per_iteration, initial=iteration * steps_per_iteration,
                        unit="step", unit_scale=True, dynamic_ncols=True, desc="train", file=sys.stderr)
    records: List[List[Dict[str, Any]]] = [[] for _ in dirs]
    compile_seconds = 0.0
    interval_time, interval_iterations, first_chunk = 0.0, 0, True
    last_log = iteration * steps_per_iteration // t.log_interval
    last_ckpt = iteration * steps_per_iteration // t.checkpoint_interval if t.checkpoint_interval else 0
    saved_step = resume_step
    try:
        while iteration < total_iterations:
            start = time.perf_counter()
            ts, metrics = fns.chunk(ts)
            metrics = jax.device_get(metrics)
            elapsed = time.perf_counter() - start
            if first_chunk:
                compile_seconds, first_chunk = elapsed, False
                say(f"first chunk (compile + {iters_per_chunk} iterations): {elapsed:.1f} s")
            else:
                interval_time += elapsed
                interval_iterations += iters_per_chunk
            first_iteration, iteration = iteration, iteration + iters_per_chunk
            step = iteration * steps_per_iteration
            for k, log in enumerate(logs):
                log.add_chunk(_chunk_arrays(metrics, k), first_iteration, steps_per_iteration)
            if progress is not None:
                progress.update(iters_per_chunk * steps_per_iteration)
                if logs[0].average_reward is not None:
                    progress.set_postfix(avg_reward=f"{logs[0].average_reward:.2f}", refresh=False)
            done = iteration >= total_iterations
            if step // t.log_interval > last_log or done:
                last_log = step // t.log_interval
                rates = _rates(interval_iterations, interval_time, config, fns, bool(metrics.learning[-1]))
                interval_time, interval_iterations = 0.0, 0
                for k, log in enumerate(logs):
                    records[k].append(log.log(step, iteration, rates))
                line = _log_line(records[0][-1], t.num_seeds)
                (progress.write(line, file=sys.stderr) if progress is not None else say(line))
            if (t.checkpoint_interval and step // t.checkpoint_interval > last_ckpt) or done:
                last_ckpt = step // t.checkpoint_interval if t.checkpoint_interval else 0
                for k, (mgr, log) in enumerate(zip(managers, logs)):
                    checkpoint.save(mgr, step, seed_slice(ts, k), config, log.host_state(), t.save_replay)
                saved_step = step
    finally:
        if progress is not None:
            progress.close()
        for log in logs:
            log.close()
        for mgr in managers:
            mgr.wait_until_finished()
            mgr.close()
    if saved_step is not None:
        say(f"checkpoint: {dirs[0] if len(dirs) == 1 else Path(t.ckpt_dir)} (step {saved_step:,})")
    return RunResult(fns=fns, state=ts, steps=iteration * steps_per_iteration, records=records,
                     compile_seconds=compile_seconds)


def _config_dict(config: Config) -> Dict[str, Any]:
    from bipedjax.config import to_dict

    return to_dict(config)


def _rates(iterations: int, seconds: float, config: Config, fns: TrainFns, learning: bool) -> Dict[str, Any]:
    if iterations == 0 or seconds <= 0:
        return {"sps/agent": None, "sps/physics": None, "sps/updates": None}
    t = config.train
    agent_sps = iterations * t.num_envs * t.num_seeds / seconds
    updates = iterations * t.updates_per_step * t.num_seeds / seconds if learning else 0.0
    return {"sps/agent": agent_sps, "sps/physics": agent_sps * config.env.substeps, "sps/updates": updates}


def _log_line(r: Dict[str, Any], num_seeds: int) -> str:
    def f(key, fmt="{:.3g}"):
        v = r.get(key)
        return "-" if v is None else fmt.format(v)

    seeds = f" (seed 0 of {num_seeds})" if num_seeds > 1 else ""
    return (f"step {r['step']:,}{seeds}: episodes {r['episodes']}, episode reward {f('episode_reward')}, "
            f"average {f('average_reward')}, Q0 {f('q0')}, length {f('episode_length', '{:.0f}')}, "
            f"critic {f('losses/critic')}, actor {f('losses/actor')}, Q {f('q_mean')}, "
            f"sigma {f('noise_sigma')}, {f('sps/agent', '{:,.0f}')} agent steps/s, "
            f"{f('sps/updates', '{:,.0f}')} updates/s, nonfinite {r['env/nonfinite_resets']}, "
            f"rss {f('sys/rss_mb', '{:,.0f}')} MiB")
