"""The learners by name: the registry, the settings they share, and each one's own section.

  LEARNERS            agent.algo -> the learner class (`bipedjax.learner.Learner`)
  AgentConfig         the settings every learner shares: networks, optimizers, the update's
                      batch, discount and target rate (`config.agent`)
  AlgoSettings        one section per learner that has settings of its own (`config.algos.<name>`,
                      the dataclass living in the learner's file); a learner may read several
                      (td3c51 reads td3's and its own)
  make_learner(config, obs_size, action_size, grad_axis=None)
                      the learner that `config.agent.algo` names (with grad_axis: its
                      optimizers average gradients over that mesh axis, data-parallel)
  check(config)       the learner's own refusals of a config (TD3: policy_delay must divide
                      updates_per_step); `Config.validate` calls it

Adding a learner is one new file (its class, its settings dataclass) and its lines here: a
`LEARNERS` entry and, if it has settings, an `AlgoSettings` field. Nothing else in the package
imports a learner's module (tests/test_layout.py checks it); the trainer, the evaluation and
`load_policy` reach it through `make_learner`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Optional, Tuple

from bipedjax.checks import check, finite, int_at_least, layer_sizes, nonnegative, positive
from bipedjax.ddpg import DDPG
from bipedjax.learner import Learner, Mirror, target_bound_applies
from bipedjax.td3 import TD3, TD3Config
from bipedjax.td3c51 import TD3C51, TD3C51Config

LEARNERS = {"ddpg": DDPG, "td3": TD3, "td3c51": TD3C51}
"""The learners by `agent.algo` name."""

AlgoName = Literal[tuple(LEARNERS)]


@dataclass(frozen=True)
class AlgoSettings:
    """Each learner's own settings (`--policy-delay`, `--num-atoms`, ...); the learner reads the
    sections it names in its `settings`."""

    td3: TD3Config = field(default_factory=TD3Config)
    """TD3's: actor delay and target policy smoothing (read by td3 and td3c51)."""
    td3c51: TD3C51Config = field(default_factory=TD3C51Config)
    """The distributional critic's support (read by td3c51)."""

    def validate(self) -> None:
        for name in LEARNERS:
            for section in LEARNERS[name].settings:
                getattr(self, section).validate()


