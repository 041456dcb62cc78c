"""Meme encodings: how what a robot observes maps to the memes active at a control step
(Hougen et al., Sec. 4's "different meme encodings"; the task's own ``[encoding]`` section).

A meme is one entry of a robot's policy: an action (left/right), and for RL and memetic
learning a score. The paper's encoding is one cell of the 8 x 8 equal-width grid over (hitch
angle, goal angle): one meme per step, whose action is taken. An encoding here says:

* **which memes are active** at a step: one per *tiling* (``k`` tilings, so ``k`` memes a step);
* **how the action is chosen**: with one tiling, the active meme's action; with several, a
  vote of the active memes, each meme's weight its score plus ``vote_floor`` (RL, memetic
  learning) or 1 (a learner without scores, the GA), ties going to the first tiling's meme;
* **which memes a step's eligibility raises**: every active one;
* **which memes are neighbours**: those next to each other on the same *plane* (a 2-D grid
  over hitch x goal; region splicing and generalization use its 3 x 3 neighbourhood).

Every built-in encoding is a union of axis-aligned grids over (hitch angle, goal angle,
distance to goal), which is what the compiled hot path takes (:class:`Tilings`); a plug-in
encoding that is one too runs compiled as well, on both backends.

Built in (``kind``):

* ``grid`` (the default): the paper's equal-width grid, ``task.n_bins`` bins per angle;
* ``nonuniform``: ``task.n_bins`` bins per angle, finer near 0 where the task's decisions are
  made: edges at 90 deg x sign(u) |u|^power for u equally spaced over [-1, 1];
* ``tiles``: tile coding, ``tilings`` grids of ``task.n_bins + 1`` cells per angle (bin width
  180 deg / n_bins), tiling t shifted by t/T of a bin along hitch and (3t mod T)/T along goal
  (Sutton & Barto's asymmetric offsets); a meme is a tile, the action a vote;
* ``distance``: the grid times ``bands`` distance-to-goal bands, of equal width between the
  goal radius and the start distance (band 0 nearest the goal).

Plug-ins: an installed distribution adds an encoding through the ``memetic_mj.encodings``
entry-point group: a frozen dataclass subclassing :class:`Encoding`, with a ``kind`` and its
parameters as fields (docs/tutorials/own-encoding.md).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import numpy as np

from memetic_mj.settings import ConfigError, check_range, section_values

AXES = ("hitch", "goal", "distance")
"""The observed variables a grid may cut: the hitch and goal angles (rad) and the trailer
rear's distance to the goal (m)."""

MAX_MEMES = 32767
"""At most this many memes (the fused engine buffers a step's raises as int16)."""

ENTRY_POINTS = "memetic_mj.encodings"
"""The entry-point group through which other installed packages add encodings."""


@dataclass(frozen=True)
class Regular:
    """An axis cut into ``cells`` cells of equal width: value v is in cell
    floor((v - origin) * scale), clipped to [0, cells - 1] (NaN: cell 0). One multiply and a
    floor, where :class:`Tilings`' edges take a search."""

    origin: float
    scale: float  # 1 / the cells' width
    cells: int

    def edges(self) -> np.ndarray:
        """The interior edges (for pictures; the cells are the formula's)."""
        return self.origin + np.arange(1, self.cells) / self.scale

    def cell(self, v: np.ndarray) -> np.ndarray:
        x = np.floor((np.asarray(v, float) - self.origin) * self.scale)
        return np.where(np.isnan(x), 0, np.clip(np.nan_to_num(x), 0, self.cells - 1)).astype(np.int64)


