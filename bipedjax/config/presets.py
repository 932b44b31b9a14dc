"""Named configurations: `train.py --preset NAME`, an experiment arm's "preset", `preset(NAME)`.

A preset is a frozen, complete configuration selected by name (FastTD3's `hyperparams.py`,
MuJoCo Playground's `locomotion_params.py`): every field that says what a run learns is stated,
so a preset means the same whatever today's defaults are. Only the fields of one run's place
and pace (`RUN_ONLY_FIELDS`: seed, run directory, logs, layout) come from the defaults. `default`
is today's `Config()`; when a default changes, the one before it is frozen here under a dated
name, so the comparisons made against it stay runnable. Flags given beside `--preset` (and an
arm's overrides) apply on top.
"""

from __future__ import annotations

from typing import Any, Dict

from bipedjax.config.checks import check
from bipedjax.config.env import DEFAULT_MODEL, PAPER_NOISE
from bipedjax.config.io import _from_dict, to_dict
from bipedjax.config.run import RUN_ONLY_FIELDS, Config

PAPER: Dict[str, Any] = {
    # The paper's biped, episodes and noise, and the MathWorks example's reset.
    "env": {"model_path": DEFAULT_MODEL, "physics_dt": 0.005, "control_dt": 0.025, "episode_seconds": 20.0,
            "init_hip_height": 0.18, "reset_randomize": 0.5, "init_joint_noise": 0.0, "fall_height": 0.1,
            "max_lateral": 1.0, "max_tilt": 0.7854, "max_qvel": 100.0},
    # The paper's proposed reward as printed (b1 on v_x, no swing term; our b1..b9).
    "reward": {"name": "r3", "scales": {}, "forward_speed_cap": 0.35, "air_time_target": 0.1},
    "randomize": {"stds": dict(PAPER_NOISE), "min_scale": 0.5, "max_scale": 1.5},
    # The learner of the paper's Table 1 with the MathWorks example's options (its TD3 settings for
    # a td3 arm on this preset), an unbounded TD target and no lever of this project's.
    "agent": {"algo": "ddpg", "actor_hidden": (400, 300), "critic_hidden": (400, 300), "final_init": 5e-3,
              "actor_lr": 1e-3, "critic_lr": 1e-3, "actor_l2": 1e-5, "critic_l2": 2e-4, "grad_clip": 1.0,
              "discount": 0.99, "batch_size": 256, "tau": 5e-3, "policy_delay": 2, "target_noise": 0.2,
              "target_noise_clip": 0.5, "num_atoms": 101, "v_min": -20.0, "v_max": 60.0,
              "critic_target_range": (), "critic_target_range_from": 2_000_000, "mirror_batches": False,
              "actor_mirror_loss": 0.0, "policy_average": 0.0, "normalize_observations": False},
    "exploration": {"noise": "ou", "theta": 1.0, "mu": 0.0, "sigma": 0.1, "env_sigma_range": ()},
    # What the paper does not give keeps our choices: the parallelism (MATLAB's 4 workers do not
    # translate into envs and updates per step), the budget and the in-training evaluation.
    "train": {"num_envs": 64, "total_steps": 2_000_000, "updates_per_step": 4, "warmup_steps": 25_600,
              "lr_anneal_to": 1.0, "lr_anneal_start": 2_000_000, "lr_anneal_steps": 1_000_000,
              "replay_capacity": 1_000_000, "chunk_iterations": 50, "eval_interval": 100_000, "eval_episodes": 20},
}
"""`--preset paper`: DDPG of the paper's Table 1 with the MathWorks example's options (400-300
networks, Adam 1e-3, L2 1e-5 and 2e-4, one OU sigma of 0.1), r3 as printed, 20 s episodes, the
paper's parameter noise (std 0.1 on contact stiffness, damping and friction) and the example's
randomized reset, with constant learning rates past any budget."""

DEFAULT_2026_12_17: Dict[str, Any] = {
    "env": {"model_path": DEFAULT_MODEL, "physics_dt": 0.005, "control_dt": 0.025, "episode_seconds": 20.0,
            "init_hip_height": 0.18, "reset_randomize": 0.0, "init_joint_noise": 0.15, "fall_height": 0.1,
            "max_lateral": 1.0, "max_tilt": 0.7854, "max_qvel": 100.0},
    "reward": {"name": "r1", "scales": {}, "forward_speed_cap": 0.35, "air_time_target": 0.1},
    "randomize": {"stds": dict(PAPER_NOISE), "min_scale": 0.5, "max_scale": 1.5},
    "agent": {"algo": "td3", "actor_hidden": (256, 256), "critic_hidden": (256, 256), "final_init": 5e-3,
              "actor_lr": 3e-4, "critic_lr": 3e-4, "actor_l2": 1e-5, "critic_l2": 2e-4, "grad_clip": 1.0,
              "discount": 0.99, "batch_size": 256, "tau": 5e-3, "policy_delay": 2, "target_noise": 0.2,
              "target_noise_clip": 0.5, "num_atoms": 101, "v_min": -20.0, "v_max": 60.0,
              "critic_target_range": (), "critic_target_range_from": 2_000_000, "mirror_batches": True,
              "actor_mirror_loss": 0.0, "policy_average": 0.0, "normalize_observations": False},
    "exploration": {"noise": "ou", "theta": 1.0, "mu": 0.0, "sigma": 0.1, "env_sigma_range": ()},
    "train": {"num_envs": 64, "total_steps": 2_000_000, "updates_per_step": 4, "warmup_steps": 25_600,
              "lr_anneal_to": 1.0, "lr_anneal_start": 2_000_000, "lr_anneal_steps": 1_000_000,
              "replay_capacity": 1_000_000, "chunk_iterations": 50, "eval_interval": 100_000, "eval_episodes": 20},
}
"""`--preset default-2026-12-17`: the default of 2026-12-17, on which claims C2 (its recipe arms) and
C3 were measured: TD3 256-256 at Adam 3e-4 with r1 as printed, mirrored minibatches and the
initial joint noise, one OU sigma of 0.1, no observation normalization or actor mirror loss,
constant learning rates and an unbounded TD target."""

FROZEN: Dict[str, Dict[str, Any]] = {"paper": PAPER, "default-2026-12-17": DEFAULT_2026_12_17}
"""The frozen presets by name, each a complete config but for `RUN_ONLY_FIELDS`."""

PRESETS = ("default",) + tuple(FROZEN)
"""Every preset's name: `default` (today's `Config()`) and the frozen ones (the paper's, and the past
defaults that committed comparisons were measured on)."""


def preset(name: str) -> Config:
    """The preset's config (ConfigError for an unknown name)."""
    check(name in PRESETS, f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    if name == "default":
        return Config()
    data = to_dict(Config())
    for section, values in FROZEN[name].items():
        data[section] = {**data[section], **values}
    data.pop("format")
    return _from_dict(Config, data)


def missing_fields(name: str) -> list:
    """The dotted names a frozen preset leaves to the defaults besides `RUN_ONLY_FIELDS` (none, for
    a complete one: tests/test_config.py holds every frozen preset to it)."""
    data = to_dict(Config())
    data.pop("format")
    stated = FROZEN[name]
    return [f"{section}.{field}" for section, fields in data.items() for field in fields
            if field not in stated.get(section, {}) and not (section == "train" and field in RUN_ONLY_FIELDS)]
