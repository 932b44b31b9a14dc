"""Configuration: frozen dataclasses with a docstring per field, validated once at start-up.

Every knob of the environment, reward, parameter noise, agent and training loop lives here, so
that `train.py --help` (tyro) documents all of them and a checkpoint can store the whole run's
config as JSON. `Config.validate()` refuses bad values with a `ConfigError` naming the field.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Dict, List, Literal, Optional, Tuple, get_args

import tyro

from bipedjax.rewards import REWARD_TABLES, TERM_NAMES

DEFAULT_MODEL_PATH = str(Path(__file__).resolve().parent.parent / "models" / "biped.xml")

RewardName = Literal[tuple(REWARD_TABLES)]  # the names of bipedjax.rewards.REWARD_TABLES
REWARD_NAMES = get_args(RewardName)


class ConfigError(ValueError):
    """A configuration value is out of range, of the wrong kind, or unknown."""


def _check(cond: bool, message: str) -> None:
    if not cond:
        raise ConfigError(message)


def _finite(name: str, value: float) -> None:
    _check(isinstance(value, (int, float)) and math.isfinite(value), f"{name} must be a finite number, got {value!r}")


def _positive(name: str, value: float) -> None:
    _finite(name, value)
    _check(value > 0, f"{name} must be > 0, got {value!r}")


def _nonnegative(name: str, value: float) -> None:
    _finite(name, value)
    _check(value >= 0, f"{name} must be >= 0, got {value!r}")


@dataclass(frozen=True)
class EnvConfig:
    """The robot, its physics and the episode."""

    model_path: str = DEFAULT_MODEL_PATH
    """MJCF file of the biped (6 motors in the action order right ankle, knee, hip, left ankle,
    knee, hip)."""
    physics_dt: float = 0.005
    """Physics time step in seconds (overrides the XML's). 5 ms is stable with implicitfast."""
    control_dt: float = 0.025
    """Control period Ts in seconds (the paper's and MathWorks' sample time); it must be a whole
    multiple of physics_dt: substeps = control_dt / physics_dt."""
    episode_seconds: float = 20.0
    """Episode length Tf in seconds (the paper: 20 s, i.e. 800 agent steps at Ts = 25 ms); reaching
    it is a time-limit truncation, not a termination."""
    solver_iterations: int = 3
    """Constraint solver (Newton) iterations per physics step, MJX's biggest speed lever on a CPU.
    3 (with 6 line-search iterations) is the fewest at which MJX still follows MuJoCo C
    (tests/test_fidelity.py checks it; benchmarks/solver_sweep.py measures the trade-off)."""
    solver_ls_iterations: int = 6
    """Line-search iterations per solver iteration (fewer lets MJX and C part ways at 3 solver
    iterations)."""
    init_hip_height: float = 0.18
    """Hip height at reset in metres (the example's 18 cm). The knees bend so that the feet rest flat
    on the floor; with dimension noise the torso height follows the sampled leg lengths."""
    reset_randomize: float = 0.0
    """Probability that an episode starts from a randomized stance, as the MathWorks example's
    reset (walkerResetFcn, 0.5 there), instead of the nominal pose at rest: the left foot moves
    fore-aft by U(+-reset_foot_offset) and the right foot by the opposite amount, both flat on
    the floor with the hips at the nominal height (joint angles by the legs' inverse
    kinematics), and with probability reset_velocity_prob the torso starts moving. MathWorks also
    moves the feet sideways (up to 2.5 cm); this robot's hips have no sideways joint, so here
    they stay at hip width. 0: always the nominal pose."""
    reset_foot_offset: float = 0.05
    """Half-width in metres of the randomized stance's fore-aft foot offset (MathWorks 0.05), for
    the nominal leg length (it scales with the legs under dimension noise)."""
    reset_velocity_prob: float = 0.5
    """Probability that a randomized stance also starts with a torso velocity (MathWorks 0.5)."""
    reset_forward_speed: float = 0.05
    """Half-width in m/s of that initial forward velocity U(+-this) (MathWorks 0.05)."""
    reset_lateral_speed: float = 0.025
    """Half-width in m/s of that initial lateral velocity U(+-this) (MathWorks 0.025)."""
    init_joint_noise: float = 0.15
    """Half-width in radians of a uniform perturbation of the initial joint angles, on top of the
    stance (0: none, the paper's fixed start). On by default because it breaks the left-right
    symmetry of the start, which mirrored minibatches need before an alternating gait appears
    (benchmarks/results/walking.md)."""
    fall_height: float = 0.1
    """Terminate when the torso centre falls below this height in metres (the example's 0.1 m; the
    torso centre starts at 0.22 m)."""
    max_lateral: float = 1.0
    """Terminate when |y| of the torso exceeds this, in metres (the example: 1 m)."""
    max_roll: float = 0.7854
    """Terminate when |roll| exceeds this, in radians (the example: pi/4)."""
    max_pitch: float = 0.7854
    """Terminate when |pitch| exceeds this, in radians (the example: pi/4)."""
    max_yaw: float = 0.7854
    """Terminate when |yaw| exceeds this, in radians (the example: pi/4)."""
    max_qvel: float = 100.0
    """Blow-up bound: an env whose |qvel| exceeds this (m/s or rad/s), or whose physics goes
    non-finite, is terminated, reset and counted in env/nonfinite_resets."""

    @property
    def substeps(self) -> int:
        return int(round(self.control_dt / self.physics_dt))

    @property
    def episode_steps(self) -> int:
        return int(round(self.episode_seconds / self.control_dt))

    def validate(self) -> None:
        _check(Path(self.model_path).is_file(), f"env.model_path: no model file at {self.model_path}")
        for name in ("physics_dt", "control_dt", "episode_seconds", "init_hip_height", "fall_height",
                     "max_lateral", "max_roll", "max_pitch", "max_yaw", "max_qvel"):
            _positive(f"env.{name}", getattr(self, name))
        for name in ("init_joint_noise", "reset_foot_offset", "reset_forward_speed", "reset_lateral_speed"):
            _nonnegative(f"env.{name}", getattr(self, name))
        for name in ("reset_randomize", "reset_velocity_prob"):
            _check(isinstance(getattr(self, name), (int, float)) and 0.0 <= getattr(self, name) <= 1.0,
                   f"env.{name} must be a probability in [0, 1], got {getattr(self, name)!r}")
        ratio = self.control_dt / self.physics_dt
        _check(abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1,
               f"env.control_dt ({self.control_dt}) must be a whole multiple of env.physics_dt ({self.physics_dt})")
        _check(self.episode_steps >= 1, "env.episode_seconds must be at least one control period")
        _check(isinstance(self.solver_iterations, int) and self.solver_iterations >= 1,
               f"env.solver_iterations must be an integer >= 1, got {self.solver_iterations!r}")
        _check(isinstance(self.solver_ls_iterations, int) and self.solver_ls_iterations >= 1,
               f"env.solver_ls_iterations must be an integer >= 1, got {self.solver_ls_iterations!r}")


@dataclass(frozen=True)
class RewardConfig:
    """The reward: the paper's r1 (Eq. 10), r2 (Eq. 11) or r3 (Eq. 12), with every coefficient.

    Each reward is a table of scales over the named terms of `bipedjax/rewards.py`; the sign of
    each scale is the sign printed in the paper (penalties are negative scales of positive terms).
    The paper gives r1's numbers; k1..k9 and b1..b9 are not given, the defaults below are ours.
    """

    name: RewardName = "r1"
    """Which reward: r1 (Heess et al., Eq. 10), r2 (Eq. 11) or r3 (the paper's proposal, Eq. 12).
    The default is r1 (the MathWorks example's reward): its -3 y^2 keeps the walk straight, where
    r3 with our b1..b9 sees only the lateral velocity and drifts (benchmarks/results/walking.md);
    `--preset paper` uses r3."""

    # r1 = v_x - 3 y^2 - 50 zhat^2 + 25 Ts/Tf - 0.02 sum(u_{t-1}^2), as printed.
    r1_forward_velocity: float = 1.0
    """r1: weight of v_x."""
    r1_lateral_position: float = 3.0
    """r1: weight of the y^2 penalty."""
    r1_height: float = 50.0
    """r1: weight of the zhat^2 penalty (zhat = z / z0 - 1, the normalized torso height)."""
    r1_alive: float = 25.0
    """r1: weight of the alive bonus Ts/Tf."""
    r1_prev_action: float = 0.02
    """r1: weight of the sum of squared previous actions."""

    # r2 = k1 v_x - k2 v_y - k3 v_z - k4 x^2 - k5 y^2 - k6 zhat^2 + k7 Ts/Tf - k8 sum(u_{t-1}^2)
    #      - k9 |(z - h) / h|. Our defaults keep r1's weights where r2 repeats its terms and make the
    # new, printed-linear v_y, v_z and the x^2 terms small: as printed they are sign-asymmetric
    # (v_y > 0 is penalized, v_y < 0 rewarded) and x^2 penalizes progress, so large weights would
    # teach drifting or standing still.
    k1: float = 1.0
    """r2: weight of v_x."""
    k2: float = 0.05
    """r2: weight of v_y (linear, as printed)."""
    k3: float = 0.05
    """r2: weight of v_z (linear, as printed)."""
    k4: float = 0.001
    """r2: weight of the x^2 penalty (as printed: it grows with the distance walked)."""
    k5: float = 3.0
    """r2: weight of the y^2 penalty."""
    k6: float = 50.0
    """r2: weight of the zhat^2 penalty."""
    k7: float = 25.0
    """r2: weight of the alive bonus Ts/Tf."""
    k8: float = 0.02
    """r2: weight of the sum of squared previous actions."""
    k9: float = 1.0
    """r2: weight of the height error |(z - h) / h|, h the initial torso height."""

    # r3 = b1 v_x - b2 ydot^2 - b3 zdot^2 - b4 (b5 theta^2 + b6 phi^2 + b7 psi^2) - b8 |zddot|
    #      - b9 sum(u^2). Defaults: v_x dominates at walking speed (0.2 m/s -> +0.2 a step), the
    # penalties are each a few hundredths at a good gait and grow fast when the torso tips or bounces.
    b1: float = 1.0
    """r3: weight of v_x."""
    b2: float = 1.0
    """r3: weight of the lateral velocity penalty ydot^2."""
    b3: float = 1.0
    """r3: weight of the vertical velocity penalty zdot^2."""
    b4: float = 1.0
    """r3: overall weight of the orientation penalty."""
    b5: float = 1.0
    """r3: weight of pitch^2 (theta) inside the orientation penalty."""
    b6: float = 1.0
    """r3: weight of roll^2 (phi) inside the orientation penalty."""
    b7: float = 1.0
    """r3: weight of yaw^2 (psi) inside the orientation penalty."""
    b8: float = 0.01
    """r3: weight of |zddot|, the torso's vertical acceleration in m/s^2 (finite difference over Ts)."""
    b9: float = 0.02
    """r3: weight of the sum of squared current actions (normalized torques u/3 N m)."""

    touchdown_height: float = 0.001
    """Feet touch the ground when their sole is below this height, in metres (for the opt-in
    feet_air_time and step_length terms; the gait classifier's `GaitConfig.contact_height`)."""
    min_air_time: float = 0.05
    """A foot's landing counts as a touchdown after at least this long in the air, s (shorter
    flights are contact chatter; 2 control steps)."""
    air_time_target: float = 0.1
    """feet_air_time pays the swing time beyond this at each touchdown, s (MuJoCo Playground's
    0.1)."""
    extra_scales: Dict[str, float] = field(default_factory=dict)
    """Overrides or additions, term name -> scale, on top of the chosen reward's table (e.g.
    {"alive": 0.5} adds an alive bonus to r3). Scale 0 turns a term off; it stays logged."""

    def validate(self) -> None:
        _check(self.name in REWARD_NAMES, f"reward.name: unknown reward {self.name!r}; choose one of {', '.join(REWARD_NAMES)}")
        for f in dataclasses.fields(self):
            if f.name not in ("name", "extra_scales"):
                _finite(f"reward.{f.name}", getattr(self, f.name))
        for name in ("touchdown_height", "min_air_time", "air_time_target"):
            _nonnegative(f"reward.{name}", getattr(self, name))
        for term, scale in self.extra_scales.items():
            _check(term in TERM_NAMES, f"reward.extra_scales: unknown reward term {term!r}; known terms: {', '.join(TERM_NAMES)}")
            _finite(f"reward.extra_scales[{term!r}]", scale)


@dataclass(frozen=True)
class RandomizeConfig:
    """Parameter-space noise: each env draws its own physics at every reset.

    A perturbed parameter is nominal * clip(1 + N(0, std), min_scale, max_scale).
    """

    enabled: bool = True
    """Master switch for all parameter-space noise (the paper: on)."""
    contact_stiffness: bool = True
    """Perturb the foot-floor contact stiffness (solref[0] in MuJoCo's direct form)."""
    contact_stiffness_std: float = 0.1
    """Relative std of the contact stiffness noise (the paper: 0.1)."""
    contact_damping: bool = True
    """Perturb the foot-floor contact damping (solref[1] in the direct form)."""
    contact_damping_std: float = 0.1
    """Relative std of the contact damping noise (the paper: 0.1)."""
    friction: bool = True
    """Perturb the foot-floor sliding friction."""
    friction_std: float = 0.1
    """Relative std of the friction noise (the paper: 0.1)."""
    leg_length: bool = False
    """Perturb the upper- and lower-leg lengths (their masses and inertias follow)."""
    leg_length_std: float = 0.1
    """Relative std of the leg-length noise."""
    foot_size: bool = False
    """Perturb the foot box's size (its mass and inertia follow)."""
    foot_size_std: float = 0.1
    """Relative std of the foot-size noise."""
    torso_size: bool = False
    """Perturb the torso box's size (its mass and inertia and the hip spacing follow)."""
    torso_size_std: float = 0.1
    """Relative std of the torso-size noise."""
    mass: bool = False
    """Perturb every link's mass (and inertia) on top of the size noise."""
    mass_std: float = 0.1
    """Relative std of the mass noise."""
    min_scale: float = 0.5
    """Lower clip of every multiplicative factor, so parameters stay physical (positive)."""
    max_scale: float = 1.5
    """Upper clip of every multiplicative factor."""

    def validate(self) -> None:
        for kind in NOISE_KINDS:
            _nonnegative(f"randomize.{kind}_std", getattr(self, f"{kind}_std"))
        _positive("randomize.min_scale", self.min_scale)
        _finite("randomize.max_scale", self.max_scale)
        _check(self.min_scale <= 1.0 <= self.max_scale,
               f"randomize: need min_scale <= 1 <= max_scale, got {self.min_scale}, {self.max_scale}")


NOISE_KINDS = tuple(f.name for f in dataclasses.fields(RandomizeConfig)
                    if f.type in ("bool", bool) and f.name != "enabled")
"""The kinds of parameter noise: each is a switch of `RandomizeConfig` with its `<kind>_std`."""

AlgoName = Literal["ddpg", "td3"]
ALGO_NAMES = get_args(AlgoName)
NoiseName = Literal["ou", "gaussian", "none"]
NOISE_NAMES = get_args(NoiseName)


def _int_at_least(name: str, value: Any, low: int) -> None:
    _check(isinstance(value, int) and not isinstance(value, bool) and value >= low,
           f"{name} must be an integer >= {low}, got {value!r}")


def _sizes(name: str, value: Any) -> None:
    _check(isinstance(value, (tuple, list)) and len(value) >= 1
           and all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in value),
           f"{name} must be one or more positive integer layer sizes, got {value!r}")


