"""Configuration: the run's schema as frozen dataclasses with a docstring per field, validated
once at start-up.

Every knob of the environment, reward, parameter noise, exploration and training loop lives here
and the learners' settings in `bipedjax.learners` (`AgentConfig`, each learner's own section), so
that `train.py --help` (tyro) documents all of them and a checkpoint can store the whole run's
config as JSON (`bipedjax.config_io`). `Config.validate()` refuses bad values with a
`ConfigError` naming the field. Named starting points are `bipedjax.presets`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Dict, Literal, Optional, Tuple, Union, get_args

import tyro

from bipedjax import devices
from bipedjax.checks import ConfigError, check, finite, int_at_least, nonnegative, positive, probability
from bipedjax.learners import AgentConfig, AlgoSettings, check_config as check_learner_config
from bipedjax.rewards import REWARD_TABLES, TERM_NAMES

__all__ = ["ConfigError", "AgentConfig", "AlgoSettings", "Config", "EnvConfig", "RewardConfig", "RandomizeConfig",
           "ExplorationConfig", "TrainConfig", "NOISE_KINDS", "HOST_FIELDS", "LAYOUT_FIELDS"]

DEFAULT_MODEL_PATH = str(Path(__file__).resolve().parent.parent / "models" / "biped.xml")

RewardName = Literal[tuple(REWARD_TABLES)]  # the names of bipedjax.rewards.REWARD_TABLES
REWARD_NAMES = get_args(RewardName)


FootContacts = Literal["box", "spheres"]
FOOT_CONTACTS = get_args(FootContacts)


@dataclass(frozen=True)
class EnvConfig:
    """The robot, its physics and the episode."""

    model_path: str = DEFAULT_MODEL_PATH
    """MJCF file of the biped (6 motors in the action order right ankle, knee, hip, left ankle,
    knee, hip)."""
    foot_contacts: FootContacts = "box"
    """How the soles touch the floor. box: each foot's box collides with the floor (the model's
    own pairs); spheres: 4 spheres of 3 mm at each sole's corners instead (same friction and
    softness; the boxes stay for the masses, the measures and the video). MJX's box-plane keeps
    only the corners within 1 mm of the deepest, so a tilted sole pressed in at a touchdown is
    held by fewer corners on MJX than in the C engine; sphere-plane contacts are exact in both
    (benchmarks/results/contact_tilt.md)."""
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
    stance (0: none, the paper's fixed start). It breaks the left-right symmetry of the start."""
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
        check(Path(self.model_path).is_file(), f"env.model_path: no model file at {self.model_path}")
        check(self.foot_contacts in FOOT_CONTACTS,
              f"env.foot_contacts: unknown {self.foot_contacts!r}; choose one of {', '.join(FOOT_CONTACTS)}")
        for name in ("physics_dt", "control_dt", "episode_seconds", "init_hip_height", "fall_height",
                     "max_lateral", "max_roll", "max_pitch", "max_yaw", "max_qvel"):
            positive(f"env.{name}", getattr(self, name))
        for name in ("init_joint_noise", "reset_foot_offset", "reset_forward_speed", "reset_lateral_speed"):
            nonnegative(f"env.{name}", getattr(self, name))
        for name in ("reset_randomize", "reset_velocity_prob"):
            probability(f"env.{name}", getattr(self, name))
        ratio = self.control_dt / self.physics_dt
        check(abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1,
               f"env.control_dt ({self.control_dt}) must be a whole multiple of env.physics_dt ({self.physics_dt})")
        check(self.episode_steps >= 1, "env.episode_seconds must be at least one control period")
        int_at_least("env.solver_iterations", self.solver_iterations, 1)
        int_at_least("env.solver_ls_iterations", self.solver_ls_iterations, 1)


