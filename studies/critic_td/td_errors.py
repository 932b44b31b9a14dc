"""The critic's TD errors over a run's own replay buffer: where the critic loss comes from.

A checkpoint saved with its replay buffer (`train.save_replay`, which the experiment runner
turns on) holds every transition the critic trains on. For each stored row this computes the
critic target y of the learner's own update (`critic_target`, target policy smoothing drawn
once) and every critic's Q(s, a), so the logged `losses/critic` (the mean over the minibatch and
the critics of (Q - y)^2) can be taken apart by row: how much of it a few rows carry, whether
those rows end in a fall (`done`), how far Q strays from anything the rewards can add up to, and
where those rows lie: how far out their inputs are (normalized where the run normalizes) and how
much the twin critics disagree there, which TD3's minimum turns into a lower target.

Why: on corner-sphere feet the logged critic loss grows from 0.3 at 2.5M agent steps to above
1,000 at 3.5M while the mean Q stays at 25 (walking.md); this is the measurement that tells a
diverging corner of the critic from a noisy target everywhere.

  report = td_report(run_dir, step)     # TDReport: quantiles, loss shares, Q and target ranges, where
  rows = load_replay_rows(run_dir, step)  # a checkpoint's stored transitions (numpy)
  python studies/critic_td/critic_td.py RUN...  # one table row per checkpoint that kept its replay
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, NamedTuple, Optional, Tuple

import jax
import jax.numpy as jnp
import numpy as np

import bipedjax  # noqa: F401  (mujoco's GL backend and a quiet mujoco.mjx import, before the rest)
from bipedjax.agents.replay import Transition
from bipedjax.runs.checkpoint import (CheckpointError, has_replay, load_config, load_learner_state, restore_state,
                                      saved_abstract, saved_layout)
from bipedjax.training.program import training_learner

CHUNK = 50_000
"""Rows per jitted call (memory: a few hundred MB at the default network sizes)."""
TOP_SHARES = (1e-4, 1e-3, 1e-2)
"""Fractions of the rows (largest errors first) whose share of the summed squared error is told."""


class TDReport(NamedTuple):
    """The squared TD errors (Q - y)^2 of every stored row, averaged over the critics."""

    step: int
    rows: int
    mean: float  # the critic loss over the whole buffer (what the minibatch loss estimates)
    median: float
    p99: float
    p999: float
    max: float
    top_share: Dict[float, float]  # fraction of rows -> their share of the summed error
    done_share: float  # of all rows: terminations
    top_done_share: float  # of the 0.1% of rows with the largest errors: terminations
    q_range: Tuple[float, float]  # critic 1's Q(s, a) over the rows
    target_range: Tuple[float, float]  # y over the rows
    reward_range: Tuple[float, float]  # r over the rows
    discount: float
    input_extent: Tuple[float, float]  # median max |observation as the critic sees it|: top 0.1% of rows, the others
    critic_gap: Tuple[float, float]  # median |Q1 - Q2| of twin critics: top 0.1%, the others (NaN with one critic)

    @property
    def return_bound(self) -> Tuple[float, float]:
        """[min r, max r] / (1 - gamma): no discounted return of these rewards leaves it."""
        return self.reward_range[0] / (1 - self.discount), self.reward_range[1] / (1 - self.discount)


def load_replay_rows(where: Path, step: int) -> Transition:
    """The filled rows of checkpoint `step`'s replay buffer as numpy (every ring of a
    data-parallel run's buffer, `bipedjax.agents.replay.relay_shards`' layout)."""
    if not has_replay(where, step):
        raise CheckpointError(f"checkpoint {Path(where) / str(step)} holds no replay buffer "
                              f"(train with --save-replay, as the experiment runner does)")
    _, _, raw = restore_state(where, step, replay_template=saved_abstract(where, step, "replay"))
    data = {k: np.asarray(v) for k, v in raw["data"].items() if v is not None}
    shards = int(saved_layout(where, step).get("replay_shards", 1))
    capacity = data["reward"].shape[0]
    size = int(np.asarray(raw["size"]).reshape(-1)[0])  # rows filled in each ring
    rows = np.concatenate([np.arange(size) + d * (capacity // shards) for d in range(shards)])
    return Transition(**{k: v[rows] for k, v in data.items()})


def td_report(where: Path, step: int, key: Optional[jax.Array] = None) -> TDReport:
    """The squared TD errors of checkpoint `step` of run directory `where` over its replay."""
    config = load_config(where, step)
    _, agent = load_learner_state(where, step, config)
    # the training loop's learner: its agent-step clock is what the TD target's bound reads
    losses = training_learner(config).losses
    rows = load_replay_rows(where, step)
    key = jax.random.PRNGKey(0) if key is None else key

    def observe(obs):
        # as an update sees the rows: normalized where the run normalizes them
        return obs if agent.obs_stats is None else agent.obs_stats.normalize(obs)

    @jax.jit
    def errors(batch: Transition, key):
        batch = batch.replace(obs=observe(batch.obs), next_obs=observe(batch.next_obs))
        target, _ = losses.target(agent, batch, key)
        q = jnp.moveaxis(losses.q_values(agent.critic_params, batch.obs, batch.action), -1, 0)  # (critics, N)
        gap = jnp.abs(q[0] - q[1]) if q.shape[0] > 1 else jnp.full(q.shape[1:], jnp.nan)
        return jnp.mean(jnp.square(q - target), axis=0), q[0], target, jnp.max(jnp.abs(batch.obs), axis=-1), gap

    first = jax.tree.map(lambda x: x[:1], rows)
    if jax.eval_shape(lambda b: losses.target(agent, b, key)[0], first).ndim != 1:
        raise ValueError(f"{where}: the {config.agent.algo} learner's critic target is a distribution over returns, "
                         f"not a value: there is no squared TD error to take apart")
    n = rows.reward.shape[0]
    parts = [errors(jax.tree.map(lambda x: x[i:i + CHUNK], rows), jax.random.fold_in(key, i))
             for i in range(0, n, CHUNK)]
    err, q, target, extent, gap = (np.concatenate([np.asarray(p[j]) for p in parts]) for j in range(5))
    order = np.argsort(-err)
    cumulative = np.cumsum(err[order]) / max(err.sum(), 1e-30)
    top, others = order[:max(1, n // 1000)], order[max(1, n // 1000):]

    def top_and_others(x):
        return float(np.median(x[top])), float(np.median(x[others])) if others.size else float("nan")

    done = np.asarray(rows.done) > 0.5
    return TDReport(
        step=step, rows=n, mean=float(err.mean()), median=float(np.median(err)),
        p99=float(np.percentile(err, 99)), p999=float(np.percentile(err, 99.9)), max=float(err.max()),
        top_share={f: float(cumulative[max(1, int(f * n)) - 1]) for f in TOP_SHARES},
        done_share=float(done.mean()), top_done_share=float(done[top].mean()),
        q_range=(float(q.min()), float(q.max())), target_range=(float(target.min()), float(target.max())),
        reward_range=(float(rows.reward.min()), float(rows.reward.max())), discount=float(config.agent.discount),
        input_extent=top_and_others(extent), critic_gap=top_and_others(gap))
