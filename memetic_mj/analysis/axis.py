"""The axes a study's figures and checks are read on, each one object that knows its own values.

An axis is a ``str`` (its name, as a study file and every report write it) with the behaviour that
belongs to it: its default check window and position label, the per-run value of a finished
experiment at a position (:meth:`Axis.values`), the furthest position an experiment reaches
(:meth:`Axis.last`), its points for a figure (:meth:`Axis.xs`) and the trials per robot a run
needs to reach a position (:meth:`Axis.trials_for`). Code asks the axis instead of comparing
its name.
"""

from __future__ import annotations

import math

import numpy as np

from memetic_mj.analysis.fleet import FLEET_WINDOW_S


class Axis(str):
    """One axis (a ``str``: its name). Subclasses give its behaviour."""

    window: float = 1.0
    """A check's default window (the value at x is each run's mean success over (x - window, x])."""
    at_label: str = "{}"
    """How a report names a position on this axis (``{}``: the position)."""
    clock: bool = False
    """Whether the axis is the fleet clock (its values come from trial end times, not steps)."""

    def __new__(cls, name: str):
        return super().__new__(cls, name)

    @property
    def words(self) -> str:
        return self.replace("_", " ")

    def step_width(self, spec) -> float:
        """The width of one of the learner's steps on this axis (a window of ``"step"``)."""
        return spec.trials_per_step

    def applies(self, spec) -> bool:
        """Whether an experiment of ``spec`` has values on this axis."""
        return True

    def xs(self, e) -> np.ndarray | None:
        """The position at the end of each of ``e``'s steps (None: not a step axis)."""
        return None

    def values(self, e, x: float, window: float, points: str = "window") -> np.ndarray | None:
        """Per-run values of the finished experiment ``e`` at ``x`` (None where not evaluable).
        ``points`` "point": a single curve point (the step that ends at x) instead of the window."""
        xs = self.xs(e)
        if xs is None:
            return None
        return e.window(xs, x, self.step_width(e.spec) if points == "point" else window)

    def last(self, e) -> float:
        """The furthest position ``e`` reaches on this axis."""
        return float(self.xs(e)[-1])

    def trials_for(self, spec, x: float) -> int:
        """Trials per robot a run of ``spec`` needs to reach position ``x`` (whole steps, at most
        its budget)."""
        return spec.trials


class _TrialsPerRobot(Axis):
    window, at_label = 10, "{} trials per robot"

    def xs(self, e):
        return e.tpr

    def trials_for(self, spec, x):
        return _whole_steps(spec, math.ceil(x - 1e-9))


class _TotalTrials(Axis):
    window, at_label = 100, "{} total trials"

    def step_width(self, spec):
        return spec.trials_per_step * spec.population

    def xs(self, e):
        return e.total

    def trials_for(self, spec, x):
        return _whole_steps(spec, math.ceil(x / spec.population - 1e-9))


class _Generation(Axis):
    window, at_label = 1, "generation {}"

    def applies(self, spec):
        return spec.algo.generational

    def xs(self, e):
        return np.arange(1, len(e.tpr) + 1)

    def values(self, e, x, window, points="window"):
        if e is None or not e.spec.algo.generational:
            return None
        return e.window(self.xs(e), x, window)

    def trials_for(self, spec, x):
        return _whole_steps(spec, math.ceil(x - 1e-9) * spec.trials_per_step)


class _FleetTime(Axis):
    window, at_label, clock = FLEET_WINDOW_S, "fleet time {} s", True

    def values(self, e, x, window, points="window"):
        return e.at_time(x, window)

    def last(self, e):
        return float(len(e.tpr))  # as the claims always read it: a position count, never used for time


def _whole_steps(spec, trials: int) -> int:
    k = spec.trials_per_step
    return min(spec.trials, max(k, -(-trials // k) * k))


TRIALS_PER_ROBOT = _TrialsPerRobot("trials_per_robot")
GENERATION = _Generation("generation")
TOTAL_TRIALS = _TotalTrials("total_trials")
FLEET_TIME = _FleetTime("fleet_time_s")
AXES: dict[str, Axis] = {a: a for a in (TRIALS_PER_ROBOT, GENERATION, TOTAL_TRIALS, FLEET_TIME)}
"""Every axis by name, in the order reports list them."""


def axis(name: str) -> Axis:
    """The axis named ``name`` (KeyError for another name: the study loader checks names)."""
    return AXES[name]
