"""Round 2: tests against the survivors of the mutation run begun in the fourth wave's third
session (see test_round_1.py's doc: a file here is added, then never edited)."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from memetic_mj.learners import REGISTRY, Config
from memetic_mj.learners.base import Told
from memetic_mj.learners.comms import hearing
from memetic_mj.learners.genetic import neighbourhood_generation, next_generation, select_elites
from memetic_mj.rng import RunRngs

GA = REGISTRY["ga"]


def _ga(topology: str, population: int = 8, k: int = 2):
    cfg = Config()
    cfg = dataclasses.replace(
        cfg,
        ga=dataclasses.replace(cfg.ga, population=population, fitness_trials=k),
        comms=dataclasses.replace(cfg.comms, topology=topology),
    )
    return cfg.validate()


def _told(rng, runs: int, p: int, k: int) -> Told:
    outcome = rng.integers(1, 4, (runs, p * k)).astype(np.int8)  # success, jackknife or missed
    return Told(outcome, rng.integers(1, 300, (runs, p * k)).astype(np.uint16))


@pytest.mark.parametrize("topology", ["all", "ring", "random", "range"])
def test_a_ga_generation_through_tell_is_its_operator_on_the_same_draws(topology):
    """``GA.tell`` of a generation that is not the last: each told run's fitness is its
    successes over k + the bonus, and its next tables are the paper's generation ('all') or
    the neighbourhood GA over whom each robot hears (the others), from the same draws in the
    same order; the runs not told are left alone."""
    cfg = _ga(topology)
    p, k, r = cfg.ga.population, cfg.ga.fitness_trials, 4
    rngs = RunRngs.from_seed(4, r)
    state = GA.init(cfg, rngs, 3)
    runs = np.array([3, 0, 2])
    told = _told(np.random.default_rng(2), len(runs), p, k)
    before = {key: v.copy() for key, v in state.items()}
    twin = RunRngs.from_seed(4, r)
    GA.init(cfg, twin, 3)  # the same draws so far
    fitness = (told.outcome == 1).reshape(len(runs), p, k).sum(axis=2) + cfg.ga.fitness_bonus
    mine = twin.subset(runs)
    if topology == "all":
        want = next_generation(mine, before["tables"][runs], fitness, cfg.ga)
    else:
        hears = hearing(mine, cfg.comms, len(runs), p)
        want = neighbourhood_generation(mine, before["tables"][runs], fitness, hears, cfg.ga)
    GA.tell(cfg, state, runs, rngs.subset(runs), told, False)
    assert_array_equal(state["tables"][runs], want)
    assert_array_equal(state["fitness"][runs], fitness)
    assert_array_equal(state["tables"][1], before["tables"][1])
    assert_array_equal(state["fitness"][1], before["fitness"][1])
    assert_array_equal(state["best"], before["best"])
    assert rngs.state() == twin.state()


def test_the_last_generation_through_tell_keeps_the_tables_and_saves_each_runs_fittest():
    """``GA.tell`` of the last generation changes no table; each told run's best is its
    fittest individual, ties broken by the run's own draws (``select_elites``)."""
    cfg = _ga("all", population=6, k=1)
    p, r = cfg.ga.population, 3
    rngs, twin = RunRngs.from_seed(9, r), RunRngs.from_seed(9, r)
    state = GA.init(cfg, rngs, 2)
    GA.init(cfg, twin, 2)
    runs = np.array([2, 1])
    told = _told(np.random.default_rng(3), len(runs), p, 1)
    tables = state["tables"].copy()
    GA.tell(cfg, state, runs, rngs.subset(runs), told, True)
    assert_array_equal(state["tables"], tables)
    fitness = (told.outcome == 1).astype(float) + cfg.ga.fitness_bonus
    pick = select_elites(twin.subset(runs), fitness, 1)[:, 0]
    assert_array_equal(state["best"][runs], tables[runs, pick])
    assert_array_equal(state["best"][0], 0)
    assert rngs.state() == twin.state()


def test_a_fleet_of_two_builds_gives_each_kinematic_slot_its_own_builds_geometry():
    """With exactly two builds (the smallest mixed fleet) each slot's geometry is its build's,
    not the model's."""
    from memetic_mj.learners import config_from_dict
    from memetic_mj.rig import make_backend

    cfg = config_from_dict({"fleet": {"size": 2, "wheelbase_m": [0.8, 1.3]}}).validate()
    be = make_backend("kinematic", cfg.task)
    assert len(be.builds) == 2
    be.allocate(4)
    be.set_builds(np.arange(4), np.array([1, 0, 0, 1]))
    assert_array_equal(be.geometry_of(np.array([0, 1, 3])).wheelbase_m, [1.3, 0.8, 1.3])
