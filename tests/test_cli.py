"""Tiny-budget smoke tests of the command line, determinism of results, and bad input."""

import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from memetic_mj.cli import main
from memetic_mj.config import MODELS_DIR
from memetic_mj.rig.geometry import model_fingerprint


def run(*args):
    return subprocess.run([sys.executable, "-m", "memetic_mj.cli", *args], capture_output=True, text=True)


def test_train_rl_writes_all_outputs_and_is_deterministic(tmp_path, capsys):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for out, seed in ((a, 0), (b, 0), (c, 1)):
        assert (
            main(["train", "rl", "--runs", "3", "--trials", "20", "--seed", str(seed), "--out", str(out), "--no-progress"]) == 0
        )
    for f in ("config.json", "curve.csv", "runs.npz", "policies.npz", "curve.png"):
        assert (a / f).is_file()
    header = (a / "curve.csv").read_text().splitlines()[0].split(",")
    assert header[:7] == ["trials_per_robot", "total_trials", "fleet_time_s", "success_rate", "ci95_low", "ci95_high", "runs"]
    for f in ("curve.csv", "curve_time.csv", "runs.npz", "policies.npz"):
        assert (a / f).read_bytes() == (b / f).read_bytes()
    ra, rc = np.load(a / "runs.npz"), np.load(c / "runs.npz")
    # RL's fleet clock is its own driving time: trials back to back, 0.1 s per control step
    end = np.cumsum(ra["length"][:, :, 0, 0], axis=1) * 0.1
    np.testing.assert_allclose(ra["end_s"][:, :, 0, 0], end)
    np.testing.assert_allclose(ra["start_s"] + ra["length"] * 0.1, ra["end_s"])
    rows = (a / "curve.csv").read_text().splitlines()[1:]
    np.testing.assert_allclose([float(r.split(",")[2]) for r in rows], end[:, [9, 19]].mean(axis=0), atol=1e-6)
    assert not np.array_equal(ra["outcome"], rc["outcome"]) or not np.array_equal(ra["length"], rc["length"])
    meta = json.loads((a / "config.json").read_text())
    assert meta["seed"] == 0 and meta["memetic_mj_version"] and meta["geometry"]["hitch_offset_m"] == 0.1
    pol = np.load(a / "policies.npz")
    assert pol["tables"].shape == (3, 1, 64) and pol["best"].shape == (3, 64)
    assert np.load(a / "runs.npz")["outcome"].shape == (3, 20, 1, 1)