@dataclass(frozen=True)
class AgentConfig:
    """The settings every learner shares: networks, optimizers and the update (the paper's Table
    1, the MathWorks example's options); each learner's own are in `AlgoSettings`."""

    algo: AlgoName = "td3"
    """Learning algorithm: ddpg (the paper's Table 1), td3 (Fujimoto et al.: twin critics,
    clipped double-Q target with target policy smoothing, delayed actor and target updates;
    the paper's and MathWorks' second agent) or td3c51 (TD3 with FastTD3's distributional
    critic)."""
    actor_hidden: Tuple[int, ...] = (256, 256)
    """Actor hidden layer sizes, each followed by ReLU: obs -> 256 -> 256 -> 6 -> tanh (the
    paper's and MathWorks' 400-300 is in `--preset paper`)."""
    critic_hidden: Tuple[int, ...] = (256, 256)
    """Critic observation-path layer sizes (ReLU between them, none after the last); the action
    path is one linear layer of the last size, added to the observation path, then ReLU -> 1."""
    actor_final_init: float = 5e-3
    """Half-width of the uniform init of the actor's last layer (MathWorks 5e-3; Lillicrap et al.
    used 3e-3). Other layers: U(+-1/sqrt(fan_in)), weights and biases."""
    critic_final_init: float = 5e-3
    """Half-width of the uniform init of the critic's last layer (MathWorks 5e-3; Lillicrap 3e-3)."""
    actor_lr: float = 3e-4
    """Actor Adam learning rate (the paper: 1e-3, in `--preset paper`; Fujimoto et al.'s TD3: 3e-4)."""
    critic_lr: float = 3e-4
    """Critic Adam learning rate (the paper: 1e-3, in `--preset paper`)."""
    actor_l2: float = 1e-5
    """Actor L2 regularization factor lambda: adds lambda/2 * sum(W^2) over the weight matrices
    (not biases) to the actor loss, as MATLAB's L2RegularizationFactor (MathWorks: 1e-5)."""
    critic_l2: float = 2e-4
    """Critic L2 regularization factor, same form (MathWorks: 2e-4)."""
    grad_clip: float = 1.0
    """Gradient threshold: the global L2 norm of each network's gradient is clipped to this before
    Adam (MathWorks: 1). 0 turns clipping off."""
    discount: float = 0.99
    """Discount factor gamma (0.99)."""
    batch_size: int = 256
    """Minibatch size of each gradient update (256)."""
    tau: float = 5e-3
    """Target smoothing factor: target <- tau * online + (1 - tau) * target after each actor
    update (5e-3)."""
    critic_layer_norm: bool = False
    """Layer normalization before each ReLU of the critic (a common stabilizer of off-policy
    critics; the paper's critic has none)."""
    critic_huber_delta: float = 0.0
    """0: the critic fits the TD target by squared error (the paper). > 0: by a Huber loss of this
    width (as DQN), scaled to equal the squared error within +-delta and grow linearly beyond,
    so a few rows with huge errors (a critic diverging in a corner of its inputs, critic_td.md)
    cannot take over the clipped gradient. The logged critic loss stays the squared error. A
    resume may change it (`config.RESUME_MAY_DIFFER`). Not for td3c51 (its loss is a
    cross-entropy)."""
    critic_target_range: Tuple[float, ...] = (-50.0, 50.0)
    """(low, high): the critic's TD target is clipped to this range of returns, as td3c51's support
    [v_min, v_max] bounds its critic, from `critic_target_range_from` agent steps on; (): unbounded
    (the paper). Its aim: a floor under a downward spiral that TD3's minimum over its twin critics
    feeds where they disagree, a corner of rare inputs (near falls, far out in the normalized
    observations) whose Q sinks far below any return the reward pays (critic_td.md). Set it
    around the reward's returns: r1-capped's and r1-swing's stay within about [-51, 23] on a
    sound critic, and 0.375 / (1 - gamma) = 37.5 bounds them above; another reward has other
    returns. `--critic-target-range` with no values: unbounded. A resume may change it
    (`config.RESUME_MAY_DIFFER`). td3c51 ignores the default and refuses another range (its
    support bounds it already)."""
    critic_target_range_from: int = 2_000_000
    """Agent steps (per seed, summed over its envs) from which `critic_target_range` bounds the TD
    target; 0: from the first update. The default starts at the default budget, with the
    learning rates' annealing (`train.lr_anneal_start`): the default run is unbounded, and a run
    trained or resumed past 2.0M agent steps is bounded there (walking.md rows 46 and 54). A run
    whose budget ends there or before is not bounded. A resume may change it."""
    mirror_batches: bool = True
    """Use the robot's left-right mirror symmetry: the second half of every minibatch is the
    mirror image of the first half (states, actions and next states mirrored, `task.mirror_obs`
    and `task.mirror_action`; the reward's part that changes sign in the mirror, r2's linear
    v_y, is stored with each transition and flipped), so the critic and actor learn both sides
    of every transition (batch_size must be even). The paper has no mirroring."""
    actor_mirror_loss: float = 1.0
    """Weight w of an actor symmetry loss (Yu, Turk & Liu 2018, "Learning Symmetric and Low-Energy
    Locomotion"): w * mean over the minibatch of |mu(mirror(s)) - mirror(mu(s))|^2 is added to the
    actor's loss, so the policy acts in a state's mirror image as the mirror image of its action
    there; a gait with one leg always leading (a skip, a split stance) breaks that. It regularizes
    the policy, where `mirror_batches` adds mirrored data (either works without the other). With
    `normalize_observations` the mirror image is that of the raw observation, normalized. 0: off
    (before 2026-12-21's default, and in `--preset paper`)."""
    policy_average: float = 0.0
    """Rate rho of a Polyak average of the actor, average <- (1 - rho) average + rho actor after
    every actor update, which is then the run's policy: the in-training evaluation, the best
    checkpoint's choice, `load_policy` and evaluate.py use it (0: the online actor). It smooths
    the policy over about 1 / rho actor updates."""
    act_with_average: bool = False
    """Explore with the averaged actor too (needs policy_average > 0), instead of the online one."""
    normalize_observations: bool = True
    """Normalize the observations the actor and critic see by the running mean and std of those
    trained on (every minibatch adds to them; clipped to +-10 std), as FastTD3 and brax do; the
    statistics are part of the policy (checkpoints, evaluation). Off before 2026-12-21's default
    and in `--preset paper`."""

    def validate(self) -> None:
        check(self.algo in LEARNERS, f"agent.algo: unknown algorithm {self.algo!r}; choose one of {', '.join(LEARNERS)}")
        layer_sizes("agent.actor_hidden", self.actor_hidden)
        layer_sizes("agent.critic_hidden", self.critic_hidden)
        for name in ("actor_final_init", "critic_final_init", "actor_lr", "critic_lr", "tau"):
            positive(f"agent.{name}", getattr(self, name))
        for name in ("actor_l2", "critic_l2", "grad_clip"):
            nonnegative(f"agent.{name}", getattr(self, name))
        finite("agent.discount", self.discount)
        check(0.0 <= self.discount <= 1.0, f"agent.discount must be in [0, 1], got {self.discount!r}")
        check(self.tau <= 1.0, f"agent.tau must be in (0, 1], got {self.tau!r}")
        int_at_least("agent.batch_size", self.batch_size, 1)
        nonnegative("agent.actor_mirror_loss", self.actor_mirror_loss)
        nonnegative("agent.critic_huber_delta", self.critic_huber_delta)
        bound = self.critic_target_range
        check(bound == () or (len(bound) == 2 and all(math.isfinite(x) for x in bound) and bound[0] < bound[1]),
              f"agent.critic_target_range must be () or (low, high) with finite low < high, got {bound!r}")
        int_at_least("agent.critic_target_range_from", self.critic_target_range_from, 0)
        nonnegative("agent.policy_average", self.policy_average)
        check(self.policy_average <= 1.0, f"agent.policy_average must be in [0, 1], got {self.policy_average!r}")
        check(not self.act_with_average or self.policy_average > 0,
              "agent.act_with_average needs agent.policy_average > 0")
        check(not self.mirror_batches or self.batch_size % 2 == 0,
              f"agent.batch_size ({self.batch_size}) must be even with agent.mirror_batches")


