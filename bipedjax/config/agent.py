"""The learner's sections of the config: the agent (`AgentConfig`: the algorithm, networks,
optimizers and the update, the paper's Table 1 and the MathWorks example's options) and its
exploration while training (`ExplorationConfig`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Tuple, get_args

from bipedjax.config.checks import check, finite, int_at_least, layer_sizes, nonnegative, positive

AlgoName = Literal["ddpg", "td3", "td3c51"]
ALGOS = get_args(AlgoName)


@dataclass(frozen=True)
class AgentConfig:
    """The learner. ddpg, td3 and td3c51 share every setting here; the TD3 settings (policy
    delay, target smoothing) are read by td3 and td3c51, the support by td3c51 only."""

    algo: AlgoName = "td3"
    """Learning algorithm: ddpg (the paper's Table 1: one critic, the actor and targets every
    update, no target smoothing), td3 (Fujimoto et al.: twin critics and their minimum in the
    target, target policy smoothing, a delayed actor and targets; the paper's and MathWorks'
    second agent) or td3c51 (TD3 with FastTD3's distributional critic over `num_atoms` atoms)."""
    actor_hidden: Tuple[int, ...] = (256, 256)
    """Actor hidden layer sizes, each followed by ReLU: obs -> 256 -> 256 -> 6 -> tanh (the
    paper's and MathWorks' 400-300 is in `--preset paper`)."""
    critic_hidden: Tuple[int, ...] = (256, 256)
    """Critic observation-path layer sizes (ReLU between them, none after the last); the action
    path is one linear layer of the last size, added to the observation path, then ReLU -> 1."""
    final_init: float = 5e-3
    """Half-width of the uniform init of both networks' last layer (MathWorks 5e-3; Lillicrap et
    al. used 3e-3). Other layers: U(+-1/sqrt(fan_in)), weights and biases."""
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
    policy_delay: int = 2
    """td3, td3c51: critic updates per actor update; the targets move with the actor (MathWorks'
    PolicyUpdateFrequency and TargetUpdateFrequency, 2). It must divide updates_per_step."""
    target_noise: float = 0.2
    """td3, td3c51: std of the Gaussian noise on the target actor's action in the critic's target
    (target policy smoothing; MathWorks 0.2)."""
    target_noise_clip: float = 0.5
    """td3, td3c51: the smoothing noise is clipped to +-this before it is added (MathWorks 0.5)."""
    num_atoms: int = 101
    """td3c51: atoms of the critic's return distribution, evenly spaced on [v_min, v_max]
    (FastTD3: 101)."""
    v_min: float = -20.0
    """td3c51: the lowest atom; returns below it count at it."""
    v_max: float = 60.0
    """td3c51: the highest atom; returns above it count at it. [-20, 60] covers the discounted
    returns of r1 and r2 at gamma 0.99 (about 0.3-0.5 a step at a walk, so 30-50)."""
    critic_target_range: Tuple[float, ...] = (-50.0, 50.0)
    """ddpg, td3: (low, high) clips the critic's TD target to this range of returns from
    `critic_target_range_from` agent steps on; (): unbounded (the paper). It floors the downward
    spiral that TD3's minimum over its twins feeds where they disagree, in a corner of rare inputs
    (docs/notebook/critic_td.md); set it around the reward's returns (the default reward's stay
    within about [-51, 23] on a sound critic). td3c51's support bounds its critic instead."""
    critic_target_range_from: int = 2_000_000
    """Agent steps (per seed) from which `critic_target_range` bounds the TD target; 0: from the
    first update. Measured: bounded from 2.0M, twice the default budget keeps the walk on every
    seed tried (walking.md rows 46, 54, 62); bounded from the start, a 2.0M run cannot be told from
    an unbounded one (row 47). A resume may change it."""
    mirror_batches: bool = True
    """Use the robot's left-right mirror symmetry: the second half of every minibatch is the
    mirror image of the first half (states, actions and next states mirrored; the reward's part
    that changes sign in the mirror, r2's linear v_y, is stored with each transition and flipped),
    so both sides of every transition are learned (batch_size must be even). The paper has none."""
    actor_mirror_loss: float = 1.0
    """Weight w of an actor symmetry loss (Yu, Turk & Liu 2018): w * mean |mu(mirror(s)) -
    mirror(mu(s))|^2 is added to the actor's loss, so the policy acts in a state's mirror image
    as the mirror image of its action there; a gait with one leg always leading breaks that.
    With `normalize_observations` the mirror image is that of the raw observation. 0: off."""
    policy_average: float = 0.0
    """Rate rho of a Polyak average of the actor, average <- (1 - rho) average + rho actor after
    every actor update, which is then the run's policy (the in-training evaluation, the best
    checkpoint, `load_policy`); exploration keeps the online actor. 0: the online actor."""
    normalize_observations: bool = True
    """Normalize the observations the actor and critic see by the running mean and std of those
    trained on (every minibatch adds to them; clipped to +-10 std), as FastTD3 and brax do; the
    statistics are part of the policy (checkpoints, evaluation)."""

    def validate(self) -> None:
        check(self.algo in ALGOS, f"agent.algo: unknown algorithm {self.algo!r}; choose one of {', '.join(ALGOS)}")
        layer_sizes("agent.actor_hidden", self.actor_hidden)
        layer_sizes("agent.critic_hidden", self.critic_hidden)
        for name in ("final_init", "actor_lr", "critic_lr", "tau"):
            positive(f"agent.{name}", getattr(self, name))
        for name in ("actor_l2", "critic_l2", "grad_clip", "actor_mirror_loss", "target_noise", "target_noise_clip"):
            nonnegative(f"agent.{name}", getattr(self, name))
        finite("agent.discount", self.discount)
        check(0.0 <= self.discount <= 1.0, f"agent.discount must be in [0, 1], got {self.discount!r}")
        check(self.tau <= 1.0, f"agent.tau must be in (0, 1], got {self.tau!r}")
        int_at_least("agent.batch_size", self.batch_size, 1)
        int_at_least("agent.policy_delay", self.policy_delay, 1)
        int_at_least("agent.num_atoms", self.num_atoms, 2)
        finite("agent.v_min", self.v_min)
        finite("agent.v_max", self.v_max)
        check(self.v_min < self.v_max, f"agent: need v_min < v_max, got {self.v_min} and {self.v_max}")
        bound = self.critic_target_range
        check(bound == () or (len(bound) == 2 and all(math.isfinite(x) for x in bound) and bound[0] < bound[1]),
              f"agent.critic_target_range must be () or (low, high) with finite low < high, got {bound!r}")
        check(self.algo != "td3c51" or bound in ((), AgentConfig.critic_target_range),
              "agent.critic_target_range is for ddpg and td3; td3c51's support (agent.v_min, v_max) bounds "
              "its critic (it ignores the default range)")
        int_at_least("agent.critic_target_range_from", self.critic_target_range_from, 0)
        nonnegative("agent.policy_average", self.policy_average)
        check(self.policy_average <= 1.0, f"agent.policy_average must be in [0, 1], got {self.policy_average!r}")
        check(not self.mirror_batches or self.batch_size % 2 == 0,
              f"agent.batch_size ({self.batch_size}) must be even with agent.mirror_batches")


NoiseName = Literal["ou", "none"]
NOISE_NAMES = get_args(NoiseName)


@dataclass(frozen=True)
class ExplorationConfig:
    """Action noise added to the actor's output while training (parameter-space noise is
    `RandomizeConfig`)."""

    noise: NoiseName = "ou"
    """ou: Ornstein-Uhlenbeck per env and action, x <- x + theta (mu - x) Ts + sigma sqrt(Ts) N(0, 1)
    (MathWorks' discretization, Ts = env.control_dt), reset to 0 at each episode start; none:
    the deterministic actor."""
    theta: float = 1.0
    """OU mean attraction constant (MathWorks: 1)."""
    mu: float = 0.0
    """OU mean."""
    sigma: float = 0.1
    """OU's sigma in every env (stationary std about sigma / sqrt(2 theta); MathWorks: 0.1) when
    `env_sigma_range` is empty; with a range, the reference its stds are scaled from."""
    env_sigma_range: Tuple[float, ...] = (0.01, 0.3)
    """Mixed exploration (Parallel Q-Learning, Li et al. 2023; FastTD3): (low, high) gives env i
    of N the noise std low + (high - low) i / (N - 1), so a few envs explore far and the rest
    stay near the policy (with the envs split over devices, each device spreads its own envs
    over the range); empty: every env uses sigma (the paper's and MathWorks' one std)."""

    def validate(self) -> None:
        check(self.noise in NOISE_NAMES, f"exploration.noise: unknown noise {self.noise!r}; choose one of {', '.join(NOISE_NAMES)}")
        finite("exploration.mu", self.mu)
        for name in ("theta", "sigma"):
            nonnegative(f"exploration.{name}", getattr(self, name))
        r = self.env_sigma_range
        check(len(r) in (0, 2), f"exploration.env_sigma_range must be empty or (low, high), got {r!r}")
        if r:
            for v in r:
                nonnegative("exploration.env_sigma_range", v)
            check(r[0] <= r[1] and self.sigma > 0,
                  f"exploration.env_sigma_range needs low <= high and sigma > 0, got {r!r} and sigma {self.sigma}")