@dataclass(frozen=True)
class Tilings:
    """An encoding as the compiled hot path takes it: ``k`` axis-aligned grids over (hitch,
    goal, distance). On tiling t, axis a's cell is, for a :class:`Regular` axis
    (``scale[t, a] > 0``), floor((v - origin) * scale) clipped to its ``n_edges + 1`` cells, and
    otherwise the number of its interior edges ``edges[t, a, :n_edges[t, a]]`` (ascending) at or
    below the value (NaN: cell 0); the active meme is ``base[t] + sum_a cell_a * stride[t, a]``.
    ``uniform``: the paper's grid, computed exactly as the first waves did (floor of the scaled
    angle)."""

    edges: np.ndarray  # (k, 3, E) float64, padded with +inf
    n_edges: np.ndarray  # (k, 3) int64
    stride: np.ndarray  # (k, 3) int64
    base: np.ndarray  # (k,) int64
    uniform: bool = False
    origin: np.ndarray | None = None  # (k, 3) float64: a Regular axis's origin
    scale: np.ndarray | None = None  # (k, 3) float64: a Regular axis's scale, 0 for an axis of edges

    @property
    def k(self) -> int:
        return int(self.base.shape[0])

    @classmethod
    def of(cls, grids: list[tuple[int, list, list[int]]], uniform: bool = False) -> Tilings:
        """From ``(base, [axis] * 3, [stride per axis])`` per tiling, each axis an array of
        interior edges (empty: the axis is not cut) or a :class:`Regular` axis."""
        k = len(grids)
        e = max(1, max(len(x) for _, axes, _ in grids for x in axes if not isinstance(x, Regular)))
        edges = np.full((k, 3, e), np.inf)
        n_edges = np.zeros((k, 3), np.int64)
        origin, scale = np.zeros((k, 3)), np.zeros((k, 3))
        for t, (_, axes, _) in enumerate(grids):
            for a, x in enumerate(axes):
                if isinstance(x, Regular):
                    origin[t, a], scale[t, a], n_edges[t, a] = x.origin, x.scale, x.cells - 1
                else:
                    edges[t, a, : len(x)] = x
                    n_edges[t, a] = len(x)
        stride = np.array([list(s) for _, _, s in grids], np.int64).reshape(k, 3)
        base = np.array([b for b, _, _ in grids], np.int64)
        return cls(edges, n_edges, stride, base, uniform, origin, scale)

    def args(self) -> tuple:
        """The arrays as the compiled kernels take them (:func:`memetic_mj.rig.task.encode_one`)."""
        k = self.k
        origin = np.zeros((k, 3)) if self.origin is None else self.origin
        scale = np.zeros((k, 3)) if self.scale is None else self.scale
        return (self.uniform, self.edges, self.n_edges, self.stride, self.base, origin, scale)


@dataclass(frozen=True)
class Plane:
    """A 2-D grid of memes over (hitch, goal): meme ``base + i * n_goal + j`` covers hitch in
    ``hitch_edges[i:i + 2]`` and goal in ``goal_edges[j:j + 2]`` (rad, the outer edges at the
    task's limits), on ``label`` (a tiling or a distance band)."""

    base: int
    hitch_edges: np.ndarray
    goal_edges: np.ndarray
    label: str = ""

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.hitch_edges) - 1, len(self.goal_edges) - 1


_HALF = math.pi / 2


def _equal_edges(n: int) -> np.ndarray:
    return np.linspace(-_HALF, _HALF, n + 1)


