"""The whole run's config (`Config`), and which of its fields a resume and the compiled program
may ignore."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Annotated

import tyro

from bipedjax.config.agent import AgentConfig, ExplorationConfig
from bipedjax.config.checks import check
from bipedjax.config.env import EnvConfig, RandomizeConfig
from bipedjax.config.reward import RewardConfig
from bipedjax.config.train import TrainConfig, check_divisible


@dataclass(frozen=True)
class Config:
    """The whole run."""

    env: EnvConfig = field(default_factory=EnvConfig)
    """The robot, its physics and the episode."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """The reward: a named scale table and its changes."""
    randomize: RandomizeConfig = field(default_factory=RandomizeConfig)
    """Parameter-space noise on the physics."""
    # The learner's and the loop's options are flat on the command line (train.py --num-envs 64
    # --actor-lr 3e-4 --policy-delay 2 --sigma 0.2).
    agent: Annotated[AgentConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=AgentConfig)
    """The learner: algorithm, networks, optimizers, the update."""
    exploration: Annotated[ExplorationConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=ExplorationConfig)
    """Action noise while training."""
    train: Annotated[TrainConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=TrainConfig)
    """The training loop, replay, logs and checkpoints."""

    def validate(self) -> "Config":
        for f in dataclasses.fields(self):
            getattr(self, f.name).validate()
        if self.agent.algo in ("td3", "td3c51"):
            # the learner scans groups of policy_delay critic updates and one actor update, so an
            # iteration's updates come in whole groups
            check(self.train.updates_per_step % self.agent.policy_delay == 0,
                  f"agent.policy_delay ({self.agent.policy_delay}) must divide train.updates_per_step "
                  f"({self.train.updates_per_step}) for {self.agent.algo}")
        if self.train.devices != "auto":  # auto is counted when the program is built
            check_divisible(self, self.train.devices)
        return self


HOST_FIELDS = ("total_steps", "seed", "ckpt_dir", "resume", "log_interval", "checkpoint_interval",
               "max_to_keep", "save_replay", "progress", "tensorboard", "eval_interval", "eval_episodes")
"""TrainConfig fields that never enter the compiled training program: runs differing only in
them share one program (the trainer's memo)."""
LAYOUT_FIELDS = ("devices", "parallel")
"""TrainConfig fields that say how a process runs the program, not what it learns: they shape the
compiled program, but a resume may change them (restore onto another device count)."""
SCHEDULE_FIELDS = ("lr_anneal_to", "lr_anneal_start", "lr_anneal_steps")
"""TrainConfig fields of the learning-rate schedule: they plan the steps ahead."""
RUN_ONLY_FIELDS = ("seed", "num_seeds", "ckpt_dir", "resume", "progress", "tensorboard", "log_interval",
                   "checkpoint_interval", "max_to_keep", "save_replay", "devices", "parallel")
"""TrainConfig fields that say where and how one run goes, not what it learns: a preset leaves them
to the defaults, and the experiment store's key leaves them out (the layout but where it changes
what a seed computes)."""
RESUME_MAY_DIFFER = (tuple(f"train.{name}" for name in HOST_FIELDS if name != "seed")
                     + tuple(f"train.{name}" for name in LAYOUT_FIELDS + SCHEDULE_FIELDS)
                     + ("agent.critic_target_range", "agent.critic_target_range_from"))
"""Dotted names of the fields a resume may change: the host's, the layout, and what plans the
steps ahead (the schedule, the TD target's bound: no state depends on them). The seed may not
change (the restored state carries on its random streams); every other field must match."""
