"""The committed rigs: the 25 ms rig is the default, the 12.5 ms rig it replaced is kept byte for
byte where the studies that ran on it name it, and a model is identified by what it holds, not
by where its file lies."""

import json
from pathlib import Path

import numpy as np
import pytest

from memetic_mj.analysis.study import load_study
from memetic_mj.config import MODELS_DIR, ConfigError, TaskConfig
from memetic_mj.experiments.reproduce import experiment_specs
from memetic_mj.learners import Config
from memetic_mj.results_io import check_out_dir, same_experiment
from memetic_mj.rig.geometry import load_geometry, model_fingerprint

ROOT = Path(__file__).resolve().parents[1]
RIG12 = "rig_12p5ms/truck_trailer.xml"
R25 = "truck_trailer.xml"  # the default


def _recorded_sha(folder: str) -> str:
    return json.loads((ROOT / folder / "config.json").read_text())["model_sha256"]


def test_the_12p5ms_rig_is_the_one_the_rig_studies_ran_on():
    sha = model_fingerprint(MODELS_DIR / RIG12)
    assert sha == _recorded_sha("results/regimes/rl") == _recorded_sha("results/fleets_rig/ga_s30")
    assert model_fingerprint(MODELS_DIR / R25) != sha  # the default is another rig


def test_transfer_on_the_12p5ms_rig_is_the_committed_grid():
    """``transfer --model rig_12p5ms/truck_trailer.xml`` (make transfer) finds every committed
    job's result under its own key; on another rig every job is another one (a job's key holds its
    model's SHA-256, the kinematic jobs' too)."""
    from memetic_mj.experiments import transfer as T
    from memetic_mj.experiments.execution import Checkpoints

    folders = [str(ROOT / "results/kinematic" / n) for n in ("rl", "sarsa", "ga_k1", "memetic")]
    summary = json.loads((ROOT / "results/transfer/transfer.json").read_text())
    grid = dict(summary["grid"])
    for model, rig_jobs_found in ((RIG12, True), (R25, False)):
        todo = T.jobs(T.sources(folders, model), grid, summary["n_starts"], summary["seed"])
        assert len(todo) == 72
        for j in todo:
            with np.load(T.job_dir(ROOT / "results/transfer", j) / "result.npz") as z:
                found = str(z["_key"]) == Checkpoints(Path("/nonexistent"), j.meta()).key
            assert found == rig_jobs_found, (model, j.source.name, j.backend, j.regime.label())


@pytest.mark.parametrize("study", ["regimes", "fleets_rig"])
def test_a_rig_study_runs_its_rig_experiments_on_the_12p5ms_rig(study):
    """Every experiment of the study is on the rig its committed results record: the MuJoCo ones
    by SHA-256, the kinematic references by geometry (they read nothing else of the model)."""
    s = load_study(ROOT / "memetic_mj/studies" / f"{study}.toml")
    specs = experiment_specs(s, "mujoco", 10, 0, Config())  # as make regimes and make fleets-rig run them
    for name, spec in specs.items():
        committed = json.loads((ROOT / "results" / study / name / "config.json").read_text())
        assert spec.config.task.model_path == RIG12, name
        if spec.backend == "kinematic":
            assert "model_sha256" not in committed
        else:
            assert model_fingerprint(spec.config.task.model_file) == committed["model_sha256"], name
        assert same_experiment(committed, spec.pinned().meta()), name


def test_the_committed_mujoco_study_and_validation_ran_on_the_default_rig():
    """A change of the default rig regenerates the MuJoCo study and the validation with it: every
    experiment of results/mujoco records the default's SHA-256 and names a file that holds it, and
    so do the claims' provenance and the validation report."""
    sha = model_fingerprint(MODELS_DIR / R25)
    folders = sorted(p.parent for p in (ROOT / "results/mujoco").glob("*/config.json"))
    assert len(folders) == 9
    for f in folders:
        meta = json.loads((f / "config.json").read_text())
        assert meta["status"] == "complete" and meta["model_sha256"] == sha, f.name
        assert model_fingerprint(TaskConfig(model_path=meta["config"]["task"]["model_path"]).model_file) == sha, f.name
    rigs = json.loads((ROOT / "results/mujoco/claims.json").read_text())["provenance"]["rigs"]
    assert [(r["model"], r["model_sha256"]) for r in rigs] == [(R25, sha)]
    assert f"SHA-256 `{sha}`" in (ROOT / "results/validation/VALIDATION.md").read_text()


def test_the_rigs_share_the_geometry_the_kinematic_results_used():
    """Only the physics differs: the kinematic backend reads the same geometry from every rig file,
    so every kinematic result keeps its identity whichever is the default."""
    new, old = load_geometry(str(MODELS_DIR / R25)), load_geometry(str(MODELS_DIR / RIG12))
    assert load_geometry(str(MODELS_DIR / "truck_trailer.xml")) == old
    assert new == old
    committed = json.loads((ROOT / "results/kinematic/rl/config.json").read_text())["geometry"]
    assert committed == pytest.approx(new.__dict__)


