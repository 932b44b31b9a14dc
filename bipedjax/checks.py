"""`ConfigError` and the field checks that every config dataclass's `validate` uses.

Its own module, below the learners and `bipedjax.config`, because each learner's settings
dataclass lives in the learner's file (`bipedjax.td3.TD3Config`, ...) and validates itself with
the same checks and the same error as the rest of the config.
"""

from __future__ import annotations

import math
from typing import Any


class ConfigError(ValueError):
    """A configuration value is out of range, of the wrong kind, or unknown."""


def check(cond: bool, message: str) -> None:
    if not cond:
        raise ConfigError(message)


def finite(name: str, value: Any) -> None:
    check(isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value),
          f"{name} must be a finite number, got {value!r}")


def positive(name: str, value: Any) -> None:
    finite(name, value)
    check(value > 0, f"{name} must be > 0, got {value!r}")


def nonnegative(name: str, value: Any) -> None:
    finite(name, value)
    check(value >= 0, f"{name} must be >= 0, got {value!r}")


def probability(name: str, value: Any) -> None:
    check(isinstance(value, (int, float)) and not isinstance(value, bool) and 0.0 <= value <= 1.0,
          f"{name} must be a probability in [0, 1], got {value!r}")


def int_at_least(name: str, value: Any, low: int) -> None:
    check(isinstance(value, int) and not isinstance(value, bool) and value >= low,
          f"{name} must be an integer >= {low}, got {value!r}")


def layer_sizes(name: str, value: Any) -> None:
    check(isinstance(value, (tuple, list)) and len(value) >= 1
          and all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in value),
          f"{name} must be one or more positive integer layer sizes, got {value!r}")
