"""Genetic algorithm (Hougen et al., Sec. 3.1.2), as small pure operators over (runs, pop, loci).

Each policy table is a chromosome of 64 binary alleles (0 = left, 1 = right). Per generation:
fitness = successes over k trials + 0.25; the best 10% (5 of 50) are copied unchanged (ties
broken at random); the other 90% are produced as two-offspring pairs from two parents chosen by
proportional (roulette-wheel) selection, two-point crossover, then mutation flipping each locus
with probability 0.2%. 45 offspring need 23 pairs: the last pair's second child is dropped.

Without generations (``schedule = "async"``, Sec. 4: a steady-state GA): a robot's fitness is
the successes of its most recent evaluation of k trials + 0.25. When robot i completes an
evaluation it is ranked with its new fitness among the robots that have a fitness, and the
rule ``steady_state`` decides whether it keeps its table:

- ``"matched"`` (the default; the paper's GA on another schedule): exactly round(0.1 P) robots
  are elites, the top ranks by current fitness with ties broken by uniforms from the run's own
  stream; robot i keeps its table if it holds one of those ranks. Otherwise it is replaced by
  one child: two parents by roulette on the current fitnesses, two-point crossover (the child
  takes the first parent's loci outside the cut and the second's inside), then mutation. The
  untested child carries no fitness: it is out of the ranking and the roulette until its own
  evaluation ends.
- ``"keep_if_top"`` (the second wave's rule, kept as a named variant): robot i keeps its table
  when fewer than round(0.1 P) robots have a strictly higher fitness, so every robot tied at the
  top is kept (with k = 1, every robot whose last trial succeeded: the effective elitism is the
  success rate), and a replaced robot keeps its predecessor's fitness until its child is tested.

Robots that have not completed an evaluation yet have no fitness and are left out of both the
ranking and the roulette; robot i itself is in both with its new fitness. A robot's last
evaluation is not followed by a replacement (as the last generation is not).

Every operator takes an explicit generator (``numpy.random.Generator`` or per-run
:class:`~memetic_mj.rng.RunRngs`) and only draws uniforms from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from memetic_mj.config import ConfigError, check, check_range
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

STEADY_STATE_RULES = ("matched", "keep_if_top")


@dataclass(frozen=True)
class GAConfig:
    """Genetic algorithm (Sec. 3.1.2); TOML section [ga]."""

    population: int = 50
    """Individuals per run."""
    fitness_trials: int = 1
    """k: trials per fitness evaluation (the paper compares 1, 5 and 10)."""
    fitness_bonus: float = 0.25
    """Added to every fitness before proportional selection."""
    elite_fraction: float = 0.1
    """Fraction of the population copied unchanged (rounded to the nearest individual)."""
    mutation_rate: float = 0.002
    """Per-locus probability of flipping the allele after crossover."""
    schedule: str = field(default="generational", metadata={"omit_if_default": True, "choices": SCHEDULES})
    """'generational' (the paper's) or 'async' (steady state: each robot is replaced as its own
    evaluation ends, Sec. 4)."""
    steady_state: str = field(default="matched", metadata={"omit_if_default": True, "choices": STEADY_STATE_RULES})
    """The async schedule's replacement rule (module doc): 'matched' (exactly round(elite_fraction x
    population) elites by current fitness; an untested child has no fitness) or 'keep_if_top'
    (the second wave's rule: every robot with fewer than that many strictly fitter is kept)."""

    def validate(self) -> GAConfig:
        check_range("ga.population", self.population, 2, 100_000, integer=True)
        check_range("ga.fitness_trials", self.fitness_trials, 1, 100_000, integer=True)
        check_range("ga.fitness_bonus", self.fitness_bonus, 0, 1e6, lo_open=True)
        check_range("ga.elite_fraction", self.elite_fraction, 0, 1, hi_open=True)
        check_range("ga.mutation_rate", self.mutation_rate, 0, 1)
        check(self.schedule in SCHEDULES, f"ga.schedule must be one of {', '.join(SCHEDULES)}, got {self.schedule!r}")
        check(
            self.steady_state in STEADY_STATE_RULES,
            f"ga.steady_state must be one of {', '.join(STEADY_STATE_RULES)}, got {self.steady_state!r}",
        )
        return self


def proportional_select(rng: Rng, weights: np.ndarray, m: int) -> np.ndarray:
    """Indices (R, m) drawn with probability proportional to ``weights`` (R, P) (> 0)."""
    cum = np.cumsum(weights, axis=-1)
    u = uniform(rng, (weights.shape[0], m)) * cum[:, -1:]
    idx = (cum[:, None, :] <= u[:, :, None]).sum(axis=-1)
    return np.minimum(idx, weights.shape[1] - 1)


def select_elites(rng: Rng, fitness: np.ndarray, n_elite: int) -> np.ndarray:
    """Indices (R, n_elite) of the fittest individuals, ties broken uniformly at random."""
    if n_elite == 0:
        return np.zeros((fitness.shape[0], 0), dtype=np.int64)
    tie = uniform(rng, fitness.shape)
    order = np.lexsort((tie, -fitness), axis=-1)
    return order[:, :n_elite]


def crossover_points(rng: Rng, shape: tuple[int, ...], n_loci: int) -> tuple[np.ndarray, np.ndarray]:
    """Two distinct cut points 1 <= a < b <= n_loci - 1 per pair, uniformly over such pairs."""
    u = uniform(rng, (*shape, 2))
    a = np.floor(u[..., 0] * (n_loci - 1)).astype(np.int64) + 1
    b = np.floor(u[..., 1] * (n_loci - 2)).astype(np.int64) + 1
    b = np.where(b >= a, b + 1, b)
    return np.minimum(a, b), np.maximum(a, b)


def two_point_crossover(p1: np.ndarray, p2: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Children of parents (..., L): the loci in [a, b) are swapped between them."""
    loci = np.arange(p1.shape[-1])
    mid = (loci >= a[..., None]) & (loci < b[..., None])
    return np.where(mid, p2, p1), np.where(mid, p1, p2)


def mutate(rng: Rng, tables: np.ndarray, rate: float) -> np.ndarray:
    """Flip each allele independently with probability ``rate``."""
    flip = uniform(rng, tables.shape) < rate
    return np.where(flip, 1 - tables, tables).astype(tables.dtype)


def n_elites(cfg: GAConfig) -> int:
    return int(round(cfg.elite_fraction * cfg.population))


def next_generation(rng: Rng, tables: np.ndarray, fitness: np.ndarray, cfg: GAConfig) -> np.ndarray:
    """One GA generation: (R, P, L) tables and (R, P) fitness -> the next (R, P, L) tables."""
    r, p, n_loci = tables.shape
    ne = n_elites(cfg)
    n_children = p - ne
    n_pairs = (n_children + 1) // 2
    runs = np.arange(r)[:, None]
    elite = tables[runs, select_elites(rng, fitness, ne)]
    parents = proportional_select(rng, fitness, 2 * n_pairs).reshape(r, n_pairs, 2)
    a, b = crossover_points(rng, (r, n_pairs), n_loci)
    c1, c2 = two_point_crossover(tables[runs, parents[..., 0]], tables[runs, parents[..., 1]], a, b)
    children = np.stack([c1, c2], axis=2).reshape(r, 2 * n_pairs, n_loci)[:, :n_children]
    children = mutate(rng, children, cfg.mutation_rate)
    return np.concatenate([elite, children], axis=1)


def next_generation_in_place(rng: Rng, tables: np.ndarray, runs: np.ndarray, fitness: np.ndarray, cfg: GAConfig) -> None:
    """:func:`next_generation` for runs ``runs`` (distinct rows of every run's (R, P, L)
    ``tables``, written in place), from their (n, P) ``fitness``, in one compiled pass: the same
    draws and the same tables."""
    n, (p, n_loci) = len(runs), tables.shape[1:]
    ne = n_elites(cfg)
    n_children = p - ne
    n_pairs = (n_children + 1) // 2
    sizes = (p if ne else 0, 2 * n_pairs, 2 * n_pairs, n_children * n_loci)  # ties, parents, cuts, mutation
    u = uniform_in_turn(rng, n, sizes)
    _next_generation_kernel(
        tables, np.asarray(runs, np.int64), np.ascontiguousarray(fitness, float), u, ne, n_pairs, float(cfg.mutation_rate),
        np.empty((p, n_loci), tables.dtype), np.empty(p), np.zeros(p, np.bool_), np.empty(ne, np.int64),
        np.empty(2, np.int64),
    )  # fmt: skip


def _next_generation_kernel(tables, runs, fitness, u, ne, n_pairs, rate, old, cum, taken, elite, par):  # pragma: no cover
    p, n_loci = tables.shape[1], tables.shape[2]
    n_children = p - ne
    for j in range(runs.shape[0]):
        r = runs[j]
        old[:, :] = tables[r]
        tie = u[j, :p]
        at = p if ne else 0
        taken[:] = False
        for e in range(ne):  # select_elites: by fitness, then the tie uniform, then the index (lexsort)
            best = -1
            for i in range(p):
                if taken[i]:
                    continue
                if best < 0 or fitness[j, i] > fitness[j, best] or (fitness[j, i] == fitness[j, best] and tie[i] < tie[best]):
                    best = i
            taken[best] = True
            elite[e] = best
        for e in range(ne):
            tables[r, e, :] = old[elite[e]]
        c = 0.0
        for i in range(p):  # proportional_select's cumulative fitness
            c += fitness[j, i]
            cum[i] = c
        cuts = at + 2 * n_pairs
        mut = cuts + 2 * n_pairs
        for k in range(n_pairs):
            for h in range(2):
                par[h] = roulette_pick(cum, u[j, at + 2 * k + h] * c)
            a = int(math.floor(u[j, cuts + 2 * k] * (n_loci - 1))) + 1  # crossover_points
            b = int(math.floor(u[j, cuts + 2 * k + 1] * (n_loci - 2))) + 1
            if b >= a:
                b += 1
            lo_cut, hi_cut = min(a, b), max(a, b)
            for h in range(2):  # the pair's two children, the second left out past the population
                child = 2 * k + h
                if child >= n_children:
                    break
                for loc in range(n_loci):
                    swapped = loc >= lo_cut and loc < hi_cut  # two_point_crossover: [a, b) from the other parent
                    t = old[par[1 - h] if swapped else par[h], loc]
                    if u[j, mut + child * n_loci + loc] < rate:  # mutate
                        t = 1 - t
                    tables[r, ne + child, loc] = t


_next_generation_kernel = compiled(_next_generation_kernel)


def neighbourhood_generation(rng: Rng, tables: np.ndarray, fitness: np.ndarray, hears: np.ndarray, cfg: GAConfig) -> np.ndarray:
    """One generation of the neighbourhood GA: robot i's next table is its own if it is among
    the max(1, round(elite_fraction x |N(i)|)) fittest of the robots it hears N(i) (itself
    included; ties by uniforms), else one child of two parents drawn by roulette among N(i),
    two-point crossover (the first child) and mutation. With everyone heard this is the paper's
    GA in distribution (5 elites of 50; each child is a pair's first child), though not in its
    draws. ``hears`` (R, P, P). Draws per run: P tie uniforms, 2P parent, 2P cut, P L mutation."""
    r, p, n_loci = tables.shape
    tie = uniform(rng, (r, p))
    f_i, f_d = fitness[:, :, None], fitness[:, None, :]
    beats = (f_d > f_i) | ((f_d == f_i) & (tie[:, None, :] < tie[:, :, None]))  # [r, i, d]: d ranks above i
    n_local = np.maximum(1, np.round(cfg.elite_fraction * hears.sum(axis=2)))
    elite = (beats & hears).sum(axis=2) < n_local
    cum = np.cumsum(np.where(hears, fitness[:, None, :], 0.0), axis=2)  # roulette over the heard
    u = uniform(rng, (r, p, 2)) * cum[:, :, -1:]
    parents = np.minimum((cum[:, :, None, :] <= u[..., None]).sum(axis=3), p - 1)
    a, b = crossover_points(rng, (r, p), n_loci)
    runs = np.arange(r)[:, None]
    child, _ = two_point_crossover(tables[runs, parents[..., 0]], tables[runs, parents[..., 1]], a, b)
    child = mutate(rng, child, cfg.mutation_rate)
    return np.where(elite[..., None], tables, child)


def steady_state_replace(
    rng: Rng, tables: np.ndarray, fitness: np.ndarray, evaluated: np.ndarray, robots: np.ndarray, cfg: GAConfig
) -> tuple[np.ndarray, np.ndarray]:
    """The steady-state step (module doc, rule ``cfg.steady_state``) for robot ``robots[r]`` of
    each run r, which has just completed an evaluation: ``tables`` (R, P, L), current ``fitness``
    (R, P) (the robot's new one included) and ``evaluated`` (R, P), which robots have a fitness.
    Returns the robot's next table (R, L) and whether it was kept as an elite (R,). Draws, per
    run: 'matched' P tie-breaking uniforms first, then (both rules) 2 + 2 + L."""
    r, p, n_loci = tables.shape
    rows = np.arange(r)
    if cfg.steady_state == "matched":
        tie = uniform(rng, (r, p))
        order = np.lexsort((tie, -np.where(evaluated, fitness, -np.inf)), axis=-1)
        elite = (order[:, : n_elites(cfg)] == robots[:, None]).any(axis=1)
    else:
        own = fitness[rows, robots]
        higher = ((fitness > own[:, None]) & evaluated).sum(axis=1)
        elite = higher < n_elites(cfg)
    parents = proportional_select(rng, np.where(evaluated, fitness, 0.0), 2)
    a, b = crossover_points(rng, (r,), n_loci)
    child, _ = two_point_crossover(tables[rows, parents[:, 0]], tables[rows, parents[:, 1]], a, b)
    child = mutate(rng, child, cfg.mutation_rate)
    return np.where(elite[:, None], tables[rows, robots], child), elite


def _steady_state_events(clock, population, settings):  # pragma: no cover - compiled
    """:meth:`GA.tell_robots` then :meth:`GA.ask_robots` for every event that may go
    (:class:`~memetic_mj.learners.base.EventClock`), run by run, with the draws of
    :func:`steady_state_replace` and :func:`~memetic_mj.rig.task.sample_start` in their order.
    In bundles: ``clock`` (:meth:`EventClock.bundle`), ``population`` (tables, fitness,
    evaluated), ``settings`` (n_elite, matched, bonus, rate, goal_scale, hitch_scale)."""
    key, pending, outcome, length, step, began, steps, k, u, pos, fill, starved = clock[:12]
    out_run, out_robot, out_goal, out_hitch, out_tables, n_out, _ = clock[12:]
    tables, fitness, evaluated = population
    n_elite, matched, bonus, rate, goal_scale, hitch_scale = settings
    r, p, n_loci = tables.shape
    draws = (p if matched else 0) + 4 + n_loci + 2 * k
    cum = np.empty(p)
    child = np.empty(n_loci, tables.dtype)
    events = 0
    for run in range(r):
        while True:
            first, first_key = next_event(key, pending, run)
            if first < 0:
                break
            if fill[run] - pos[run] < draws:
                starved[run] = True
                break
            i, end = first, first_key // p
            s = step[run, i]
            base = ((run * steps + s) * p + i) * k
            wins = 0
            for j in range(k):
                if outcome[base + j] == 1:
                    wins += 1
            fitness[run, i] = wins + bonus
            evaluated[run, i] = True
            at = pos[run]
            own = fitness[run, i]
            if matched:  # rank by (-fitness, tie uniform, index) among the evaluated: lexsort's order
                tie_i = u[run, at + i]
                ahead = 0
                for j in range(p):
                    if evaluated[run, j] and j != i:
                        f = fitness[run, j]
                        if f > own or (f == own and (u[run, at + j] < tie_i or (u[run, at + j] == tie_i and j < i))):
                            ahead += 1
                at += p
            else:
                ahead = 0
                for j in range(p):
                    if evaluated[run, j] and fitness[run, j] > own:
                        ahead += 1
            elite = ahead < n_elite
            total = 0.0
            for j in range(p):
                total += fitness[run, j] if evaluated[run, j] else 0.0
                cum[j] = total
            x0, x1 = u[run, at] * total, u[run, at + 1] * total
            c0 = c1 = 0
            for j in range(p):
                c0 += cum[j] <= x0
                c1 += cum[j] <= x1
            p0, p1 = min(c0, p - 1), min(c1, p - 1)
            a = np.int64(np.floor(u[run, at + 2] * (n_loci - 1))) + 1
            b = np.int64(np.floor(u[run, at + 3] * (n_loci - 2))) + 1
            if b >= a:
                b += 1
            lo, hi = min(a, b), max(a, b)
            at += 4
            for locus in range(n_loci):
                v = tables[run, p1, locus] if lo <= locus < hi else tables[run, p0, locus]
                if u[run, at + locus] < rate:
                    v = 1 - v
                child[locus] = v
            at += n_loci
            last = s == steps - 1
            if not last and not elite:
                tables[run, i] = child
                if matched:  # an untested child has no fitness until its evaluation ends
                    evaluated[run, i] = False
                    fitness[run, i] = 0.0
            events += 1
            pos[run] = end_event(
                key, pending, step, began, run, i, end, steps, u, at, out_run, out_robot, out_goal, out_hitch, out_tables,
                n_out, tables[run, i], goal_scale, hitch_scale,
            )  # fmt: skip
    return events


_steady_state_events = compiled(_steady_state_events)


@dataclass(frozen=True)
class GAState(State):
    """Each run's population: tables (R, P, S), their last fitness (R, P), the run's best table
    (R, S); on the asynchronous schedule, whether each robot has been evaluated (R, P)."""

    tables: np.ndarray
    fitness: np.ndarray
    best: np.ndarray
    evaluated: np.ndarray | None = None


class GA(Learner):
    """Per step (a generation): each individual's k trials, then the next generation; after the
    last generation, each run's best individual (ties broken at random)."""

    name = "ga"
    title = "genetic algorithm"
    sections = ("ga", "comms")
    default_trials = 500
    options = {
        "population": ("ga", "population"),
        "fitness_trials": ("ga", "fitness_trials"),
        "schedule": ("ga", "schedule"),
        "steady_state": ("ga", "steady_state"),
    }

    def schedule(self, cfg):
        return cfg.ga.schedule

    def check_budget(self, cfg, trials: int) -> None:
        super().check_budget(cfg, trials)
        if not cfg.comms.channel_default:
            raise ConfigError(
                "comms.bandwidth, comms.loss and comms.latency apply to memetic learning; the GA reads comms.topology only"
            )
        if cfg.comms.topology != "all" and cfg.ga.schedule == "async":
            raise ConfigError("the neighbourhood GA (comms.topology other than 'all') runs on the generational schedule only")

    def population(self, cfg):
        return cfg.ga.population

    def trials_per_step(self, cfg):
        return cfg.ga.fitness_trials

    def init(self, cfg, rngs, steps):
        r, p, s = len(rngs), cfg.ga.population, cfg.task.n_states
        evaluated = np.zeros((r, p), dtype=bool) if cfg.ga.schedule == "async" else None
        return GAState(random_tables(rngs, (r, p, s)), np.zeros((r, p)), np.zeros((r, s), np.int8), evaluated)

    def ask(self, cfg, state, runs, rngs):
        p, k = cfg.ga.population, cfg.ga.fitness_trials
        goal, hitch = sample_start(rngs, (len(runs), p * k), cfg.task)
        return Ask(goal, hitch, np.repeat(state["tables"][runs], k, axis=1))

    def tell(self, cfg, state, runs, rngs, told: Told, last):
        ga = cfg.ga
        fitness = told.success.reshape(len(runs), ga.population, ga.fitness_trials).sum(axis=2) + ga.fitness_bonus
        state["fitness"][runs] = fitness
        tables = state["tables"][runs]
        if not last and cfg.comms.topology != "all":  # the neighbourhood GA
            from memetic_mj.learners.comms import hearing

            hears = hearing(rngs, cfg.comms, len(runs), ga.population)
            state["tables"][runs] = neighbourhood_generation(rngs, tables, fitness, hears, ga)
        elif not last:  # next_generation, in one compiled pass
            next_generation_in_place(rngs, state["tables"], runs, fitness, ga)
        else:
            state["best"][runs] = tables[np.arange(len(runs)), select_elites(rngs, fitness, 1)[:, 0]]

    def ask_robots(self, cfg, state, runs, robots, rngs):
        goal, hitch = sample_start(rngs, (len(runs), cfg.ga.fitness_trials), cfg.task)
        return Ask(goal, hitch, np.repeat(state["tables"][runs, robots][:, None], cfg.ga.fitness_trials, axis=1))

    def tell_robots(self, cfg, state, runs, robots, rngs, told: Told, last):
        ga = cfg.ga
        state["fitness"][runs, robots] = told.success.sum(axis=1) + ga.fitness_bonus
        state["evaluated"][runs, robots] = True
        tables, fitness, evaluated = state["tables"][runs], state["fitness"][runs], state["evaluated"][runs]
        nxt, elite = steady_state_replace(rngs, tables, fitness, evaluated, robots, ga)
        keep = np.asarray(last, bool)
        state["tables"][runs[~keep], robots[~keep]] = nxt[~keep]
        if ga.steady_state == "matched":  # an untested child has no fitness until its evaluation ends
            child = ~keep & ~elite
            state["evaluated"][runs[child], robots[child]] = False
            state["fitness"][runs[child], robots[child]] = 0.0

    def compiled_events(self, cfg):
        ga = cfg.ga
        matched = ga.steady_state == "matched"
        # the settings, once: handle is called on every pass of the schedule (with this cfg)
        settings = (
            n_elites(ga), matched, float(ga.fitness_bonus), float(ga.mutation_rate),
            float(np.radians(cfg.task.start_goal_angle_deg)), float(np.radians(cfg.task.start_hitch_angle_deg)),
        )  # fmt: skip

        def handle(cfg, state, c: EventClock) -> int:
            return _steady_state_events(c.bundle(), (state["tables"], state["fitness"], state["evaluated"]), settings)

        return (ga.population if matched else 0) + 4 + cfg.task.n_states + 2 * ga.fitness_trials, handle

    def finish(self, cfg, state, runs, rngs):
        fitness = state["fitness"][runs]
        state["best"][runs] = state["tables"][runs, select_elites(rngs, fitness, 1)[:, 0]]

    def policies(self, cfg, state):
        return {"tables": state["tables"], "fitness": state["fitness"], "best": state["best"]}


LEARNER = GA()