def test_an_experiment_is_the_same_wherever_its_model_lies_not_whatever_it_holds(tmp_path):
    meta = {
        "learner": "rl",
        "backend": "mujoco",
        "config": {"task": {"model_path": "truck_trailer.xml", "n_bins": 16}},
        "model_sha256": "a" * 64,
        "status": "complete",
    }
    moved = meta | {"config": {"task": {"model_path": RIG12, "n_bins": 16}}}
    assert same_experiment(meta, moved)
    assert not same_experiment(meta, moved | {"model_sha256": "b" * 64})  # another model
    assert not same_experiment(meta, moved | {"config": {"task": {"model_path": RIG12, "n_bins": 12}}})
    from memetic_mj.experiments.execution import Checkpoints

    key = Checkpoints(tmp_path, meta).key  # a chunk saved before the rig moved resumes after it
    assert Checkpoints(tmp_path, moved).key == key
    assert Checkpoints(tmp_path, moved | {"model_sha256": "b" * 64}).key != key
    out = tmp_path / "exp"
    out.mkdir()
    (out / "config.json").write_text(json.dumps(meta))
    check_out_dir(out, moved)  # the same experiment: the folder is taken
    with pytest.raises(ConfigError, match="differs in: model_sha256"):
        check_out_dir(out, moved | {"model_sha256": "b" * 64})


def test_a_missing_model_is_one_line():
    import dataclasses

    with pytest.raises(ConfigError, match="no such file: rig_9ms/truck_trailer.xml"):
        dataclasses.replace(TaskConfig(), model_path="rig_9ms/truck_trailer.xml").validate()


def test_render_says_when_a_rig_policy_is_shown_on_another_rig(tmp_path, capsys):
    """train --model records the rig it ran on; render shows the policy there by default, and says
    so when --model puts it on another rig (by SHA-256: the same files elsewhere are no other rig)."""
    from memetic_mj.cli import main
    from memetic_mj.tools.render import load_policy

    exp = tmp_path / "exp"
    argv = ["train", "rl", "--backend", "mujoco", "--runs", "1", "--trials", "1", "--out", str(exp), "--no-progress"]
    assert main([*argv, "--model", R25]) == 0
    meta = json.loads((exp / "config.json").read_text())
    assert meta["config"]["task"]["model_path"] == R25 and meta["model_sha256"] == model_fingerprint(MODELS_DIR / R25)
    rng = np.random.default_rng(0)
    capsys.readouterr()
    _, _, task, *_ = load_policy(str(exp), 0, None, rng)
    assert task.model_path == R25 and "note:" not in capsys.readouterr().err
    _, _, task, *_ = load_policy(str(exp), 0, None, rng, model=str(MODELS_DIR / R25))  # the same files by path
    assert "note:" not in capsys.readouterr().err
    _, _, task, *_ = load_policy(str(exp), 0, None, rng, model=RIG12)
    assert task.model_path == RIG12
    err = capsys.readouterr().err
    assert "was trained on a rig with SHA-256" in err and RIG12 in err
    with pytest.raises(ConfigError, match="no such file"):
        load_policy(str(exp), 0, None, rng, model="nowhere.xml")
    assert main([*argv, "--model", "nowhere.xml"]) == 2
    assert "task.model_path: no such file: nowhere.xml" in capsys.readouterr().err


def test_a_finished_experiment_follows_its_model_when_the_file_moves(tmp_path, capsys):
    """A finished folder whose config.json names a model file that is gone, or that now holds
    another rig, is found complete under the same model elsewhere, and its config.json is pointed
    there (so render and resume find the rig); nothing else in the folder changes. A saved path
    that still finds the model is left as it is."""
    import shutil

    from memetic_mj.cli import main
    from memetic_mj.results_io import located
    from memetic_mj.tools.render import load_policy

    rig = tmp_path / "rig"
    shutil.copytree(MODELS_DIR, rig, ignore=shutil.ignore_patterns("rig_*"))
    out = tmp_path / "exp"
    argv = ["train", "rl", "--backend", "mujoco", "--runs", "1", "--trials", "1", "--out", str(out), "--no-progress"]
    assert main([*argv, "--model", str(rig / "truck_trailer.xml")]) == 0
    files = {f.name: f.read_bytes() for f in out.iterdir() if f.is_file()}
    capsys.readouterr()

    assert main(argv) == 0  # the bundled rig is the same model, and the saved path still finds it
    assert "already holds this experiment's results" in capsys.readouterr().out
    assert {f.name: f.read_bytes() for f in out.iterdir() if f.is_file()} == files

    physics = rig / "common" / "physics.xml"
    physics.write_text(physics.read_text().replace('timestep="0.025"', 'timestep="0.02"'))  # another rig took its name
    assert model_fingerprint(rig / "truck_trailer.xml") != model_fingerprint(MODELS_DIR / R25)
    assert main(argv) == 0
    said = capsys.readouterr().out
    assert f"config.json (its model moved from {rig / 'truck_trailer.xml'} to {R25})" in said
    meta = json.loads((out / "config.json").read_text())
    saved = json.loads(files["config.json"])
    assert meta["config"]["task"]["model_path"] == R25
    assert located(meta) == located(saved)
    assert meta["model_sha256"] == saved["model_sha256"] == model_fingerprint(MODELS_DIR / R25)
    assert {n: b for n, b in ((f.name, f.read_bytes()) for f in out.iterdir() if f.is_file()) if n != "config.json"} == {
        n: b for n, b in files.items() if n != "config.json"
    }
    _, _, task, *_ = load_policy(str(out), 0, None, np.random.default_rng(0))
    assert task.model_file == MODELS_DIR / R25
    assert "note:" not in capsys.readouterr().err

    gone = tmp_path / "exp2"
    shutil.rmtree(rig)
    shutil.copytree(MODELS_DIR, rig, ignore=shutil.ignore_patterns("rig_*"))
    argv2 = [*argv[:-3], "--out", str(gone), "--no-progress"]
    assert main([*argv2, "--model", str(rig / "truck_trailer.xml")]) == 0
    shutil.rmtree(rig)  # the file is gone
    capsys.readouterr()
    assert main(argv2) == 0
    assert "its model moved" in capsys.readouterr().out
    assert json.loads((gone / "config.json").read_text())["config"]["task"]["model_path"] == R25
