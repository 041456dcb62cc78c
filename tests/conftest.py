import numpy as np
import pytest

from memetic_mj.experiments.driver import run_learner
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.learners import Config
from memetic_mj.rig import make_backend
from memetic_mj.rig.geometry import load_geometry
from memetic_mj.rng import RunRngs


@pytest.fixture(scope="session")
def cfg():
    return Config().validate()


@pytest.fixture(scope="session")
def geom(cfg):
    return load_geometry(str(cfg.task.model_file))


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def train(learner, cfg, seed, runs, trials, backend="kinematic", subset=None, **kw):
    """Train ``learner`` through the experiment driver (runs ``subset`` of a ``runs``-run experiment)."""
    spec = ExperimentSpec(learner, backend, runs, trials, seed, cfg).validate()
    rngs = RunRngs.from_seed(seed, runs, subset=subset)
    return run_learner(spec, make_backend(backend, cfg.task), rngs, **kw)
