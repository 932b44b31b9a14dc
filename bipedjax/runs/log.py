"""A run's log: the writer and the reader of `metrics.jsonl`, and its TensorBoard mirror.

metrics.jsonl: one JSON object per line; every line has "kind" and "step" (agent steps summed
over all envs when it was written). Kinds:

  {"kind": "start", "step": 0, "time", "config", "replay_bytes", "bytes_per_transition"}
      once, when a run starts (not on resume).
  {"kind": "episode", "step", "episode", "env", "reward", "average_reward", "q0", "length",
   "terminated"}
      one per finished training episode, in order of completion: "episode" counts from 1 over
      the run (resumes continue the count), "env" is the env index, "reward" the undiscounted
      episode return, "average_reward" the mean of the last 250 episode rewards including this
      one (MATLAB's training-monitor average; fewer at the start), "q0" the critic's estimate
      Q(s0, mu(s0)) at the episode's first observation, taken when that step was acted on,
      "length" in agent steps, "terminated" true for a fall (false: time limit reached).
      This is what Fig. 5 (episode reward vs average reward) and Fig. 6 (reward vs Q0) plot.
  {"kind": "log", "step", "time", "iteration", <metrics>}
      one per log interval. Every metric is named `<group>/<name>`, the same in TensorBoard:
        episodes/count                  episodes finished since the run started
        episodes/reward, episodes/q0, episodes/length
                                        means over the episodes finished in the interval (null
                                        when none)
        episodes/average_reward         the last-250 average
        reward/total, reward/<term>     per-step means over all envs and steps of the interval
                                        (terms raw, unscaled)
        <the learner's metrics>         whatever its update returns (DDPG: losses/critic, the
                                        TD loss; losses/actor, -mean Q, L2 excluded; q/mean;
                                        q/target), means over the interval's updates (null in
                                        warm-up)
        <the learner's explore metrics> their values at the end of the interval (the default
                                        exploration: noise/sigma, the action noise's sigma)
        train/learning                  updates ran at the end of the interval
        env/nonfinite_resets            blown-up physics resets in the interval
        sps/agent, sps/physics, sps/updates
                                        agent steps, physics steps and gradient updates per
                                        second of wall time over the interval (summed over
                                        seeds; the first chunk's compile excluded)
        sys/rss_mb                      the process's resident memory
  {"kind": "eval", "step", "time", "wall_seconds", "eval/<metric>"..., "eval/best"}
      one per evaluation inside training (`train.eval_interval`; the metrics: see
      bipedjax/evaluation/score.py): "wall_seconds" is the run's training wall-clock time so far,
      compiles and evaluations included, continued over resumes (against it, eval/walk_fraction
      is the time-to-walk curve); "eval/best" whether this evaluation's score is the run's best so
      far (its checkpoint is then in <run dir>/best/).
TensorBoard (`tb/`) gets every numeric metric of the "log" and "eval" lines at their step, and per
episode `episode/reward`, `episode/average_reward` and `episode/q0` at the episode's number.
On resume, lines with a step beyond the restored checkpoint's (written after it, before the
run stopped) are dropped, so the log continues without duplicates.
"""

from __future__ import annotations

import collections
import json
import os
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np
import psutil
from tensorboardX import SummaryWriter

AVERAGE_WINDOW = 250
"""Episodes in the average reward (MATLAB's ScoreAveragingWindowLength in the example)."""


def rss_mb() -> float:
    return psutil.Process(os.getpid()).memory_info().rss / 2**20


def _mean_or_none(values) -> Optional[float]:
    return float(np.mean(values)) if len(values) else None


