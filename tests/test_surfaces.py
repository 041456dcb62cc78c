"""The promises on the study, tracker and report surfaces, one test (or parametrized family) per
failure class: a study file's errors name the file, the experiment and the key; hostile nesting
is one line; a tracker that cannot connect fails in bounded time and one that fails later costs
a warning, never the results; a folder holds one study and a report is written only by its own
command; the training time is recorded apart from the wait for a worker."""

import errno
import json
import socket
import threading
import time

import pytest
from test_hostile import one_line_exit_2  # the one-line, exit-2 check every failure class uses

from memetic_mj.cli import main

TINY = ["--runs", "1", "--trials", "4", "--no-progress"]
HEAD = """
[study]
name = "{name}"
[budgets.trials]
default = 10
"""


def _experiment(name="a", learner="rl", extra=""):
    return f'\n[[experiments]]\nname = "{name}"\nlearner = "{learner}"\nbudget = "trials"\n{extra}\n'


def _study(tmp_path, body, name="t", file="s.toml"):
    f = tmp_path / file
    f.write_text(HEAD.format(name=name) + body)
    return f


# 1. every study-file error names the file, the experiment and the key, with no Python internals
@pytest.mark.parametrize(
    "learner,extra,needles",
    [
        ("rl", "config.rl = { decai = 0.9 }", ["config.rl.decai", "known: increment, decay, mode"]),
        ("rl", "config.rll = { decay = 0.9 }", ["config.rll", "known: task, rl"]),
        ("rl", 'config.task = { speed_mps = "fast" }', ["config.task.speed_mps", "'fast'"]),
        ("rl", "config.task = { speed_mps = -1 }", ["task.speed_mps", "-1"]),
        ("rl", "config.task = 3", ["config.task", "table"]),
        ("ga", "options = { populaton = 20 }", ["options.populaton", "its options: population"]),
        ("ga", 'options = { population = "x" }', ["options.population", "'x'"]),
        ("rlx", "", ["learner", "unknown learner 'rlx'", "choose from: rl"]),
        ("rl", 'schedule = "async"', ["schedule", "does not apply to learner 'rl'"]),
        ("rl", "config.regime = { frction = 0.3 }", ["config.regime", "frction", "known: friction"]),
        ("rl", 'backend = "kinematic"\nconfig.regime = { friction = 0.3 }', ["regime.friction", "kinematic"]),
        ("memetic", "config.fleet = { size = 3, wheelbase_m = [1.0, 1.1] }", ["config.fleet", "2 values for a fleet of 3"]),
        ("memetic", "config.fleet = { wheelbase_m = [] }", ["config.fleet", "empty list"]),
        ("memetic", 'config.fleet = { wheelbase_m = "long" }', ["config.fleet", "list of numbers"]),
        ("rl", 'init_from = "/nonexistent/rl"', ["init_from", "no such folder"]),
    ],
)
def test_a_study_experiments_error_names_the_file_the_experiment_and_the_key(tmp_path, capsys, learner, extra, needles):
    f = _study(tmp_path, _experiment("first") + _experiment("bad", learner, extra))
    out = tmp_path / "out"
    err = one_line_exit_2(main(["reproduce", "--study", str(f), "--runs", "2", "--out", str(out), "--no-progress"]), capsys)
    assert f"study file {f}: experiments[1]" in err, err
    for needle in needles:
        assert needle in err, err
    for internal in ("__init__", "TypeError", "KeyError", "unexpected keyword"):
        assert internal not in err, err
    assert not out.exists()  # refused before any work
    # the same experiment errors reach plan, which also builds the study's experiments
    err = one_line_exit_2(main(["plan", "--study", str(f), "--backend", "kinematic", "--rate", "1e6"]), capsys)
    assert "experiments[1]" in err


def test_a_study_file_is_called_a_study_file_and_its_claims_figure_is_checked(tmp_path, capsys):
    one_line_exit_2(main(["reproduce", "--study", str(tmp_path / "none.toml")]), capsys, "study file not found")
    body = _experiment() + '\n[[figures]]\nfile = "curves"\ntitle = "t"\naxis = "trials_per_robot"\nseries = ["a"]\n'
    claim = (
        '\n[[claims]]\nfigure = "{}"\nclaim = "c"\n[[claims.checks]]\nkind = "threshold"\nseries = "a"\n'
        'axis = "trials_per_robot"\nat = [10]\nthreshold = 0.5\n'
    )
    f = _study(tmp_path, body + claim.format("curvs"))
    one_line_exit_2(
        main(["plan", "--study", str(f), "--rate", "1e6"]), capsys, "claims[0].figure names 'curvs'", "its figures: curves"
    )
    for ok in ("curves", "Fig. 2", "curves, Fig. 3"):  # a figure of the study, or free text for one outside it
        f = _study(tmp_path, body + claim.format(ok))
        assert main(["plan", "--study", str(f), "--backend", "kinematic", "--rate", "1e6", "--cores", "2"]) == 0


