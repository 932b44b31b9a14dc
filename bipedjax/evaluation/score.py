"""Evaluation inside training: deterministic full-length episodes on fixed keys, scored, so that
a run keeps its best policy and not only its last one.

Every `train.eval_interval` agent steps the trainer runs the actor without exploration noise on
`train.eval_episodes` episodes drawn from the keys of `EVAL_SEED` (the same episodes every
time; the run's env config, parameter noise and reset strategy included), batched on MJX in one
compiled program (`bipedjax.evaluation.rollout.MjxRollout`, compiled at the first evaluation), and sorts
them with the paper's gait rule (`bipedjax.evaluation.gait`, its default thresholds). Metrics:

  eval/episodes        episodes per evaluation
  eval/return          mean episode return
  eval/falls           episodes that ended before Tf (fall, stray, tip or blow-up)
  eval/length          mean episode length, s
  eval/forward_speed   mean forward speed (distance / duration), m/s
  eval/lateral_drift   mean |y_end - y_start|, m
  eval/walk_fraction   share of the episodes classified res4 (two legs, straight, no fall)
  eval/score           walk_fraction + 0.5 (1 - falls / episodes) + 0.1 length / Tf: what
                       "best" maximizes; a walk counts twice as much as staying up, and the
                       length term orders the checkpoints that all fall (the first ones of
                       every run) by how long they stay up

evaluate.py draws its episodes from --seed 0 by default, other keys than these, so that a
checkpoint chosen on these episodes is judged on fresh ones.
"""

from __future__ import annotations

from typing import Any, Dict, Optional

import jax
import numpy as np

from bipedjax.evaluation.stats import episode_stats
from bipedjax.config import Config
from bipedjax.envs.env import BipedEnv
from bipedjax.evaluation.gait import GaitConfig, classify_rollout
from bipedjax.agents.learner import Learner
from bipedjax.evaluation.rollout import MjxRollout, Rollout


EVAL_SEED = 1000
"""Seed of the in-training evaluation's episode keys: the same episodes at every evaluation, and
other keys than evaluate.py's (seed 0 by default), so a checkpoint chosen on them is judged on
fresh ones."""


def score(walk_fraction: float, fall_fraction: float, length_fraction: float) -> float:
    """The best checkpoint's criterion (see the module docstring)."""
    return float(walk_fraction + 0.5 * (1.0 - fall_fraction) + 0.1 * length_fraction)


def rollout_metrics(r: Rollout, gait_cfg: GaitConfig, episode_seconds: float) -> Dict[str, float]:
    """The eval/* metrics of recorded deterministic episodes."""
    s = episode_stats(r)
    labels = [g["class"] for g in classify_rollout(r, gait_cfg)]
    walk_fraction = float(np.mean([label == "res4" for label in labels]))
    falls = int(s["fell"].sum())
    return {
        "eval/episodes": r.num_episodes,
        "eval/return": float(s["reward"].mean()),
        "eval/falls": falls,
        "eval/length": float(s["seconds"].mean()),
        "eval/forward_speed": float(s["forward_speed"].mean()),
        "eval/lateral_drift": float(s["lateral_drift"].mean()),
        "eval/walk_fraction": walk_fraction,
        "eval/score": score(walk_fraction, falls / r.num_episodes, float(s["seconds"].mean()) / episode_seconds),
    }


def evaluation_rollout(config: Config, learner: Learner) -> MjxRollout:
    """The MJX rollout an Evaluator of `config` runs: its env without auto-reset, the learner's
    deterministic policy."""
    return MjxRollout(BipedEnv(config, auto_reset=False), learner.policy)


class Evaluator:
    """`evaluator(policy_params) -> eval/* metrics` for one seed's policy (`learner.policy_params`
    of its state: with observation normalization the actor and its statistics; see the module
    docstring)."""

    def __init__(self, config: Config, learner: Learner, rollout: Optional[MjxRollout] = None):
        """`rollout`: the compiled rollout of an earlier Evaluator of the same env and learner, to
        reuse (`evaluation_rollout`); by default a new one, compiled at its first call."""
        t = config.train
        self.rollout = rollout or evaluation_rollout(config, learner)
        self.keys = jax.random.split(jax.random.PRNGKey(EVAL_SEED), t.eval_episodes)
        self.gait_cfg = GaitConfig()
        self.episode_seconds = config.env.episode_seconds

    def __call__(self, policy_params: Any) -> Dict[str, float]:
        return rollout_metrics(self.rollout(policy_params, self.keys), self.gait_cfg, self.episode_seconds)
