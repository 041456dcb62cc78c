"""Memetic learning by splicing (Hougen et al., Sec. 3.1.3).

All individuals are kept; a generation is one trial for each. Every individual first learns by
direct experience: exactly the RL update of Sec. 3.1.1 (saturating traces, Eq. 3 with the score
flip; :func:`memetic_mj.eligibility.apply_feedback`). Then each individual that failed imitates,
locus by locus: it keeps its allele with probability max(s, 0) (its score after the direct
update); otherwise a donor is chosen among *all* individuals of the run (itself included) with
probability proportional to the donor's score at that locus + 0.05, and the donor's allele is
copied (it may well be the same allele).

What happens to the imitator's score at a copied locus is not said in the paper:
``imitated_score`` = 'keep' (default: its own score stays), 'donor' (copy the donor's score) or
'reset' (0).

When imitation happens is not said exactly either. By default it sees the scores after Eq. 3's
flip, which are never negative, so the retention probability max(s, 0) is s. With
``imitate_before_flip`` it sees the signed scores after s += e f and before the flip: a locus
with a negative score is then never kept (retention max(s, 0) = 0), donors are weighted by
max(s, 0) + allele_bonus and give their alleles as they stand before their own flips. No flip is
left to do: a score turns negative only on a failure, and a failed individual never keeps such a
locus. A replaced locus gets, by ``imitated_score``, the imitator's own |s| ('keep'), the
donor's max(s, 0) ('donor') or 0; every score stays clipped at 1.

Without generations (``schedule = "async"``, Sec. 4): when robot i's trial ends it learns by
direct experience (Eq. 3) at once and, if it failed, imitates at once from the alleles and
scores all robots have at that moment on the fleet clock (its own updated ones included), with
the same probabilities; then it starts its next trial. The draws per event are fixed: L
retention uniforms, then L donor uniforms.

Beyond the paper (Sec. 4's "more sophisticated splicing"), on both schedules: region splicing,
confidence-gated splicing, build-aware donors and generalization (``MemeticConfig``'s last four
fields), and a fleet that communicates imperfectly (:mod:`memetic_mj.learners.comms`). Any of
them runs :func:`splice_fleet`; with none set, the learner runs the paper's code above.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from memetic_mj.config import check, check_range
from memetic_mj.engine.eligibility import apply_feedback
from memetic_mj.jit import compiled
from memetic_mj.learners.base import (
    SCHEDULES,
    Ask,
    EventClock,
    Learner,
    State,
    Told,
    end_event,
    next_event,
    random_tables,
    roulette_pick,
)
from memetic_mj.rig.task import sample_start
from memetic_mj.rng import Rng, uniform, uniform_in_turn

SPLICINGS = ("cell", "region")


@dataclass(frozen=True)
class MemeticConfig:
    """Memetic learning by splicing (Sec. 3.1.3); TOML section [memetic]."""

    population: int = 50
    """Individuals per run; all are kept across generations."""
    allele_bonus: float = 0.05
    """Added to every allele score before proportional selection at a locus."""
    imitated_score: str = "keep"
    """Score of a locus after imitation: 'keep' own score, 'donor' copy the donor's, 'reset' to 0."""
    imitate_before_flip: bool = field(default=False, metadata={"omit_if_default": True})
    """Imitate from the signed scores before Eq. 3's flip (a negatively scored allele is never kept)."""
    schedule: str = field(default="generational", metadata={"omit_if_default": True, "choices": SCHEDULES})
    """'generational' (the paper's) or 'async' (each robot learns and imitates as its own trial
    ends, Sec. 4)."""
    splicing: str = field(default="cell", metadata={"omit_if_default": True, "choices": SPLICINGS})
    """'cell' (the paper's: one locus at a time) or 'region' (an imitated cell brings its 3 x 3
    neighbourhood of the state grid from the same donor)."""
    donor_threshold: float = field(default=-1.0, metadata={"omit_if_default": True})
    """Confidence-gated splicing: copy only where the donor's score exceeds this (-1: always)."""
    build_scale: float = field(default=0.0, metadata={"omit_if_default": True})
    """Build-aware donors: weight donor d by exp(-distance / scale), the distance between the
    two robots' builds relative to the model's (0: builds are ignored)."""
    generalization: float = field(default=0.0, metadata={"omit_if_default": True})
    """Generalization: the direct update (Eq. 3) also moves each cell's 8 neighbours on the state
    grid by this fraction of its own trace (0: off)."""

    def validate(self) -> MemeticConfig:
        check_range("memetic.population", self.population, 2, 100_000, integer=True)
        check_range("memetic.allele_bonus", self.allele_bonus, 0, 1e6, lo_open=True)
        check(
            self.imitated_score in ("keep", "donor", "reset"),
            f"memetic.imitated_score must be 'keep', 'donor' or 'reset', got {self.imitated_score!r}",
        )
        check(
            isinstance(self.imitate_before_flip, bool),
            f"memetic.imitate_before_flip must be true or false, got {self.imitate_before_flip!r}",
        )
        check(
            self.schedule in SCHEDULES,
            f"memetic.schedule must be one of {', '.join(SCHEDULES)}, got {self.schedule!r}",
        )
        check(
            self.splicing in SPLICINGS,
            f"memetic.splicing must be one of {', '.join(SPLICINGS)}, got {self.splicing!r}",
        )
        check_range("memetic.donor_threshold", self.donor_threshold, -1, 1)
        check_range("memetic.build_scale", self.build_scale, 0, 1e6)
        check_range("memetic.generalization", self.generalization, 0, 1)
        check(
            not (self.imitate_before_flip and self.variant),
            "memetic.imitate_before_flip is an ablation of the paper's splicing: it does not combine with "
            "memetic.splicing, donor_threshold, build_scale or generalization",
        )
        return self

    @property
    def variant(self) -> bool:
        """Any splicing variant set (else the paper's splicing)."""
        return self.splicing != "cell" or self.donor_threshold != -1.0 or self.build_scale != 0.0 or self.generalization != 0.0


