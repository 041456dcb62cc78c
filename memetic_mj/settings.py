"""Checking settings: the one error type for bad configuration (:class:`ConfigError`, one line
naming the problem) and the checks every params dataclass uses. The config modules
(:mod:`memetic_mj.config`, :mod:`memetic_mj.encoding`) import these from here;
:mod:`memetic_mj.config` re-exports them, where the rest of the project takes them from."""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any


class ConfigError(ValueError):
    """A configuration value or file is invalid; the message names the problem."""


def check(cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(msg)


def check_range(name: str, value, lo=None, hi=None, lo_open: bool = False, hi_open: bool = False, integer: bool = False):
    """``value`` is a finite number (an int if ``integer``) within [lo, hi] (open ends as asked);
    otherwise a :class:`ConfigError` naming ``name`` and showing the bad value ("got inf")."""
    kind = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, int if integer else (int, float)):
        raise ConfigError(f"{name} must be {kind}, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    below = lo is not None and (value <= lo if lo_open else value < lo)
    above = hi is not None and (value >= hi if hi_open else value > hi)
    if below or above:
        left = "-inf" if lo is None else f"{lo:g}"
        right = "inf" if hi is None else f"{hi:g}"
        interval = f"{'(' if lo_open or lo is None else '['}{left}, {right}{')' if hi_open or hi is None else ']'}"
        raise ConfigError(f"{name} must be in {interval}, got {value!r}")
    return value


def section_values(cls: type, section: str, values: Any) -> dict[str, Any]:
    """The settings of a TOML table for the frozen params dataclass ``cls``, checked: unknown
    keys (with the known ones listed) and wrong types are errors naming ``section.key``."""
    if not isinstance(values, dict):
        raise ConfigError(f"[{section}] must be a table")
    known = {f.name: f for f in fields(cls)}
    kwargs = {}
    for key, val in values.items():
        if key not in known:
            raise ConfigError(f"unknown key '{section}.{key}' (known: {', '.join(known)})")
        default = known[key].default
        if not isinstance(default, (bool, int, float, str)):
            raise ConfigError(f"'{section}.{key}' cannot be set")
        if isinstance(default, float) and isinstance(val, int) and not isinstance(val, bool):
            val = float(val)
        if type(val) is not type(default):
            raise ConfigError(f"'{section}.{key}' must be {type(default).__name__}, got {type(val).__name__} {val!r}")
        if isinstance(val, float) and not math.isfinite(val):
            raise ConfigError(f"'{section}.{key}' must be a finite number, got {val!r}")
        kwargs[key] = val
    return kwargs
