"""Entry-point plug-ins: what the learner registry (``memetic_mj.learners``) and the encodings
(``memetic_mj.encodings``) load from other installed packages, each the same way."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any


def load_entry_points(group: str, errors: dict[str, str]) -> Iterator[tuple[Any, str, Any]]:
    """Each entry point of ``group`` that loads, in name order, as (entry point, where it comes
    from, the loaded object); one that fails to import is recorded in ``errors`` (name -> why)
    instead: a broken plug-in must not break the project, and is named when asked for."""
    from importlib.metadata import entry_points

    for ep in sorted(entry_points(group=group), key=lambda e: e.name):
        where = f"{ep.value} (package {ep.dist.name if ep.dist else '?'})"
        try:
            obj = ep.load()
        except Exception as exc:
            errors[ep.name] = f"{where} failed to load: {type(exc).__name__}: {exc}"
            continue
        yield ep, where, obj