@dataclass(frozen=True)
class RewardConfig:
    """The reward: the paper's r1 (Eq. 10), r2 (Eq. 11) or r3 (Eq. 12), with every coefficient.

    Each reward is a table of scales over the named terms of `bipedjax/rewards.py`; the sign of
    each scale is the sign printed in the paper (penalties are negative scales of positive terms).
    The paper gives r1's numbers; k1..k9 and b1..b9 are not given, the defaults below are ours.
    """

    name: RewardName = "r1-swing"
    """Which reward: r1 (Heess et al., Eq. 10; the MathWorks example's), r2 (Eq. 11), r3 (the
    paper's proposal, Eq. 12, with b1 on the capped v_x while `r3_speed_capped` is on and the
    swing-phase term at `r3_feet_air_time`; `--preset paper` is r3 as printed), r3-untuned (r3
    with this project's b1..b9 before they were tuned, `bipedjax.rewards.R3_UNTUNED`; the b fields
    do not apply to it), r3-uncapped (r3 as printed: b1 on v_x, no swing term, whatever
    `r3_speed_capped` and `r3_feet_air_time` say),
    r1-capped (r1 with its v_x term capped at `forward_speed_cap`: a faster gait earns no more;
    r1 was the default before it) or r1-swing (r1-capped plus the swing-phase term feet_air_time
    at scale 5, `bipedjax.rewards.SWING_AIR_TIME_SCALE`: the default, r1-capped before it)."""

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
    #      - b9 sum(u^2). Defaults: the best vector of the sweeps in benchmarks/results/r3-sweep*/
    # (v3; the vector before them is the reward r3-untuned). A fall ends the episode, so what a
    # step earns (b1 v_x less the penalties) is what staying up is worth: v_x weighs 2 against the
    # velocity penalties' 1, the torso's pitch (b4 b5 = 3) costs more than an early dive earns, and
    # yaw, |zddot| and effort are light.
    b1: float = 2.0
    """r3: weight of v_x."""
    b2: float = 1.0
    """r3: weight of the lateral velocity penalty ydot^2."""
    b3: float = 1.0
    """r3: weight of the vertical velocity penalty zdot^2."""
    b4: float = 3.0
    """r3: overall weight of the orientation penalty."""
    b5: float = 1.0
    """r3: weight of pitch^2 (theta) inside the orientation penalty."""
    b6: float = 1.0
    """r3: weight of roll^2 (phi) inside the orientation penalty."""
    b7: float = 0.3
    """r3: weight of yaw^2 (psi) inside the orientation penalty."""
    b8: float = 0.005
    """r3: weight of |zddot|, the torso's vertical acceleration in m/s^2 (finite difference over Ts)."""
    b9: float = 0.01
    """r3: weight of the sum of squared current actions (normalized torques u/3 N m)."""
    r3_speed_capped: bool = True
    """r3: b1 weighs forward_velocity_capped, v_x up to `forward_speed_cap`, instead of v_x (kept in
    the table at scale 0, logged). On since 2026-12-21: r3 held its walk only so (walking.md rows
    48 and 53; r3-capped-n3); off is r3 as printed, also the reward r3-uncapped."""
    r3_feet_air_time: float = 10.0
    """r3: weight of the swing-phase term feet_air_time, appended to r3's table (no term of the
    paper's Eq. 12: its swing-phase strategy, as r1-swing's; on since 2026-12-21, walking.md row
    58: r3's split stance walks with it). 10 keeps r1-swing's ratio of swing pay to speed pay (r3
    pays b1 = 2 on the speed, r1 1). 0: r3 without it; r3-uncapped and r3-untuned ignore it."""

    touchdown_height: float = 0.001
    """Feet touch the ground when their sole is below this height, in metres (for the opt-in
    feet_air_time and step_length terms; the gait classifier's `GaitConfig.contact_height`)."""
    min_air_time: float = 0.05
    """A foot's landing counts as a touchdown after at least this long in the air, s (shorter
    flights are contact chatter; 2 control steps)."""
    air_time_target: float = 0.1
    """feet_air_time pays the swing time beyond this at each touchdown, s (MuJoCo Playground's
    0.1)."""
    forward_speed_cap: float = 0.35
    """The forward_velocity_capped term (r1-capped's speed term) pays v_x up to this, in m/s, and
    no more (0.35: the default's walk, below the gait classes' res3 line at 0.44 m/s for the
    nominal leg)."""
    extra_scales: Dict[str, float] = field(default_factory=dict)
    """Overrides or additions, term name -> scale, on top of the chosen reward's table (e.g.
    {"alive": 0.5} adds an alive bonus to r3). Scale 0 turns a term off; it stays logged."""

    def validate(self) -> None:
        check(self.name in REWARD_NAMES, f"reward.name: unknown reward {self.name!r}; choose one of {', '.join(REWARD_NAMES)}")
        for f in dataclasses.fields(self):
            if f.name not in ("name", "extra_scales", "r3_speed_capped"):
                finite(f"reward.{f.name}", getattr(self, f.name))
        check(isinstance(self.r3_speed_capped, bool), f"reward.r3_speed_capped must be true or false, got {self.r3_speed_capped!r}")
        for name in ("touchdown_height", "min_air_time", "air_time_target"):
            nonnegative(f"reward.{name}", getattr(self, name))
        positive("reward.forward_speed_cap", self.forward_speed_cap)
        for term, scale in self.extra_scales.items():
            check(term in TERM_NAMES, f"reward.extra_scales: unknown reward term {term!r}; known terms: {', '.join(TERM_NAMES)}")
            finite(f"reward.extra_scales[{term!r}]", scale)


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
            nonnegative(f"randomize.{kind}_std", getattr(self, f"{kind}_std"))
        positive("randomize.min_scale", self.min_scale)
        finite("randomize.max_scale", self.max_scale)
        check(self.min_scale <= 1.0 <= self.max_scale,
               f"randomize: need min_scale <= 1 <= max_scale, got {self.min_scale}, {self.max_scale}")


