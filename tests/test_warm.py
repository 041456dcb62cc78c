"""Warm starts (train --init-from): run r starts from the source's run r, exactly (the source's
tables at step 0), draws the same numbers as the cold run of the same seed afterwards, does not
depend on chunks, and is identified by the source's fingerprint."""

import dataclasses
import json
import shutil

import numpy as np
import pytest

from memetic_mj.cli import main
from memetic_mj.config import ConfigError
from memetic_mj.experiments.driver import LearnerClient
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.learners import Config
from memetic_mj.rng import RunRngs

SMALL = ["--no-progress"]


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    root = tmp_path_factory.mktemp("warm")
    small = "[ga]\npopulation = 6\n[memetic]\npopulation = 6\n"
    (root / "c.toml").write_text(small)
    for learner, trials in (("rl", 20), ("sarsa", 20), ("ga", 4), ("memetic", 6)):
        args = ["train", learner, "--runs", "4", "--trials", str(trials), "--config", str(root / "c.toml"), *SMALL]
        assert main([*args, "--out", str(root / learner)]) == 0
    return root


def _saved(folder):
    with np.load(folder / "policies.npz") as z:
        return {k: z[k] for k in z.files}


def _cfg(root):
    from memetic_mj.learners import load_config

    return load_config(root / "c.toml")


@pytest.mark.parametrize(
    "learner,keys", [("rl", ("tables", "scores")), ("sarsa", ("q",)), ("ga", ("tables",)), ("memetic", ("tables", "scores"))]
)
def test_each_run_starts_from_the_sources_same_run(sources, learner, keys):
    cfg = _cfg(sources)
    saved = _saved(sources / learner)
    spec = ExperimentSpec(learner, "kinematic", 4, 6, 9, cfg, init_from=str(sources / learner)).validate().pinned()
    for first, n in ((0, 4), (1, 2), (3, 1)):
        client = LearnerClient(spec, RunRngs.from_seed(9, 4, subset=range(first, first + n)), first=first)
        for k in keys:
            np.testing.assert_array_equal(client.state[k], saved[k][first : first + n])
        jobs = client.start()
        if "tables" in keys:  # the tables the first step asks for are the source's
            for j, job in enumerate(jobs):
                k = spec.trials_per_step
                np.testing.assert_array_equal(job.tables, np.repeat(saved["tables"][first + j], k, axis=0))


def test_a_warm_run_draws_what_the_cold_run_of_its_seed_draws(sources):
    cfg = _cfg(sources)
    warm = ExperimentSpec("memetic", "kinematic", 4, 6, 3, cfg, init_from=str(sources / "memetic")).validate().pinned()
    cold = dataclasses.replace(warm, init_from=None, init_sha256=None)
    a, b = (LearnerClient(s, RunRngs.from_seed(3, 4)) for s in (warm, cold))
    ja, jb = a.start(), b.start()
    for x, y in zip(ja, jb, strict=True):
        np.testing.assert_array_equal(x.goal, y.goal)
        np.testing.assert_array_equal(x.hitch, y.hitch)
    assert any(not np.array_equal(x.tables, y.tables) for x, y in zip(ja, jb, strict=True))


def test_warm_results_do_not_depend_on_chunks_or_executor(sources, tmp_path):
    base = ["train", "memetic", "--runs", "4", "--trials", "6", "--config", str(sources / "c.toml"), "--seed", "2", *SMALL]
    warm = ["--init-from", str(sources / "memetic")]
    assert main([*base, *warm, "--out", str(tmp_path / "one")]) == 0
    assert main([*base, *warm, "--chunk-runs", "1", "--out", str(tmp_path / "chunks")]) == 0
    assert main([*base, *warm, "--executor", "processes", "--workers", "2", "--out", str(tmp_path / "procs")]) == 0
    assert main([*base, "--out", str(tmp_path / "cold")]) == 0
    for name in ("runs.npz", "policies.npz", "curve.csv"):
        one = (tmp_path / "one" / name).read_bytes()
        assert (tmp_path / "chunks" / name).read_bytes() == one and (tmp_path / "procs" / name).read_bytes() == one
    assert (tmp_path / "cold" / "runs.npz").read_bytes() != (tmp_path / "one" / "runs.npz").read_bytes()


