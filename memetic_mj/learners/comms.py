"""Communication between the robots of a fleet (TOML section ``[comms]``): who can hear whom,
how many alleles an imitation step may copy, how many are lost on the way, and how old what a
donor offers is. Memetic learning reads all of it; the GA reads the topology (a neighbourhood
GA: selection and crossover only among the robots a robot can hear).

The defaults are the paper's fleet: everyone hears everyone at once, without loss or limit,
and the learners then run exactly their paper code paths (results unchanged, bit for bit).

- ``topology``: ``all``; ``ring`` (robot i hears the ``neighbours`` nearest on a ring of the
  population, half on each side); ``random`` (``neighbours`` others drawn anew at every
  exchange, from the run's own stream); ``range`` (robots stand on a square yard grid, row by
  row, ``yard_spacing_m`` apart, and hear those within ``range_m``). A robot always hears
  itself: its own allele is one of the donors', as in the paper.
- ``bandwidth``: at most b alleles copied per imitation step (0: no limit); when more would
  be copied, b of them are kept, chosen by a uniform priority per locus.
- ``loss``: each copied allele is lost with this probability (the imitator keeps its own
  allele and score there).
- ``latency``: donors offer their tables and scores as they were L of their own trials
  earlier: a robot that has learned from n trials offers what it had after n - L of them
  (before its first: its initial table and zero scores). On the generational schedule L = 1
  is the population as it was before this generation's direct updates.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, fields

import numpy as np

from memetic_mj.config import check, check_range
from memetic_mj.rng import Rng, uniform

TOPOLOGIES = ("all", "ring", "random", "range")
_OMIT = {"omit_if_default": True}


@dataclass(frozen=True)
class CommsConfig:
    """Communication between the robots (module doc); TOML section [comms]."""

    topology: str = field(default="all", metadata=_OMIT | {"choices": TOPOLOGIES})
    """Who hears whom: 'all', 'ring', 'random' (k others per exchange) or 'range' (on the yard)."""
    neighbours: int = field(default=2, metadata=_OMIT)
    """k: robots heard besides itself ('ring': k/2 each side, k even; 'random': k drawn per exchange)."""
    range_m: float = field(default=15.0, metadata=_OMIT)
    """'range': a robot hears those within this distance on the yard (m)."""
    yard_spacing_m: float = field(default=10.0, metadata=_OMIT)
    """'range': the yard grid's spacing (m); robots stand row by row on a square grid."""
    bandwidth: int = field(default=0, metadata=_OMIT)
    """b: most alleles copied per imitation step (0: no limit)."""
    loss: float = field(default=0.0, metadata=_OMIT)
    """Probability that a copied allele is lost (the imitator keeps its own there)."""
    latency: int = field(default=0, metadata=_OMIT)
    """L: donors offer their tables and scores as they were L of their own trials earlier."""

    def validate(self) -> CommsConfig:
        check(
            self.topology in TOPOLOGIES,
            f"comms.topology must be one of {', '.join(TOPOLOGIES)}, got {self.topology!r}",
        )
        check_range("comms.neighbours", self.neighbours, 1, 100_000, integer=True)
        check(
            self.topology != "ring" or self.neighbours % 2 == 0,
            f"comms.neighbours must be even on a ring (half on each side), got {self.neighbours}",
        )
        check_range("comms.range_m", self.range_m, 0, 1e6)
        check_range("comms.yard_spacing_m", self.yard_spacing_m, 0, 1e6, lo_open=True)
        check_range("comms.bandwidth", self.bandwidth, 0, 1_000_000, integer=True)
        check_range("comms.loss", self.loss, 0, 1, hi_open=True)
        check_range("comms.latency", self.latency, 0, 1000, integer=True)
        return self

    @property
    def default(self) -> bool:
        """The paper's fleet: everyone hears everyone, no limit, loss or delay."""
        return all(getattr(self, f.name) == f.default for f in fields(self))

    @property
    def channel_default(self) -> bool:
        """No bandwidth limit, loss or latency (whatever the topology)."""
        return self.bandwidth == 0 and self.loss == 0 and self.latency == 0


