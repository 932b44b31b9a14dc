"""Named starting points for a run: `train.py --preset NAME`, `bipedjax.presets.preset(NAME)`.

A preset is a table of {dotted config path: value} applied on top of `Config()`, stated in full
for what it fixes, so that it means the same whatever today's defaults are (FastTD3's
`hyperparams.py` keeps its presets the same way, apart from the schema). Flags given beside
`--preset` still apply on top.
"""

from __future__ import annotations

from bipedjax.checks import check
from bipedjax.config import Config
from bipedjax.config_io import replace_paths

PAPER = {
    # The learner of the paper's Table 1 with the MathWorks example's options.
    "agent.algo": "ddpg",
    "agent.actor_hidden": (400, 300),
    "agent.critic_hidden": (400, 300),
    "agent.actor_final_init": 5e-3,
    "agent.critic_final_init": 5e-3,
    "agent.critic_layer_norm": False,
    "agent.mirror_batches": False,
    "agent.normalize_observations": False,
    "agent.actor_mirror_loss": 0.0,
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
    "exploration.env_sigma_range": (),
    "train.replay_capacity": 1_000_000,
    "train.lr_anneal_to": 1.0,  # constant learning rates, past any budget
    "agent.critic_target_range": (),  # an unbounded TD target, past any budget
    # The paper's proposed reward, its episodes and noise, and the example's reset.
    "reward.name": "r3",
    "reward.r3_speed_capped": False,  # as printed: b1 v_x
    "reward.r3_feet_air_time": 0.0,  # as printed: no swing-phase term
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
r3 as printed (b1 v_x, uncapped, no swing-phase term), 20 s episodes, parameter noise on
contact stiffness, damping and friction with std 0.1, the example's reset), stated in full so
that they hold whatever today's defaults are. What the paper does not give keeps our documented
choices: r3's coefficients b1..b9, and the parallelism (envs, updates per iteration), which
MATLAB's 4 workers do not translate into."""

PRESETS = {"paper": PAPER}
"""Named starting points for `train.py --preset NAME` (flags given beside it still apply)."""


def preset(name: str) -> Config:
    """`Config()` with a preset's settings."""
    check(name in PRESETS, f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    return replace_paths(Config(), PRESETS[name])