# 2. hostile nesting: one line naming the file, for every reader of TOML and JSON
def test_files_nested_too_deeply_are_one_line(tmp_path, capsys):
    deep_toml = "x = " + "[" * 5000 + "]" * 5000 + "\n"
    for flag, name in (("--study", "study file"), ("--config", "config file")):
        f = tmp_path / f"deep{flag}.toml"
        f.write_text(deep_toml)
        one_line_exit_2(main(["reproduce", flag, str(f), "--out", str(tmp_path / "o")]), capsys, name, "too deeply")
    grid = tmp_path / "grid.toml"
    grid.write_text(deep_toml)
    one_line_exit_2(main(["transfer", str(tmp_path), "--grid", str(grid), "--out", str(tmp_path / "t")]), capsys, "too deeply")
    exp = tmp_path / "exp"
    assert main(["train", "rl", *TINY, "--out", str(exp)]) == 0
    capsys.readouterr()
    (exp / "config.json").write_text('{"a": ' * 100_000 + "1" + "}" * 100_000)
    one_line_exit_2(main(["plot", str(exp), "--out", str(tmp_path / "p.png")]), capsys, "config.json", "too deeply")
    assert not (tmp_path / "o").exists() and not (tmp_path / "t").exists()


# 3. ablate --study on a study with no claims: one line, nothing written
def test_ablate_on_a_study_without_claims_is_refused_before_any_work(tmp_path, capsys):
    f = _study(tmp_path, _experiment())
    out, base = tmp_path / "abl", tmp_path / "base"
    args = ["ablate", "--study", str(f), "--runs", "2", "--variants", "a_on_entry", "--out", str(out), "--base", str(base)]
    one_line_exit_2(main([*args, "--no-progress"]), capsys, "has no claims")
    assert not out.exists() and not base.exists()