@dataclass(frozen=True)
class AgentConfig:
    """The learner: networks, optimizers and the update (the paper's Table 1, the MathWorks
    example's options). DDPG and TD3 share every field but the TD3 ones at the end."""

    algo: AlgoName = "td3"
    """Learning algorithm: ddpg (the paper's Table 1) or td3 (Fujimoto et al.: twin critics,
    clipped double-Q target with target policy smoothing, delayed actor and target updates;
    the paper's and MathWorks' second agent). The default is td3: on this env it holds the
    critic's overestimation down where DDPG oscillates (benchmarks/results/walking.md)."""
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
    """Actor Adam learning rate (the paper: 1e-3, in `--preset paper`). 3e-4 by default, as in
    Fujimoto et al.'s TD3: with the default recipe it walked where 1e-3 did not
    (benchmarks/results/walking.md)."""
    critic_lr: float = 3e-4
    """Critic Adam learning rate (the paper: 1e-3, in `--preset paper`; 3e-4 by default, as the actor's)."""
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
    mirror_batches: bool = True
    """Use the robot's left-right mirror symmetry: the second half of every minibatch is the
    mirror image of the first half (states, actions and next states mirrored, `task.mirror_obs`
    and `task.mirror_action`; the reward's part that changes sign in the mirror, r2's linear
    v_y, is stored with each transition and flipped), so the critic and actor learn both sides
    of every transition (batch_size must be even). On by default: without it the learner
    settles into a split-stance skip with one foot always ahead (the paper's res1/res2); the
    paper has no mirroring."""
    policy_delay: int = 2
    """TD3: critic updates per actor update; the target networks move with the actor (MathWorks'
    PolicyUpdateFrequency and TargetUpdateFrequency, 2). It must divide updates_per_step."""
    target_noise: float = 0.2
    """TD3: std of the Gaussian noise added to the target actor's action in the critic target
    (target policy smoothing; MathWorks 0.2)."""
    target_noise_clip: float = 0.5
    """TD3: the smoothing noise is clipped to +-this before it is added (MathWorks 0.5)."""

    def validate(self) -> None:
        _check(self.algo in ALGO_NAMES, f"agent.algo: unknown algorithm {self.algo!r}; choose one of {', '.join(ALGO_NAMES)}")
        _sizes("agent.actor_hidden", self.actor_hidden)
        _sizes("agent.critic_hidden", self.critic_hidden)
        for name in ("actor_final_init", "critic_final_init", "actor_lr", "critic_lr", "tau"):
            _positive(f"agent.{name}", getattr(self, name))
        for name in ("actor_l2", "critic_l2", "grad_clip"):
            _nonnegative(f"agent.{name}", getattr(self, name))
        _finite("agent.discount", self.discount)
        _check(0.0 <= self.discount <= 1.0, f"agent.discount must be in [0, 1], got {self.discount!r}")
        _check(self.tau <= 1.0, f"agent.tau must be in (0, 1], got {self.tau!r}")
        _int_at_least("agent.batch_size", self.batch_size, 1)
        _int_at_least("agent.policy_delay", self.policy_delay, 1)
        _check(not self.mirror_batches or self.batch_size % 2 == 0,
               f"agent.batch_size ({self.batch_size}) must be even with agent.mirror_batches")
        _nonnegative("agent.target_noise", self.target_noise)
        _nonnegative("agent.target_noise_clip", self.target_noise_clip)


