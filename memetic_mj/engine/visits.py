"""The engine's per-cell visit counts (``policy.png``'s numbers), compiled."""

from __future__ import annotations

from memetic_mj.jit import compiled


def count_visits(counts, index):  # pragma: no cover - compiled
    """``counts[i] += 1`` for every ``i`` of ``index`` (repeats counted each time)."""
    for i in index:
        counts[i] += 1


count_visits = compiled(count_visits)
