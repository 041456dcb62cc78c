"""KinematicBackend.reset_at_start: the engine's compiled start of trials puts rigs exactly where
``reset(start_pose(...))`` does, bit for bit, on one build and on a mixed fleet."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from memetic_mj.config import Fleet
from memetic_mj.engine.trials import run_trials
from memetic_mj.learners import Config
from memetic_mj.learners.base import random_tables
from memetic_mj.rig import make_backend
from memetic_mj.rig.kinematic import KinematicBackend
from memetic_mj.rig.task import sample_start, start_pose

MIXED = Fleet(wheelbase_spread=0.3, hitch_offset_spread=0.3, trailer_length_spread=0.3, seed=1)


def _task(fleet):
    task = Config().validate().task
    return task if fleet is None else dataclasses.replace(task, fleet=fleet.validate())


@pytest.mark.parametrize("fleet", [None, MIXED], ids=["one build", "mixed fleet"])
def test_the_compiled_start_is_the_reset_to_the_start_pose_bit_for_bit(fleet):
    task = _task(fleet)
    a, b = make_backend("kinematic", task), make_backend("kinematic", task)
    n, rng = 3000, np.random.default_rng(3)
    for be in (a, b):
        be.allocate(n)
        be.set_builds(np.arange(n), rng.integers(0, len(a.builds), n) if fleet else np.zeros(n, np.int64))
    b.set_builds(np.arange(n), a._slot_build)
    ids = np.sort(rng.choice(n, 2000, replace=False))
    g, h = sample_start(rng, (len(ids),), task)
    g[:4], h[:4] = [0.0, -0.0, 1e-300, 0.7], [-0.0, 0.0, -0.0, -1e-300]  # signed zeros and tiny angles
    a.reset(ids, start_pose(g, h, a.geometry_of(ids), task))
    b.reset_at_start(ids, g, h)
    assert_array_equal(a._st.view(np.int64), b._st.view(np.int64))  # every bit, the untouched rows too
    assert np.isfinite(b._st[ids]).all() and (b._st[ids, :4] != 0).any()


class _ResetOnly(KinematicBackend):
    reset_at_start = None  # the engine then starts trials through reset(start_pose(...))


@pytest.mark.parametrize("fleet", [None, MIXED], ids=["one build", "mixed fleet"])
def test_trials_started_either_way_end_the_same(fleet):
    task, rng = _task(fleet), np.random.default_rng(4)
    n = 600
    tables = random_tables(rng, (n, task.n_states))
    g, h = sample_start(rng, (n,), task)
    builds = np.arange(n) % len(make_backend("kinematic", task).builds)
    fast = make_backend("kinematic", task)
    slow = _ResetOnly(task, fast.geom)
    got = [run_trials(be, tables, g, h, task, Config().rl, pool_size=97, builds=builds) for be in (fast, slow)]
    assert_array_equal(got[0].outcome, got[1].outcome)
    assert_array_equal(got[0].length, got[1].length)
    assert_array_equal(got[0].traces, got[1].traces)
    assert len(np.unique(got[0].outcome)) > 1  # trials that end in different ways