@dataclass(frozen=True)
class ExplorationConfig:
    """Action noise added to the actor's output while training (parameter-space noise is
    `RandomizeConfig`)."""

    noise: NoiseName = "ou"
    """ou: Ornstein-Uhlenbeck per env and action, x <- x + theta (mu - x) Ts + sigma sqrt(Ts) N(0, 1)
    (MathWorks' discretization, Ts = env.control_dt), reset to 0 at each episode start; gaussian:
    i.i.d. sigma N(0, 1) each step; none: the deterministic actor (ablations)."""
    theta: float = 1.0
    """OU mean attraction constant (MathWorks: 1)."""
    mu: float = 0.0
    """OU mean."""
    sigma: float = 0.1
    """Noise standard deviation: OU's sigma (stationary std about sigma / sqrt(2 theta)) or the
    Gaussian's std (MathWorks: 0.1)."""
    sigma_decay: float = 0.0
    """Per agent step (per env) decay rate of sigma, as MATLAB's StandardDeviationDecayRate:
    sigma_k = max(sigma_min, sigma (1 - sigma_decay)^k). 0: constant."""
    sigma_min: float = 0.0
    """Floor of the decayed sigma."""

    def validate(self) -> None:
        _check(self.noise in NOISE_NAMES, f"exploration.noise: unknown noise {self.noise!r}; choose one of {', '.join(NOISE_NAMES)}")
        _finite("exploration.mu", self.mu)
        for name in ("theta", "sigma", "sigma_decay", "sigma_min"):
            _nonnegative(f"exploration.{name}", getattr(self, name))
        _check(self.sigma_decay < 1.0, f"exploration.sigma_decay must be < 1, got {self.sigma_decay!r}")
        _check(self.sigma_min <= self.sigma, f"exploration.sigma_min ({self.sigma_min}) must be <= sigma ({self.sigma})")


