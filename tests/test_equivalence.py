"""Every learner's curve held against the other backend: the TOST of validate --learning."""

import json
import shutil

import numpy as np
import pytest

from memetic_mj.cli import main
from memetic_mj.config import ConfigError
from memetic_mj.experiments.equivalence import curve_equivalence
from memetic_mj.rig.task import Outcome


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    """A kinematic study folder with rl (12 runs) and ga_k1 (10 runs), and a copy labelled MuJoCo."""
    d = tmp_path_factory.mktemp("studies")
    kin, mj = d / "kinematic", d / "mujoco"
    base = ["--no-progress", "--seed"]
    assert main(["train", "rl", "--runs", "12", "--trials", "60", *base, "0", "--out", str(kin / "rl")]) == 0
    assert (
        main(["train", "ga", "--runs", "10", "--trials", "20", "--population", "10", *base, "1", "--out", str(kin / "ga_k1")])
        == 0
    )
    return kin, mj


def _as_mujoco(kin, mj, name, edit=None, runs=None):
    shutil.rmtree(mj / name, ignore_errors=True)
    shutil.copytree(kin / name, mj / name)
    meta = json.loads((mj / name / "config.json").read_text())
    meta["backend"] = "mujoco"
    meta["config"]["task"].pop("kinematic_integrator", None)
    if edit:
        edit(meta)
    (mj / name / "config.json").write_text(json.dumps(meta))
    with np.load(mj / name / "runs.npz") as z:
        arrays = {k: z[k] for k in z.files}
    if runs:
        arrays = {k: v[:runs] for k, v in arrays.items()}
        meta["runs"] = runs
        (mj / name / "config.json").write_text(json.dumps(meta))
    return arrays


def test_the_same_curves_are_equivalent_and_shifted_ones_are_not(studies):
    kin, mj = studies
    _as_mujoco(kin, mj, "rl")
    arrays = _as_mujoco(kin, mj, "ga_k1")
    # MuJoCo's GA: every robot succeeds from generation 6 on (+ a large gap after 5 trials per robot)
    arrays["outcome"][:, 5:] = Outcome.SUCCESS
    np.savez_compressed(mj / "ga_k1" / "runs.npz", **arrays)
    eq = curve_equivalence(kin, mj)
    assert set(eq) == {"rl", "ga_k1"}
    rl = eq["rl"]
    assert rl["runs"] == 12 and rl["equivalent"] is True
    done = [r for r in rl["positions"] if r["evaluated"]]
    assert [r["at"] for r in done] == [50]  # the RL budget (60 trials) reaches only trial 50
    assert done[0]["diff"] == 0 and done[0]["ci90"] == [0, 0]
    ga = {(r["axis"], r["at"]): r for r in eq["ga_k1"]["positions"]}
    assert ga[("trials_per_robot", 10)]["equivalent"] is False and ga[("trials_per_robot", 10)]["diff"] > 0.05
    assert ga[("generation", 5)]["equivalent"] is True and ga[("generation", 5)]["diff"] == 0
    assert eq["ga_k1"]["equivalent"] is False
    assert not ga[("trials_per_robot", 50)]["evaluated"]  # beyond the 20-trial budget


def test_too_few_runs_and_other_settings(studies, tmp_path):
    kin, _ = studies
    mj = tmp_path / "mujoco"
    arrays = _as_mujoco(kin, mj, "rl", runs=6)
    np.savez_compressed(mj / "rl" / "runs.npz", **arrays)
    eq = curve_equivalence(kin, mj)
    assert eq["rl"]["equivalent"] is None and "fewer than 10 runs" in eq["rl"]["why"]
    _as_mujoco(kin, mj, "rl", edit=lambda m: m.update(seed=99))
    with pytest.raises(ConfigError, match="not the same experiment"):
        curve_equivalence(kin, mj)


def test_validate_checks_the_studies_before_simulating(studies, tmp_path, capsys):
    """Folders that cannot be compared fail at once with one line (exit 2), before any simulation."""
    kin, _ = studies
    mj = tmp_path / "mujoco"
    _as_mujoco(kin, mj, "rl")
    out = str(tmp_path / "v")

    def error(*args):
        assert main(["validate", *args, "--out", out]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "validate: sampling" not in err
        return err

    assert "no experiment in common" in error("--learning", "--studies", str(kin / "rl"), str(mj))
    assert "ran on the kinematic backend, not mujoco" in error("--learning", "--studies", str(kin), str(kin))
    assert "ran on the mujoco backend, not kinematic" in error("--learning", "--studies", str(mj), str(mj))
    assert "needs --learning" in error("--studies", str(kin), str(mj))
    _as_mujoco(kin, mj, "rl", edit=lambda m: m.update(seed=99))
    assert "not the same experiment" in error("--learning", "--studies", str(kin), str(mj))
    assert not (tmp_path / "v").exists() or not any((tmp_path / "v").iterdir())


def test_validate_learning_trains_its_rl_runs_as_experiments(tmp_path, monkeypatch):
    """validate --learning's RL runs are experiment folders (config.json, curve.csv, runs.npz),
    the same runs as the direct training of the same seed on either backend, loaded and not
    trained again when complete."""
    from memetic_mj.experiments import experiment as E
    from memetic_mj.experiments import validation as V
    from memetic_mj.learners import Config
    from memetic_mj.rig import make_backend

    cfg = Config().validate()
    vc = V.ValidationConfig(seed=3, learning=True, learning_runs=2, learning_trials=12, threads=1)
    got = V.learning_experiments(cfg, vc, tmp_path)
    for backend in ("kinematic", "mujoco"):
        folder = tmp_path / V.LEARNING / backend
        assert {"config.json", "curve.csv", "runs.npz"} <= {p.name for p in folder.iterdir()}
        assert json.loads((folder / "config.json").read_text())["status"] == "complete"
        direct = V.train_rl(make_backend(backend, cfg.task, threads=1), cfg, 3, 2, 12)
        for key in ("outcome", "length"):
            assert np.array_equal(got[backend][key], direct[key]), (backend, key)

    def no_training(*args, **kwargs):
        raise AssertionError("a complete experiment was trained again")

    monkeypatch.setattr(E, "execute", no_training)
    again = V.learning_experiments(cfg, vc, tmp_path)
    assert all(np.array_equal(again[b]["outcome"], got[b]["outcome"]) for b in got)
