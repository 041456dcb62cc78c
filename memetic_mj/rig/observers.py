"""Observers of a backend: public hooks for recording (video), logging or checks, instead of
subclasses that override a backend's internals. Override what you need."""

from __future__ import annotations

import numpy as np


class BackendObserver:
    """Sees rigs reset and stepped. ``substeps = True`` asks a physics backend to call
    :meth:`on_substep` after every physics substep (it then steps one substep per call, which
    gives the same trajectory)."""

    substeps = False

    def on_reset(self, backend, ids: np.ndarray) -> None:
        """Rigs ``ids`` were put at a start pose."""

    def on_substep(self, backend, ids: np.ndarray) -> None:
        """Rigs ``ids`` advanced one physics substep."""

    def on_step(self, backend, ids: np.ndarray, diverged: np.ndarray) -> None:
        """Rigs ``ids`` advanced one control period; ``diverged`` flags each."""


class Observable:
    """Mixin: a backend's list of observers."""

    observers: list[BackendObserver]

    def add_observer(self, obs: BackendObserver) -> BackendObserver:
        self.observers = [*getattr(self, "observers", []), obs]
        return obs

    def _notify(self, event: str, *args) -> None:
        for obs in getattr(self, "observers", ()):
            getattr(obs, event)(self, *args)
