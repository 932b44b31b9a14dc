"""The env's sections of the config: the robot, its physics and episode (`EnvConfig`), and the
parameter-space noise on its physics (`RandomizeConfig`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from bipedjax.config.checks import check, known_keys, nonnegative, positive, probability, table_field

PROJECT_ROOT = Path(__file__).resolve().parents[2]
"""The checkout that holds the package and its `models/` folder."""

DEFAULT_MODEL = "models/biped.xml"
"""The paper's robot, named relative to `PROJECT_ROOT` (so a config, and a store key, does not
depend on where the checkout lives)."""


def model_file(model_path: str) -> Path:
    """Where a config's `env.model_path` is: an absolute path as it is, a relative one under
    `PROJECT_ROOT`."""
    path = Path(model_path)
    return path if path.is_absolute() else PROJECT_ROOT / path


@dataclass(frozen=True)
class EnvConfig:
    """The robot, its physics and the episode. The solver's settings (Newton, 3 iterations with 6
    line-search steps, implicitfast) are the model file's own `<option>`."""

    model_path: str = DEFAULT_MODEL
    """MJCF file of the biped (6 motors in the action order right ankle, knee, hip, left ankle,
    knee, hip): an absolute path, or one relative to the bipedjax checkout."""
    physics_dt: float = 0.005
    """Physics time step in seconds (overrides the model's). 5 ms is stable with implicitfast."""
    control_dt: float = 0.025
    """Control period Ts in seconds (the paper's and MathWorks' sample time); a whole multiple of
    physics_dt: substeps = control_dt / physics_dt."""
    episode_seconds: float = 20.0
    """Episode length Tf in seconds (the paper: 20 s, 800 agent steps at Ts = 25 ms); reaching it
    is a time-limit truncation, not a termination."""
    init_hip_height: float = 0.18
    """Hip height at reset in metres (the example's 18 cm). The knees bend so that the feet rest flat
    on the floor; with dimension noise the torso height follows the sampled leg lengths."""
    reset_randomize: float = 0.0
    """Probability that an episode starts from MathWorks' randomized stance (walkerResetFcn, 0.5
    there) instead of the nominal pose at rest: the left foot U(+-5 cm) fore-aft and the right
    foot the opposite, both flat with the hips at the nominal height, and with probability 0.5
    the torso moving at U(+-0.05) m/s forward and U(+-0.025) m/s sideways (`bipedjax.envs.task`).
    MathWorks also moves the feet sideways; this robot's hips have no sideways joint."""
    init_joint_noise: float = 0.15
    """Half-width in radians of a uniform perturbation of the initial joint angles, on top of the
    stance (0: the paper's fixed start). It breaks the left-right symmetry of the start."""
    fall_height: float = 0.1
    """Terminate when the torso centre falls below this height in metres (the example's 0.1 m; the
    torso centre starts at 0.22 m)."""
    max_lateral: float = 1.0
    """Terminate when |y| of the torso exceeds this, in metres (the example: 1 m)."""
    max_tilt: float = 0.7854
    """Terminate when |roll|, |pitch| or |yaw| of the torso exceeds this, in radians (the example:
    pi/4 for each)."""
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
        check(model_file(self.model_path).is_file(), f"env.model_path: no model file at {model_file(self.model_path)}")
        for name in ("physics_dt", "control_dt", "episode_seconds", "init_hip_height", "fall_height", "max_lateral",
                     "max_tilt", "max_qvel"):
            positive(f"env.{name}", getattr(self, name))
        nonnegative("env.init_joint_noise", self.init_joint_noise)
        probability("env.reset_randomize", self.reset_randomize)
        ratio = self.control_dt / self.physics_dt
        check(abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1,
              f"env.control_dt ({self.control_dt}) must be a whole multiple of env.physics_dt ({self.physics_dt})")
        check(self.episode_steps >= 1, "env.episode_seconds must be at least one control period")


NOISE_KINDS = ("contact_stiffness", "contact_damping", "friction", "leg_length", "foot_size", "torso_size", "mass")
"""The kinds of parameter noise, in the order an episode's key is split over them."""

PAPER_NOISE = {"contact_stiffness": 0.1, "contact_damping": 0.1, "friction": 0.1}
"""The paper's parameter-space noise: std 0.1 on contact stiffness, damping and friction."""


@dataclass(frozen=True)
class RandomizeConfig:
    """Parameter-space noise: each env draws its own physics at every reset.

    A perturbed parameter is nominal * clip(1 + N(0, std), min_scale, max_scale).
    """

    stds: table_field("KIND=STD") = field(default_factory=lambda: dict(PAPER_NOISE))
    """Relative std per kind of noise, kind -> std; a kind absent or at 0 is off, {} is no noise.
    Kinds: contact_stiffness (the foot-floor solref[0], direct form), contact_damping
    (solref[1]), friction (the sliding coefficients), leg_length (thigh and shank, drawn apart;
    masses and inertias follow), foot_size and torso_size (the boxes; masses, inertias and the
    hip spacing follow), mass (every link's mass and inertia). Default: the paper's 0.1 on the
    three contact kinds."""
    min_scale: float = 0.5
    """Lower clip of every multiplicative factor, so parameters stay physical (positive)."""
    max_scale: float = 1.5
    """Upper clip of every multiplicative factor."""

    def std(self, kind: str) -> float:
        """The std of a kind (0: off)."""
        return float(self.stds.get(kind, 0.0))

    def validate(self) -> None:
        known_keys("randomize.stds", self.stds, NOISE_KINDS, "noise kind")
        for kind, std in self.stds.items():
            nonnegative(f"randomize.stds[{kind!r}]", std)
        positive("randomize.min_scale", self.min_scale)
        positive("randomize.max_scale", self.max_scale)
        check(self.min_scale <= 1.0 <= self.max_scale,
              f"randomize: need min_scale <= 1 <= max_scale, got {self.min_scale}, {self.max_scale}")