NOISE_KINDS = tuple(f.name for f in dataclasses.fields(RandomizeConfig)
                    if f.type in ("bool", bool) and f.name != "enabled")
"""The kinds of parameter noise: each is a switch of `RandomizeConfig` with its `<kind>_std`."""

NoiseName = Literal["ou", "gaussian", "none"]
NOISE_NAMES = get_args(NoiseName)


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
    Gaussian's std (MathWorks: 0.1). With `env_sigma_range` set (the default) the envs' stds are
    that range's and sigma is only the reference its decay scales from."""
    sigma_decay: float = 0.0
    """Per agent step (per env) decay rate of sigma, as MATLAB's StandardDeviationDecayRate:
    sigma_k = max(sigma_min, sigma (1 - sigma_decay)^k). 0: constant."""
    sigma_min: float = 0.0
    """Floor of the decayed sigma."""
    env_sigma_range: Tuple[float, ...] = (0.01, 0.3)
    """Mixed exploration (Parallel Q-Learning, Li et al. 2023; FastTD3): (low, high) gives env i
    of N the noise std low + (high - low) i / (N - 1) instead of sigma, so that a few envs explore
    far and the rest stay near the policy (decayed as sigma is; with the envs split over devices,
    `--parallel data`, each device spreads its own envs over the range); empty: every env uses
    sigma (the paper's and MathWorks' single std, `--preset paper`)."""

    def validate(self) -> None:
        check(self.noise in NOISE_NAMES, f"exploration.noise: unknown noise {self.noise!r}; choose one of {', '.join(NOISE_NAMES)}")
        finite("exploration.mu", self.mu)
        for name in ("theta", "sigma", "sigma_decay", "sigma_min"):
            nonnegative(f"exploration.{name}", getattr(self, name))
        check(self.sigma_decay < 1.0, f"exploration.sigma_decay must be < 1, got {self.sigma_decay!r}")
        check(self.sigma_min <= self.sigma, f"exploration.sigma_min ({self.sigma_min}) must be <= sigma ({self.sigma})")
        r = self.env_sigma_range
        check(len(r) in (0, 2), f"exploration.env_sigma_range must be empty or (low, high), got {r!r}")
        if r:
            for v in r:
                nonnegative("exploration.env_sigma_range", v)
            check(r[0] <= r[1] and self.sigma > 0,
                  f"exploration.env_sigma_range needs low <= high and sigma > 0, got {r!r} and sigma {self.sigma}")


