"""Frozen, validated configuration: the task, and the machinery every params section shares.

The task parameters the paper (Hougen et al., Sec. 3) leaves open live in :class:`TaskConfig`.
Each learner keeps its own params dataclass in its module (``memetic_mj.learners.*``); the full
:class:`~memetic_mj.learners.Config` (task + every learner's TOML section) is assembled by the
learner registry. Every field has a docstring-style comment, a unit in its name where it has
one, and a range check. Unknown TOML keys are errors, not silently ignored.
"""

from __future__ import annotations

import contextlib
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from memetic_mj.encoding import Encoding, Grid, encoding_from_table
from memetic_mj.settings import ConfigError, check, check_range, section_values

_PKG = Path(__file__).resolve().parent
# The repository's models/ (source checkout, editable install) or the copy a wheel carries.
MODELS_DIR = _PKG.parent / "models" if (_PKG.parent / "models").is_dir() else _PKG / "models"


@contextlib.contextmanager
def _naming(where: str, default: str):
    """Errors raised inside name ``where`` first, unless it is the section's own default name
    (the caller then names the file)."""
    try:
        yield
    except ConfigError as exc:
        if where == default or str(exc).startswith(where):
            raise
        raise ConfigError(f"{where}: {exc}") from None


def _coerce(cls, value: Any, where: str):
    """A validated ``cls`` (:class:`Regime` or :class:`Fleet`) from an instance, a dict of
    settings, None (the default) or, where ``cls`` parses it, the command line's text."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value.validate()
    if isinstance(value, dict):
        return cls.from_table(value, where)
    if isinstance(value, str) and hasattr(cls, "parse"):
        return cls.parse(value)
    forms = "a dict of settings or 'K=V,...' text" if hasattr(cls, "parse") else "or a dict of settings"
    raise ConfigError(f"{where} must be a {cls.__name__}, {forms}, got {type(value).__name__}")


@dataclass(frozen=True)
class Regime:
    """A physics regime: settings that change the MuJoCo rig away from its MJCF without editing
    the file (applied with ``mujoco.MjSpec`` to the loaded model, :mod:`memetic_mj.rig.regime`).
    A setting left out (None) is the model's own value; the empty regime is the nominal rig.
    Only ``speed_mps`` has a kinematic meaning (it is the task's backing speed); the kinematic
    backend refuses the others."""

    friction: float | None = field(
        default=None, metadata={"range": (0.0, 10.0), "help": "sliding mu, model 1.5", "nominal": "model friction"}
    )
    """Sliding friction coefficient mu of the tyre-ground contact (the model's: 1.5)."""
    speed_mps: float | None = field(
        default=None,
        metadata={"range": (0.0, 10.0), "help": "backing speed; the kinematic backend honours it", "nominal": "task speed"},
    )
    """Backing speed (m/s); sets task.speed_mps on both backends."""
    payload_kg: float | None = field(
        default=None, metadata={"range": (0.0, 1000.0), "help": "on the trailer bed", "nominal": 0.0}
    )
    """Payload on the trailer bed (kg): a uniform box over the bed, with that box's inertia."""
    tyre_timeconst_s: float | None = field(
        default=None,
        metadata={"range": (0.0, 1.0), "help": "contact softness, model 0.02 s", "nominal": "model contact time constant"},
    )
    """Contact softness: the time constant of the tyre-ground contact (MuJoCo solref[0], s; the
    model's: 0.02). Larger is softer; at least twice the physics timestep."""
    steer_rate_radps: float | None = field(
        default=None, metadata={"range": (0.0, 1000.0), "help": "steering servo's top speed", "nominal": None}
    )
    """Steering rate limit: the fastest the steering servos' setpoint may move (rad/s); unlimited
    in the model."""

    # Each setting is declared once, above: its range (lo, hi], its help on the command line and
    # its nominal value ("model ...", "task speed", a number, or None where the nominal rig has
    # no value on the setting's axis: an unlimited steering rate). RANGES, the command line's
    # --regime help and transfer's nominal points are read from there.

    @classmethod
    def declared(cls) -> dict[str, dict]:
        """Each setting's declaration (its field's metadata: ``range``, ``help``, ``nominal``)."""
        return {f.name: dict(f.metadata) for f in fields(cls)}

    def validate(self) -> Regime:
        for name, value in self.settings().items():
            lo, hi = self.RANGES[name]
            check_range(f"regime.{name}", value, lo, hi, lo_open=True)
        return self

    def settings(self) -> dict[str, float]:
        """The settings that are set, by name (in the fields' order)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}

    def physics_settings(self) -> dict[str, float]:
        """The settings with no kinematic meaning (all but the speed)."""
        return {k: v for k, v in self.settings().items() if k != "speed_mps"}

    @property
    def nominal(self) -> bool:
        return not self.settings()

    def label(self) -> str:
        """``friction=0.4,payload_kg=20`` (the command line's form); ``nominal`` when empty."""
        return ",".join(f"{k}={v:g}" for k, v in self.settings().items()) or "nominal"

    @classmethod
    def from_table(cls, values: Any, where: str = "[regime]") -> Regime:
        """A validated regime from a TOML table or a config.json object: known keys only, each a
        finite number."""
        if not isinstance(values, dict):
            raise ConfigError(f"{where} must be a table of settings")
        with _naming(where, "[regime]"):
            return cls._from_dict(values)

    @classmethod
    def _from_dict(cls, values: dict) -> Regime:
        known = [f.name for f in fields(cls)]
        kwargs = {}
        for key, val in values.items():
            if key not in known:
                raise ConfigError(f"unknown regime setting 'regime.{key}' (known: {', '.join(known)})")
            if isinstance(val, bool) or not isinstance(val, (int, float)):
                raise ConfigError(f"'regime.{key}' must be a number, got {type(val).__name__} {val!r}")
            kwargs[key] = float(val)
        return cls(**kwargs).validate()

    @classmethod
    def parse(cls, text: str) -> Regime:
        """A regime from the command line's ``KEY=VALUE[,KEY=VALUE...]`` (e.g.
        ``friction=0.4,payload_kg=20``); ``nominal`` or an empty string is the nominal rig."""
        text = text.strip()
        if text in ("", "nominal"):
            return cls()
        values: dict[str, float] = {}
        for item in text.split(","):
            key, eq, val = (part.strip() for part in item.partition("="))
            if not key or not eq or not val:
                raise ConfigError(f"--regime: {item.strip()!r} is not KEY=VALUE (e.g. friction=0.4,payload_kg=20)")
            if key in values:
                raise ConfigError(f"--regime: {key} is given twice")
            try:
                number = float(val)
            except ValueError:
                raise ConfigError(f"--regime: {key}={val!r} is not a number") from None
            values[key] = number
        return cls.from_table(values, "--regime")

    @classmethod
    def coerce(cls, value: Any, where: str = "regime") -> Regime:
        """A validated regime from what a Python API takes: a :class:`Regime`, a dict of settings
        or the command line's ``K=V,...`` text (None: the nominal rig)."""
        return _coerce(cls, value, where)


Regime.RANGES = {name: d["range"] for name, d in Regime.declared().items()}
"""Each regime setting's range (lo, hi], from its declaration."""


def regime_help() -> str:
    """The command line's ``--regime`` help, from the settings' declarations."""
    items = ", ".join(f"{name} ({d['help']})" for name, d in Regime.declared().items())
    return (
        f"physics regime of the MuJoCo rig, KEY=VALUE[,KEY=VALUE]: {items}; e.g. friction=0.4,payload_kg=20. "
        "Default: the model as it is. Joins a config file's [regime]"
    )


BUILD_PARAMS = ("wheelbase_m", "hitch_offset_m", "trailer_length_m")
"""The build parameters a fleet may vary per robot (m), in the order of a build's row."""


@dataclass(frozen=True)
class Fleet:
    """Robots of different build (its own ``[fleet]`` section): each robot's wheelbase, hitch
    offset and trailer length, as lists (one value per robot, m) or spread uniformly around the
    model's values (relative half-widths, drawn from the fleet's own ``seed``: the fleet is part
    of the experiment's identity, the same in every run). Every other dimension is the model's.

    Robot ``i`` drives build ``i % size``: a population learner's individual ``i``, a
    single-robot learner's (RL's, SARSA's) run ``i``. The empty fleet is the model's rig for
    every robot (the paper's fleet of identical robots)."""

    size: int = 50
    """Builds in the fleet (the paper's 50 robots); lists set it to their length."""
    wheelbase_m: tuple[float, ...] = ()
    """Each robot's wheelbase (m), or empty: the model's (spread by ``wheelbase_spread``)."""
    hitch_offset_m: tuple[float, ...] = ()
    """Each robot's hitch offset behind the rear axle (m), or empty: the model's (spread by
    ``hitch_offset_spread``)."""
    trailer_length_m: tuple[float, ...] = ()
    """Each robot's trailer length, hitch to trailer axle (m), or empty: the model's (spread by
    ``trailer_length_spread``)."""
    wheelbase_spread: float = 0.0
    """Relative half-width: wheelbase = model x (1 + spread u), u ~ U(-1, 1) per robot; in [0, 0.9]."""
    hitch_offset_spread: float = 0.0
    """Relative half-width of the hitch offset's spread, as for the wheelbase; in [0, 0.9]."""
    trailer_length_spread: float = 0.0
    """Relative half-width of the trailer length's spread, as for the wheelbase; in [0, 0.9]."""
    seed: int = 0
    """The seed of the builds' own random stream (a ``numpy.random.Generator``)."""

    def validate(self) -> Fleet:
        check_range("fleet.size", self.size, 1, 100_000, integer=True)
        check_range("fleet.seed", self.seed, 0, 2**63 - 1, integer=True)
        for name in BUILD_PARAMS:
            values, spread = getattr(self, name), getattr(self, name.replace("_m", "_spread"))
            check(isinstance(values, tuple), f"fleet.{name} must be a list of numbers")
            check_range(f"fleet.{name.replace('_m', '_spread')}", spread, 0, 0.9)
            if values:
                check(spread == 0, f"fleet.{name} and fleet.{name.replace('_m', '_spread')} are both set: give one")
                check(
                    len(values) == self.size,
                    f"fleet.{name} has {len(values)} values for a fleet of {self.size} (set fleet.size, or give one per robot)",
                )
                for i, v in enumerate(values):
                    lo = -10.0 if name == "hitch_offset_m" else 0.0
                    check_range(f"fleet.{name}[{i}]", v, lo, 10.0, lo_open=name != "hitch_offset_m")
        return self

    @property
    def identical(self) -> bool:
        """Every robot is the model's rig (no list, no spread)."""
        return all(not getattr(self, n) and not getattr(self, n.replace("_m", "_spread")) for n in BUILD_PARAMS)

    def builds(self, model: tuple[float, float, float]) -> np.ndarray:
        """(size, 3) builds, columns :data:`BUILD_PARAMS`, around the ``model``'s values: four
        uniforms per robot drawn from the fleet's seed whatever is set, so a spread's values
        do not depend on the others."""
        u = np.random.default_rng(self.seed).uniform(-1.0, 1.0, (self.size, len(BUILD_PARAMS)))
        out = np.empty((self.size, len(BUILD_PARAMS)))
        for j, name in enumerate(BUILD_PARAMS):
            values, spread = getattr(self, name), getattr(self, name.replace("_m", "_spread"))
            out[:, j] = np.asarray(values, float) if values else model[j] * (1.0 + spread * u[:, j])
        return out

    def settings(self) -> dict[str, Any]:
        """What config.json records: the fields that differ from the identical fleet's."""
        return {
            f.name: (list(v) if isinstance(v, tuple) else v) for f in fields(self) if (v := getattr(self, f.name)) != f.default
        }

    @classmethod
    def from_table(cls, values: Any, where: str = "[fleet]") -> Fleet:
        """A validated fleet from a TOML table or a config.json object: known keys only; lists
        of numbers for the per-robot values (setting ``size`` to their length unless given)."""
        if not isinstance(values, dict):
            raise ConfigError(f"{where} must be a table of settings")
        with _naming(where, "[fleet]"):
            return cls._from_dict(values)

    @classmethod
    def _from_dict(cls, values: dict) -> Fleet:
        known = {f.name: f for f in fields(cls)}
        kwargs: dict[str, Any] = {}
        for key, val in values.items():
            if key not in known:
                raise ConfigError(f"unknown fleet setting 'fleet.{key}' (known: {', '.join(known)})")
            if key in BUILD_PARAMS:
                if isinstance(val, (list, tuple)) and not val:
                    raise ConfigError(f"'fleet.{key}' is an empty list: give one value per robot, or leave it out (the model's)")
                if not isinstance(val, (list, tuple)) or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in val
                ):
                    raise ConfigError(f"'fleet.{key}' must be a list of numbers (m), one per robot, got {val!r}")
                kwargs[key] = tuple(float(v) for v in val)
            elif key in ("size", "seed"):
                if isinstance(val, bool) or not isinstance(val, int):
                    raise ConfigError(f"'fleet.{key}' must be an integer, got {val!r}")
                kwargs[key] = val
            else:
                if isinstance(val, bool) or not isinstance(val, (int, float)):
                    raise ConfigError(f"'fleet.{key}' must be a number, got {val!r}")
                kwargs[key] = float(val)
        lengths = {len(kwargs[k]) for k in BUILD_PARAMS if kwargs.get(k)}
        if "size" not in kwargs and len(lengths) == 1:
            kwargs["size"] = lengths.pop()
        return cls(**kwargs).validate()

    @classmethod
    def coerce(cls, value: Any, where: str = "fleet") -> Fleet:
        """A validated fleet from a :class:`Fleet`, a dict of settings or None (identical robots)."""
        return _coerce(cls, value, where)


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
    kinematic_integrator: str = "exact"
    """Kinematic backend's hitch-angle integrator: "exact" (closed form) or "rk4" (the first wave's)."""
    kinematic_substeps: int = 4
    """RK4 substeps per control step for the trailer angle (integrator "rk4" only)."""
    regime: Regime = field(default_factory=Regime)
    """The physics regime (its own ``[regime]`` section; :class:`Regime`)."""
    fleet: Fleet = field(default_factory=Fleet)
    """The robots' builds (its own ``[fleet]`` section; :class:`Fleet`)."""
    encoding: Encoding = field(default_factory=Grid)
    """The meme encoding (its own ``[encoding]`` section; :mod:`memetic_mj.encoding`): the
    paper's uniform grid by default."""

    def validate(self) -> TaskConfig:
        f = self.model_file
        if f.is_dir():
            raise ConfigError(f"task.model_path: {self.model_path} is a folder, not an MJCF file")
        check(f.is_file(), f"task.model_path: no such file: {self.model_path}")
        check_range("task.speed_mps", self.speed_mps, 0, 10, lo_open=True)
        check_range("task.control_period_s", self.control_period_s, 0, 2, lo_open=True)
        check_range("task.goal_radius_m", self.goal_radius_m, 0, 1000, lo_open=True)
        check_range("task.start_distance_m", self.start_distance_m, 0, 1000, lo_open=True)
        check(
            self.start_distance_m > self.goal_radius_m,
            f"task.start_distance_m ({self.start_distance_m}) must exceed task.goal_radius_m ({self.goal_radius_m}): "
            "the rig would start inside the goal",
        )
        check_range("task.max_hitch_angle_deg", self.max_hitch_angle_deg, 0, 90, lo_open=True)
        check_range("task.max_goal_angle_deg", self.max_goal_angle_deg, 0, 90, lo_open=True)
        check_range("task.start_goal_angle_deg", self.start_goal_angle_deg, 0, self.max_goal_angle_deg, hi_open=True)
        check_range("task.start_hitch_angle_deg", self.start_hitch_angle_deg, 0, self.max_hitch_angle_deg, hi_open=True)
        check_range("task.n_bins", self.n_bins, 2, 64, integer=True)
        check_range("task.steer_deg", self.steer_deg, 0, 60, lo_open=True, hi_open=True)
        check_range("task.max_steps", self.max_steps, 1, 60_000, integer=True)
        check(
            self.kinematic_integrator in ("exact", "rk4"),
            f"task.kinematic_integrator must be 'exact' or 'rk4', got {self.kinematic_integrator!r}",
        )
        check_range("task.kinematic_substeps", self.kinematic_substeps, 1, 100, integer=True)
        check(isinstance(self.regime, Regime), f"task.regime must be a Regime, got {type(self.regime).__name__}")
        self.regime.validate()
        check(isinstance(self.fleet, Fleet), f"task.fleet must be a Fleet, got {type(self.fleet).__name__}")
        self.fleet.validate()
        check(isinstance(self.encoding, Encoding), f"task.encoding must be an Encoding, got {type(self.encoding).__name__}")
        self.encoding.validate(self)
        speed = self.regime.speed_mps
        check(
            speed is None or speed == self.speed_mps,
            f"regime.speed_mps ({speed}) and task.speed_mps ({self.speed_mps}) differ: set the speed in one place",
        )
        return self

    def with_model(self, path: str | Path) -> TaskConfig:
        """This task on another MJCF rig (a path, or a name inside the bundled models/), checked:
        a missing file is one line."""
        import dataclasses

        return dataclasses.replace(self, model_path=str(path)).validate()

    def in_regime(self, regime) -> TaskConfig:
        """This task with ``regime``'s settings (a Regime, a dict or ``K=V,...`` text) joined to
        its own regime, overriding the same settings; a regime speed becomes the task's."""
        extra = Regime.coerce(regime)
        if extra.nominal:
            return self
        merged = Regime(**(self.regime.settings() | extra.settings())).validate()
        return with_regime_task(self, merged).validate()

    @property
    def model_file(self) -> Path:
        """``model_path`` resolved: as given if it exists, else inside the bundled models/."""
        p = Path(self.model_path)
        return p if p.is_absolute() or p.exists() else MODELS_DIR / p

    @property
    def n_states(self) -> int:
        """Memes in a policy (the paper's grid: n_bins**2)."""
        return self.n_bins * self.n_bins if type(self.encoding) is Grid else self.encoding.n_memes(self)

    @property
    def memes_per_step(self) -> int:
        """Memes active at each control step (1 but for an encoding of several tilings)."""
        return 1 if type(self.encoding) is Grid else self.encoding.k(self)

    @property
    def steer_rad(self) -> float:
        return math.radians(self.steer_deg)


TASK_SECTIONS = ("regime", "fleet", "encoding")
"""The task's parts that have a config section of their own (``[regime]``, ``[fleet]``,
``[encoding]``); config.json records each only where it is not the task's default (results from
before the part existed keep their identity and regenerate byte-identically)."""


def task_sections(task: TaskConfig) -> dict[str, dict[str, Any]]:
    """config.json's sections of ``task``'s own parts (:data:`TASK_SECTIONS`) that are not at
    their defaults: the regime's settings, the fleet's, the encoding's kind and parameters."""
    from memetic_mj.encoding import encoding_settings

    out: dict[str, dict[str, Any]] = {}
    if not task.regime.nominal:
        out["regime"] = task.regime.settings()
    if not task.fleet.identical:
        out["fleet"] = task.fleet.settings()
    if not task.encoding.default:
        out["encoding"] = encoding_settings(task.encoding)
    return out


def with_encoding_task(task: TaskConfig, values: Any, where: str = "[encoding]") -> TaskConfig:
    """``task`` with the encoding of a TOML table or config.json object (checked, then checked
    against the task: its number of memes)."""
    import dataclasses

    return dataclasses.replace(task, encoding=encoding_from_table(values, where)).validate()


def with_regime_task(task: TaskConfig, regime: Regime, speed_given: bool = False) -> TaskConfig:
    """``task`` in ``regime``: a regime's speed is the task's backing speed (unless the task's
    speed was given explicitly: then the two must agree, which validation checks)."""
    import dataclasses

    if regime.speed_mps is not None and not speed_given:
        task = dataclasses.replace(task, speed_mps=regime.speed_mps)
    return dataclasses.replace(task, regime=regime)


def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of a params dataclass (its source's string literals), for
    help texts and the reference; {} where the source is not available."""
    import ast
    import inspect
    import textwrap

    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError, SyntaxError):
        return {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    docs = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def build_section(cls: type, section: str, values: Any) -> Any:
    """An instance of the frozen params dataclass ``cls`` from a TOML table
    (:func:`section_values`)."""
    return cls(**section_values(cls, section, values))


def read_toml(path: str | Path, kind: str = "config file") -> dict[str, Any]:
    """The tables of a TOML file; a missing, malformed or hostile file (nested too deeply for
    the parser) is a :class:`ConfigError` naming it as ``kind`` (a config file, a study file...)."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{kind} {p} is a folder, not a TOML file")
    if not p.is_file():
        raise ConfigError(f"{kind} not found: {p}")
    try:
        return tomllib.loads(p.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{kind} {p} is not UTF-8 text (byte {exc.start}); TOML files are UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{kind} {p} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{kind} {p} nests its tables or arrays too deeply to read") from None
