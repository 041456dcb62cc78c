"""A study as data: its experiments, figures and claims, read from a TOML study file.

The paper's study is :data:`PAPER` (``memetic_mj/studies/paper.toml``); ``reproduce --study
FILE`` runs any other file of the same format. The format (README, "Write your own study"):

``[study]``
    ``name``, ``title``; ``alpha`` (each test's one-sided level, default 0.05), ``power`` (for
    an unresolved check's runs needed, default 0.8), ``min_evaluated`` (the drop rule's share,
    default 0.75) and ``ablation_claims`` (the claims ``ablate`` decides, default all).
``[budgets.NAME]``
    trials per robot by backend (``kinematic = 500``, ``mujoco = 400``; ``default = N`` for any).
``[[experiments]]``
    ``name``, ``learner`` (a registered learner, or one from an installed package's
    ``memetic_mj.learners`` entry point), ``budget`` (a budget's name), ``seed`` (added to the
    command's seed), optional ``schedule``, ``config`` (overrides by section), ``options``
    (the learner's command-line options; ``config.regime``: the experiment's physics regime),
    ``init_from`` (a finished experiment folder, relative to the working directory, that each
    run starts from: a warm start), ``backend`` (``kinematic`` or ``mujoco``: the experiment
    always runs there, whatever ``--backend`` says, e.g. a kinematic reference beside rig
    experiments), ``label`` (legend), ``short`` (claims' wording) and
    ``marker``.
``[[figures]]``
    ``file``, ``title``, ``series`` (experiment names, or tables with ``experiment``, ``every``,
    ``window``, ``until``), ``axis`` or ``panels`` (each with ``axis``, optional ``xlabel`` and
    ``title``), ``every`` and ``window`` (numbers, or ``"step"``), ``until`` and ``only_with``.
``[[sweeps]]``
    success at one position against a setting: ``file``, ``title``, ``xlabel``, ``axis``,
    ``at``, ``window`` and ``lines`` (each: ``label``, ``marker``, ``points``: [x, experiment]
    pairs, x a number or, for categories side by side, a name).
``[[claims]]``
    ``id``, ``figure`` (the figure the claim is read from: the file names of the study's figures or
    sweeps, comma-separated, each checked; or free text for a figure outside the study, such as
    the paper's ``"Fig. 2"``), ``claim`` (the words), ``checks`` (each: ``kind`` threshold |
    superiority | equivalence | interaction, ``series`` or ``pairs`` ([A, B, C, D] quads for an
    interaction: A - B > C - D), ``axis``, ``at``, optional ``window``,
    ``threshold``, ``margin``, ``alpha``, ``comparison`` and ``at_label``), ``report`` (as-found
    differences: ``key``, ``title``, ``pairs``, ``axis``, ``at``) and ``waiting``. A superiority or
    interaction check may set ``sesoi``, its smallest effect of interest (default 0): the check
    is contradicted when the difference is shown to lie below it.
``[design]``
    a group-sequential design (optional): ``spending`` (the error-spending rule over the looks,
    ``pocock`` or ``obrien_fleming``, Lan-DeMets), and per backend a table
    (``[design.mujoco]``) with ``looks`` (increasing run counts per experiment at which the
    checks are decided; the last is the most runs any experiment gets) and ``cap_core_hours``
    (the most compute the study may spend on that backend).

Every name a figure or a claim uses must be one of the file's experiments; every error names the
file and the field.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from memetic_mj.analysis.axis import AXES as _AXES
from memetic_mj.analysis.checks import KINDS as CHECK_KINDS
from memetic_mj.config import ConfigError, read_toml
from memetic_mj.rig import BACKENDS

STUDIES_DIR = Path(__file__).resolve().parent.parent / "studies"
PAPER = STUDIES_DIR / "paper.toml"
"""The paper's study file, shipped in the package."""

