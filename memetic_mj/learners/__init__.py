"""The learner registry, and the full configuration it implies.

Every learner is one module (its params dataclass and a :class:`~.base.Learner` object) and one
entry in :data:`REGISTRY`. The CLI, the experiment driver, bench, reproduce and render read the
registry; nothing else tests a learner's name. :data:`SECTIONS` maps each TOML section to its
params dataclass, and :class:`Config` holds the task and one instance of each.

Adding a learner here: write ``learners/mine.py`` (a params dataclass with ``validate()``, a
``Learner`` subclass, ``LEARNER = Mine()``), add it to ``REGISTRY`` and its section to
``SECTIONS``.

Adding a learner from another package (no edit here): give the package an entry point in the
group ``memetic_mj.learners`` naming its :class:`~.base.Learner` object (``[project.entry-points.
"memetic_mj.learners"] mine = "mypkg.learner:LEARNER"``). The object's ``params`` is its params
dataclass and ``sections`` its one TOML section. Installed plug-ins join :data:`REGISTRY` and
:data:`SECTIONS` when this module is imported, so ``train``, studies, ``bench`` and worker
processes see them; one that fails to load (or clashes with a learner or section already
registered) is left out, and :func:`get_learner` says why when it is asked for.
"""

from __future__ import annotations

import dataclasses
from dataclasses import field
from pathlib import Path
from typing import Any

import numpy as np

from memetic_mj.config import (
    TASK_SECTIONS,
    ConfigError,
    Fleet,
    Regime,
    TaskConfig,
    build_section,
    read_toml,
    task_sections,
    with_encoding_task,
    with_regime_task,
)
from memetic_mj.engine.eligibility import TraceConfig
from memetic_mj.learners import comms, genetic, memetic, rl, sarsa
from memetic_mj.learners.base import Learner

REGISTRY: dict[str, Learner] = {m.LEARNER.name: m.LEARNER for m in (rl, genetic, memetic, sarsa)}

SECTIONS: dict[str, type] = {
    "task": TaskConfig,
    "rl": TraceConfig,
    "ga": genetic.GAConfig,
    "memetic": memetic.MemeticConfig,
    "sarsa": sarsa.SarsaConfig,
    "comms": comms.CommsConfig,
}

REFERENCE_LEARNER = "rl"
"""The learner the task is calibrated against (Figure 2) and whose curves ``validate --learning``
trains on both backends."""
POPULATION_LEARNER = "memetic"
"""The population learner ``bench`` times on the processes executor."""

ENTRY_POINTS = "memetic_mj.learners"
"""The entry-point group through which other installed packages add learners."""
PLUGIN_ERRORS: dict[str, str] = {}
"""Entry-point name -> why that plug-in was left out."""
PLUGINS: dict[str, str] = {}
"""Learner name -> the distribution that provides it (plug-ins only)."""


def _load_plugins() -> None:
    from memetic_mj.plugins import load_entry_points

    for ep, where, obj in load_entry_points(ENTRY_POINTS, PLUGIN_ERRORS):
        lrn = getattr(obj, "LEARNER", obj)
        params = getattr(lrn, "params", None)
        sections = tuple(getattr(lrn, "sections", ()))
        why = None
        if not isinstance(lrn, Learner):
            why = "is not a memetic_mj.learners.base.Learner"
        elif not lrn.name or lrn.name in REGISTRY:
            why = f"its name {lrn.name!r} is empty or already taken"
        elif len(sections) != 1 or sections[0] in SECTIONS:
            why = f"it must read exactly one config section of its own, not {sections!r}"
        elif not (dataclasses.is_dataclass(params) and hasattr(params, "validate")):
            why = "its 'params' must be a dataclass with validate()"
        if why:
            PLUGIN_ERRORS[ep.name] = f"{where}: {why}"
            continue
        REGISTRY[lrn.name] = lrn
        SECTIONS[sections[0]] = params
        PLUGINS[lrn.name] = ep.dist.name if ep.dist else ep.value


_load_plugins()