@dataclass(frozen=True)
class Encoding:
    """A meme encoding: a frozen dataclass whose fields are its ``[encoding]`` parameters
    (each with a default; metadata ``range`` (lo, hi) checks it). Subclasses set ``kind`` and
    ``title`` and give :meth:`tilings` (compiled on both backends) and :meth:`planes`;
    :meth:`n_memes` and :meth:`neighbourhood` follow from those."""

    kind: ClassVar[str] = ""
    title: ClassVar[str] = ""

    vote_floor: float = field(default=0.1, metadata={"range": (0.0, 1.0)})
    """With several tilings: a meme's vote weight is its score plus this (a learner without
    scores, the GA: every weight 1)."""

    def validate(self, task=None) -> Encoding:
        for f in fields(self):
            lo_hi = f.metadata.get("range")
            if lo_hi is not None:
                check_range(f"encoding.{f.name}", getattr(self, f.name), *lo_hi, integer=isinstance(f.default, int))
        if task is not None:
            n = self.n_memes(task)
            if n > MAX_MEMES:
                raise ConfigError(
                    f"encoding '{self.kind}' has {n} memes at task.n_bins = {task.n_bins}; at most {MAX_MEMES}: "
                    "use fewer bins or tilings"
                )
        return self

    # -- what a subclass gives ----------------------------------------------------------------

    def tilings(self, task) -> Tilings:
        raise NotImplementedError

    def planes(self, task) -> list[Plane]:
        raise NotImplementedError

    # -- what follows ---------------------------------------------------------------------------

    def n_memes(self, task) -> int:
        return sum(p.shape[0] * p.shape[1] for p in self.planes(task))

    def k(self, task) -> int:
        """Memes active at each step (the number of tilings)."""
        return self.tilings(task).k

    def votes(self, task) -> bool:
        return self.k(task) > 1

    @property
    def default(self) -> bool:
        """The paper's encoding (results from before encodings keep their identity)."""
        return type(self) is Grid

    def label(self) -> str:
        """``tiles(tilings=8)``: the kind, and the parameters that differ from its defaults."""
        names = {v: k for k, v in keys(type(self)).items()}
        extra = ",".join(f"{names[f.name]}={getattr(self, f.name):g}" for f in fields(self) if getattr(self, f.name) != f.default)
        return self.kind + (f"({extra})" if extra else "")

    def active(self, hitch, goal, dist, task) -> np.ndarray:
        """(n, k) memes active at observations ``hitch``, ``goal`` (rad) and ``dist`` (m),
        numpy's reference of the compiled :func:`memetic_mj.rig.task.encode_one` (the tests
        hold the two equal)."""
        h, g, d = (np.asarray(x, float).ravel() for x in np.broadcast_arrays(hitch, goal, dist))
        tl = self.tilings(task)
        if tl.uniform:
            n = task.n_bins
            cells = [np.clip(np.floor((v + _HALF) * (n / math.pi)), 0, n - 1) for v in (h, g)]
            cells = [np.where(np.isnan(c), 0, c).astype(np.int64) for c in cells]
            return (cells[0] * n + cells[1])[:, None]
        out = np.empty((len(h), tl.k), np.int64)
        _, _, _, _, _, origin, scale = tl.args()
        for t in range(tl.k):
            m = np.full(len(h), tl.base[t])
            for a, v in enumerate((h, g, d)):
                if tl.n_edges[t, a] == 0:
                    continue
                if scale[t, a] > 0:
                    cell = Regular(origin[t, a], scale[t, a], int(tl.n_edges[t, a]) + 1).cell(v)
                else:
                    e = tl.edges[t, a, : tl.n_edges[t, a]]
                    cell = np.where(np.isnan(v), 0, np.searchsorted(e, v, side="right"))
                m += cell * tl.stride[t, a]
            out[:, t] = m
        return out

    def neighbourhood(self, task) -> np.ndarray:
        """(9, S): for each offset of the 3 x 3 neighbourhood on its plane (the centre first,
        then the four edge neighbours, then the corners) and each meme, the neighbouring meme,
        or -1 off the plane's edge."""
        out = np.full((9, self.n_memes(task)), -1, np.int64)
        for p in self.planes(task):
            nh, ng = p.shape
            i, j = np.divmod(np.arange(nh * ng), ng)
            for o, (di, dj) in enumerate(NEIGHBOUR_OFFSETS):
                ii, jj = i + di, j + dj
                ok = (ii >= 0) & (ii < nh) & (jj >= 0) & (jj < ng)
                out[o, p.base + np.flatnonzero(ok)] = p.base + ii[ok] * ng + jj[ok]
        return out

    def vote_weights(self, tables: np.ndarray, scores: np.ndarray | None) -> np.ndarray:
        """Each meme's signed vote (..., S): +w for action 1, -w for action 0, w = score +
        ``vote_floor`` (1 without scores)."""
        sign = 2.0 * np.asarray(tables, float) - 1.0
        return sign if scores is None else sign * (np.maximum(scores, 0.0) + self.vote_floor)