def test_the_source_is_part_of_the_identity(sources, tmp_path, capsys):
    src = tmp_path / "src"
    shutil.copytree(sources / "rl", src)
    args = ["train", "rl", "--runs", "3", "--trials", "5", *SMALL, "--out", str(tmp_path / "w")]
    assert main([*args, "--init-from", str(src)]) == 0
    meta = json.loads((tmp_path / "w" / "config.json").read_text())
    assert meta["init_from"]["learner"] == "rl" and meta["init_from"]["runs"] == 4
    assert len(meta["init_from"]["policies_sha256"]) == 64 and meta["init_from_folder"] == str(src)
    moved = tmp_path / "moved"
    shutil.copytree(src, moved)  # the same source elsewhere is the same experiment
    before = (tmp_path / "w" / "runs.npz").read_bytes()
    assert main([*args, "--init-from", str(moved)]) == 0
    assert (tmp_path / "w" / "runs.npz").read_bytes() == before
    capsys.readouterr()
    shutil.copy(sources / "sarsa" / "policies.npz", moved / "policies.npz")  # another source: another experiment
    assert main([*args, "--init-from", str(moved)]) == 2
    assert "no 'scores'" in capsys.readouterr().err
    other = tmp_path / "other"
    assert main(["train", "rl", "--runs", "4", "--trials", "7", "--seed", "5", *SMALL, "--out", str(other)]) == 0
    assert main([*args, "--init-from", str(other)]) == 2
    assert "holds another experiment (differs in: init_from)" in capsys.readouterr().err
    assert main([*args]) == 2  # and cold is another experiment too
    assert "differs in: init_from" in capsys.readouterr().err


def test_a_changed_source_is_refused_by_the_workers(sources, tmp_path):
    from memetic_mj.experiments.warm import warm_arrays

    src = tmp_path / "src"
    shutil.copytree(sources / "rl", src)
    spec = ExperimentSpec("rl", "kinematic", 2, 5, 0, Config().validate(), init_from=str(src)).validate().pinned()
    assert warm_arrays(spec, 0, 2)["tables"].shape == (2, 1, 64)
    z = _saved(src)
    z["scores"] = z["scores"] + 0.5
    np.savez(src / "policies.npz", **z)
    with pytest.raises(ConfigError, match="changed since this experiment began"):
        warm_arrays(spec, 0, 2)


@pytest.mark.parametrize(
    "case,needle",
    [
        ("missing", "no such folder"),
        ("file", "is a file, not an experiment folder"),
        ("empty", "no config.json or policies.npz"),
        ("fewer", "holds 4 runs, fewer than the 6 asked for"),
        ("learner", "has no 'q', which sarsa starts from"),
        ("shape", "ga here needs (6, 64)"),
        ("states", "its tables have 64 states, this task 36"),
        ("running", "not finished"),
        ("same", "name the same folder"),
    ],
)
def test_a_source_that_cannot_serve_is_one_line_and_exit_2(sources, tmp_path, case, needle, capsys):
    runs, learner, extra = "2", "rl", []
    src = sources / "rl"
    if case == "missing":
        src = tmp_path / "nope"
    elif case == "file":
        src = sources / "c.toml"
    elif case == "empty":
        src = tmp_path / "empty"
        src.mkdir()
    elif case == "fewer":
        runs = "6"
    elif case == "learner":
        learner = "sarsa"
    elif case == "shape":
        learner, extra = "ga", ["--config", str(sources / "c.toml")]
    elif case == "states":
        (tmp_path / "s.toml").write_text("[task]\nn_bins = 6\n")
        extra = ["--config", str(tmp_path / "s.toml")]
    elif case == "running":
        src = tmp_path / "running"
        shutil.copytree(sources / "rl", src)
        meta = json.loads((src / "config.json").read_text()) | {"status": "running"}
        (src / "config.json").write_text(json.dumps(meta))
    out = src if case == "same" else tmp_path / "out"
    code = main(["train", learner, "--runs", runs, "--trials", "4", *extra, *SMALL, "--init-from", str(src), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "out").exists()


def test_an_asynchronous_learner_starts_warm_too(sources, tmp_path):
    from memetic_mj.experiments.asynchronous import AsyncClient

    cfg = _cfg(sources)
    cfg = dataclasses.replace(cfg, memetic=dataclasses.replace(cfg.memetic, schedule="async"))
    spec = ExperimentSpec("memetic", "kinematic", 4, 6, 0, cfg, init_from=str(sources / "memetic")).validate().pinned()
    client = AsyncClient(spec, RunRngs.from_seed(0, 4, subset=range(2, 4)), first=2)
    np.testing.assert_array_equal(client.state["tables"], _saved(sources / "memetic")["tables"][2:4])


def test_a_study_experiment_may_start_warm(sources, tmp_path):
    from memetic_mj.analysis.study import load_study
    from memetic_mj.experiments.reproduce import experiment_specs

    study = tmp_path / "warm.toml"
    study.write_text(
        f"""
[study]
name = "warm"
title = "warm starts"
[budgets.b]
default = 6
[[experiments]]
name = "cold"
learner = "rl"
budget = "b"
[[experiments]]
name = "warm"
learner = "rl"
budget = "b"
init_from = "{(sources / "rl").as_posix()}"
config.regime = {{ speed_mps = 0.7 }}
"""
    )
    specs = experiment_specs(load_study(study), "kinematic", 3, 0, Config().validate())
    assert specs["cold"].init_from is None and specs["warm"].init_from == str(sources / "rl")
    assert specs["warm"].config.task.speed_mps == 0.7
    specs["warm"].validate()
    bad = study.read_text().replace(f'"{(sources / "rl").as_posix()}"', "3")
    study.write_text(bad)
    with pytest.raises(ConfigError, match="init_from must be a non-empty string"):
        load_study(study)
