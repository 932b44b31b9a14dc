"""A config as data: JSON (de)serialization, the values and names of older saved configs, and
dotted-path access and overrides. The one place that reads or writes a config by name.

  to_dict(config) / from_dict(data)     plain JSON-able data <-> `Config` (checkpoints, logs)
  LEGACY_VALUES, LEGACY_PATHS           what a config saved by an older version means today
  get_path / replace_path               `cfg.randomize.friction_std` by the name "randomize.friction_std"
  parse_like / override                 a KEY=VALUE text typed as the field it replaces (train
                                        presets, evaluate.py --override, experiment arms)

Every function takes any dataclass (a `Config`, a `GaitConfig`, ...), and old dotted names
(`agent.policy_delay`) are read as their new ones (`algos.td3.policy_delay`).
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any, Dict, Optional, Tuple

from bipedjax.checks import ConfigError, check
from bipedjax.config import Config


def to_dict(config: Any) -> Dict[str, Any]:
    """The config as plain JSON-able data (for checkpoints and logs)."""
    return dataclasses.asdict(config)


LEGACY_VALUES = {
    "env.reset_randomize": 0.0,
    "agent.critic_layer_norm": False,
    "agent.mirror_batches": False,
    "train.eval_interval": 0,
    "exploration.env_sigma_range": (),
    "train.lr_anneal_to": 1.0,
    "agent.normalize_observations": False,
    "agent.actor_mirror_loss": 0.0,
    "agent.critic_huber_delta": 0.0,
    "agent.critic_target_range": (),
    "agent.critic_target_range_from": 0,
    "reward.r3_speed_capped": False,
    "reward.r3_feet_air_time": 0.0,
}
"""Fields added after configs were first saved with checkpoints, and the value that reproduces the
behaviour from before they existed: a saved config without one reads as that value, not as
today's default."""

LEGACY_PATHS = {
    "agent.policy_delay": "algos.td3.policy_delay",
    "agent.target_noise": "algos.td3.target_noise",
    "agent.target_noise_clip": "algos.td3.target_noise_clip",
}
"""Fields that moved: their old dotted name -> today's (TD3's settings left the shared agent
section for TD3's own). Saved configs and overrides may use either."""


def current_path(path: str) -> str:
    """Today's dotted name of a field (`LEGACY_PATHS`)."""
    return LEGACY_PATHS.get(path, path)


def _from_dict(cls, data: Dict[str, Any]):
    kwargs = {}
    names = {f.name: f for f in dataclasses.fields(cls)}
    for key, value in data.items():
        check(key in names, f"{cls.__name__}: unknown field {key!r}")
        sub = names[key].default_factory if names[key].default_factory is not dataclasses.MISSING else None
        if dataclasses.is_dataclass(sub):
            value = _from_dict(sub, value)
        elif isinstance(value, list):
            value = tuple(value)
        elif names[key].type in (float, "float") and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)  # 2 in a JSON spec is the 2.0 of the defaults: one config, one store key
        kwargs[key] = value
    return cls(**kwargs)


def _nested(data: Dict[str, Any], path: str) -> Tuple[Dict[str, Any], str]:
    *sections, name = path.split(".")
    for section in sections:
        data = data.setdefault(section, {})
    return data, name


def from_dict(data: Dict[str, Any], cls=Config):
    """Rebuild a config from `to_dict` output; unknown keys are refused, moved fields are read at
    their new place (`LEGACY_PATHS`), and fields the data predates take their `LEGACY_VALUES`."""
    if cls is Config:
        data = json.loads(json.dumps(data))  # a deep copy to edit
        for old, new in LEGACY_PATHS.items():
            section, name = old.split(".")
            if isinstance(data.get(section), dict) and name in data[section]:
                target, new_name = _nested(data, new)
                target[new_name] = data[section].pop(name)
        for path, value in LEGACY_VALUES.items():
            section, name = path.split(".")
            if isinstance(data.get(section), dict):
                data[section].setdefault(name, value)
    return _from_dict(cls, data)


def get_path(config: Any, path: str) -> Any:
    """`get_path(cfg, "randomize.friction_std")`: a nested field's value (ConfigError if unknown)."""
    value = config
    for part in current_path(path).split("."):
        names = {f.name for f in dataclasses.fields(value)} if dataclasses.is_dataclass(value) else set()
        check(part in names, f"unknown config key {path!r} (no field {part!r} in {type(value).__name__})")
        value = getattr(value, part)
    return value


def replace_path(config: Any, path: str, value: Any) -> Any:
    """`replace_path(cfg, "randomize.friction_std", 0.2)`: a copy with one nested field changed."""
    head, _, rest = current_path(path).partition(".")
    names = {f.name for f in dataclasses.fields(config)}
    check(head in names, f"unknown config key {path!r} (no field {head!r} in {type(config).__name__})")
    if rest:
        return dataclasses.replace(config, **{head: replace_path(getattr(config, head), rest, value)})
    return dataclasses.replace(config, **{head: value})


def replace_paths(config: Any, values: Dict[str, Any]) -> Any:
    """A copy with every {dotted path: value} of `values` set."""
    for path, value in values.items():
        config = replace_path(config, path, value)
    return config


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


def override(config: Any, path: str, text: str, name: Optional[str] = None) -> Tuple[Any, Any]:
    """(config with the field at `path` set from `text`, the parsed value), typed as the field it
    replaces; a ConfigError names the option as `name` (default: the path)."""
    name = path if name is None else name
    try:
        current = get_path(config, path)
    except ConfigError as err:
        raise ConfigError(f"{name}: {err}") from None
    value = parse_like(current, text, name)
    return replace_path(config, path, value), value