AXES = tuple(_AXES)
"""The axes' names (:mod:`memetic_mj.analysis.axis`: each an object with its own behaviour)."""
KINDS = tuple(CHECK_KINDS)
"""The check kinds' names (:mod:`memetic_mj.analysis.checks`: one class each)."""
CLAIM_WINDOW = {a: ax.window for a, ax in _AXES.items()}
"""A check's default window (the value at x is each run's mean success over (x - window, x])."""
AT_LABEL = {a: ax.at_label for a, ax in _AXES.items()}
SPENDING = ("pocock", "obrien_fleming")
"""Lan-DeMets error-spending rules a sequential design may name."""
STEP = "step"
"""``every`` / ``window`` value: one of the learner's steps (a trial, or a generation)."""


@dataclass(frozen=True)
class StudyExperiment:
    name: str
    learner: str
    budget: str
    seed: int
    label: str
    short: str
    marker: str
    schedule: str | None = None
    config: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    init_from: str | None = None
    """A finished experiment folder each run starts from (a warm start, ``train --init-from``)."""
    backend: str | None = None
    """The backend this experiment always runs on, whatever the command's ``--backend`` (None:
    the command's)."""


@dataclass(frozen=True)
class Series:
    experiment: str
    every: float | str
    window: float | str
    until: tuple[str, ...] = ()


@dataclass(frozen=True)
class Panel:
    axis: str
    xlabel: str
    title: str
    series: tuple[Series, ...]


@dataclass(frozen=True)
class Figure:
    file: str
    title: str
    panels: tuple[Panel, ...]
    only_with: tuple[str, ...] = ()


@dataclass(frozen=True)
class Check:
    """One check entry: a test at every position of ``at`` (and every pair)."""

    kind: str
    axis: str
    at: tuple[float, ...]
    window: float
    alpha: float
    pairs: tuple[tuple[str, str], ...] = ()
    series: str | None = None
    threshold: float | None = None
    margin: float | None = None
    comparison: str | None = None
    at_label: str = "{}"
    sesoi: float = 0.0
    """The smallest effect of interest (superiority and interaction): a difference shown to lie
    below it contradicts the check."""

    @property
    def experiments(self) -> tuple[str, ...]:
        return (self.series,) if self.series else tuple(dict.fromkeys(n for p in self.pairs for n in p))

    @property
    def checker(self):
        """The check's kind (:class:`memetic_mj.analysis.checks.CheckKind`): how it is decided,
        described and reported."""
        return CHECK_KINDS[self.kind]


@dataclass(frozen=True)
class Report:
    key: str
    title: str
    pairs: tuple[tuple[str, str], ...]
    axis: str
    at: tuple[float, ...]
    window: float
    at_label: str


@dataclass(frozen=True)
class Claim:
    id: int | str
    figure: str
    claim: str
    checks: tuple[Check, ...]
    report: tuple[Report, ...] = ()
    waiting: tuple[str, ...] = ()


@dataclass(frozen=True)
class SweepLine:
    label: str
    marker: str
    points: tuple[tuple[float | str, str], ...]
    """(x, experiment name) per point: x a number, or a category's name."""


@dataclass(frozen=True)
class Sweep:
    """A figure of success at one position (``axis``, ``at``, ``window``) against a setting:
    one line per learner or variant, one point per experiment (``[[sweeps]]``)."""

    file: str
    title: str
    xlabel: str
    axis: str
    at: float
    window: float
    lines: tuple[SweepLine, ...]

    @property
    def experiments(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(n for line in self.lines for _, n in line.points))


@dataclass(frozen=True)
class Design:
    """A group-sequential design (``[design]``): the looks (runs per experiment at which the
    checks are decided) and the compute cap, per backend, and the error-spending rule."""

    spending: str
    looks: dict[str, tuple[int, ...]]
    cap_core_hours: dict[str, float]

    def on(self, backend: str) -> tuple[tuple[int, ...], float] | None:
        """(looks, cap in core-hours) on ``backend``, or None where the design names none."""
        if backend in self.looks:
            return self.looks[backend], self.cap_core_hours[backend]
        return None