# the 3 x 3 neighbourhood on the (hitch bin, goal bin) grid: the cell itself, then its four edge
# neighbours, then the corners (the order in which overlapping regions claim a cell)
_OFFSETS = ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))
_OPPOSITE = tuple(_OFFSETS.index((-dh, -dg)) for dh, dg in _OFFSETS)


@functools.lru_cache(maxsize=8)
def neighbourhood(n_bins: int) -> np.ndarray:
    """(9, S) for each offset of the 3 x 3 neighbourhood (centre first) and each state, the
    state at that offset on the (hitch bin, goal bin) grid, or -1 past its edge."""
    s = np.arange(n_bins * n_bins)
    h, g = s // n_bins, s % n_bins
    out = np.full((len(_OFFSETS), len(s)), -1, dtype=np.int64)
    for o, (dh, dg) in enumerate(_OFFSETS):
        hh, gg = h + dh, g + dg
        ok = (hh >= 0) & (hh < n_bins) & (gg >= 0) & (gg < n_bins)
        out[o, ok] = hh[ok] * n_bins + gg[ok]
    return out


def grid_neighbourhood(grid: int | np.ndarray) -> np.ndarray:
    """The (9, S) neighbourhood of the paper's grid of ``grid`` bins per angle, or ``grid``
    itself: an encoding's (:meth:`memetic_mj.encoding.Encoding.neighbourhood`, its planes' 3 x 3
    neighbourhoods in the same order)."""
    return neighbourhood(grid) if isinstance(grid, (int, np.integer)) else grid


@functools.lru_cache(maxsize=8)
def task_neighbourhood(task) -> int | np.ndarray:
    """What :func:`generalize` and :func:`splice_fleet` take for ``task``: its bins per angle on
    the paper's grid, else its encoding's neighbourhood."""
    return int(task.n_bins) if task.encoding.default else task.encoding.neighbourhood(task)


