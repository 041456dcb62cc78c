"""Frozen, validated configuration: one dataclass per concern, loadable from TOML.

The task parameters the paper (Hougen et al., Sec. 3) leaves open live in :class:`TaskConfig`;
the learners' parameters in :class:`TraceConfig` (Eq. 1-3), :class:`GAConfig` (Sec. 3.1.2) and
:class:`MemeticConfig` (Sec. 3.1.3). Every field has a docstring-style comment, a unit in its
name where it has one, and a range check. Unknown TOML keys are errors, not silently ignored.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

_PKG = Path(__file__).resolve().parent
# The repository's models/ (source checkout, editable install) or the copy a wheel carries.
MODELS_DIR = _PKG.parent / "models" if (_PKG.parent / "models").is_dir() else _PKG / "models"


class ConfigError(ValueError):
    """A configuration value or file is invalid; the message names the problem."""


def _check(cond: bool, msg: str) -> None:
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
        _check(self.model_file.is_file(), f"task.model_path: no such file: {self.model_path}")
        _check(0 < self.speed_mps <= 10, "task.speed_mps must be in (0, 10]")
        _check(0 < self.control_period_s <= 2, "task.control_period_s must be in (0, 2]")
        _check(0 < self.goal_radius_m, "task.goal_radius_m must be > 0")
        _check(
            self.start_distance_m > self.goal_radius_m,
            "task.start_distance_m must exceed task.goal_radius_m (the rig would start inside the goal)",
        )
        _check(
            0 <= self.start_goal_angle_deg < self.max_goal_angle_deg,
            "task.start_goal_angle_deg must be in [0, max_goal_angle_deg) (start past the failure limit)",
        )
        _check(
            0 <= self.start_hitch_angle_deg < self.max_hitch_angle_deg,
            "task.start_hitch_angle_deg must be in [0, max_hitch_angle_deg) (start past the failure limit)",
        )
        _check(0 < self.max_hitch_angle_deg <= 90, "task.max_hitch_angle_deg must be in (0, 90]")
        _check(0 < self.max_goal_angle_deg <= 90, "task.max_goal_angle_deg must be in (0, 90]")
        _check(2 <= self.n_bins <= 64, "task.n_bins must be in [2, 64]")
        _check(0 < self.steer_deg < 60, "task.steer_deg must be in (0, 60)")
        _check(1 <= self.max_steps <= 60_000, "task.max_steps must be in [1, 60000]")
        _check(1 <= self.kinematic_substeps <= 100, "task.kinematic_substeps must be in [1, 100]")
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


@dataclass(frozen=True)
class TraceConfig:
    """Saturating eligibility traces and score update (Sec. 3.1.1, Eq. 1-3)."""

    increment: float = 0.1
    """I in Eq. 1: eligibility added when a state is visited (saturates at 1)."""
    decay: float = 0.99041915
    """delta in Eq. 2: per-step decay (half-life 72 steps)."""
    mode: str = "every_step"
    """'every_step': each control step spent in a state adds I; 'on_entry': only entering a new state."""

    def validate(self) -> TraceConfig:
        _check(0 < self.increment <= 1, "rl.increment must be in (0, 1]")
        _check(0 < self.decay <= 1, "rl.decay must be in (0, 1]")
        _check(self.mode in ("every_step", "on_entry"), "rl.mode must be 'every_step' or 'on_entry'")
        return self


@dataclass(frozen=True)
class GAConfig:
    """Genetic algorithm (Sec. 3.1.2)."""

    population: int = 50
    """Individuals per run."""
    fitness_trials: int = 1
    """k: trials per fitness evaluation (the paper compares 1, 5 and 10)."""
    fitness_bonus: float = 0.25
    """Added to every fitness before proportional selection."""
    elite_fraction: float = 0.1
    """Fraction of the population copied unchanged (rounded to the nearest individual)."""
    mutation_rate: float = 0.002
    """Per-locus probability of flipping the allele after crossover."""

    def validate(self) -> GAConfig:
        _check(self.population >= 2, "ga.population must be >= 2")
        _check(self.fitness_trials >= 1, "ga.fitness_trials must be >= 1")
        _check(self.fitness_bonus > 0, "ga.fitness_bonus must be > 0")
        _check(0 <= self.elite_fraction < 1, "ga.elite_fraction must be in [0, 1)")
        _check(0 <= self.mutation_rate <= 1, "ga.mutation_rate must be in [0, 1]")
        return self


@dataclass(frozen=True)
class MemeticConfig:
    """Memetic learning by splicing (Sec. 3.1.3)."""

    population: int = 50
    """Individuals per run; all are kept across generations."""
    allele_bonus: float = 0.05
    """Added to every allele score before proportional selection at a locus."""
    imitated_score: str = "keep"
    """Score of a locus after imitation: 'keep' own score, 'donor' copy the donor's, 'reset' to 0."""

    def validate(self) -> MemeticConfig:
        _check(self.population >= 2, "memetic.population must be >= 2")
        _check(self.allele_bonus > 0, "memetic.allele_bonus must be > 0")
        _check(
            self.imitated_score in ("keep", "donor", "reset"),
            "memetic.imitated_score must be 'keep', 'donor' or 'reset'",
        )
        return self


@dataclass(frozen=True)
class Config:
    """Everything an experiment depends on besides the learner, runs, trials and seed."""

    task: TaskConfig = field(default_factory=TaskConfig)
    rl: TraceConfig = field(default_factory=TraceConfig)
    ga: GAConfig = field(default_factory=GAConfig)
    memetic: MemeticConfig = field(default_factory=MemeticConfig)

    def validate(self) -> Config:
        self.task.validate()
        self.rl.validate()
        self.ga.validate()
        self.memetic.validate()
        return self

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


_SECTIONS = {"task": TaskConfig, "rl": TraceConfig, "ga": GAConfig, "memetic": MemeticConfig}


def _build(cls: type, section: str, values: Any) -> Any:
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


def config_from_dict(data: dict[str, Any]) -> Config:
    """Build and validate a :class:`Config` from nested dicts (TOML or JSON shaped)."""
    for key in data:
        if key not in _SECTIONS:
            raise ConfigError(f"unknown section '[{key}]' (known: {', '.join(_SECTIONS)})")
    parts = {name: _build(cls, name, data.get(name, {})) for name, cls in _SECTIONS.items()}
    return Config(**parts).validate()


def load_config(path: str | Path | None) -> Config:
    """Load a TOML config file (``None`` gives the defaults), validated."""
    if path is None:
        return Config().validate()
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file not found: {p}")
    try:
        data = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {p} is not valid TOML: {exc}") from None
    return config_from_dict(data)
