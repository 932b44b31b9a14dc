"""The run's configuration: frozen dataclasses with a docstring per field, validated once at
start-up, and named presets. Pure data: nothing here imports jax or an implementation.

  run        `Config`, the whole run, and which fields a resume or the program may ignore
  env        `EnvConfig` (robot, physics, episode), `RandomizeConfig` (parameter noise)
  reward     `RewardConfig` and the named rewards as scale tables (`REWARDS`)
  agent      `AgentConfig` (the learner), `ExplorationConfig` (action noise)
  train      `TrainConfig` (the loop) and the device-split checks
  presets    `preset(name)`: default, paper
  io         to/from JSON (with the format version), dotted-path overrides
  checks     `ConfigError` and the field checks

`Config.validate()` refuses a bad value with a `ConfigError` naming the field.
"""

from bipedjax.config.agent import ALGOS, AgentConfig, ExplorationConfig
from bipedjax.config.checks import ConfigError
from bipedjax.config.env import NOISE_KINDS, EnvConfig, RandomizeConfig
from bipedjax.config.reward import REWARDS, TERM_NAMES, RewardConfig
from bipedjax.config.run import HOST_FIELDS, LAYOUT_FIELDS, RESUME_MAY_DIFFER, Config
from bipedjax.config.train import TrainConfig

__all__ = ["ALGOS", "AgentConfig", "Config", "ConfigError", "EnvConfig", "ExplorationConfig", "HOST_FIELDS",
           "LAYOUT_FIELDS", "NOISE_KINDS", "RESUME_MAY_DIFFER", "REWARDS", "RandomizeConfig", "RewardConfig",
           "TERM_NAMES", "TrainConfig"]