def generalize(traces: np.ndarray, fraction: float, n_bins: int | np.ndarray) -> np.ndarray:
    """Traces (..., S) with each cell's 8 grid neighbours moved by ``fraction`` of its trace:
    e'_l = e_l + fraction * sum of e_n over the neighbours n of l (the paper's "combine
    splicing with generalization", Sec. 4)."""
    nb = grid_neighbourhood(n_bins)[1:]
    padded = np.concatenate([traces, np.zeros((*traces.shape[:-1], 1))], axis=-1)  # index -1 reads 0
    return traces + fraction * padded[..., nb].sum(axis=-2)


@functools.lru_cache(maxsize=16)
def build_similarity(task, population: int, scale: float) -> np.ndarray:
    """(P, P) donor weights exp(-distance / scale) between robots i and d, the distance between
    their builds (:meth:`memetic_mj.config.Fleet.builds`) relative to the model's values."""
    from memetic_mj.rig.geometry import fleet_builds, load_geometry

    g = load_geometry(str(task.model_file))
    model = np.array([g.wheelbase_m, g.hitch_offset_m, g.trailer_length_m])
    rel = fleet_builds(task)[np.arange(population) % task.fleet.size] / model
    dist = np.linalg.norm(rel[:, None, :] - rel[None, :, :], axis=-1)
    return np.exp(-dist / scale)