NEIGHBOUR_OFFSETS = ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))
"""The 3 x 3 neighbourhood's offsets (hitch, goal), the centre first, then its four edge
neighbours, then the corners (the order in which overlapping regions claim a cell)."""


@dataclass(frozen=True)
class Grid(Encoding):
    kind: ClassVar[str] = "grid"
    title: ClassVar[str] = "uniform grid (the paper's)"

    def tilings(self, task) -> Tilings:
        n = task.n_bins
        inner = _equal_edges(n)[1:-1]
        return Tilings.of([(0, [inner, inner, []], [n, 1, 0])], uniform=True)

    def planes(self, task) -> list[Plane]:
        e = _equal_edges(task.n_bins)
        return [Plane(0, e, e)]


@dataclass(frozen=True)
class NonUniformGrid(Encoding):
    kind: ClassVar[str] = "nonuniform"
    title: ClassVar[str] = "non-uniform grid (finer near 0)"

    power: float = field(default=2.0, metadata={"range": (1.0, 4.0)})
    """Edges at 90 deg x sign(u) |u|^power, u equally spaced over [-1, 1] (1: the uniform grid's
    edges)."""

    def edges(self, n: int) -> np.ndarray:
        u = np.linspace(-1.0, 1.0, n + 1)
        e = _HALF * np.sign(u) * np.abs(u) ** self.power
        e[0], e[-1] = -_HALF, _HALF
        return e

    def tilings(self, task) -> Tilings:
        n = task.n_bins
        inner = self.edges(n)[1:-1]
        return Tilings.of([(0, [inner, inner, []], [n, 1, 0])])

    def planes(self, task) -> list[Plane]:
        e = self.edges(task.n_bins)
        return [Plane(0, e, e)]


@dataclass(frozen=True)
class TileCoding(Encoding):
    kind: ClassVar[str] = "tiles"
    title: ClassVar[str] = "tile coding"

    tilings_n: int = field(default=4, metadata={"range": (2, 16), "key": "tilings"})
    """Offset grids (tilings); each step one tile of each is active."""

    def _offsets(self, t: int) -> tuple[float, float]:
        n = self.tilings_n
        return t / n, (3 * t % n) / n

    def _axis(self, n: int, offset: float) -> Regular:
        """A tiling axis of n + 1 cells of the grid's width (180 deg / n), shifted down by
        ``offset`` of a cell: its edges at -90 deg + width (j - offset), j = 1..n."""
        return Regular(-_HALF - offset * math.pi / n, n / math.pi, n + 1)

    def tilings(self, task) -> Tilings:
        n, c = task.n_bins, task.n_bins + 1
        grids = []
        for t in range(self.tilings_n):
            oh, og = self._offsets(t)
            grids.append((t * c * c, [self._axis(n, oh), self._axis(n, og), []], [c, 1, 0]))
        return Tilings.of(grids)

    def planes(self, task) -> list[Plane]:
        n, c = task.n_bins, task.n_bins + 1
        out = []
        for t in range(self.tilings_n):
            oh, og = self._offsets(t)
            he = np.concatenate([[-_HALF], self._axis(n, oh).edges(), [_HALF]])
            ge = np.concatenate([[-_HALF], self._axis(n, og).edges(), [_HALF]])
            out.append(Plane(t * c * c, np.minimum(he, _HALF), np.minimum(ge, _HALF), f"tiling {t}"))
        return out