class RunLog:
    """One seed's metrics.jsonl, TensorBoard writer and episode bookkeeping (host side)."""

    def __init__(self, run_dir: Path, tensorboard: bool, host: Optional[Dict[str, Any]] = None,
                 resume_step: Optional[int] = None, write: bool = True):
        """`host`: a checkpoint's `host_state()` to continue from (on resume). `write` False: the
        same bookkeeping, nothing written (the other processes of a distributed run)."""
        host = host or {}
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / "metrics.jsonl"
        if write:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            if resume_step is not None and self.path.exists():
                _truncate_log(self.path, resume_step)
        self.file = open(self.path if write else os.devnull, "a", buffering=1)
        self.writer = SummaryWriter(str(self.run_dir / "tb")) if tensorboard and write else None
        self.episodes = host.get("episodes", 0)
        self.recent = collections.deque(host.get("recent_rewards") or [], maxlen=AVERAGE_WINDOW)
        self.best_score: Optional[float] = host.get("best_score")
        self.best_step: Optional[int] = host.get("best_step")
        self.wall_seconds: float = host.get("wall_seconds", 0.0)
        self._reset_interval()

    def _reset_interval(self):
        self.interval_returns, self.interval_q0, self.interval_lengths = [], [], []
        self.interval_steps: List[Dict[str, Any]] = []

    @property
    def average_reward(self) -> Optional[float]:
        return _mean_or_none(self.recent)

    def write(self, record: Dict[str, Any]) -> None:
        self.file.write(json.dumps(record) + "\n")

    def add_chunk(self, m: Dict[str, Any], first_iteration: int, num_envs: int) -> None:
        """Record a chunk's metrics for this seed (`ChunkMetrics` fields as numpy arrays, the
        seed axis removed)."""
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
        self.interval_steps.append({k: m[k] for k in ("reward", "terms", "nonfinite_resets", "explore", "update",
                                                      "learning")})

    def log(self, step: int, iteration: int, extra: Dict[str, Any]) -> Dict[str, Any]:
        """Write the interval's "log" record (and TensorBoard scalars) with `extra` metrics
        (rates) added; returns it."""
        chunks = self.interval_steps
        learning = np.concatenate([c["learning"] for c in chunks]) if chunks else np.zeros(0, bool)

        def cat(key):
            return np.concatenate([c[key] for c in chunks]) if chunks else np.zeros(0)

        record: Dict[str, Any] = {
            "kind": "log", "step": step, "time": time.time(), "iteration": iteration,
            "episodes/count": self.episodes,
            "episodes/reward": _mean_or_none(self.interval_returns),
            "episodes/average_reward": self.average_reward,
            "episodes/q0": _mean_or_none(self.interval_q0),
            "episodes/length": _mean_or_none(self.interval_lengths),
            "reward/total": _mean_or_none(cat("reward")),
        }
        if chunks:
            for term in chunks[0]["terms"]:
                record[term] = float(np.mean(np.concatenate([c["terms"][term] for c in chunks])))
            for name in chunks[0]["explore"]:  # the learner's exploration metrics, at the interval's end
                record[name] = float(np.asarray(chunks[-1]["explore"][name])[-1])
            for name in chunks[0]["update"]:  # the learner's own metrics, whatever they are
                values = np.concatenate([c["update"][name] for c in chunks])[learning]
                record[name] = float(np.mean(values)) if values.size else None
        record.update({
            "train/learning": bool(learning[-1]) if learning.size else False,
            "env/nonfinite_resets": int(np.sum(cat("nonfinite_resets"))),
            **extra,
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

    def log_eval(self, step: int, metrics: Dict[str, float]) -> bool:
        """Write an "eval" record (and TensorBoard scalars); returns whether its eval/score is the
        best so far (strictly: a tie keeps the earlier checkpoint)."""
        best = self.best_score is None or metrics["eval/score"] > self.best_score
        if best:
            self.best_score, self.best_step = metrics["eval/score"], step
        record = {"kind": "eval", "step": step, "time": time.time(), "wall_seconds": self.wall_seconds,
                  **metrics, "eval/best": best}
        self.write(record)
        if self.writer is not None:
            for key, value in metrics.items():
                self.writer.add_scalar(key, value, step)
            self.writer.flush()
        return best

    def host_state(self) -> Dict[str, Any]:
        """What a checkpoint keeps of the host-side bookkeeping (to continue counts on resume)."""
        return {"episodes": self.episodes, "recent_rewards": list(self.recent), "best_score": self.best_score,
                "best_step": self.best_step, "wall_seconds": self.wall_seconds}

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


def read_records(path: Path, kind: str) -> List[Dict[str, Any]]:
    """The lines of one kind, in file order; lines that are not JSON objects (a run killed
    mid-write) are skipped."""
    records = []
    with open(path) as fh:
        for line in fh:
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and rec.get("kind") == kind:
                records.append(rec)
    return records


def read_training_log(path: Path) -> Dict[str, np.ndarray]:
    """The episode records of a run's metrics.jsonl as arrays: episode, episode_reward,
    average_reward, q0 (empty arrays when the log has no episodes)."""
    episodes, rewards, averages, q0s = [], [], [], []
    for rec in read_records(path, "episode"):
        if rec.get("reward") is None:
            continue
        episodes.append(rec.get("episode", len(episodes) + 1))
        rewards.append(rec["reward"])
        averages.append(_number(rec.get("average_reward")))
        q0s.append(_number(rec.get("q0")))
    as_array = lambda x: np.asarray(x, np.float64)  # noqa: E731
    return {"episode": as_array(episodes), "episode_reward": as_array(rewards),
            "average_reward": as_array(averages), "q0": as_array(q0s)}


def _number(x) -> float:
    return float("nan") if x is None else float(x)