def bounds_td_target(config) -> bool:
    """Whether the run's TD targets are bounded within its budget (`learner.target_bound_applies`,
    by a learner that reads `agent.critic_target_range`)."""
    return target_bound_applies(config) and learner_class(config).bounds_target


def learner_class(config):
    check(config.agent.algo in LEARNERS,
          f"agent.algo: unknown algorithm {config.agent.algo!r}; choose one of {', '.join(LEARNERS)}")
    return LEARNERS[config.agent.algo]


def check_config(config) -> None:
    """The chosen learner's own refusals of `config` (a `bipedjax.config.Config`)."""
    learner_class(config).check_config(config)


def make_learner(config, obs_size: int, action_size: int, grad_axis: Optional[str] = None,
                 mirror: Optional[Mirror] = None) -> Learner:
    """The learner that `config.agent.algo` names, for obs_size observations and action_size
    actions (`bipedjax.task.OBS_SIZE`, `bipedjax.robot.ACTION_SIZE`); with `grad_axis`, its
    optimizers average the gradients over that mapped axis (data-parallel training,
    `bipedjax.learner.average_gradients`); `mirror`: the task's mirror maps, which
    `agent.actor_mirror_loss` needs (a policy alone does not)."""
    return learner_class(config)(config, obs_size, action_size, grad_axis=grad_axis, mirror=mirror)
