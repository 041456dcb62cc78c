"""A finished experiment as the study layer sees it: its spec and per-run success per step, with
the fleet clock where its trials' lengths are known."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from memetic_mj.analysis.fleet import FLEET_WINDOW_S, fleet_steps, waiting_fraction, window_success


class ExperimentView(Protocol):
    """What the study layer reads of an experiment's spec (an
    :class:`~memetic_mj.experiments.spec.ExperimentSpec`, which lives a layer above): its config,
    learner, schedule and the sizes of its steps."""

    config: Any
    schedule: str

    @property
    def algo(self) -> Any: ...

    @property
    def trials_per_step(self) -> int: ...

    @property
    def population(self) -> int: ...


@dataclass
class Loaded:
    """One finished experiment: its spec and per-run success per step; with ``outcome`` and
    ``length`` (each trial's outcome code and length in control steps, (runs, steps, population,
    k)) also its fleet clock."""

    spec: ExperimentView
    success: np.ndarray  # (runs, steps)
    outcome: np.ndarray | None = None
    length: np.ndarray | None = None

    @property
    def period(self) -> float:
        return self.spec.config.task.control_period_s

    @functools.cached_property
    def end(self) -> np.ndarray | None:
        """Each trial's end on the fleet clock in control steps (None without lengths)."""
        return None if self.length is None else fleet_steps(self.length, self.spec.schedule)[1]

    def at_time(self, t_s: float, width: float = FLEET_WINDOW_S) -> np.ndarray | None:
        """Per-run success of the trials ending in the fleet-time window (t - width, t] (None
        without a clock, or if a run has no trial there or is past its horizon)."""
        if self.end is None:
            return None
        v = window_success(self.outcome, self.end, [t_s], width, self.period)[:, 0]
        return None if np.isnan(v).any() else v

    def waiting(self) -> np.ndarray | None:
        """(runs,) share of robot time spent waiting for other robots."""
        return None if self.length is None else waiting_fraction(self.length, self.spec.schedule)

    @property
    def tpr(self) -> np.ndarray:
        """Trials per robot at the end of each step."""
        return self.spec.trials_per_step * np.arange(1, self.success.shape[1] + 1)

    @property
    def total(self) -> np.ndarray:
        return self.tpr * self.spec.population

    def window(self, x: np.ndarray, end: float, width: float) -> np.ndarray | None:
        """Per-run mean success over the steps with end - width < x <= end (None if out of range)."""
        sel = (x > end - width) & (x <= end)
        if not sel.any() or end > x[-1]:
            return None
        return self.success[:, sel].mean(axis=1)