@dataclass(frozen=True)
class Study:
    name: str
    title: str
    alpha: float
    power: float
    min_evaluated: float
    budgets: dict[str, dict[str, int]]
    experiments: dict[str, StudyExperiment]
    figures: tuple[Figure, ...]
    claims: tuple[Claim, ...]
    path: str
    sha256: str
    ablation_claims: tuple | None = None
    sweeps: tuple[Sweep, ...] = ()
    design: Design | None = None

    def budget(self, name: str, backend: str, override: dict[str, int] | None = None) -> int:
        """Trials per robot of budget ``name`` on ``backend`` (an override wins)."""
        if override and name in override:
            return override[name]
        b = self.budgets[name]
        if backend in b:
            return b[backend]
        if "default" in b:
            return b["default"]
        raise ConfigError(
            f"{self.path}: budgets.{name} gives no value for the {backend} backend (add {backend} = N or default = N)"
        )

    def provenance(self) -> dict:
        return {"name": self.name, "file": self.path, "sha256": self.sha256}


# -- parsing ----------------------------------------------------------------------------------

KEYS: dict[str, tuple[str, ...]] = {
    "": ("study", "budgets", "experiments", "figures", "sweeps", "claims", "design"),
    "study": ("name", "title", "alpha", "power", "min_evaluated", "ablation_claims"),
    "experiments": (
        "name",
        "learner",
        "budget",
        "seed",
        "label",
        "short",
        "marker",
        "schedule",
        "config",
        "options",
        "init_from",
        "backend",
    ),
    "figures": ("file", "title", "axis", "xlabel", "every", "window", "series", "until", "panels", "only_with"),
    "figures.series": ("experiment", "every", "window", "until"),
    "figures.panels": ("axis", "xlabel", "title"),
    "sweeps": ("file", "title", "xlabel", "axis", "at", "window", "lines"),
    "sweeps.lines": ("label", "marker", "points"),
    "claims": ("id", "figure", "claim", "checks", "report", "waiting"),
    "claims.report": ("key", "title", "pairs", "axis", "at", "window", "at_label"),
    "design": ("spending", *BACKENDS),
    "design.BACKEND": ("looks", "cap_core_hours"),
}
"""Every table of the format (by its path in the file; "" is the file's top level) and the keys
it may hold; a claim check's keys are :func:`check_keys` (they grow with the registered kinds).
``docs/tutorials/own-study.md`` documents each of them, and a test holds the two together."""


