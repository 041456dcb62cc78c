"""Frozen, validated configuration: the task, and the machinery every params section shares.

The task parameters the paper (Hougen et al., Sec. 3) leaves open live in :class:`TaskConfig`.
Each learner keeps its own params dataclass in its module (``memetic_mj.learners.*``); the full
:class:`~memetic_mj.learners.Config` (task + every learner's TOML section) is assembled by the
learner registry. Every field has a docstring-style comment, a unit in its name where it has
one, and a range check. Unknown TOML keys are errors, not silently ignored.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

_PKG = Path(__file__).resolve().parent
# The repository's models/ (source checkout, editable install) or the copy a wheel carries.
MODELS_DIR = _PKG.parent / "models" if (_PKG.parent / "models").is_dir() else _PKG / "models"


class ConfigError(ValueError):
    """A configuration value or file is invalid; the message names the problem."""


def check(cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(msg)


@dataclass(frozen=True)
class TaskConfig:
    """The trailer-backing task (Sec. 3). Geometry is *not* here: it is read from the model."""

    model_path: str = "truck_trailer.xml"
    """MJCF file of the rig, the single source of truth for its geometry: a path, or a name in models/."""
    speed_mps: float = 0.5
    """Constant backing speed of the truck's rear axle (m/s, magnitude)."""
    control_period_s: float = 0.1
    """Time between decisions; one policy lookup per control step (s)."""
    start_distance_m: float = 8.0
    """Distance from the trailer's rear to the goal at the start of a trial (m)."""
    goal_radius_m: float = 1.0
    """Success when the trailer's rear is within this distance of the goal (m)."""
    start_goal_angle_deg: float = 15.0
    """Start goal angle ~ U(-x, x) (deg); the paper uses 15."""
    start_hitch_angle_deg: float = 45.0
    """Start hitch angle ~ U(-x, x) (deg); the paper uses 45."""
    max_hitch_angle_deg: float = 90.0
    """Failure (jackknife) when |hitch angle| exceeds this (deg); the paper uses 90."""
    max_goal_angle_deg: float = 90.0
    """Failure (missed goal) when |goal angle| exceeds this (deg); the paper uses 90."""
    n_bins: int = 8
    """Equal-width bins per angle over (-90, 90) deg; states = n_bins**2 (paper: 8 -> 64)."""
    steer_deg: float = 30.0
    """Bicycle-equivalent steering angle of the two actions, left = +x, right = -x (deg)."""
    max_steps: int = 1000
    """Safety cap on control steps per trial; capped trials are counted separately."""
    kinematic_substeps: int = 4
    """RK4 substeps per control step for the trailer angle in the kinematic backend."""

    def validate(self) -> TaskConfig:
        check(self.model_file.is_file(), f"task.model_path: no such file: {self.model_path}")
        check(0 < self.speed_mps <= 10, "task.speed_mps must be in (0, 10]")
        check(0 < self.control_period_s <= 2, "task.control_period_s must be in (0, 2]")
        check(0 < self.goal_radius_m, "task.goal_radius_m must be > 0")
        check(
            self.start_distance_m > self.goal_radius_m,
            "task.start_distance_m must exceed task.goal_radius_m (the rig would start inside the goal)",
        )
        check(
            0 <= self.start_goal_angle_deg < self.max_goal_angle_deg,
            "task.start_goal_angle_deg must be in [0, max_goal_angle_deg) (start past the failure limit)",
        )
        check(
            0 <= self.start_hitch_angle_deg < self.max_hitch_angle_deg,
            "task.start_hitch_angle_deg must be in [0, max_hitch_angle_deg) (start past the failure limit)",
        )
        check(0 < self.max_hitch_angle_deg <= 90, "task.max_hitch_angle_deg must be in (0, 90]")
        check(0 < self.max_goal_angle_deg <= 90, "task.max_goal_angle_deg must be in (0, 90]")
        check(2 <= self.n_bins <= 64, "task.n_bins must be in [2, 64]")
        check(0 < self.steer_deg < 60, "task.steer_deg must be in (0, 60)")
        check(1 <= self.max_steps <= 60_000, "task.max_steps must be in [1, 60000]")
        check(1 <= self.kinematic_substeps <= 100, "task.kinematic_substeps must be in [1, 100]")
        return self

    @property
    def model_file(self) -> Path:
        """``model_path`` resolved: as given if it exists, else inside the bundled models/."""
        p = Path(self.model_path)
        return p if p.is_absolute() or p.exists() else MODELS_DIR / p

    @property
    def n_states(self) -> int:
        return self.n_bins * self.n_bins

    @property
    def steer_rad(self) -> float:
        return math.radians(self.steer_deg)


def build_section(cls: type, section: str, values: Any) -> Any:
    """An instance of the frozen params dataclass ``cls`` from a TOML table; unknown keys and
    wrong types are errors naming ``section.key``."""
    if not isinstance(values, dict):
        raise ConfigError(f"[{section}] must be a table")
    known = {f.name: f for f in fields(cls)}
    kwargs = {}
    for key, val in values.items():
        if key not in known:
            raise ConfigError(f"unknown key '{section}.{key}' (known: {', '.join(known)})")
        default = known[key].default
        if isinstance(default, bool) or not isinstance(default, (int, float, str)):
            raise ConfigError(f"'{section}.{key}' cannot be set")
        if isinstance(default, float) and isinstance(val, int) and not isinstance(val, bool):
            val = float(val)
        if type(val) is not type(default):
            raise ConfigError(f"'{section}.{key}' must be {type(default).__name__}, got {type(val).__name__}")
        kwargs[key] = val
    return cls(**kwargs)


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML file; a missing or malformed file is a :class:`ConfigError`."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file not found: {p}")
    try:
        return tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {p} is not valid TOML: {exc}") from None
