import numpy as np
import pytest

from memetic_mj.config import Config
from memetic_mj.geometry import load_geometry


@pytest.fixture(scope="session")
def cfg():
    return Config().validate()


@pytest.fixture(scope="session")
def geom(cfg):
    return load_geometry(str(cfg.task.model_file))


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