@pytest.mark.parametrize(
    "learner,extra",
    [
        ("ga", ["--fitness-trials", "2", "--population", "6"]),
        ("memetic", ["--population", "6"]),
        ("ga", ["--fitness-trials", "2", "--population", "6", "--schedule", "async"]),
        ("memetic", ["--population", "6", "--schedule", "async"]),
    ],
)
def test_train_population_learners(tmp_path, learner, extra):
    out = tmp_path / learner
    args = ["train", learner, "--runs", "2", "--trials", "4", "--no-progress", *extra]
    assert main([*args, "--out", str(out)]) == 0
    header = (out / "curve.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["generation", "trials_per_robot", "total_trials", "fleet_time_s", "success_rate"]
    pol = np.load(out / "policies.npz")
    assert pol["tables"].shape == (2, 6, 64) and pol["best"].shape == (2, 64)
    z = np.load(out / "runs.npz")
    start, end, k = z["start_s"], z["end_s"], z["length"].shape[3]
    assert start.shape == z["outcome"].shape
    np.testing.assert_allclose(start + 0.1 * z["length"], end)
    np.testing.assert_allclose(start[..., 1:], end[..., :-1])  # a robot's k trials run back to back
    first, last = start[..., 0], end[..., -1]  # (runs, steps, robots): each robot's steps
    if "async" in extra:  # a robot starts its next step when its own last one ends
        np.testing.assert_allclose(first[:, 1:], last[:, :-1])
        assert json.loads((out / "config.json").read_text())["config"][learner]["schedule"] == "async"
    else:  # the next generation starts for all when the slowest robot is done
        np.testing.assert_allclose(first[:, 1:], last[:, :-1].max(axis=2, keepdims=True).repeat(6, axis=2))
        assert "schedule" not in json.loads((out / "config.json").read_text())["config"][learner]
    again = tmp_path / "again"
    assert main([*args, "--out", str(again)]) == 0
    for f in ("curve.csv", "curve_time.csv", "runs.npz", "policies.npz"):
        assert (out / f).read_bytes() == (again / f).read_bytes(), f
    assert k == (2 if learner == "ga" else 1)


@pytest.mark.parametrize("learner", ["rl", "sarsa"])
def test_train_on_mujoco_backend(tmp_path, learner):
    out = tmp_path / "mj"
    args = ["train", learner, "--backend", "mujoco", "--runs", "2", "--trials", "2", "--out", str(out), "--no-progress"]
    assert main(args) == 0
    meta = json.loads((out / "config.json").read_text())
    assert meta["backend"] == "mujoco"
    assert meta["model_sha256"] == model_fingerprint(MODELS_DIR / "truck_trailer.xml")
    assert np.load(out / "runs.npz")["outcome"].shape == (2, 2, 1, 1)


def test_changed_physics_is_another_experiment(tmp_path, capsys):
    models = tmp_path / "models"
    shutil.copytree(MODELS_DIR, models)
    toml = tmp_path / "c.toml"
    toml.write_text(f"[task]\nmodel_path = '{models / 'truck_trailer.xml'}'\n")
    args = ["train", "rl", "--backend", "mujoco", "--runs", "1", "--trials", "1", "--config", str(toml), "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "mj")]) == 0
    # the same files elsewhere are the same model: the bundled rig finds its results there
    bundled = ["train", "rl", "--backend", "mujoco", "--runs", "1", "--trials", "1", "--no-progress"]
    capsys.readouterr()
    assert main([*bundled, "--out", str(tmp_path / "mj")]) == 0
    assert "already holds this experiment's results" in capsys.readouterr().out
    physics = models / "common" / "physics.xml"
    text = physics.read_text()
    changed = re.sub(r'timestep="[0-9.]+"', 'timestep="0.02"', text)  # geometry unchanged
    assert changed != text and 'timestep="0.02"' not in text
    physics.write_text(changed)
    assert main([*args, "--out", str(tmp_path / "mj")]) == 2
    assert "holds another experiment" in capsys.readouterr().err


@pytest.mark.parametrize("learner", ["ga", "memetic"])
def test_async_schedule_on_mujoco_backend(tmp_path, learner):
    out = tmp_path / "mj"
    args = ["train", learner, "--backend", "mujoco", "--runs", "1", "--trials", "2", "--population", "4"]
    assert main([*args, "--schedule", "async", "--out", str(out), "--no-progress"]) == 0
    z = np.load(out / "runs.npz")
    np.testing.assert_allclose(z["start_s"][:, 1, :, 0], z["end_s"][:, 0, :, -1])
    assert "fleet_time_s" in (out / "curve.csv").read_text().splitlines()[0]


def test_reproduce_tiny(tmp_path):
    out = tmp_path / "rep"
    assert main(["reproduce", "--runs", "3", "--trials-rl", "20", "--trials-pop", "10", "--out", str(out), "--no-progress"]) == 0
    for f in ("fig2.png", "fig3.png", "fig4.png", "fig5.png", "fig6.png", "fig6.csv", "fig7.png", "claims.json", "CLAIMS.md"):
        assert (out / f).is_file(), f
    claims = json.loads((out / "claims.json").read_text())["claims"]
    assert [c["id"] for c in claims] == [1, 2, 3, 4, 5, 6, 7]
    fig7 = [row.split(",")[:2] for row in (out / "fig7.csv").read_text().splitlines()[1:]]
    for name in ("ga_k1", "ga_k1_async", "ga_k1_async_matched", "memetic", "memetic_async", "rl"):
        assert [name, "trials_per_robot"] in fig7, name
    waits = claims[6]["waiting_fraction"]
    assert waits["ga_k1_async_matched"]["mean"] == 0 and 0 < waits["ga_k1"]["mean"] < 1
    assert "sarsa" in {row.split(",")[0] for row in (out / "fig2.csv").read_text().splitlines()[1:]}
    md = (out / "CLAIMS.md").read_text()
    word = {"holds": "**holds**", "contradicted": "**contradicted**", "not resolved": "not resolved"}
    word["not evaluated"] = "not evaluated"
    for c in claims:  # the report says what claims.json says, claim by claim and check by check
        assert f"## {c['id']}. {c['claim']} ({c['figure']}): {word[c['verdict']]}" in md
        for ch in c["checks"]:
            assert f"{ch['comparison']} at {ch['at']}" in md or ch["comparison"] in md
            if "p" in ch:
                line = (
                    f"{ch['comparison']} at {ch['at']}: means {ch['mean_a']:.3f} vs {ch['mean_b']:.3f} (diff {ch['diff']:+.3f})"
                )
                line += f", p = {ch['p']:.2g} (reverse {ch['p_reverse']:.2g}"
                assert line in md and f"-> {ch['verdict']}" in md
            if ch.get("verdict") == "not resolved":  # with the runs to confirm and to contradict, or why none can be given
                assert ("runs_to_confirm" in ch and "runs_to_contradict" in ch) or ch.get("why")
    report = json.loads((out / "claims.json").read_text())
    assert report["study"]["file"] == "memetic_mj/studies/paper.toml" and len(report["study"]["sha256"]) == 64
    assert report["provenance"]["memetic_mj_version"]
    mtime = (out / "rl" / "runs.npz").stat().st_mtime_ns
    assert main(["reproduce", "--runs", "3", "--trials-rl", "20", "--trials-pop", "10", "--out", str(out), "--no-progress"]) == 0
    assert (out / "rl" / "runs.npz").stat().st_mtime_ns == mtime  # complete experiments are loaded, not rerun


@pytest.mark.parametrize(
    "args,needle",
    [
        (["train", "qlearning"], "unknown learner 'qlearning' (choose from: rl, ga, memetic, sarsa"),
        (["train", "rl", "--population", "5"], "--population does not apply to learner 'rl'"),
        (["train", "rl", "--backend", "bullet"], "invalid choice: 'bullet'"),
        (["train", "rl", "--runs", "0"], "positive integer"),
        (["train", "rl", "--trials", "-3"], "positive integer"),
        (["train", "ga", "--population", "1", "--runs", "1", "--trials", "1"], "ga.population must be in [2, 100000], got 1"),
        (["train", "ga", "--fitness-trials", "0"], "positive integer"),
        (["train", "rl", "--config", "/nonexistent.toml"], "config file not found"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, needle):
    r = run(*args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr


@pytest.mark.parametrize(
    "toml,needle",
    [
        ("[task]\nspeed = 1.0\n", "unknown key 'task.speed'"),
        ("[task]\ngoal_radius_m = -1.0\n", "goal_radius_m"),
        ("[ga]\nelite_fraction = 1.0\n", "elite_fraction"),
        ("[ga]\nmutation_rate = 2.0\n", "mutation_rate"),
        ("[memetic]\nimitated_score = 'copy'\n", "imitated_score"),
        ("[task]\nmodel_path = 'missing.xml'\n", "no such file"),
        ("[task]\nstart_distance_m = 0.5\n", "inside the goal"),
    ],
)
def test_bad_toml_is_one_line_and_exit_2(tmp_path, toml, needle):
    f = tmp_path / "c.toml"
    f.write_text(toml)
    r = run("train", "rl", "--config", str(f), "--runs", "1", "--trials", "1", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and needle in r.stderr
    assert not (tmp_path / "o").exists()


def test_output_folder_of_another_experiment_is_refused_and_untouched(tmp_path):
    out = tmp_path / "x"
    assert main(["train", "rl", "--runs", "2", "--trials", "10", "--out", str(out), "--no-progress"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    r = run("train", "rl", "--runs", "2", "--trials", "20", "--out", str(out))
    assert r.returncode == 2 and "holds another experiment" in r.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    other = tmp_path / "notes"
    other.mkdir()
    (other / "mine.txt").write_text("keep")
    r = run("train", "rl", "--runs", "1", "--trials", "1", "--out", str(other))
    assert r.returncode == 2 and (other / "mine.txt").read_text() == "keep"


def test_help_explains():
    r = run("train", "--help")
    assert r.returncode == 0 and "--fitness-trials" in r.stdout and "examples:" in r.stdout


def test_reproduce_subset_of_experiments(tmp_path):
    out = tmp_path / "sub"
    assert (
        main(
            [
                "reproduce",
                "--runs",
                "2",
                "--trials-rl",
                "20",
                "--trials-pop",
                "10",
                "--only",
                "rl,memetic",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    assert (out / "fig6.png").is_file() and not (out / "fig3.png").exists() and not (out / "ga_k1").exists()
    claims = {c["id"]: c["verdict"] for c in json.loads((out / "claims.json").read_text())["claims"]}
    assert claims[2] == claims[3] == "not evaluated"
    for only in ("qlearning", "", "rl,,memetic"):
        r = run("reproduce", "--only", only, "--out", str(tmp_path / "bad"))
        assert r.returncode == 2 and "--only" in r.stderr and len(r.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "bad").exists()


def test_reproduce_passes_its_execution_options_on(tmp_path, monkeypatch):
    """reproduce hands --executor/--workers/--chunk-runs/--threads/--pool-size to every experiment."""
    import memetic_mj.experiments.reproduce as rep

    seen = []
    real = rep.train
    monkeypatch.setattr(rep, "train", lambda spec, out, ctx: seen.append(ctx.ex) or real(spec, out, ctx))
    args = ["reproduce", "--runs", "2", "--trials-rl", "10", "--trials-pop", "10", "--only", "rl,memetic", "--no-progress"]
    opts = ["--executor", "processes", "--workers", "2", "--chunk-runs", "1", "--threads", "1", "--pool-size", "7"]
    assert main([*args, *opts, "--out", str(tmp_path / "p")]) == 0
    assert len(seen) == 2
    for ex in seen:
        assert (ex.executor, ex.workers, ex.chunk_runs, ex.threads, ex.pool_size) == ("processes", 2, 1, 1, 7)
    assert main([*args, "--out", str(tmp_path / "l")]) == 0
    for name in ("rl", "memetic"):
        assert (tmp_path / "p" / name / "curve.csv").read_bytes() == (tmp_path / "l" / name / "curve.csv").read_bytes()
    r = run(*args, "--executor", "ray", "--ray-address", "127.0.0.1:9", "--out", str(tmp_path / "r"))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "r").exists()


def test_reproduce_runs_experiments_at_once_through_one_pool(tmp_path, monkeypatch):
    """With the processes executor and no --chunk-runs, every experiment shares one worker pool,
    a single-robot learner's runs form one chunk, a population learner's are split only when
    there are more workers than experiments, and the results equal a local run's."""
    from memetic_mj.analysis.study import load_study
    from memetic_mj.experiments.context import ExecConfig
    from memetic_mj.experiments.execution import executor_for
    from memetic_mj.experiments.reproduce import experiment_specs
    from memetic_mj.learners import Config

    specs = experiment_specs(load_study(), "kinematic", 100, 0, Config())

    def chunk(name, workers):
        return executor_for(ExecConfig("processes", workers)).study_chunk_runs(specs[name], 6)

    assert [chunk(n, 2) for n in ("rl", "ga_k1", "memetic")] == [100, 100, 100]
    assert [chunk(n, 16) for n in ("rl", "ga_k1", "sarsa")] == [100, 50, 100]
    assert executor_for(ExecConfig("processes", 16, chunk_runs=7)).study_chunk_runs(specs["ga_k1"], 6) is None  # the setting's
    import memetic_mj.experiments.reproduce as rep

    seen = {}
    real = rep.train
    monkeypatch.setattr(rep, "train", lambda spec, out, ctx: seen.setdefault(spec.learner, (spec, ctx)) and real(spec, out, ctx))
    args = ["reproduce", "--runs", "3", "--trials-rl", "10", "--trials-pop", "10", "--only", "rl,memetic", "--no-progress"]
    assert main([*args, "--executor", "processes", "--workers", "2", "--out", str(tmp_path / "p")]) == 0
    ctx = {n: c for n, (_, c) in seen.items()}
    assert ctx["rl"].ex.chunk_runs == 3 and ctx["memetic"].ex.chunk_runs == 3  # 2 workers, 2 experiments: 1 chunk each
    rl, mem = ctx["rl"].pool, ctx["memetic"].pool  # views of one pool, each at its experiment's rank
    assert rl.pool is not None and rl.pool is mem.pool
    costlier = max(seen, key=lambda n: rep._cost(seen[n][0]))
    assert sorted((rl.priority, mem.priority)) == [0, 1] and ctx[costlier].pool.priority == 0  # its chunks first
    assert main([*args, "--out", str(tmp_path / "l")]) == 0
    for name in ("rl", "memetic"):
        for f in ("curve.csv", "runs.npz", "policies.npz"):
            assert (tmp_path / "p" / name / f).read_bytes() == (tmp_path / "l" / name / f).read_bytes()