def _regions(copied: np.ndarray, donors: np.ndarray, nb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """'region' splicing: each copied cell's donor reaches its neighbourhood ``nb`` (offsets x
    cells) too; a cell claimed by several regions takes the nearest centre's donor, in
    :data:`_OFFSETS`' order. Returns (copied, donors) over every cell."""
    source = np.full(copied.shape, -1, dtype=np.int64)
    for o in range(len(nb)):
        centre = nb[_OPPOSITE[o]]  # the centre whose region reaches each cell at offset o
        ok = centre >= 0
        take = np.zeros(copied.shape, dtype=bool)
        take[..., ok] = copied[..., centre[ok]]
        take &= source < 0
        cand = np.zeros(copied.shape, dtype=np.int64)
        cand[..., ok] = donors[..., centre[ok]]
        source = np.where(take, cand, source)
    return source >= 0, np.maximum(source, 0)


def splice_fleet(
    rng: Rng,
    tables: np.ndarray,
    scores: np.ndarray,
    view_tables: np.ndarray,
    view_scores: np.ndarray,
    failed: np.ndarray,
    hears: np.ndarray,
    mc: MemeticConfig,
    comms,
    n_bins: int | np.ndarray,
    similarity: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Splicing on a fleet that communicates imperfectly, with the splicing variants: for the
    imitators' own ``tables``/``scores`` (R, Q, L) after their direct updates, whose donors offer
    ``view_tables``/``view_scores`` (R, P, L), ``failed`` (R, Q), ``hears`` (R, Q, P) whom each
    imitator hears and ``similarity`` (R, Q, P) extra donor weights (or None). Returns (new
    tables, new scores, the copied loci (R, Q, L)).

    Per locus: keep with probability max(s, 0) (own score); else a donor among those heard,
    with probability proportional to (its max(s, 0) + bonus) x its weight; copy only if the
    donor's score exceeds ``donor_threshold``; 'region' splicing copies the donor's 3 x 3
    neighbourhood of the cell too (a cell claimed by several regions takes the nearest centre's
    donor, in :data:`_OFFSETS`' order); then at most ``bandwidth`` copies per imitator, and
    each is lost with probability ``loss``. Draws per run: L retention, L donor uniforms per
    imitator; then L priority uniforms (a bandwidth) and L loss uniforms (a loss)."""
    r, q, n_loci = tables.shape
    p = view_tables.shape[1]
    retain = uniform(rng, (r, q, n_loci)) < np.maximum(scores, 0.0)
    replace = np.asarray(failed, bool)[..., None] & ~retain
    u = uniform(rng, (r, q, n_loci))
    weight = hears.astype(float) if similarity is None else hears * similarity
    donors = np.zeros((r, q, n_loci), dtype=np.int64)
    rr, qq, ll = np.nonzero(replace)
    cum = np.cumsum((np.maximum(view_scores[rr, :, ll], 0.0) + mc.allele_bonus) * weight[rr, qq, :], axis=1)
    at = np.arange(len(rr))
    donors[rr, qq, ll] = np.minimum(count_at_most(cum[:, :, None], at, np.zeros_like(at), u[rr, qq, ll] * cum[:, -1]), p - 1)
    runs = np.arange(r)[:, None, None]
    loci = np.arange(n_loci)
    copied = replace & (np.maximum(view_scores[runs, donors, loci], 0.0) > mc.donor_threshold)
    if mc.splicing == "region":
        copied, donors = _regions(copied, donors, grid_neighbourhood(n_bins))
    if comms.bandwidth:
        from memetic_mj.learners.comms import priority_cap

        copied = priority_cap(rng, copied, comms.bandwidth)
    if comms.loss:
        copied &= uniform(rng, (r, q, n_loci)) >= comms.loss
    at_donor = (runs, donors, loci)
    new_tables = np.where(copied, view_tables[at_donor], tables).astype(tables.dtype)
    return new_tables, imitated_scores(mc.imitated_score, copied, scores, view_scores, at_donor), copied


def choose_donors(rng: Rng, scores: np.ndarray, bonus: float, where: np.ndarray | None = None) -> np.ndarray:
    """For every (run, individual, locus), a donor index drawn over the run's individuals with
    probability proportional to the donor's score at that locus + ``bonus``. (R, P, L) -> (R, P, L).

    A uniform is drawn for every entry either way (the draw order never changes); with
    ``where`` (a mask of the same shape) donors are worked out only there (0 elsewhere)."""
    w = np.maximum(scores, 0.0) + bonus  # scores are >= 0 unless imitation precedes the flip
    cum = np.cumsum(w, axis=1)  # over donors
    u = uniform(rng, scores.shape) * cum[:, -1:, :]
    if where is None:
        donors = (cum[:, None, :, :] <= u[:, :, None, :]).sum(axis=2)
    else:
        donors = np.zeros(scores.shape, dtype=np.int64)
        r, i, loc = np.nonzero(where)
        donors[r, i, loc] = count_at_most(cum, r, loc, u[r, i, loc])
    return np.minimum(donors, scores.shape[1] - 1)


def count_at_most(cum: np.ndarray, runs: np.ndarray, loci: np.ndarray, u: np.ndarray) -> np.ndarray:
    """For each j, how many donors d have ``cum[runs[j], d, loci[j]] <= u[j]`` (the roulette's
    pick): ``(cum[runs, :, loci] <= u[:, None]).sum(axis=1)``, without that (n, P) array."""
    out = np.empty(len(u), dtype=np.int64)
    _count_at_most_kernel(np.ascontiguousarray(cum, dtype=float), runs.astype(np.int64), loci.astype(np.int64), u, out)
    return out


def _count_at_most_kernel(cum, runs, loci, u, out):  # pragma: no cover - compiled
    for j in range(u.shape[0]):
        r, loc, x = runs[j], loci[j], u[j]
        c = 0
        for d in range(cum.shape[1]):
            if cum[r, d, loc] <= x:
                c += 1
        out[j] = c


_count_at_most_kernel = compiled(_count_at_most_kernel)


def splice(rng: Rng, tables: np.ndarray, scores: np.ndarray, failed: np.ndarray, bonus: float):
    """Splicing for the ``failed`` (R, P) individuals, locus by locus: keep the allele with
    probability max(s, 0), else copy the allele of a donor drawn with probability proportional
    to its max(s, 0) + ``bonus``. Returns (new tables, the replaced loci, the index of each
    locus's donor into (R, P, L) arrays)."""
    retain = uniform(rng, scores.shape) < np.maximum(scores, 0.0)
    replace = failed[..., None] & ~retain
    donors = choose_donors(rng, scores, bonus, where=replace)
    r, _, n_loci = tables.shape
    at_donor = (np.arange(r)[:, None, None], donors, np.arange(n_loci)[None, None, :])
    new_tables = np.where(replace, tables[at_donor], tables).astype(tables.dtype)
    return new_tables, replace, at_donor


def learn_and_imitate(rng: Rng, tables, scores, runs, traces, feedback, failed, cfg: MemeticConfig) -> None:
    """The paper's generational update of runs ``runs`` in place, in one compiled pass: Eq. 3
    with the flip (:func:`memetic_mj.engine.eligibility.apply_feedback`), then :func:`imitate`
    for the ``failed`` (n, P), with the same draws and the same bits. ``tables``/``scores``: every
    run's (R, P, L) state arrays; ``traces`` (n, P, L) and ``feedback`` (n, P) of runs ``runs``
    (distinct rows)."""
    n, p, n_loci = traces.shape
    u = uniform_in_turn(rng, n, (p * n_loci, p * n_loci)).reshape(n, 2, p, n_loci)  # retention, then donor uniforms
    _learn_and_imitate_kernel(
        tables, scores, np.asarray(runs, np.int64), np.ascontiguousarray(traces, float),
        np.ascontiguousarray(feedback, float), np.ascontiguousarray(failed, np.bool_), u, float(cfg.allele_bonus),
        IMITATED_SCORES.index(cfg.imitated_score), np.empty((p, n_loci), tables.dtype), np.empty((p, n_loci)), np.empty(p),
    )  # fmt: skip


def _learn_and_imitate_kernel(  # pragma: no cover - compiled
    tables, scores, runs, traces, feedback, failed, u, bonus, mode, own_t, own_s, cum
):
    p, n_loci = tables.shape[1], tables.shape[2]
    for j in range(runs.shape[0]):
        r = runs[j]
        for q in range(p):  # Eq. 3 and the flip, for the whole run first: the donors' new alleles
            f = feedback[j, q]
            for loc in range(n_loci):
                s = scores[r, q, loc] + traces[j, q, loc] * f
                own_t[q, loc] = 1 - tables[r, q, loc] if s < 0 else tables[r, q, loc]
                own_s[q, loc] = min(abs(s), 1.0)
        for loc in range(n_loci):
            c = 0.0
            for d in range(p):  # the roulette over donors: the cumulative sum, in donor order
                c += max(own_s[d, loc], 0.0) + bonus
                cum[d] = c
            for q in range(p):
                tables[r, q, loc], scores[r, q, loc] = own_t[q, loc], own_s[q, loc]
                if not failed[j, q] or u[j, 0, q, loc] < max(own_s[q, loc], 0.0):
                    continue  # succeeded, or kept its allele
                d = roulette_pick(cum, u[j, 1, q, loc] * c)  # the donor
                tables[r, q, loc] = own_t[d, loc]
                if mode == 1:
                    scores[r, q, loc] = own_s[d, loc]
                elif mode == 2:
                    scores[r, q, loc] = 0.0


_learn_and_imitate_kernel = compiled(_learn_and_imitate_kernel)


def imitate(
    rng: Rng, tables: np.ndarray, scores: np.ndarray, failed: np.ndarray, cfg: MemeticConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Imitation by splicing for the ``failed`` (R, P) individuals; returns new (tables, scores)."""
    new_tables, replace, at_donor = splice(rng, tables, scores, failed, cfg.allele_bonus)
    return new_tables, imitated_scores(cfg.imitated_score, replace, scores, scores, at_donor)


def imitated_scores(mode: str, replaced: np.ndarray, own: np.ndarray, donors: np.ndarray, at_donor) -> np.ndarray:
    """The imitator's scores after splicing, by ``imitated_score`` ``mode``: its ``own`` ('keep'),
    the donor's (``donors[at_donor]``) at each ``replaced`` locus ('donor'), or 0 there ('reset')."""
    if mode == "keep":
        return own
    if mode == "donor":
        return np.where(replaced, donors[at_donor], own)
    return np.where(replaced, 0.0, own)


def imitate_before_flip(
    rng: Rng, tables: np.ndarray, signed: np.ndarray, failed: np.ndarray, cfg: MemeticConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Imitation from the ``signed`` scores (after s += e f, before the flip; see the module
    doc); returns new (tables, scores)."""
    new_tables, replace, at_donor = splice(rng, tables, signed, failed, cfg.allele_bonus)
    mag = np.minimum(np.abs(signed), 1.0)
    if cfg.imitated_score == "keep":
        at_copy = mag
    elif cfg.imitated_score == "donor":
        at_copy = np.minimum(np.maximum(signed[at_donor], 0.0), 1.0)
    else:
        at_copy = np.zeros_like(mag)
    return new_tables, np.where(replace, at_copy, mag)


def splice_robot(
    rng: Rng, tables: np.ndarray, scores: np.ndarray, runs: np.ndarray, robots: np.ndarray, failed: np.ndarray, bonus: float
):
    """Splicing for robot ``robots[i]`` of run ``runs[i]`` if ``failed[i]``, from the population
    as it stands in ``tables``/``scores`` (all runs' (R, P, L) arrays, the imitator's row as it
    sees its own scores): keep each allele with probability max(s, 0), else copy the allele of a
    donor drawn over the run's robots with probability proportional to max(s, 0) + ``bonus`` at
    that locus. Returns (the robot's new table (n, L), the replaced loci (n, L), each replaced
    locus's donor (n, L); 0 elsewhere)."""
    n, (p, n_loci) = len(runs), tables.shape[1:]
    own = scores[runs, robots]
    u = uniform(rng, (n, 2, n_loci))  # L retention uniforms, then L donor uniforms, in one call
    retain = u[:, 0] < np.maximum(own, 0.0)
    replace = np.asarray(failed, bool)[:, None] & ~retain
    u = u[:, 1]
    donors = np.zeros((n, n_loci), dtype=np.int64)
    i, loc = np.nonzero(replace)
    cum = np.cumsum(np.maximum(scores[runs[i], :, loc], 0.0) + bonus, axis=1)  # (replaced loci, P)
    at = np.arange(len(i))
    donors[i, loc] = np.minimum(count_at_most(cum[:, :, None], at, np.zeros_like(at), u[i, loc] * cum[:, -1]), p - 1)
    new = tables[runs, robots].copy()
    new[i, loc] = tables[runs[i], donors[i, loc], loc]
    return new, replace, donors


IMITATED_SCORES = ("keep", "donor", "reset")


def _async_events(clock, population, settings):  # pragma: no cover - compiled
    """:meth:`Memetic.tell_robots` (the paper's splicing; ``mode`` indexes
    :data:`IMITATED_SCORES`) then :meth:`Memetic.ask_robots` for every event that may go
    (:class:`~memetic_mj.learners.base.EventClock`), run by run, with the draws of
    :func:`splice_robot` and :func:`~memetic_mj.rig.task.sample_start` in their order;
    ``traces`` (R x P, L): each robot's last trial's final traces. In bundles: ``clock``
    (:meth:`EventClock.bundle`), ``population`` (tables, scores), ``settings`` (before_flip,
    mode, bonus, goal_scale, hitch_scale)."""
    key, pending, outcome, _, step, began, steps, _, u, pos, fill, starved = clock[:12]
    out_run, out_robot, out_goal, out_hitch, out_tables, n_out, traces = clock[12:]
    tables, scores = population
    before_flip, mode, bonus, goal_scale, hitch_scale = settings
    r, p, n_loci = tables.shape
    draws = 2 * n_loci + 2
    cum = np.empty(p)
    replaced = np.zeros(n_loci, np.bool_)
    donor = np.zeros(n_loci, np.int64)
    new_score = np.empty(n_loci)
    events = 0
    for run in range(r):
        while True:
            i, first_key = next_event(key, pending, run)
            if i < 0:
                break
            if fill[run] - pos[run] < draws:
                starved[run] = True
                break
            end, s = first_key // p, step[run, i]
            success = outcome[(run * steps + s) * p + i] == 1
            f = 1.0 if success else -1.0
            row = run * p + i
            for locus in range(n_loci):  # the direct update (Eq. 3), or the signed scores
                sv = scores[run, i, locus] + traces[row, locus] * f
                if before_flip:
                    scores[run, i, locus] = sv
                else:
                    if sv < 0:
                        tables[run, i, locus] = 1 - tables[run, i, locus]
                    scores[run, i, locus] = min(abs(sv), 1.0)
            at = pos[run]
            for locus in range(n_loci):  # splicing: L retention uniforms, then L donor uniforms
                replaced[locus] = not success and not (u[run, at + locus] < max(scores[run, i, locus], 0.0))
                if replaced[locus]:  # (donor[] is read at the replaced loci only)
                    total = 0.0
                    for d in range(p):
                        total += max(scores[run, d, locus], 0.0) + bonus
                        cum[d] = total
                    x = u[run, at + n_loci + locus] * total
                    c = 0
                    for d in range(p):
                        c += cum[d] <= x
                    donor[locus] = min(c, p - 1)
            at += 2 * n_loci
            for locus in range(n_loci):
                own = min(abs(scores[run, i, locus]), 1.0)
                if replaced[locus] and mode == 1:
                    own = min(max(scores[run, donor[locus], locus], 0.0), 1.0)
                elif replaced[locus] and mode == 2:
                    own = 0.0
                new_score[locus] = own
            for locus in range(n_loci):
                if replaced[locus]:
                    tables[run, i, locus] = tables[run, donor[locus], locus]
                scores[run, i, locus] = new_score[locus]
            events += 1
            pos[run] = end_event(
                key, pending, step, began, run, i, end, steps, u, at, out_run, out_robot, out_goal, out_hitch, out_tables,
                n_out, tables[run, i], goal_scale, hitch_scale,
            )  # fmt: skip
    return events


_async_events = compiled(_async_events)


@dataclass(frozen=True)
class MemeticState(State):
    """Each run's population: tables (R, P, S) and scores (R, P, S); with a latency
    (``comms.latency``), what each robot offered its last L trials ago (a
    :class:`~memetic_mj.learners.comms.History`, filled before the first trial is learned from)."""

    tables: np.ndarray
    scores: np.ndarray
    history: object | None = None


class Memetic(Learner):
    """Per step (a generation): one trial for each individual, the direct-experience update for
    all, then imitation by the failed. Best individual: the highest total score (ties to the
    lowest index)."""

    name = "memetic"
    title = "memetic learning (splicing)"
    sections = ("rl", "memetic", "comms")
    warm_keys = ("tables", "scores")
    default_trials = 500
    options = {"population": ("memetic", "population"), "schedule": ("memetic", "schedule")}

    def schedule(self, cfg):
        return cfg.memetic.schedule

    def population(self, cfg):
        return cfg.memetic.population

    vote_key = "scores"

    def trace_config(self, cfg):
        return cfg.rl

    def init(self, cfg, rngs, steps):
        from memetic_mj.learners.comms import History

        r, p, s = len(rngs), cfg.memetic.population, cfg.task.n_states
        history = History(np.zeros((r, p, s), np.int8), np.zeros((r, p, s)), cfg.comms.latency) if cfg.comms.latency else None
        return MemeticState(random_tables(rngs, (r, p, s)), np.zeros((r, p, s)), history)

    def ask(self, cfg, state, runs, rngs):
        goal, hitch = sample_start(rngs, (len(runs), cfg.memetic.population), cfg.task)
        return Ask(goal, hitch, state["tables"][runs])

    def tell(self, cfg, state, runs, rngs, told: Told, last):
        mc = cfg.memetic
        if mc.variant or not cfg.comms.default:
            robots = np.broadcast_to(np.arange(mc.population), (len(runs), mc.population))
            return self._learn_in_fleet(cfg, state, runs, robots, rngs, told.traces, told.feedback, ~told.success)
        if not mc.imitate_before_flip:  # apply_feedback, then imitate: one compiled pass
            learn_and_imitate(rngs, state["tables"], state["scores"], runs, told.traces, told.feedback, ~told.success, mc)
            return
        signed = state["scores"][runs] + told.traces * np.asarray(told.feedback, float)[..., None]
        state["tables"][runs], state["scores"][runs] = imitate_before_flip(rngs, state["tables"][runs], signed, ~told.success, mc)

    def ask_robots(self, cfg, state, runs, robots, rngs):
        goal, hitch = sample_start(rngs, (len(runs), 1), cfg.task)
        return Ask(goal, hitch, state["tables"][runs, robots][:, None])

    def _learn_in_fleet(self, cfg, state, runs, robots, rngs, traces, feedback, failed):
        """The direct update and splicing of robots ``robots`` (n, Q) of ``runs`` (n,) with the
        fleet's communication (``[comms]``) and the splicing variants (:func:`splice_fleet`):
        traces (n, Q, S), feedback and failed (n, Q). Draws per run: the 'random' topology's
        hearing uniforms, then :func:`splice_fleet`'s."""
        from memetic_mj.learners.comms import hearing

        mc, comms, n_bins = cfg.memetic, cfg.comms, task_neighbourhood(cfg.task)
        tables, scores = state["tables"], state["scores"]
        rows = (np.broadcast_to(runs[:, None], robots.shape), robots)
        own_t, own_s = tables[rows], scores[rows]
        view = None
        if comms.latency:
            history = state["history"]
            if not history.begun:  # what every robot had before its first trial (a warm start's tables)
                history.begin(tables, scores)
            history.push(*rows, own_t, own_s)  # what the told robots had before this trial
            view = history.view(runs)
        if mc.generalization:
            traces = generalize(traces, mc.generalization, n_bins)
        new_s, new_t = apply_feedback(own_s, own_t, traces, feedback)
        tables[rows], scores[rows] = new_t, new_s
        view_t, view_s = view if view is not None else (tables[runs], scores[runs])
        hears = hearing(rngs, comms, len(runs), mc.population, robots)
        sim = build_similarity(cfg.task, mc.population, mc.build_scale)[robots] if mc.build_scale else None
        tables[rows], scores[rows], _ = splice_fleet(rngs, new_t, new_s, view_t, view_s, failed, hears, mc, comms, n_bins, sim)

    def tell_robots(self, cfg, state, runs, robots, rngs, told: Told, last):
        mc, tables, scores = cfg.memetic, state["tables"], state["scores"]
        traces, f, failed = told.traces[:, 0], told.feedback[:, 0], ~told.success[:, 0]
        if mc.variant or not cfg.comms.default:
            return self._learn_in_fleet(cfg, state, runs, robots[:, None], rngs, traces[:, None], f[:, None], failed[:, None])
        if mc.imitate_before_flip:
            signed = scores[runs, robots] + traces * f[:, None]
            scores[runs, robots] = signed  # the imitator sees its signed scores
        else:
            scores[runs, robots], tables[runs, robots] = apply_feedback(scores[runs, robots], tables[runs, robots], traces, f)
        new, replace, donors = splice_robot(rngs, tables, scores, runs, robots, failed, mc.allele_bonus)
        own = np.minimum(np.abs(scores[runs, robots]), 1.0)
        if mc.imitated_score == "keep":
            at_copy = own
        elif mc.imitated_score == "donor":
            at_copy = np.minimum(np.maximum(scores[runs[:, None], donors, np.arange(donors.shape[1])], 0.0), 1.0)
        else:
            at_copy = np.zeros_like(own)
        scores[runs, robots] = np.where(replace, at_copy, own)
        tables[runs, robots] = new

    def compiled_events(self, cfg):
        mc = cfg.memetic
        if mc.variant or not cfg.comms.default:
            return None  # the fleet's communication and the splicing variants: tell_robots per pass

        # the settings, once: handle is called on every pass of the schedule (with this cfg)
        settings = (
            mc.imitate_before_flip, IMITATED_SCORES.index(mc.imitated_score), float(mc.allele_bonus),
            float(np.radians(cfg.task.start_goal_angle_deg)), float(np.radians(cfg.task.start_hitch_angle_deg)),
        )  # fmt: skip

        def handle(cfg, state, c: EventClock) -> int:
            return _async_events(c.bundle(), (state["tables"], state["scores"]), settings)

        return 2 * cfg.task.n_states + 2, handle

    def policies(self, cfg, state):
        tables, scores = state["tables"], state["scores"]
        best = tables[np.arange(len(tables)), scores.sum(axis=2).argmax(axis=1)]
        return {"tables": tables, "scores": scores, "best": best}


LEARNER = Memetic()
