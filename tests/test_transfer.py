"""memetic-mj transfer: each run's best table on the rig across regimes against the kinematic
model from shared starts; its numbers agree with a hand-run evaluation, do not depend on chunks,
resume, and its boundary is the first value past the threshold."""

import json

import numpy as np
import pytest

from memetic_mj.cli import main
from memetic_mj.config import Regime
from memetic_mj.experiments import transfer as T
from memetic_mj.rig.task import Outcome
from memetic_mj.tools.plan import plan_transfer

VALUES = "friction=0.3;speed_mps=1.0"
GRID = ["--values", VALUES, "--starts", "12", "--seed", "4"]  # every run of this file: the same jobs


@pytest.fixture(scope="module")
def src(tmp_path_factory):
    root = tmp_path_factory.mktemp("transfer")
    assert main(["train", "rl", "--runs", "3", "--trials", "30", "--no-progress", "--out", str(root / "study" / "rl")]) == 0
    assert main(["train", "sarsa", "--runs", "2", "--trials", "30", "--no-progress", "--out", str(root / "study" / "sarsa")]) == 0
    return root


@pytest.fixture(scope="module")
def done(src):
    out = src / "t"
    assert main(["transfer", str(src / "study"), *GRID, "--no-progress", "--out", str(out)]) == 0
    return out


def test_transfer_numbers_agree_with_a_hand_run_evaluation(src, done):
    from memetic_mj.engine.trials import run_trials
    from memetic_mj.learners import load_config
    from memetic_mj.rig import make_backend
    from memetic_mj.rig.task import sample_start

    summary = json.loads((done / "transfer.json").read_text())
    with np.load(src / "study" / "rl" / "policies.npz") as z:
        best = z["best"]
    task = load_config(None).task
    g, h = sample_start(np.random.default_rng(4), (12,), task)
    for regime, kin_regime in ((Regime(friction=0.3), Regime()), (Regime(speed_mps=1.0), Regime(speed_mps=1.0))):
        rates = {}
        for name, r in (("mujoco", regime), ("kinematic", kin_regime)):
            t = task.in_regime(r)
            res = run_trials(make_backend(name, t, threads=1), np.repeat(best, 12, axis=0), np.tile(g, 3), np.tile(h, 3), t)
            rates[name] = (res.outcome == Outcome.SUCCESS).reshape(3, 12).mean(axis=1)
        row = next(x for x in summary["rows"] if x["source"] == "rl" and x["regime"] == regime.label())
        assert row["success"] == pytest.approx(rates["mujoco"].mean(), abs=1e-4)
        assert row["kinematic"] == pytest.approx(rates["kinematic"].mean(), abs=1e-4)
        assert row["drop_pp"] == pytest.approx(100 * (rates["kinematic"] - rates["mujoco"]).mean(), abs=0.01)
    assert {x["regime"] for x in summary["rows"]} == {"nominal", "friction=0.3", "speed_mps=1"}
    assert [s["name"] for s in summary["sources"]] == ["rl", "sarsa"]


def test_outputs_and_resume(src, done, capsys):
    for f in T.TRANSFER_FILES:
        assert (done / f).is_file()
    md = (done / "TRANSFER.md").read_text()
    assert "## friction" in md and "## Boundaries" in md and "| rl | 3 |" in md
    results = sorted(done.glob("jobs/*/*/result.npz"))
    assert len(results) == 2 * (3 + 2)  # per source: 3 MuJoCo regimes, 2 kinematic speeds
    assert not list(done.glob("jobs/*/*/chunks"))  # chunks are cleared once a job's result is in
    stamps = [p.stat().st_mtime_ns for p in results]
    before = (done / "transfer.json").read_bytes()
    args = ["transfer", str(src / "study"), *GRID, "--no-progress"]
    assert main([*args, "--out", str(done)]) == 0
    assert [p.stat().st_mtime_ns for p in results] == stamps and (done / "transfer.json").read_bytes() == before
    capsys.readouterr()


def test_chunks_and_executor_do_not_change_the_numbers(src, done, tmp_path):
    args = ["transfer", str(src / "study" / "rl"), str(src / "study" / "sarsa"), *GRID]
    assert (
        main(
            [
                *args,
                "--no-progress",
                "--chunk-runs",
                "1",
                "--executor",
                "processes",
                "--workers",
                "2",
                "--out",
                str(tmp_path / "p"),
            ]
        )
        == 0
    )
    a = json.loads((done / "transfer.json").read_text())
    b = json.loads((tmp_path / "p" / "transfer.json").read_text())
    assert a["rows"] == b["rows"] and a["boundaries"] == b["boundaries"]