def best_policies(task: TaskConfig, learner: str, arrays) -> tuple[np.ndarray, np.ndarray | None]:
    """Each run's best table (R, S) of a saved experiment's policies.npz ``arrays``, and, under
    an encoding that votes, its memes' signed votes as ``learner`` acts on them (R, S; else
    None): what ``render`` and ``transfer`` drive."""
    tables = np.asarray(arrays["best"] if "best" in arrays else arrays["tables"][:, 0], np.int8)
    if task.memes_per_step == 1:
        return tables, None
    saved = {k: arrays[k] for k in arrays} | {"best": tables}
    return tables, get_learner(learner).saved_votes(task, saved)


def get_learner(name: str) -> Learner:
    try:
        return REGISTRY[name]
    except KeyError:
        if name in PLUGIN_ERRORS:
            raise ConfigError(f"learner '{name}': the plug-in {PLUGIN_ERRORS[name]}") from None
        raise ConfigError(f"unknown learner '{name}' (choose from: {', '.join(REGISTRY)})") from None


def _validate(self):
    for f in dataclasses.fields(self):
        getattr(self, f.name).validate()
    return self


def _to_dict(self) -> dict[str, Any]:
    """Every section as a dict; the regime as its own section, and only where it is not nominal
    (results of the nominal rig keep the shape they had before regimes existed)."""
    out = dataclasses.asdict(self)
    for part in TASK_SECTIONS:
        out["task"].pop(part, None)
    return out | task_sections(self.task)


Config = dataclasses.make_dataclass(
    "Config",
    [(name, cls, field(default_factory=cls)) for name, cls in SECTIONS.items()],
    frozen=True,
    namespace={"validate": _validate, "to_dict": _to_dict, "__doc__": "The task and every learner's params section."},
)
Config.__module__ = __name__  # picklable as memetic_mj.learners.Config (worker processes, Ray)


def config_from_dict(data: dict[str, Any]) -> Config:
    """Build and validate a :class:`Config` from nested dicts (TOML or JSON shaped)."""
    if not isinstance(data, dict):
        raise ConfigError("a config must be a table of sections")
    for key in data:
        if key not in SECTIONS and key not in TASK_SECTIONS:
            raise ConfigError(f"unknown section '[{key}]' (known: {', '.join([*SECTIONS, *TASK_SECTIONS])})")
    parts = {name: build_section(cls, name, data.get(name, {})) for name, cls in SECTIONS.items()}
    if "regime" in data:
        speed_given = "speed_mps" in data.get("task", {})
        parts["task"] = with_regime_task(parts["task"], Regime.from_table(data["regime"]), speed_given)
    if "fleet" in data:
        parts["task"] = dataclasses.replace(parts["task"], fleet=Fleet.from_table(data["fleet"]))
    if "encoding" in data:
        parts["task"] = with_encoding_task(parts["task"], data["encoding"])
    return Config(**parts).validate()


def with_fleet(cfg: Config, fleet) -> Config:
    """``cfg`` with the robots' builds ``fleet`` (a :class:`~memetic_mj.config.Fleet` or a dict of
    settings; None: unchanged)."""
    if fleet is None:
        return cfg
    return dataclasses.replace(cfg, task=dataclasses.replace(cfg.task, fleet=Fleet.coerce(fleet))).validate()


def with_regime(cfg: Config, regime: Regime | None) -> Config:
    """``cfg`` with the command line's ``--regime`` (None: unchanged): its settings join (and
    override) those of the config file's [regime] (:meth:`TaskConfig.in_regime`)."""
    if regime is None or regime.nominal:
        return cfg
    return dataclasses.replace(cfg, task=cfg.task.in_regime(regime)).validate()


def load_config(path: str | Path | None) -> Config:
    """Load a TOML config file (``None`` gives the defaults), validated."""
    if path is None:
        return Config().validate()
    data = read_toml(path)
    try:
        return config_from_dict(data)
    except ConfigError as exc:  # the file the bad value came from, then the value
        raise ConfigError(f"config file {path}: {exc}") from None


def with_options(cfg: Config, learner: Learner, **values) -> Config:
    """``cfg`` with the learner's command-line overrides (``options``) applied; an option the
    learner does not take is an error naming it."""
    for opt, val in values.items():
        if val is None:
            continue
        if opt not in learner.options:
            takes = ", ".join(learner.options) or "none"
            raise ConfigError(f"{opt.replace('_', '-')} does not apply to learner '{learner.name}' (its options: {takes})")
        section, key = learner.options[opt]
        cfg = dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section), **{key: val})})
    return cfg.validate()