@dataclass(frozen=True)
class TrainConfig:
    """The training loop: parallel envs, step budget, replay, chunks, logs and checkpoints.

    Agent steps are counted summed over all envs (one iteration of the loop = num_envs agent
    steps); the budget is rounded up to whole chunks of chunk_iterations iterations.
    """

    num_envs: int = 64
    """Number of parallel envs (each iteration steps all of them once). With updates_per_step it
    sets how often each transition is replayed: 64 envs x 4 updates is one update per 16 new
    transitions (benchmarks/results/walking.md compares regimes)."""
    total_steps: int = 2_000_000
    """Training budget in agent steps summed over all envs (rounded up to whole chunks)."""
    seed: int = 0
    """Random seed (seed k of --num-seeds K uses seed + k)."""
    num_seeds: int = 1
    """Independent agents trained at once, vmapped in one compiled program; each has its own logs
    and checkpoints in <ckpt_dir>/seed_<k>/ when more than one."""
    updates_per_step: int = 4
    """Gradient updates (critic, actor, targets) per iteration, i.e. per num_envs agent steps."""
    warmup_steps: int = 25_600
    """Agent steps (summed over envs) of uniform random actions, without updates, that fill the
    replay buffer before learning starts; also after a resume that did not restore the buffer."""
    replay_capacity: int = 1_000_000
    """Replay buffer size in transitions (per seed)."""
    chunk_iterations: int = 50
    """Iterations per jitted chunk (a lax.scan); logs and checkpoints happen between chunks."""
    log_interval: int = 100_000
    """Agent steps between log lines and metrics records (at the next chunk boundary)."""
    checkpoint_interval: int = 500_000
    """Agent steps between checkpoints (at the next chunk boundary); one is always written at the
    end. 0: only at the end."""
    max_to_keep: int = 3
    """Checkpoints kept per run (older ones are deleted); the best one is kept apart in best/."""
    eval_interval: int = 100_000
    """Agent steps between evaluations inside training (at the next chunk boundary, and one at the
    end): deterministic episodes scored by `bipedjax.evaluation`, logged as eval/*, and the best
    score's checkpoint kept in <run dir>/best/. 0: no evaluation."""
    eval_episodes: int = 20
    """Episodes per evaluation inside training (full length Tf, batched on MJX)."""
    eval_seed: int = 1000
    """Seed of the evaluation episodes' keys (the same episodes at every evaluation; evaluate.py
    uses other keys by default, so a checkpoint chosen here is judged on fresh episodes)."""
    ckpt_dir: str = "ckpt"
    """Run directory: checkpoints (<step>/ sub-dirs), metrics.jsonl and tb/ (TensorBoard)."""
    save_replay: bool = False
    """Also checkpoint the replay buffer (large: bytes per transition x capacity), for a
    bit-for-bit resume."""
    resume: Optional[str] = None
    """Resume from this run directory's latest checkpoint (its config must match this run's but
    for total_steps, intervals, progress and tensorboard; train.py takes the saved config as the
    defaults)."""
    progress: bool = True
    """Show a tqdm progress bar."""
    tensorboard: bool = True
    """Write TensorBoard event files to <run dir>/tb/."""

    def validate(self) -> None:
        for name, low in (("num_envs", 1), ("total_steps", 1), ("num_seeds", 1), ("updates_per_step", 0),
                          ("warmup_steps", 0), ("replay_capacity", 1), ("chunk_iterations", 1),
                          ("log_interval", 1), ("checkpoint_interval", 0), ("max_to_keep", 1),
                          ("eval_interval", 0), ("eval_episodes", 1), ("eval_seed", 0)):
            _int_at_least(f"train.{name}", getattr(self, name), low)
        _check(isinstance(self.seed, int) and not isinstance(self.seed, bool) and 0 <= self.seed < 2**31,
               f"train.seed must be an integer in [0, 2^31), got {self.seed!r}")
        _check(self.replay_capacity >= self.num_envs,
               f"train.replay_capacity ({self.replay_capacity}) must hold at least one step of all envs (num_envs {self.num_envs})")
        _check(isinstance(self.ckpt_dir, str) and self.ckpt_dir != "", "train.ckpt_dir must be a non-empty path")