# 4. trackers: bounded failure at the start, a warning (never the results) later
def _silent_server():
    """A TCP port that accepts connections and never answers."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(8)
    return s


def test_a_tracker_that_cannot_connect_fails_within_15_s_in_one_line(tmp_path, capsys):
    pytest.importorskip("mlflow", reason="the [mlflow] extra")
    closed = socket.socket()
    closed.bind(("127.0.0.1", 0))
    port = closed.getsockname()[1]
    closed.close()  # nothing listens there now
    silent = _silent_server()
    notdb = tmp_path / "notdb.txt"
    notdb.write_text("not a database\n")
    try:
        for uri, needle in (
            (f"http://127.0.0.1:{port}", "nothing answers"),
            (f"http://127.0.0.1:{silent.getsockname()[1]}", "cannot open the tracking store"),
            (f"sqlite:///{notdb}", "not a database"),
        ):
            out = tmp_path / f"o{len(uri)}"
            t0 = time.monotonic()
            code = main(["train", "rl", *TINY, "--out", str(out), "--track", f"mlflow:{uri}"])
            assert time.monotonic() - t0 < 15, uri
            one_line_exit_2(code, capsys, needle)
    finally:
        silent.close()


def test_a_tracker_that_fails_mid_run_costs_one_warning_and_never_the_results(tmp_path, capsys, monkeypatch):
    pytest.importorskip("tensorboardX", reason="the [tensorboard] extra")
    from tensorboardX import record_writer

    plain = tmp_path / "plain"
    assert main(["train", "rl", *TINY, "--out", str(plain)]) == 0
    real, n = record_writer.RecordWriter.write, [0]

    def full_disk(self, data):  # the disk under the TensorBoard folder fills after a few events
        n[0] += 1
        if n[0] > 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, data)

    monkeypatch.setattr(record_writer.RecordWriter, "write", full_disk)
    capsys.readouterr()
    out = tmp_path / "tracked"
    assert main(["train", "rl", *TINY, "--out", str(out), "--track", f"tensorboard:{tmp_path / 'tb'}"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("memetic-mj: warning: --track tensorboard:"), err
    assert "No space left on device" in err[0] and "Traceback" not in err[0]
    assert threading.active_count() < 20  # no writer thread left blocked on a full queue
    for name in ("runs.npz", "policies.npz", "curve.csv"):
        assert (out / name).read_bytes() == (plain / name).read_bytes(), name


def test_track_given_twice_is_one_line(tmp_path, capsys):
    args = ["train", "rl", *TINY, "--out", str(tmp_path / "o")]
    one_line_exit_2(main([*args, "--track", "tensorboard:a", "--track", "mlflow:sqlite:///b.db"]), capsys, "given 2 times")
    assert not (tmp_path / "o").exists()


# 5. one study per folder; a report is written only by its own command
@pytest.fixture(scope="module")
def held(tmp_path_factory):
    """A finished folder of a tiny study named 'mine'."""
    root = tmp_path_factory.mktemp("held")
    f = root / "mine.toml"
    f.write_text(HEAD.format(name="mine") + _experiment("zz"))
    out = root / "mine"
    assert main(["reproduce", "--study", str(f), "--runs", "2", "--out", str(out), "--no-progress"]) == 0
    return out


def _snapshot(folder):
    return {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_a_folder_holds_one_study(tmp_path, capsys, held):
    assert not (held / "study.json").exists()  # once claims.json is written, it says which study
    before = _snapshot(held)
    other = _study(tmp_path, _experiment("yy"), name="other")
    args = ["reproduce", "--study", str(other), "--runs", "2", "--out", str(held), "--no-progress"]
    one_line_exit_2(main(args), capsys, "holds the study 'mine'", "this is the study 'other'")
    assert _snapshot(held) == before
    # a study that has not finished is recorded too: its study.json, written before any experiment
    half = tmp_path / "half"
    (half).mkdir()
    (half / "study.json").write_text(json.dumps({"name": "mine", "file": "mine.toml", "sha256": "0"}))
    one_line_exit_2(main([*args[:-2], str(half), "--no-progress"]), capsys, "holds the study 'mine'")
    # the same study on another backend is another set of results: another folder
    mine = str(held.parent / "mine.toml")
    one_line_exit_2(
        main(["reproduce", "--study", mine, "--backend", "mujoco", "--runs", "2", "--out", str(held), "--no-progress"]),
        capsys,
        "on the kinematic backend; this run is on mujoco",
    )
    assert _snapshot(held) == before
    # the same study goes on in its own folder
    capsys.readouterr()
    assert main(["reproduce", "--study", str(held.parent / "mine.toml"), "--runs", "2", "--out", str(held), "--no-progress"]) == 0
    assert _snapshot(held) == before


def test_a_report_is_written_only_by_its_own_command(tmp_path, capsys, held):
    before = _snapshot(held)
    one_line_exit_2(
        main(["compare", str(held), str(held), "--out", str(held / "CLAIMS.md")]),
        capsys,
        "CLAIMS.md is the reproduce command's report",
    )
    one_line_exit_2(main(["plot", str(held / "zz"), "--out", str(tmp_path / "ablation.png")]), capsys, "ablate command's report")
    assert _snapshot(held) == before
    abl = tmp_path / "abl"
    abl.mkdir()
    (abl / "ABLATION.md").write_text("an ablation's report\n")
    f = _study(tmp_path, _experiment())
    one_line_exit_2(
        main(["reproduce", "--study", str(f), "--runs", "2", "--out", str(abl), "--no-progress"]),
        capsys,
        "ablate command's report",
    )
    one_line_exit_2(main(["transfer", str(held / "zz"), "--out", str(held), "--plan"]), capsys, "reproduce command's report")
    assert sorted(p.name for p in abl.iterdir()) == ["ABLATION.md"]


def test_ablate_refuses_a_base_folder_of_another_study(tmp_path, capsys, held):
    before = _snapshot(held)
    args = [
        "ablate",
        "--variants",
        "a_on_entry",
        "--runs",
        "2",
        "--base",
        str(held),
        "--out",
        str(tmp_path / "a"),
        "--no-progress",
    ]
    one_line_exit_2(main(args), capsys, "--base", "holds the study 'mine', not 'paper'")
    assert _snapshot(held) == before and not (tmp_path / "a").exists()


def test_plan_refuses_a_claims_report_of_another_study(tmp_path, capsys, held):
    one_line_exit_2(main(["plan", "--claims", str(held / "claims.json")]), capsys, "that report is of the study file")
    # a report of the right file that names an experiment the study does not have
    report = json.loads((held / "claims.json").read_text())
    report["runs_needed"] = {"per_experiment": {"ghost": 30}, "extra_core_hours": None}
    edited = tmp_path / "claims.json"
    edited.write_text(json.dumps(report))
    study = held.parent / "mine.toml"
    one_line_exit_2(main(["plan", "--study", str(study), "--claims", str(edited)]), capsys, "'ghost'", "does not have")


def test_a_refused_transfer_grid_leaves_no_folder_behind(tmp_path, capsys, held):
    out = tmp_path / "tr"
    args = [
        "transfer",
        str(held / "zz"),
        "--values",
        "tyre_timeconst_s=0.01",
        "--starts",
        "2",
        "--out",
        str(out),
        "--no-progress",
    ]
    one_line_exit_2(main(args), capsys, "tyre_timeconst_s", "twice the physics timestep")
    assert not out.exists()
    one_line_exit_2(main([*args[:2], "--values", "friction=fast", *args[4:]]), capsys, "not a number")
    assert not out.exists()


def test_a_claims_report_is_both_files_or_neither(tmp_path, monkeypatch, held):
    import shutil

    from memetic_mj import results_io as claims_mod  # the report writer's atomic writes

    folder = shutil.copytree(held, tmp_path / "copy")
    (folder / "claims.json").unlink()
    (folder / "CLAIMS.md").unlink()
    real = claims_mod.atomic_write_bytes

    def fail_md(path, data):
        if path.name == "CLAIMS.md":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, data)

    monkeypatch.setattr(claims_mod, "atomic_write_bytes", fail_md)
    assert (
        main(["reproduce", "--study", str(held.parent / "mine.toml"), "--runs", "2", "--out", str(folder), "--no-progress"]) == 2
    )
    assert not (folder / "claims.json").exists() and not (folder / "CLAIMS.md").exists()
    assert not [p for p in folder.iterdir() if p.name.startswith(".") or "tmp" in p.name]


# 6. the training time, and the wait apart
def test_busy_seconds_is_the_length_of_the_union_of_the_spans():
    from memetic_mj.experiments.execution import busy_seconds

    assert busy_seconds([]) == 0
    assert busy_seconds([(0, 2), (1, 3), (5, 6)]) == 4  # overlapping chunks on two workers, then a wait
    assert busy_seconds([(5, 6), (0, 10)]) == 10
    assert busy_seconds([(0, 1), (1, 2)]) == 2


def test_the_training_time_is_recorded_apart_from_the_wait(tmp_path):
    """Two experiments share one worker process: their chunks run one after the other, so their
    training times cannot overlap and add up to at most the command's wall time; the time one of
    them waited for the worker is its queue_s."""
    f = _study(
        tmp_path,
        _experiment("a", "ga", "options = { population = 20 }") + _experiment("b", "ga", "options = { population = 20 }"),
    )
    out = tmp_path / "o"
    args = ["reproduce", "--study", str(f), "--runs", "4", "--out", str(out), "--executor", "processes", "--workers", "1"]
    t0 = time.time()
    assert main([*args, "--no-progress"]) == 0
    wall = time.time() - t0
    meta = [json.loads((out / n / "config.json").read_text()) for n in ("a", "b")]
    assert all(m["elapsed_s"] > 0 and m["queue_s"] >= 0 for m in meta)
    assert sum(m["elapsed_s"] for m in meta) <= wall
    assert max(m["queue_s"] for m in meta) >= 0.5 * min(m["elapsed_s"] for m in meta)  # one waited while the other ran


@pytest.mark.parametrize(
    "grid,needle",
    [
        ('friction = ["a", 1.0]', "'regime.friction' must be a number, got str 'a'"),
        ("friction = [true]", "got bool True"),
        ("frction = [1.0]", "unknown regime setting 'regime.frction' (known: friction"),
        ("friction = []", "non-empty list"),
        ("friction = 1.0", "non-empty list"),
    ],
)
def test_a_transfer_grid_files_bad_values_name_the_grid_file(tmp_path, capsys, held, grid, needle):
    f = tmp_path / "grid.toml"
    f.write_text(f"[grid]\n{grid}\n")
    out = tmp_path / "tr"
    one_line_exit_2(
        main(["transfer", str(held / "zz"), "--grid", str(f), "--out", str(out), "--plan"]), capsys, f"grid file {f}", needle
    )
    assert not out.exists()
