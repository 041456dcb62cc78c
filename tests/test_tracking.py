"""--track: what TensorBoard and MLflow hold after a run, read back with each library's own
reader, against the experiment's curve.csv; tracking never changes a result; a resumed run
continues its tracked run."""

import csv
import json

import pytest

from memetic_mj.cli import main

pytest.importorskip("tensorboardX", reason="the [tensorboard] extra")
pytest.importorskip("mlflow", reason="the [mlflow] extra")

RESULT_FILES = ("config.json", "curve.csv", "curve_time.csv", "runs.npz", "policies.npz")
CASES = {
    "rl": ["train", "rl", "--runs", "3", "--trials", "30"],
    "memetic": ["train", "memetic", "--runs", "2", "--trials", "8", "--population", "6"],
}


def _curve(folder):
    with open(folder / "curve.csv") as f:
        return list(csv.DictReader(f))


def _time_curve(folder):
    with open(folder / "curve_time.csv") as f:
        return list(csv.DictReader(f))


def _ms(s):
    return int(round(float(s) * 1000))


def _expected(folder):
    """(tag, step) -> value of every curve point, as curve.csv and curve_time.csv print them."""
    want = {}
    for r in _curve(folder):
        s, tpr = float(r["success_rate"]), int(r["trials_per_robot"])
        want[("success_rate/trials_per_robot", tpr)] = s
        want[("success_rate/total_trials", int(r["total_trials"]))] = s
        want[("success_rate/fleet_time_ms", _ms(r["fleet_time_s"]))] = s
        if r.get("generation"):
            want[("success_rate/generation", int(r["generation"]))] = s
        for k in ("ci95_low", "ci95_high", "mean_length_steps"):
            want[(f"{k}/trials_per_robot", tpr)] = float(r[k])
    for r in _time_curve(folder):
        want[("fleet_clock/success_rate", _ms(r["fleet_time_s"]))] = float(r["success_rate"])
    return want


def _without_out(command):
    i = command.index("--out")
    return command[:i] + command[i + 2 :]


def _train(args, out, *extra):
    assert main([*args, "--out", str(out), "--no-progress", *extra]) == 0


@pytest.mark.parametrize("learner", list(CASES))
def test_tensorboard_holds_every_curve_point_config_and_plots(tmp_path, learner):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out, logs = tmp_path / learner, tmp_path / "tb"
    _train(CASES[learner], out, "--track", f"tensorboard:{logs}")
    ea = EventAccumulator(str(logs / learner), size_guidance={"scalars": 0, "images": 0, "tensors": 0})
    ea.Reload()
    got = {(tag, e.step): e.value for tag in ea.Tags()["scalars"] if tag != "trials_done" for e in ea.Scalars(tag)}
    want = _expected(out)
    assert set(got) == set(want)
    # TensorBoard keeps scalars as float32: every rate (in [0, 1]) is the printed value to its 6
    # decimals; a mean length (steps, in the hundreds) to float32's 7 significant digits
    rates = [k for k in want if not k[0].startswith("mean_length")]
    assert len(rates) > len(want) // 2
    assert all(round(got[k], 6) == want[k] for k in rates)
    assert all(got[k] == pytest.approx(want[k], rel=6e-8, abs=5e-7) for k in want if k not in rates)
    assert ("success_rate/generation" in {k for k, _ in got}) == (learner == "memetic")
    meta = json.loads((out / "config.json").read_text())
    assert ea.Scalars("trials_done")[-1].value == meta["runs"] * meta["trials"] * meta["population"]  # every trial of every robot
    assert set(ea.Tags()["images"]) == {"curve", "policy"}
    text = {t: ea.Tensors(t)[0].tensor_proto.string_val[0].decode() for t in ea.Tags()["tensors"]}
    assert "| config.task.n_bins | 8 |" in text["config/text_summary"]
    assert f"| learner | {learner} |" in text["config/text_summary"]
    from memetic_mj.learners import Config
    from memetic_mj.rig.geometry import model_fingerprint

    assert text["model_sha256/text_summary"] == model_fingerprint(Config().task.model_file)
    assert meta["status"] == "complete"


@pytest.mark.parametrize("learner", list(CASES))
def test_mlflow_holds_every_curve_point_config_and_plots(tmp_path, learner):
    from mlflow.tracking import MlflowClient

    out, uri = tmp_path / learner, f"sqlite:///{tmp_path / 'mlflow.db'}"
    _train(CASES[learner], out, "--track", f"mlflow:{uri}")
    run_id = json.loads((out / ".track.json").read_text())[f"mlflow:{uri}"]["run"]
    client = MlflowClient(tracking_uri=uri)
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED"
    got = {}
    for key in run.data.metrics:
        if key != "trials_done":
            for m in client.get_metric_history(run_id, key):
                assert (key, m.step) not in got  # each point logged once
                got[(key, m.step)] = m.value
    want = _expected(out)
    assert set(got) == set(want)
    assert all(round(got[k], 6) == want[k] for k in want)
    assert run.data.params["learner"] == learner and run.data.params["config.task.n_bins"] == "8"
    assert run.data.params["runs"] == CASES[learner][3]
    assert len(run.data.tags["model_sha256"]) == 64
    assert {a.path for a in client.list_artifacts(run_id)} >= {"curve.png", "policy.png"}


def test_the_recorded_command_leaves_the_tracker_out():
    from memetic_mj.experiments.experiment import recorded_command

    plain = ["memetic-mj", "train", "rl", "--runs", "3"]
    assert recorded_command([*plain, "--track", "tensorboard:logs"]) == plain
    assert recorded_command([*plain[:2], "--track=mlflow:sqlite:///m.db", *plain[2:]]) == plain
    assert recorded_command(plain) == plain