class _Reader:
    """Typed access to one table of the file, every error naming the file and the field."""

    def __init__(self, path: str, where: str, table: Any, known: tuple[str, ...]):
        self.path, self.where = path, where
        if not isinstance(table, dict):
            self.fail(f"{where} must be a table")
        unknown = sorted(set(table) - set(known))
        if unknown:
            self.fail(f"unknown key '{where}.{unknown[0]}' (known: {', '.join(known)})")
        self.t = table

    def fail(self, msg: str):
        raise ConfigError(f"study file {self.path}: {msg}")

    def has(self, key: str) -> bool:
        return key in self.t

    def str(self, key: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> str:
        v = self._get(key, default)
        if v is default and default is not ...:
            return v
        if not isinstance(v, str) or not v.strip():
            self.fail(f"{self.where}.{key} must be a non-empty string, got {v!r}")
        if choices and v not in choices:
            self.fail(f"{self.where}.{key} must be one of {', '.join(choices)}, got {v!r}")
        return v

    def num(self, key: str, default: Any = ..., lo: float | None = None, hi: float | None = None, integer: bool = False):
        v = self._get(key, default)
        if v is default and default is not ...:
            return v
        ok = isinstance(v, int) if integer else isinstance(v, (int, float))
        if isinstance(v, bool) or not ok or not math.isfinite(v):
            self.fail(f"{self.where}.{key} must be {'an integer' if integer else 'a finite number'}, got {v!r}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            left, right = "-inf" if lo is None else lo, "inf" if hi is None else hi
            self.fail(f"{self.where}.{key} must be in [{left}, {right}], got {v!r}")
        return v

    def open_num(self, key: str, default: Any, lo: float, hi: float):
        """A number strictly inside (lo, hi)."""
        v = self.num(key, default)
        if not lo < v < hi:
            self.fail(f"{self.where}.{key} must be in ({lo:g}, {hi:g}), got {v!r}")
        return v

    def list(self, key: str, default: Any = ..., nonempty: bool = True) -> list:
        v = self._get(key, default)
        if v is default and default is not ...:
            return v
        if not isinstance(v, list) or (nonempty and not v):
            self.fail(f"{self.where}.{key} must be a non-empty list, got {v!r}")
        return v

    def table(self, key: str, default: Any = ...) -> dict:
        v = self._get(key, default)
        if not isinstance(v, dict):
            self.fail(f"{self.where}.{key} must be a table, got {v!r}")
        return v

    def _get(self, key: str, default: Any):
        if key in self.t:
            return self.t[key]
        if default is ...:
            self.fail(f"{self.where} lacks '{key}'")
        return default


def _every(r: _Reader, key: str, default):
    v = r.t.get(key, default)
    if v == STEP:
        return STEP
    return r.num(key, default, lo=0) if key in r.t else v


def _names(r: _Reader, key: str, names: dict, default: Any = ...) -> tuple[str, ...]:
    out = r.list(key, default, nonempty=default is ...)
    for n in out:
        if not isinstance(n, str):
            r.fail(f"{r.where}.{key} must list experiment names, got {n!r}")
        if n not in names:
            r.fail(f"{r.where}.{key} names '{n}', which is not an experiment of the study (known: {', '.join(names)})")
    return tuple(out)


def _pairs(r: _Reader, names: dict, size: int = 2) -> tuple[tuple[str, ...], ...]:
    """The ``pairs`` list: [A, B] pairs of experiment names (``size`` 4: [A, B, C, D] quads)."""
    from memetic_mj.analysis.checks import parse_pairs

    return parse_pairs(r, names, size)


def _positions(r: _Reader) -> tuple[float, ...]:
    at = r.list("at")
    for x in at:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0:
            r.fail(f"{r.where}.at must list positive numbers, got {x!r}")
    return tuple(at)


def _check(path: str, where: str, t: dict, names: dict, alpha: float) -> Check:
    r = _Reader(
        path,
        where,
        t,
        check_keys(),
    )
    kind = r.str("kind", choices=tuple(CHECK_KINDS))  # read now: a kind registered after import counts
    axis = _AXES[r.str("axis", choices=AXES)]
    c = {
        "kind": kind,
        "axis": axis,
        "at": _positions(r),
        "window": r.num("window", CLAIM_WINDOW[axis], lo=0),
        "alpha": r.open_num("alpha", alpha, 0, 0.5),
        "comparison": r.str("comparison", None),
        "at_label": r.str("at_label", AT_LABEL[axis]),
    }
    if c["window"] <= 0:
        r.fail(f"{where}.window must be positive")
    if "{}" not in c["at_label"]:
        r.fail(f"{where}.at_label must hold {{}} where the position goes, got {c['at_label']!r}")
    c |= CHECK_KINDS[kind].parse(r, where, names)
    if r.has("sesoi"):
        if not CHECK_KINDS[kind].takes_sesoi:
            takes = " and ".join(k for k, v in CHECK_KINDS.items() if v.takes_sesoi)
            an = "an" if kind[0] in "aeiou" else "a"
            r.fail(f"{where}: {an} {kind} check takes no sesoi ({takes} checks do; equivalence has its margin)")
        c["sesoi"] = r.num("sesoi", lo=0, hi=1)
    return Check(**c)


_COMMON_KEYS = ("kind", "series", "pairs", "axis", "at", "window", "alpha", "threshold", "margin", "comparison", "at_label")


def check_keys() -> tuple[str, ...]:
    """A check table's keys: the common ones, then every registered kind's own."""
    return tuple(dict.fromkeys(_COMMON_KEYS + tuple(k for kind in CHECK_KINDS.values() for k in kind.keys) + ("sesoi",)))


def _report(path: str, where: str, t: dict, names: dict) -> Report:
    r = _Reader(path, where, t, KEYS["claims.report"])
    axis = _AXES[r.str("axis", choices=AXES)]
    return Report(
        key=r.str("key"),
        title=r.str("title", "As found (no verdict)"),
        pairs=_pairs(r, names),
        axis=axis,
        at=_positions(r),
        window=r.num("window", CLAIM_WINDOW[axis], lo=0),
        at_label=r.str("at_label", AT_LABEL[axis]),
    )


def _series(path: str, where: str, item: Any, names: dict, every, window, until) -> Series:
    if isinstance(item, str):
        item = {"experiment": item}
    r = _Reader(path, where, item, KEYS["figures.series"])
    name = r.str("experiment")
    if name not in names:
        r.fail(f"{where}.experiment names '{name}', which is not an experiment of the study (known: {', '.join(names)})")
    e = _every(r, "every", every)
    w = _every(r, "window", window if "every" not in item else e)
    return Series(name, e, w, _names(r, "until", names, default=list(until)) if "until" in item else tuple(until))


def _figure(path: str, where: str, t: dict, names: dict) -> Figure:
    r = _Reader(path, where, t, KEYS["figures"])
    file = r.str("file")
    if not file.replace("_", "").replace("-", "").isalnum():
        r.fail(f"{where}.file must be a plain file name (letters, digits, - and _), got {file!r}")
    every = _every(r, "every", 10)
    window = _every(r, "window", every)
    until = _names(r, "until", names, default=[])
    items = r.list("series")
    if r.has("panels") == r.has("axis"):
        r.fail(f"{where} needs either 'axis' or 'panels' (one of them)")
    raw_panels = r.list("panels") if r.has("panels") else [{"axis": t["axis"], "xlabel": t.get("xlabel")}]
    if r.has("panels") and r.has("xlabel"):
        r.fail(f"{where}.xlabel goes in each panel")
    panels = []
    for i, p in enumerate(raw_panels):
        pw = f"{where}.panels[{i}]" if r.has("panels") else where
        pr = _Reader(path, pw, {k: v for k, v in p.items() if v is not None}, KEYS["figures.panels"])
        axis = _AXES[pr.str("axis", choices=AXES)]
        series = tuple(_series(path, f"{where}.series[{j}]", s, names, every, window, until) for j, s in enumerate(items))
        panels.append(Panel(axis, pr.str("xlabel", axis.replace("_", " ")), pr.str("title", ""), series))
    return Figure(file, r.str("title"), tuple(panels), _names(r, "only_with", names, default=[]))


def _sweep(path: str, where: str, t: dict, names: dict) -> Sweep:
    r = _Reader(path, where, t, KEYS["sweeps"])
    file = r.str("file")
    if not file.replace("_", "").replace("-", "").isalnum():
        r.fail(f"{where}.file must be a plain file name (letters, digits, - and _), got {file!r}")
    axis = _AXES[r.str("axis", choices=AXES)]
    at = r.num("at", lo=0)
    window = r.num("window", CLAIM_WINDOW[axis], lo=0)
    if at <= 0 or window <= 0:
        r.fail(f"{where}.at and {where}.window must be positive")
    lines = []
    for i, line in enumerate(r.list("lines")):
        lw = f"{where}.lines[{i}]"
        lr = _Reader(path, lw, line, KEYS["sweeps.lines"])
        points = []
        for pt in lr.list("points"):
            ok = isinstance(pt, list) and len(pt) == 2 and isinstance(pt[1], str)
            ok = ok and (isinstance(pt[0], str) or (isinstance(pt[0], (int, float)) and not isinstance(pt[0], bool)))
            if not ok:
                lr.fail(f"{lw}.points must be a list of [x, experiment] pairs (x a number or a name), got {pt!r}")
            if pt[1] not in names:
                lr.fail(f"{lw}.points names '{pt[1]}', which is not an experiment of the study (known: {', '.join(names)})")
            points.append((pt[0], pt[1]))
        if len({isinstance(x, str) for x, _ in points}) > 1:
            lr.fail(f"{lw}.points mixes numbers and names on the x axis")
        lines.append(SweepLine(lr.str("label"), lr.str("marker", "o"), tuple(points)))
    kinds = {isinstance(x, str) for line in lines for x, _ in line.points}
    if len(kinds) > 1:
        r.fail(f"{where}: the lines mix numbers and names on the x axis")
    return Sweep(file, r.str("title"), r.str("xlabel", ""), axis, at, window, tuple(lines))


def _experiment(path: str, where: str, t: dict, budgets: dict) -> StudyExperiment:
    r = _Reader(path, where, t, KEYS["experiments"])
    name = r.str("name")
    if not name.replace("_", "").replace("-", "").isalnum():
        r.fail(f"{where}.name must be a plain folder name (letters, digits, - and _), got {name!r}")
    budget = r.str("budget")
    if budget not in budgets:
        r.fail(f"{where}.budget names '{budget}', which is not a budget of the study (known: {', '.join(budgets) or 'none'})")
    config = r.table("config", {})
    for section, values in config.items():
        if not isinstance(values, dict):
            r.fail(f"{where}.config.{section} must be a table of settings")
    options = r.table("options", {})
    return StudyExperiment(
        name=name,
        learner=r.str("learner"),
        budget=budget,
        seed=r.num("seed", 0, lo=0, integer=True),
        label=r.str("label", name),
        short=r.str("short", name),
        marker=r.str("marker", "o"),
        schedule=r.str("schedule", None),
        config=config,
        options=options,
        init_from=r.str("init_from", None),
        backend=r.str("backend", None, choices=BACKENDS),
    )


def _design(path: str, t: Any) -> Design:
    r = _Reader(path, "[design]", t, KEYS["design"])
    looks, caps = {}, {}
    for backend in BACKENDS:
        if not r.has(backend):
            continue
        b = _Reader(path, f"[design.{backend}]", r.table(backend), KEYS["design.BACKEND"])
        seq = b.list("looks")
        prev = 1
        for n in seq:
            if isinstance(n, bool) or not isinstance(n, int) or n <= prev:
                b.fail(f"[design.{backend}].looks must be increasing integers of at least 2 runs, got {seq!r}")
            prev = n
        looks[backend] = tuple(seq)
        caps[backend] = float(b.num("cap_core_hours", lo=0))
        if caps[backend] <= 0:
            b.fail(f"[design.{backend}].cap_core_hours must be positive")
    if not looks:
        r.fail(f"[design] gives no backend's looks (add [design.{BACKENDS[0]}] with looks = [...])")
    return Design(r.str("spending", choices=SPENDING), looks, caps)


def load_study(path: str | Path = PAPER) -> Study:
    """Read and check a study file (module doc); any problem is a ConfigError naming the file
    and the field."""
    p = Path(path)
    data = read_toml(p, "study file")
    shown = str(path)
    top = _Reader(shown, "the file", data, KEYS[""])
    s = _Reader(shown, "[study]", top.table("study"), KEYS["study"])
    alpha = s.open_num("alpha", 0.05, 0, 0.5)
    budgets = _budgets(shown, top)
    experiments: dict[str, StudyExperiment] = {}
    for i, t in enumerate(top.list("experiments")):
        e = _experiment(shown, f"experiments[{i}]", t, budgets)
        if e.name in experiments:
            top.fail(f"experiments[{i}].name '{e.name}' is used twice")
        experiments[e.name] = e
    figures = tuple(
        _figure(shown, f"figures[{i}]", t, experiments) for i, t in enumerate(top.list("figures", [], nonempty=False))
    )
    sweeps = tuple(_sweep(shown, f"sweeps[{i}]", t, experiments) for i, t in enumerate(top.list("sweeps", [], nonempty=False)))
    if len({f.file for f in figures} | {f.file for f in sweeps}) < len(figures) + len(sweeps):
        top.fail("two figures share a file name")
    claims = _claims(shown, top, experiments, alpha, [f.file for f in figures] + [f.file for f in sweeps])
    ablation = s.list("ablation_claims", None)
    if ablation is not None and not set(ablation) <= {c.id for c in claims}:
        s.fail(f"[study].ablation_claims names a claim the file does not have: {ablation!r}")
    return Study(
        name=s.str("name"),
        title=s.str("title", s.t.get("name", "")),
        alpha=alpha,
        power=s.open_num("power", 0.8, 0, 1),
        min_evaluated=s.num("min_evaluated", 0.75, lo=0, hi=1),
        budgets=budgets,
        experiments=experiments,
        figures=figures,
        claims=tuple(claims),
        path=shown if p.resolve() != PAPER else "memetic_mj/studies/paper.toml",
        sha256=hashlib.sha256(p.read_bytes()).hexdigest(),
        ablation_claims=None if ablation is None else tuple(ablation),
        sweeps=sweeps,
        design=_design(shown, top.table("design")) if top.has("design") else None,
    )


def _budgets(shown: str, top: _Reader) -> dict[str, dict[str, int]]:
    """The file's [budgets]: per budget name, trials per robot by backend (or ``default``)."""
    budgets = {}
    for name, by_backend in top.table("budgets").items():
        b = _Reader(shown, f"budgets.{name}", by_backend, tuple(by_backend) if isinstance(by_backend, dict) else ())
        if not by_backend:
            b.fail(f"budgets.{name} gives no value (e.g. kinematic = 500)")
        budgets[name] = {k: b.num(k, lo=1, hi=10_000_000, integer=True) for k in by_backend}
    return budgets


def _claims(shown: str, top: _Reader, experiments: dict, alpha: float, files: list[str]) -> list[Claim]:
    """The file's [[claims]], each with its checks and reports; ids unique, and a figure a claim
    names as a plain file name one of ``files`` (the study's figures and sweeps)."""
    claims = []
    for i, t in enumerate(top.list("claims", [], nonempty=False)):
        where = f"claims[{i}]"
        c = _Reader(shown, where, t, KEYS["claims"])
        cid = t.get("id", i + 1)
        if isinstance(cid, bool) or not isinstance(cid, (int, str)):
            c.fail(f"{where}.id must be an integer or a string, got {cid!r}")
        checks = tuple(_check(shown, f"{where}.checks[{j}]", ch, experiments, alpha) for j, ch in enumerate(c.list("checks")))
        reports = tuple(
            _report(shown, f"{where}.report[{j}]", rp, experiments) for j, rp in enumerate(c.list("report", [], nonempty=False))
        )
        if len({rp.key for rp in reports}) < len(reports) or {rp.key for rp in reports} & _CLAIM_FIELDS:
            c.fail(f"{where}.report keys must differ from each other and from {', '.join(sorted(_CLAIM_FIELDS))}")
        claims.append(
            Claim(cid, c.str("figure", ""), c.str("claim"), checks, reports, _names(c, "waiting", experiments, default=[]))
        )
    if len({c.id for c in claims}) < len(claims):
        top.fail("two claims share an id")
    for i, c in enumerate(claims):
        for part in (p.strip() for p in c.figure.split(",")):
            if _plain(part) and part not in files:
                top.fail(
                    f"claims[{i}].figure names '{part}', which is not a figure of the study (its figures: "
                    f"{', '.join(files) or 'none'}); a figure outside the study is free text, e.g. the paper's 'Fig. 2'"
                )
    return claims


def _plain(name: str) -> bool:
    """A name a figure's ``file`` could have (letters, digits, - and _)."""
    return bool(name) and name.replace("_", "").replace("-", "").isalnum()


_CLAIM_FIELDS = {"id", "figure", "claim", "test", "checks", "verdict", "dropped", "runs_needed", "waiting_fraction"}
