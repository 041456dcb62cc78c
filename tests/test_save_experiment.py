"""save_experiment compresses its two archives in threads beside the curves and figures: the
folder is marked complete (config.json) only once both are written, and a failed write raises."""

import tempfile
from pathlib import Path

import pytest

from memetic_mj.experiments import experiment
from memetic_mj.experiments.context import ExecConfig, RunContext
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.learners import Config
from memetic_mj.results_io import load_json


def _spec():
    return ExperimentSpec("memetic", "kinematic", 2, 3, 0, Config().validate()).validate()


def test_a_failed_archive_write_leaves_the_folder_incomplete(monkeypatch, tmp_path):
    real = experiment.write_npz

    def failing(path, **arrays):
        if path.name == "policies.npz":
            raise OSError(28, "No space left on device")
        real(path, **arrays)

    monkeypatch.setattr(experiment, "write_npz", failing)
    with pytest.raises(OSError, match="No space left"):
        experiment.train(_spec(), tmp_path / "x", RunContext(ExecConfig(), progress=False, log=lambda m: None))
    assert not (tmp_path / "x" / "config.json").exists() or load_json(tmp_path / "x" / "config.json").get("status") != "complete"
    assert not (tmp_path / "x" / "policies.npz").exists()


def test_the_threaded_save_writes_what_a_serial_one_does(monkeypatch):
    """The same bytes in every file whether the archives are written in threads or one by one."""
    with tempfile.TemporaryDirectory() as d:
        experiment.train(_spec(), Path(d) / "threads", RunContext(ExecConfig(), progress=False, log=lambda m: None))

        class Serial:
            def __init__(self, n):
                pass

            def __enter__(self):
                return self

            def __exit__(self, *exc):
                return False

            def submit(self, f, *a, **k):
                class Done:
                    def __init__(self, value):
                        self.value = value

                    def result(self):
                        return self.value

                return Done(f(*a, **k))

        monkeypatch.setattr(experiment, "ThreadPoolExecutor", Serial)
        experiment.train(_spec(), Path(d) / "serial", RunContext(ExecConfig(), progress=False, log=lambda m: None))
        for f in ("runs.npz", "policies.npz", "curve.csv", "curve_time.csv", "curve.png", "policy.png"):
            assert (Path(d) / "threads" / f).read_bytes() == (Path(d) / "serial" / f).read_bytes(), f