def test_a_tracked_run_writes_byte_identical_results(tmp_path, monkeypatch):
    args = CASES["memetic"]
    for folder, extra in (
        ("plain", []),
        ("tb", ["--track", f"tensorboard:{tmp_path / 'logs'}"]),
        ("ml", [f"--track=mlflow:sqlite:///{tmp_path / 'm.db'}"]),
    ):  # the command line as a shell would pass it, which config.json records
        out = ["--out", str(tmp_path / folder), "--no-progress", *extra]
        monkeypatch.setattr("sys.argv", ["memetic-mj", *args, *out])
        _train(args, tmp_path / folder, *extra)
    for folder in ("tb", "ml"):
        for f in RESULT_FILES:
            a, b = (tmp_path / "plain" / f).read_bytes(), (tmp_path / folder / f).read_bytes()
            if f == "config.json":  # the same but for where it was written and how long it took
                a, b = (
                    json.loads(x) | {"elapsed_s": 0, "queue_s": 0, "command": _without_out(json.loads(x)["command"])}
                    for x in (a, b)
                )
            assert a == b, (folder, f)
    assert "--track" not in json.loads((tmp_path / "tb" / "config.json").read_text())["command"]


def test_resuming_after_ctrl_c_continues_the_same_mlflow_run(tmp_path, monkeypatch):
    from mlflow.tracking import MlflowClient

    import memetic_mj.experiments.execution as ex

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    out = tmp_path / "rl"
    args = [*CASES["rl"], "--chunk-runs", "1", "--out", str(out), "--no-progress", "--track", f"mlflow:{uri}"]
    real = ex.Checkpoints.save

    def interrupted(self, a, b, arrays):
        real(self, a, b, arrays)
        raise KeyboardInterrupt

    monkeypatch.setattr(ex.Checkpoints, "save", interrupted)
    assert main(args) != 0
    first = json.loads((out / ".track.json").read_text())[f"mlflow:{uri}"]["run"]
    client = MlflowClient(tracking_uri=uri)
    assert client.get_run(first).info.status == "KILLED"
    monkeypatch.setattr(ex.Checkpoints, "save", real)
    assert main(args) == 0
    assert json.loads((out / ".track.json").read_text())[f"mlflow:{uri}"]["run"] == first
    (exp,) = [e for e in client.search_experiments() if e.name == "memetic-mj"]
    assert [r.info.run_id for r in client.search_runs([exp.experiment_id])] == [first]
    run = client.get_run(first)
    assert run.info.status == "FINISHED"
    assert len(client.get_metric_history(first, "success_rate/trials_per_robot")) == len(_curve(out))
    assert main(args) == 0  # a finished folder: nothing logged twice
    assert len(client.get_metric_history(first, "success_rate/trials_per_robot")) == len(_curve(out))


def test_a_tracked_reproduce_is_one_parent_run_with_a_child_per_experiment(tmp_path):
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    out = tmp_path / "study"
    args = ["reproduce", "--runs", "2", "--trials-rl", "20", "--trials-pop", "10", "--only", "rl,memetic"]
    assert main([*args, "--out", str(out), "--no-progress", "--track", f"mlflow:{uri}"]) == 0
    client = MlflowClient(tracking_uri=uri)
    parent = json.loads((out / ".track.json").read_text())[f"mlflow:{uri}"]["run"]
    (exp,) = [e for e in client.search_experiments() if e.name == "memetic-mj"]
    runs = client.search_runs([exp.experiment_id])
    children = {r.info.run_name: r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent}
    assert set(children) == {"rl", "memetic"} and len(runs) == 3
    claims = json.loads((out / "claims.json").read_text())
    verdicts = claims["claims"] if isinstance(claims, dict) else claims
    tags = client.get_run(parent).data.tags
    assert all(tags[f"claim_{c['id']}"] == c["verdict"] for c in verdicts)
    arts = {a.path for a in client.list_artifacts(parent)}
    assert "CLAIMS.md" in arts and any(a.endswith(".png") for a in arts)
    for name, r in children.items():
        hist = client.get_metric_history(r.info.run_id, "success_rate/trials_per_robot")
        assert [round(m.value, 6) for m in hist] == [float(x["success_rate"]) for x in _curve(out / name)]


@pytest.mark.parametrize(
    "value, words",
    [
        ("wandb:proj", "tensorboard:DIR or mlflow:URI"),
        ("tensorboard:", "tensorboard:DIR or mlflow:URI"),
        ("mlflow", "tensorboard:DIR or mlflow:URI"),
    ],
)
def test_a_bad_track_value_is_one_line_and_exit_2(tmp_path, capsys, value, words):
    assert main([*CASES["rl"], "--out", str(tmp_path / "x"), "--no-progress", "--track", value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]
    assert not (tmp_path / "x").exists()


def test_without_the_extra_the_flag_names_the_extra_to_install(tmp_path, capsys, monkeypatch):
    import builtins

    real = builtins.__import__

    def no(name, *a, **k):
        if name.split(".")[0] in ("mlflow", "tensorboardX"):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no)
    for value, extra in (("mlflow:sqlite:///x.db", "memetic-mj[mlflow]"), ("tensorboard:logs", "memetic-mj[tensorboard]")):
        assert main([*CASES["rl"], "--out", str(tmp_path / "x"), "--no-progress", "--track", value]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and extra in err[0]
    assert not (tmp_path / "x").exists()