HOST_FIELDS = ("total_steps", "seed", "ckpt_dir", "resume", "log_interval", "checkpoint_interval",
               "max_to_keep", "save_replay", "progress", "tensorboard", "eval_interval", "eval_episodes",
               "eval_seed")
"""TrainConfig fields that never enter the compiled training program: runs differing only in
them share one program (`bipedjax.trainer`'s memo). A resume may change all of them but `seed`
(`RESUME_MAY_DIFFER`), since the restored state carries on the seed's random streams."""
RESUME_MAY_DIFFER = tuple(name for name in HOST_FIELDS if name != "seed")


def run_dirs(root, num_seeds: int) -> List[Path]:
    """Where each seed of a run logs and checkpoints: `root` itself for one seed, else
    `root/seed_<k>` (each loadable on its own)."""
    root = Path(root)
    return [root] if num_seeds == 1 else [root / f"seed_{k}" for k in range(num_seeds)]


@dataclass(frozen=True)
class Config:
    """The whole run."""

    env: EnvConfig = field(default_factory=EnvConfig)
    """The robot, its physics and the episode."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """The reward (r1, r2, r3) and its coefficients."""
    randomize: RandomizeConfig = field(default_factory=RandomizeConfig)
    """Parameter-space noise on the physics."""
    # The learner's parts are flat on the command line (train.py --num-envs 64 --actor-lr 3e-4 --sigma 0.2).
    agent: Annotated[AgentConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=AgentConfig)
    """The learner: networks, optimizers, the DDPG update."""
    exploration: Annotated[ExplorationConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=ExplorationConfig)
    """Action noise while training."""
    train: Annotated[TrainConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=TrainConfig)
    """The training loop, replay, logs and checkpoints."""

    def validate(self) -> "Config":
        for f in dataclasses.fields(self):
            part = getattr(self, f.name)
            if hasattr(part, "validate"):
                part.validate()
        if self.agent.algo == "td3":
            # TD3's update scans groups of policy_delay critic updates and one actor update
            # (`bipedjax.td3`), so an iteration's updates come in whole groups.
            _check(self.train.updates_per_step % self.agent.policy_delay == 0,
                   f"agent.policy_delay ({self.agent.policy_delay}) must divide train.updates_per_step "
                   f"({self.train.updates_per_step}) for td3")
        return self


PAPER = {
    # The learner of the paper's Table 1 with the MathWorks example's options.
    "agent.algo": "ddpg",
    "agent.actor_hidden": (400, 300),
    "agent.critic_hidden": (400, 300),
    "agent.actor_final_init": 5e-3,
    "agent.critic_final_init": 5e-3,
    "agent.critic_layer_norm": False,
    "agent.mirror_batches": False,
    "agent.actor_lr": 1e-3,
    "agent.critic_lr": 1e-3,
    "agent.actor_l2": 1e-5,
    "agent.critic_l2": 2e-4,
    "agent.grad_clip": 1.0,
    "agent.discount": 0.99,
    "agent.batch_size": 256,
    "agent.tau": 5e-3,
    "exploration.noise": "ou",
    "exploration.theta": 1.0,
    "exploration.mu": 0.0,
    "exploration.sigma": 0.1,
    "exploration.sigma_decay": 0.0,
    "exploration.sigma_min": 0.0,
    "train.replay_capacity": 1_000_000,
    # The paper's proposed reward, its episodes and noise, and the example's reset.
    "reward.name": "r3",
    "env.episode_seconds": 20.0,
    "env.control_dt": 0.025,
    "env.reset_randomize": 0.5,
    "env.reset_foot_offset": 0.05,
    "env.reset_velocity_prob": 0.5,
    "env.reset_forward_speed": 0.05,
    "env.reset_lateral_speed": 0.025,
    "env.init_joint_noise": 0.0,
    "randomize.enabled": True,
    "randomize.contact_stiffness": True,
    "randomize.contact_stiffness_std": 0.1,
    "randomize.contact_damping": True,
    "randomize.contact_damping_std": 0.1,
    "randomize.friction": True,
    "randomize.friction_std": 0.1,
}
"""`--preset paper`: the paper's settings (DDPG of its Table 1, the MathWorks example's options,
r3, 20 s episodes, parameter noise on contact stiffness, damping and friction with std 0.1, the
example's reset), stated in full so that they hold whatever today's defaults are. What the paper
does not give keeps our documented choices: r3's coefficients b1..b9, and the parallelism (envs,
updates per iteration), which MATLAB's 4 workers do not translate into."""