@dataclass(frozen=True)
class DistanceGrid(Encoding):
    kind: ClassVar[str] = "distance"
    title: ClassVar[str] = "grid x distance bands"

    bands: int = field(default=3, metadata={"range": (2, 8)})
    """Distance-to-goal bands of equal width between the goal radius and the start distance
    (band 0 nearest the goal; beyond the start distance counts as the last band)."""

    def distance_edges(self, task) -> np.ndarray:
        r, d = float(task.goal_radius_m), float(task.start_distance_m)
        return r + (d - r) * np.arange(1, self.bands) / self.bands

    def tilings(self, task) -> Tilings:
        n = task.n_bins
        inner = _equal_edges(n)[1:-1]
        return Tilings.of([(0, [inner, inner, self.distance_edges(task)], [n, 1, n * n])])

    def planes(self, task) -> list[Plane]:
        n, e = task.n_bins, _equal_edges(task.n_bins)
        d = [float(task.goal_radius_m), *self.distance_edges(task), math.inf]
        return [Plane(b * n * n, e, e, f"distance {d[b]:g}-{d[b + 1]:g} m") for b in range(self.bands)]


BUILTIN: dict[str, type[Encoding]] = {c.kind: c for c in (Grid, NonUniformGrid, TileCoding, DistanceGrid)}
ENCODINGS: dict[str, type[Encoding]] = dict(BUILTIN)
"""Kind -> encoding class: the built-ins, then the installed plug-ins."""
PLUGIN_ERRORS: dict[str, str] = {}
"""Entry-point name -> why that plug-in encoding was left out."""


def _load_plugins() -> None:
    from memetic_mj.plugins import load_entry_points

    for ep, where, cls in load_entry_points(ENTRY_POINTS, PLUGIN_ERRORS):
        why = None
        if not (isinstance(cls, type) and issubclass(cls, Encoding) and dataclasses.is_dataclass(cls)):
            why = "is not a dataclass subclassing memetic_mj.encoding.Encoding"
        elif not cls.kind or cls.kind in ENCODINGS:
            why = f"its kind {cls.kind!r} is empty or already taken"
        if why:
            PLUGIN_ERRORS[ep.name] = f"{where}: {why}"
            continue
        ENCODINGS[cls.kind] = cls


def keys(cls: type[Encoding]) -> dict[str, str]:
    """TOML key -> field name of an encoding's parameters (a field may name its key)."""
    return {f.metadata.get("key", f.name): f.name for f in fields(cls)}


def encoding_from_table(values: Any, where: str = "[encoding]") -> Encoding:
    """A validated encoding from a TOML table or a config.json object: ``kind`` (default
    ``grid``) and that kind's parameters, known keys only."""
    if not isinstance(values, dict):
        raise ConfigError(f"{where} must be a table")
    values = dict(values)
    kind = values.pop("kind", "grid")
    if kind not in ENCODINGS:
        if kind in PLUGIN_ERRORS:
            raise ConfigError(f"encoding '{kind}': the plug-in {PLUGIN_ERRORS[kind]}")
        raise ConfigError(f"unknown encoding.kind {kind!r} (choose from: {', '.join(ENCODINGS)})")
    cls = ENCODINGS[kind]
    names = keys(cls)
    unknown = [k for k in values if k not in names]
    if unknown:
        raise ConfigError(f"unknown key 'encoding.{unknown[0]}' for kind '{kind}' (known: kind, {', '.join(names)})")

    by_key = dataclasses.make_dataclass(
        "EncodingKeys", [(k, _field(cls, n).type, field(default=_field(cls, n).default)) for k, n in names.items()]
    )
    typed = section_values(by_key, "encoding", values)  # the types, under the TOML names
    return cls(**{names[k]: v for k, v in typed.items()}).validate()


def _field(cls, name: str):
    return next(f for f in fields(cls) if f.name == name)


def encoding_settings(enc: Encoding) -> dict[str, Any]:
    """config.json's ``encoding`` object: the kind and each parameter under its TOML key."""
    names = {v: k for k, v in keys(type(enc)).items()}
    return {"kind": enc.kind} | {names[f.name]: getattr(enc, f.name) for f in fields(enc)}


_load_plugins()  # last: a plug-in may import anything above (and memetic_mj.config, which imports this)
