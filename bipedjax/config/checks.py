"""`ConfigError` and the field checks that every config section's `validate` uses."""

from __future__ import annotations

import math
from typing import Annotated, Any, Dict

from tyro.constructors import PrimitiveConstructorSpec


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


def known_keys(name: str, table: Any, known: tuple, what: str) -> None:
    """Every key of a {name: number} table is one of `known`, and every value finite."""
    check(isinstance(table, dict), f"{name} must be a table of {what} -> number, got {table!r}")
    for key, value in table.items():
        check(key in known, f"{name}: unknown {what} {key!r}; known: {', '.join(known)}")
        finite(f"{name}[{key!r}]", value)


def _table_from_strs(items) -> Dict[str, float]:
    table = {}
    for item in items:
        name, eq, value = item.partition("=")
        if not eq or not name:
            raise ValueError(f"expected NAME=VALUE, got {item!r}")
        table[name] = float(value)
    return table


def table_field(metavar: str):
    """A {name: number} field typed on the command line as NAME=VALUE items (no items: empty)."""
    return Annotated[Dict[str, float], PrimitiveConstructorSpec(
        nargs="*", metavar=metavar, instance_from_str=_table_from_strs, is_instance=lambda x: isinstance(x, dict),
        str_from_instance=lambda table: [f"{k}={v:g}" for k, v in table.items()])]