PRESETS = {"paper": PAPER}
"""Named starting points for `train.py --preset NAME` (flags given beside it still apply)."""


def preset(name: str) -> "Config":
    """`Config()` with a preset's settings."""
    _check(name in PRESETS, f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    config = Config()
    for path, value in PRESETS[name].items():
        config = replace_path(config, path, value)
    return config


def to_dict(config: Any) -> Dict[str, Any]:
    """The config as plain JSON-able data (for checkpoints and logs)."""
    return dataclasses.asdict(config)


def _from_dict(cls, data: Dict[str, Any]):
    kwargs = {}
    names = {f.name: f for f in dataclasses.fields(cls)}
    for key, value in data.items():
        _check(key in names, f"{cls.__name__}: unknown field {key!r}")
        sub = names[key].default_factory if names[key].default_factory is not dataclasses.MISSING else None
        if dataclasses.is_dataclass(sub):
            value = _from_dict(sub, value)
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[key] = value
    return cls(**kwargs)


LEGACY_VALUES = {
    "env.reset_randomize": 0.0,
    "agent.critic_layer_norm": False,
    "agent.mirror_batches": False,
    "train.eval_interval": 0,
}
"""Fields added after configs were first saved with checkpoints, and the value that reproduces the
behaviour from before they existed: a saved config without one reads as that value, not as
today's default."""


def from_dict(data: Dict[str, Any], cls=Config):
    """Rebuild a config from `to_dict` output; unknown keys are refused, and fields the data
    predates take their `LEGACY_VALUES`."""
    if cls is Config:
        data = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
        for path, value in LEGACY_VALUES.items():
            section, name = path.split(".")
            if isinstance(data.get(section), dict):
                data[section].setdefault(name, value)
    return _from_dict(cls, data)


def get_path(config: Any, path: str) -> Any:
    """`get_path(cfg, "randomize.friction_std")`: a nested field's value (ConfigError if unknown)."""
    value = config
    for part in path.split("."):
        names = {f.name for f in dataclasses.fields(value)} if dataclasses.is_dataclass(value) else set()
        _check(part in names, f"unknown config key {path!r} (no field {part!r} in {type(value).__name__})")
        value = getattr(value, part)
    return value


def parse_like(current: Any, text: str, name: str) -> Any:
    """The text of a command-line override as the type of the value it replaces: booleans
    (true/false/on/off/1/0/yes/no), ints, floats, tuples (comma-separated or a JSON list), dicts
    (a JSON object) and strings."""
    try:
        if isinstance(current, bool):
            lowered = text.lower()
            if lowered not in ("true", "false", "on", "off", "1", "0", "yes", "no"):
                raise ValueError("expected true or false")
            return lowered in ("true", "on", "1", "yes")
        if isinstance(current, int):
            return int(text)
        if isinstance(current, float):
            return float(text)
        if isinstance(current, (tuple, list)):
            value = json.loads(text) if text.startswith("[") else [v for v in text.split(",") if v]
            return tuple(type(current[0])(v) for v in value) if current else tuple(value)
        if isinstance(current, dict):
            value = json.loads(text)
            if not isinstance(value, dict):
                raise ValueError("expected a JSON object")
            return value
        return text
    except (ValueError, TypeError) as err:
        raise ConfigError(f"{name}={text}: {err}") from None


def override(config: Any, path: str, text: str) -> Tuple[Any, Any]:
    """(config with the field at `path` set from `text`, the parsed value): the KEY=VALUE
    overrides of evaluate.py, typed as the field they replace."""
    value = parse_like(get_path(config, path), text, path)
    return replace_path(config, path, value), value


def replace_path(config: Any, path: str, value: Any) -> Any:
    """`replace_path(cfg, "randomize.friction_std", 0.2)`: a copy with one nested field changed."""
    head, _, rest = path.partition(".")
    names = {f.name for f in dataclasses.fields(config)}
    _check(head in names, f"unknown config key {path!r} (no field {head!r} in {type(config).__name__})")
    if rest:
        return dataclasses.replace(config, **{head: replace_path(getattr(config, head), rest, value)})
    return dataclasses.replace(config, **{head: value})




@dataclass(frozen=True)
class GaitConfig:
    """Thresholds of the gait classifier (`bipedjax.gait.classify_gait`, where the rule is
    documented) that sorts evaluation episodes into the paper's res1..res4. Lengths relative to
    the leg are in leg lengths L = thigh + shank (0.2 m for the nominal robot). `evaluate.py
    --override gait.<field>=<value>` changes them."""

    contact_height: float = 0.001
    """A foot is on the ground while the lowest point of its box is below this, in metres (the
    standing feet sink slightly into MuJoCo's soft floor)."""
    min_swing_steps: int = 2
    """A touchdown (a step) needs at least this many control steps (2 = 50 ms) in the air before
    it; shorter flights are contact chatter."""
    min_touchdowns: int = 4
    """Touchdowns of both feet together needed before an episode can be called one-legged."""
    hop_step_share: float = 0.75
    """One-legged when one foot makes at least this share of all touchdowns (3:1 or worse)."""
    min_alternation: float = 0.5
    """One-legged when fewer than this fraction of consecutive touchdowns switch feet (walking:
    near 1, hopping on one foot: near 0)."""
    lead_threshold: float = 0.25
    """One-legged ("left leg significantly precedes the right") when one foot is ahead of the other
    by more than this, in leg lengths, averaged over the episode (0.25 L = 5 cm, a foot's length)."""
    min_steps_per_foot: int = 2
    """Both legs are used when each foot makes at least this many touchdowns."""
    max_froude: float = 0.1
    """Too fast (res3) above this Froude number v^2 / (g L) of the forward speed: 0.1 is 0.44 m/s
    for L = 0.2 m, 2.2 leg lengths per second, twice the r3 reward's design walking speed."""
    max_flight_fraction: float = 0.2
    """Too fast (res3, running or bounding) when both feet are off the ground for more than this
    fraction of the episode (walking has no flight phase)."""
    min_speed: float = 0.25
    """Good walking (res4) needs a forward speed of at least this, in leg lengths per second
    (0.05 m/s for L = 0.2 m)."""
    max_lateral_drift: float = 0.15
    """Good walking (res4) ends at most this far, in metres, to the side of its start."""
    max_heading: float = 0.35
    """Good walking (res4) ends with |yaw| at most this, in radians (20 degrees)."""

    def validate(self) -> "GaitConfig":
        for name in ("contact_height", "lead_threshold", "max_froude", "max_lateral_drift", "max_heading"):
            _positive(f"gait.{name}", getattr(self, name))
        for name in ("min_speed", "max_flight_fraction"):
            _nonnegative(f"gait.{name}", getattr(self, name))
        for name in ("min_swing_steps", "min_touchdowns", "min_steps_per_foot"):
            value = getattr(self, name)
            _check(isinstance(value, int) and not isinstance(value, bool) and value >= 1,
                   f"gait.{name} must be an integer >= 1, got {value!r}")
        for name in ("hop_step_share", "min_alternation", "max_flight_fraction"):
            _check(0.0 <= getattr(self, name) <= 1.0, f"gait.{name} must be in [0, 1], got {getattr(self, name)!r}")
        return self
