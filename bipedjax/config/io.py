"""A config as data: JSON (de)serialization with its format version, dotted-path access and
overrides. The one place that reads or writes a config by name.

  to_dict(config) / from_dict(data)     plain JSON-able data <-> `Config` (checkpoints, logs,
                                        the experiment store); a saved config carries `FORMAT`
  get_path / replace_path               `cfg.randomize.stds["friction"]` by the name
                                        "randomize.stds.friction" (a path may end in a key of a
                                        table field: reward.scales.<term>, randomize.stds.<kind>)
  parse_like / override                 a KEY=VALUE text typed as the field it replaces
                                        (evaluate.py --override, experiment arms)

Every function takes any config dataclass (a `Config`, a `GaitConfig`, ...).
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any, Dict, Optional, Tuple

from bipedjax.config.checks import ConfigError, check
from bipedjax.config.run import Config

FORMAT = 2
"""The version of a saved config's layout. 2: presets, reward scale tables, noise std tables
(2026-12-22). A config without it is format 1, read by the code up to `FORMAT_1_COMMIT`."""
FORMAT_1_COMMIT = "8b000ed"
"""The last commit that reads format-1 configs, checkpoints and experiment stores; check it out to
use them as they are, or convert a store with scripts/migrate_store.py."""


def to_dict(config: Any) -> Dict[str, Any]:
    """The config as plain JSON-able data (a `Config` with its "format")."""
    data = dataclasses.asdict(config)
    return {"format": FORMAT, **data} if isinstance(config, Config) else data


def older_format_message(what: str) -> str:
    return (f"{what} has a config of bipedjax's format 1 (before 2026-12-22); this version reads format "
            f"{FORMAT}: check out commit {FORMAT_1_COMMIT} to use it, or migrate an experiment store with "
            "scripts/migrate_store.py")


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
        elif isinstance(value, dict):
            value = {k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v for k, v in value.items()}
        kwargs[key] = value
    return cls(**kwargs)


def from_dict(data: Dict[str, Any], cls=Config, what: str = "this data"):
    """Rebuild a config from `to_dict` output; unknown keys are refused, and a `Config` must carry
    today's `FORMAT` (`what` names the data in the refusal of an older one)."""
    if cls is Config:
        data = dict(data)
        version = data.pop("format", 1)
        if version != FORMAT:
            raise ConfigError(older_format_message(what) if version == 1 else
                              f"{what} has a config of format {version!r}; this version reads format {FORMAT}")
    return _from_dict(cls, data)


def _field_names(config: Any):
    return {f.name for f in dataclasses.fields(config)} if dataclasses.is_dataclass(config) else set()


def get_path(config: Any, path: str) -> Any:
    """`get_path(cfg, "randomize.stds.friction")`: a nested field's value, or a table field's
    entry (0.0 where the table has no such key); ConfigError if unknown."""
    value = config
    parts = path.split(".")
    for i, part in enumerate(parts):
        if isinstance(value, dict) and i == len(parts) - 1:
            return value.get(part, 0.0)
        check(part in _field_names(value), f"unknown config key {path!r} (no field {part!r} in {type(value).__name__})")
        value = getattr(value, part)
    return value


def replace_path(config: Any, path: str, value: Any) -> Any:
    """`replace_path(cfg, "randomize.stds.friction", 0.2)`: a copy with one nested field (or one
    entry of a table field) changed."""
    head, sep, rest = path.partition(".")
    if isinstance(config, dict):
        check(not sep, f"unknown config key {path!r}: a table's entry has no fields")
        return {**config, head: value}
    check(head in _field_names(config), f"unknown config key {path!r} (no field {head!r} in {type(config).__name__})")
    if rest:
        return dataclasses.replace(config, **{head: replace_path(getattr(config, head), rest, value)})
    return dataclasses.replace(config, **{head: value})


def replace_paths(config: Any, values: Dict[str, Any]) -> Any:
    """A copy with every {dotted path: value} of `values` set, in order."""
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
