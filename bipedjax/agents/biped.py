"""The learner of a run's config for the biped: the one place where the learners (which know
nothing of the robot) meet the task's sizes and its left-right mirror maps."""

from __future__ import annotations

from typing import Callable, Optional

import jax

from bipedjax.agents.learner import Learner, make_learner
from bipedjax.agents.losses import Mirror
from bipedjax.agents.optimizers import Clock
from bipedjax.envs.robot import ACTION_SIZE
from bipedjax.envs.task import OBS_SIZE, mirror_action, mirror_obs

BIPED_MIRROR = Mirror(mirror_obs, mirror_action)
"""The biped's left-right mirror maps, as a learner takes them (`agent.actor_mirror_loss`)."""


def biped_learner(config, clock: Optional[Clock] = None,
                  lr_fraction: Optional[Callable[[jax.Array], jax.Array]] = None,
                  grad_axis: Optional[str] = None) -> Learner:
    """The learner that `config.agent` describes, sized for the biped, with its mirror maps (the
    training program adds the clock, the schedule and, data-parallel, the mesh axis)."""
    return make_learner(config.agent, config.exploration, config.env.control_dt, OBS_SIZE, ACTION_SIZE,
                        clock=clock, lr_fraction=lr_fraction, grad_axis=grad_axis, mirror=BIPED_MIRROR)