def test_the_boundary_is_the_first_value_past_the_threshold():
    src = T.Source("x", "/x", "rl", 4, "0" * 64, __import__("memetic_mj.config", fromlist=["TaskConfig"]).TaskConfig().validate())
    grid = {"friction": [1.0, 0.5, 0.2, 0.1]}
    S, F = Outcome.SUCCESS, Outcome.JACKKNIFE

    def outcome(rate):  # 4 runs x 20 starts, each run at ``rate``
        o = np.full((4, 20), F, np.int8)
        o[:, : int(round(rate * 20))] = S
        return {"outcome": o}

    res = {("x", "kinematic", "nominal"): outcome(0.8), ("x", "mujoco", "nominal"): outcome(0.8)}
    for v, rate in zip(grid["friction"], (0.8, 0.75, 0.7, 0.2), strict=True):  # drops 0, 5, 10, 60 pp
        res[("x", "mujoco", f"friction={v:g}")] = outcome(rate)
    s = T.summarize(res, [src], grid, 20, 0)
    (b,) = s["boundaries"]
    assert b["boundary"] == 0.2 and b["drop_pp"] == pytest.approx(10.0)  # 5 pp exactly is not past it
    drops = [x["drop_pp"] for x in s["rows"] if x["parameter"] == "friction"]
    assert drops == [0.0, 5.0, 10.0, 60.0]
    # the kinematic model stands in where every source is within 3 pp: here the nominal rig and friction 1
    assert [x["stands_in"] for x in s["stand_in"]] == [True, True, False, False, False]
    assert s["stand_in"][2] == {
        "parameter": "friction",
        "value": 0.5,
        "regime": "friction=0.5",
        "stands_in": False,
        "outside": {"x": 5.0},
    }
    assert "| friction=0.2 | **no** | x +10.0 |" in T.report(s)
    res[("x", "mujoco", "friction=0.5")] = outcome(0.85)  # 5 pp better than kinematic is as far off
    assert T.summarize(res, [src], grid, 20, 0)["stand_in"][2]["outside"] == {"x": -5.0}
    res[("x", "mujoco", "friction=0.5")] = outcome(0.75)
    res[("x", "mujoco", "friction=0.2")] = outcome(0.76)
    res[("x", "mujoco", "friction=0.1")] = outcome(0.78)
    assert T.summarize(res, [src], grid, 20, 0)["boundaries"][0]["boundary"] is None
    assert "none within the grid" in T.report(T.summarize(res, [src], grid, 20, 0))


def test_every_regime_uses_the_same_starts():
    from memetic_mj.config import TaskConfig

    task = TaskConfig().validate()
    a = T.start_states(task, 50, 3)
    b = T.start_states(task.in_regime(Regime(friction=0.2)), 50, 3)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], T.start_states(task, 50, 4)[0])


def test_the_grid_and_its_checks():
    assert T.parse_grid("friction=1,0.5; payload_kg=10") == {"friction": [1.0, 0.5], "payload_kg": [10.0]}
    assert T.check_grid(T.DEFAULT_GRID, "grid") == T.DEFAULT_GRID
    assert all(len(v) >= 4 for v in T.DEFAULT_GRID.values())
    labels = [r.label() for _, _, r in T.regimes({"friction": [1.0, 0.5]})]
    assert labels == ["nominal", "friction=1", "friction=0.5"]


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--values", "friction=0"], "regime.friction must be in (0, 10]"),
        (["--values", "grip=1"], "unknown regime setting"),
        (["--values", "friction"], "is not KEY=V,V"),
        (["--values", "friction=1,x"], "not a number"),
        (["--values", "friction=1,1"], "lists a value twice"),
        (["--values", "friction=1;friction=2"], "given twice"),
        (["--grid", "GRIDFILE"], "expected one [grid] table"),
        (["--starts", "0"], "--starts"),
    ],
)
def test_bad_grids_are_one_line_and_exit_2(src, tmp_path, args, needle, capsys):
    gf = tmp_path / "g.toml"
    gf.write_text("[other]\nx = 1\n")
    args = [gf.as_posix() if a == "GRIDFILE" else a for a in args]
    try:
        code = main(["transfer", str(src / "study"), *args, "--out", str(tmp_path / "o"), "--no-progress"])
    except SystemExit as exc:  # argparse's own checks: one line, exit 2 too
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "o").exists()