@dataclass(frozen=True)
class TrainConfig:
    """The training loop: parallel envs, step budget, replay, chunks, logs and checkpoints.

    Agent steps are counted summed over all envs (one iteration of the loop = num_envs agent
    steps); the budget is rounded up to whole chunks of chunk_iterations iterations.
    """

    num_envs: int = 64
    """Number of parallel envs (each iteration steps all of them once). With updates_per_step it
    sets how often each transition is replayed: 64 envs x 4 updates is one update per 16 new
    transitions."""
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
    lr_anneal_to: float = 0.1
    """Anneal both learning rates: from `lr_anneal_start` agent steps on they fall linearly to this
    fraction of `agent.actor_lr` and `agent.critic_lr` over `lr_anneal_steps`, and stay there
    (`bipedjax.learner.lr_schedule`; each Adam's own step count says where a run is, so a resume
    carries on). 1.0: constant learning rates. A schedule of the steps ahead: a resume may change
    these three (e.g. anneal a run that walks, resumed past its budget). The default starts at the
    default budget, so a default run is the same with it or without it, and one trained on, or
    resumed, past 2.0M agent steps is annealed."""
    lr_anneal_start: int = 2_000_000
    """Agent steps (per seed, summed over its envs) at which the annealing starts; a run whose
    budget ends there or before is not annealed."""
    lr_anneal_steps: int = 1_000_000
    """Agent steps over which the learning rates fall to `lr_anneal_to` of their value."""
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
    end): deterministic episodes scored by `bipedjax.eval_training`, logged as eval/*, and the best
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
    devices: Union[int, Literal["auto"]] = 1
    """Devices the run spreads over (`bipedjax.devices`): N, or auto (all this process sees; on a
    CPU host train.py first gives the process one XLA host device per physical core, on a GPU
    host all GPUs). On a CPU host N devices are N XLA host devices, which must be set before jax
    starts: train.py --devices does it. How they share the work is `parallel`. How a process
    runs, not what it learns: a resume may change it. The library's default is 1 (a process
    sees one CPU device unless told otherwise); train.py's is auto (`train.CLI_DEFAULTS`)."""
    parallel: Literal["auto", "data", "seeds", "pipeline"] = "auto"
    """How the devices share the work: data (the envs, their states and the replay split along
    the envs, each device sampling its share of every minibatch from its own replay shard, the
    gradients averaged; parameters replicated), seeds (the seeds split over the devices, no
    communication: num_seeds a multiple of the devices), pipeline (the actor's env chunk and the
    learner's chunk on 2 devices at once, each a chunk behind the other; see the README) or auto
    (seeds when num_seeds is a multiple of more than one device, else the pipeline on exactly 2
    devices of one process, else data: what measured fastest, benchmarks/results/modes.md). One
    device: all but pipeline are the single-device program."""

    def validate(self) -> None:
        for name, low in (("num_envs", 1), ("total_steps", 1), ("num_seeds", 1), ("updates_per_step", 0),
                          ("warmup_steps", 0), ("replay_capacity", 1), ("chunk_iterations", 1),
                          ("log_interval", 1), ("checkpoint_interval", 0), ("max_to_keep", 1),
                          ("eval_interval", 0), ("eval_episodes", 1), ("eval_seed", 0),
                          ("lr_anneal_start", 0), ("lr_anneal_steps", 1)):
            int_at_least(f"train.{name}", getattr(self, name), low)
        positive("train.lr_anneal_to", self.lr_anneal_to)
        check(self.lr_anneal_to <= 1.0, f"train.lr_anneal_to is a fraction of the learning rates, in (0, 1]; "
              f"got {self.lr_anneal_to!r}")
        check(isinstance(self.seed, int) and not isinstance(self.seed, bool) and 0 <= self.seed < 2**31,
               f"train.seed must be an integer in [0, 2^31), got {self.seed!r}")
        check(self.replay_capacity >= self.num_envs,
               f"train.replay_capacity ({self.replay_capacity}) must hold at least one step of all envs (num_envs {self.num_envs})")
        check(isinstance(self.ckpt_dir, str) and self.ckpt_dir != "", "train.ckpt_dir must be a non-empty path")
        devices.check_spec(self.devices)
        devices.resolve_mode(self.parallel, 1, self.num_seeds)  # a known layout name


HOST_FIELDS = ("total_steps", "seed", "ckpt_dir", "resume", "log_interval", "checkpoint_interval",
               "max_to_keep", "save_replay", "progress", "tensorboard", "eval_interval", "eval_episodes",
               "eval_seed")
"""TrainConfig fields that never enter the compiled training program: runs differing only in
them share one program (`bipedjax.trainer`'s memo). A resume may change all of them but `seed`
(`RESUME_MAY_DIFFER`), since the restored state carries on the seed's random streams."""
LAYOUT_FIELDS = ("devices", "parallel")
"""TrainConfig fields that say how a process runs the program, not what it learns: they shape the
compiled program, but a resume may change them (restore onto another device count)."""
SCHEDULE_FIELDS = ("lr_anneal_to", "lr_anneal_start", "lr_anneal_steps")
"""TrainConfig fields of the learning-rate schedule: they enter the program, but they plan the
steps ahead, so a resume may change them."""
AGENT_RESUME_FIELDS = ("critic_huber_delta", "critic_target_range", "critic_target_range_from")
"""AgentConfig fields of the critic's loss and target: no state depends on them, so a resume may
change them (an experiment that switches a run's critic update at a checkpoint)."""
RESUME_MAY_DIFFER = (tuple(f"train.{name}" for name in HOST_FIELDS if name != "seed")
                     + tuple(f"train.{name}" for name in LAYOUT_FIELDS + SCHEDULE_FIELDS)
                     + tuple(f"agent.{name}" for name in AGENT_RESUME_FIELDS))
"""Dotted names of the fields a resume may change; every other field must match the saved config."""


@dataclass(frozen=True)
class Config:
    """The whole run."""

    env: EnvConfig = field(default_factory=EnvConfig)
    """The robot, its physics and the episode."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """The reward (r1, r2, r3) and its coefficients."""
    randomize: RandomizeConfig = field(default_factory=RandomizeConfig)
    """Parameter-space noise on the physics."""
    # The learner's parts are flat on the command line (train.py --num-envs 64 --actor-lr 3e-4
    # --policy-delay 2 --sigma 0.2).
    agent: Annotated[AgentConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=AgentConfig)
    """The learner's shared settings: algorithm, networks, optimizers, the update."""
    algos: Annotated[AlgoSettings, tyro.conf.OmitArgPrefixes] = field(default_factory=AlgoSettings)
    """Each learner's own settings."""
    exploration: Annotated[ExplorationConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=ExplorationConfig)
    """Action noise while training."""
    train: Annotated[TrainConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=TrainConfig)
    """The training loop, replay, logs and checkpoints."""

    def validate(self) -> "Config":
        for f in dataclasses.fields(self):
            part = getattr(self, f.name)
            if hasattr(part, "validate"):
                part.validate()
        check_learner_config(self)
        if self.train.devices != "auto":  # auto is counted when the program is built
            devices.check_divisible(self, self.train.devices)
        return self