def yard_positions(population: int, spacing_m: float) -> np.ndarray:
    """(P, 2) positions of the robots on a square yard grid, row by row (m)."""
    side = math.ceil(math.sqrt(population))
    i = np.arange(population)
    return np.column_stack([i % side, i // side]).astype(float) * spacing_m


@functools.lru_cache(maxsize=32)
def _fixed_hearing(comms: CommsConfig, population: int) -> np.ndarray:
    p = population
    if comms.topology == "all":
        return np.ones((p, p), dtype=bool)
    if comms.topology == "ring":
        half = comms.neighbours // 2
        gap = np.abs(np.arange(p)[:, None] - np.arange(p)[None, :])
        gap = np.minimum(gap, p - gap)  # distance along the ring
        return gap <= half
    xy = yard_positions(p, comms.yard_spacing_m)
    dist = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=-1)
    return dist <= comms.range_m + 1e-9 * comms.yard_spacing_m


def hearing(rng: Rng, comms: CommsConfig, n_runs: int, population: int, robots: np.ndarray | None = None) -> np.ndarray:
    """(R, Q, P) masks: whom imitator q of each run hears (itself always), for the imitators
    ``robots`` (R, Q) (default: every robot, Q = P). 'random' draws P uniforms per imitator
    from the run's stream: it hears itself and the k others with the smallest."""
    robots = np.broadcast_to(np.arange(population), (n_runs, population)) if robots is None else robots
    if comms.topology != "random":
        return _fixed_hearing(comms, population)[robots]
    u = uniform(rng, (*robots.shape, population))
    own = np.arange(population) == robots[..., None]
    u = np.where(own, np.inf, u)  # itself is heard anyway; draw k among the others
    k = min(comms.neighbours, population - 1)
    kth = np.sort(u, axis=-1)[..., k - 1 : k]
    return own | (u <= kth)


class History:
    """Per robot, the (tables, scores) it had before each of its last L direct updates, for
    ``latency`` L: a ring indexed by the robot's own count of trials (module doc). Push the
    robots about to learn first, then take the view."""

    def __init__(self, tables: np.ndarray, scores: np.ndarray, latency: int):
        self.latency = latency
        self.tables = np.repeat(tables[:, :, None], latency, axis=2)  # (R, P, L, S)
        self.scores = np.repeat(scores[:, :, None], latency, axis=2)
        self.count = np.zeros(tables.shape[:2], dtype=np.int64)  # trials each robot has been told of
        self.begun = False  # :meth:`begin` has filled the ring

    def begin(self, tables: np.ndarray, scores: np.ndarray) -> None:
        """Fill every robot's ring with what it has before its first trial (a warm start's
        tables, if any), as the ring of a History made from them holds."""
        self.tables[...] = tables[:, :, None]
        self.scores[...] = scores[:, :, None]
        self.begun = True

    def view(self, runs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(tables, scores) (n, P, S) each robot of ``runs`` had L of its trials ago: after
        count - L of them (count: the trials it has been told of, this one included)."""
        slot = self.count[runs] % self.latency  # (n, P)
        at = (runs[:, None], np.arange(slot.shape[1])[None, :], slot)
        return self.tables[at], self.scores[at]

    def push(self, runs: np.ndarray, robots: np.ndarray, tables: np.ndarray, scores: np.ndarray) -> None:
        """Robots ``robots`` of ``runs`` (same shape) are about to learn from a trial: keep what
        they have now (``tables``/``scores`` of that shape + (S,))."""
        slot = self.count[runs, robots] % self.latency
        self.tables[runs, robots, slot] = tables
        self.scores[runs, robots, slot] = scores
        self.count[runs, robots] += 1


def priority_cap(rng: Rng, mask: np.ndarray, cap: int) -> np.ndarray:
    """``mask`` (R, Q, L) with at most ``cap`` True per (r, q): those with the smallest of one
    uniform per entry (drawn for every entry, so the draws never depend on the mask)."""
    u = np.where(mask, uniform(rng, mask.shape), np.inf)
    if cap >= mask.shape[-1]:
        return mask
    kth = np.sort(u, axis=-1)[..., cap - 1 : cap]
    return mask & (u <= kth)