def test_bad_sources_and_targets_are_one_line_and_exit_2(src, tmp_path, capsys):
    def fails(argv, needle):
        code = main(["transfer", *argv, "--values", "friction=0.5", "--no-progress"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and needle in err[0], err

    fails([str(tmp_path / "nope"), "--out", str(tmp_path / "o")], "no such folder")
    (tmp_path / "empty").mkdir()
    fails([str(tmp_path / "empty"), "--out", str(tmp_path / "o")], "no experiment in it")
    fails([str(src / "study"), "--out", str(src / "study" / "rl" / "t")], "inside the experiment folder")
    ice = tmp_path / "ice"
    assert (
        main(
            [
                "train",
                "rl",
                "--backend",
                "mujoco",
                "--runs",
                "2",
                "--trials",
                "2",
                "--regime",
                "friction=0.4",
                "--no-progress",
                "--out",
                str(ice),
            ]
        )
        == 0
    )
    fails([str(ice), "--out", str(tmp_path / "o")], "transfer starts from results of the nominal rig")
    fails([str(src / "study" / "rl"), str(src / "study" / "rl"), "--out", str(tmp_path / "o")], "two sources are named rl")


def test_plan_projects_the_grids_cost_from_the_bench(src, tmp_path, capsys):
    bench = tmp_path / "bench.json"
    bench.write_text(json.dumps({"mujoco_threads1": {"closed_loop": 8.0}, "kinematic_robot_steps_per_s_N5000": 400.0}))
    folders = [str(src / "study")]
    grid = {"friction": [0.3]}
    p = plan_transfer(folders, grid, 10, 1, bench, [1, 2])
    with np.load(src / "study" / "rl" / "runs.npz") as z:
        rl_len = float(z["length"][:, -1].mean())
    assert p["mean_trial_steps"]["rl"] == pytest.approx(rl_len, abs=0.05)
    rl_mujoco = [r for r in p["rows"] if r["source"] == "rl" and r["backend"] == "mujoco"]
    from memetic_mj.config import TaskConfig
    from memetic_mj.rig.physics import model_layout_geometry

    nsub = model_layout_geometry(TaskConfig().validate())[1].nsub  # the committed rig's substeps per decision
    assert len(rl_mujoco) == 2 and rl_mujoco[0]["core_s"] == pytest.approx(3 * 10 * rl_len * nsub / 8.0, rel=1e-3, abs=0.05)
    assert p["jobs"] == 2 * (2 + 1) and p["trials"] == (3 + 2) * 10 * 3
    assert p["wall_h"]["2"] < p["wall_h"]["1"] and p["core_hours"] == pytest.approx(p["wall_h"]["1"], abs=0.01)
    assert plan_transfer(folders, grid, 20, 1, bench, [1])["core_hours"] >= 2 * p["core_hours"] - 0.01
    assert (
        main(["transfer", *folders, "--values", "friction=0.3", "--plan", "--bench", str(bench), "--out", str(tmp_path / "o")])
        == 0
    )
    out = capsys.readouterr().out
    assert "core-hours" in out and "overheads: not counted" in out and not (tmp_path / "o").exists()
    assert p["overheads"] is None
    # with the executor's measured overheads: every run-chunk pays its backend's chunk_s +
    # backend_build_s, and each core one worker start (the slower backend's)
    over = {"mujoco": (100.0, 20.0, 7.0), "kinematic": (1.0, 0.5, 3.0)}
    keys = ("chunk_s", "backend_build_s", "worker_start_s")
    data = json.loads(bench.read_text()) | {"executor_overheads": {b: dict(zip(keys, v, strict=True)) for b, v in over.items()}}
    bench.write_text(json.dumps(data))
    q = plan_transfer(folders, grid, 10, 1, bench, [1, 2])
    chunks = {b: sum(r["backend"] == b for r in p["rows"]) for b in over}  # 1 run per chunk
    n_chunks = {b: sum(3 if r["source"] == "rl" else 2 for r in p["rows"] if r["backend"] == b) for b in over}
    assert chunks["mujoco"] and chunks["kinematic"]
    extra_1 = sum(n_chunks[b] * (over[b][0] + over[b][1]) for b in over) + max(v[2] for v in over.values())
    assert q["wall_h"]["1"] == pytest.approx(p["wall_h"]["1"] + extra_1 / 3600, abs=2e-3)
    assert q["core_hours"] == p["core_hours"] and q["overheads"]["mujoco"]["chunk_s"] == 100.0
    assert q["wall_h"]["2"] > p["wall_h"]["2"]
