"""``memetic-mj plan``: the study's cost model on hand-made numbers."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from memetic_mj.analysis.study import load_study
from memetic_mj.cli import main
from memetic_mj.learners import Config
from memetic_mj.tools.plan import makespan, plan


def test_makespan_places_the_largest_chunks_first():
    # 2 cores: 5 -> A, 4 -> B, 3 -> B (7), 3 -> A (8), 3 -> B (10)
    assert makespan([3, 5, 3, 4, 3], 2) == 10
    # 3 cores: 5 -> A, 4 -> B, 3 -> C, 3 -> C (6), 3 -> B (7)
    assert makespan([3, 3, 4, 5, 3], 3) == 7
    assert makespan([7, 1, 1], 8) == 7  # never below the longest chunk
    assert makespan([1.0] * 10, 4) == 3.0  # never below total / cores, in whole chunks
    assert makespan([], 4) == 0.0
    with pytest.raises(ValueError):
        makespan([1.0], 0)


def test_makespan_charges_each_chunk_its_overhead_and_each_used_core_one_start():
    # 2 cores, 1 s per chunk, 2 s per core's start: A = 2 + (4 + 1) = 7, B = 2 + (3 + 1) + (3 + 1) = 10
    assert makespan([4, 3, 3], 2, per_chunk=1.0, start=2.0) == 10.0
    assert makespan([4, 3, 3], 2) == 6.0
    # a core that gets no chunk starts no worker: one chunk on 8 cores is one start and one chunk
    assert makespan([5.0], 8, per_chunk=0.5, start=2.0) == 7.5
    assert makespan([], 8, per_chunk=0.5, start=2.0) == 0.0


def test_the_projection_counts_the_measured_overheads_and_reports_the_scaling(tmp_path):
    """With overheads each run-chunk costs chunk_s + backend_build_s more and each used core one
    worker start; the speed-up is one process's time for the work over the wall time, and the
    efficiency is that over the cores; without overheads 2 cores of 8 equal runs are exactly 2x."""
    budgets = {"trials_rl": 4}
    bare = plan(STUDY, "kinematic", 8, 0, Config(), budgets, ["rl"], tmp_path / "none", rate=1.0, cores=[1, 2, 16])
    assert bare["overheads"] is None and bare["speedup"]["2"] == 2.0 and bare["efficiency"]["2"] == 1.0
    work = 4 * 150  # seconds per run at 1 step/s: 4 trials of the default 150 steps
    assert bare["speedup"]["16"] == 8.0 and bare["efficiency"]["16"] == 0.5  # 8 runs cannot fill 16 cores
    o = {"chunk_s": 10.0, "backend_build_s": 5.0, "worker_start_s": 30.0, "from": "b.json"}
    p = plan(STUDY, "kinematic", 8, 0, Config(), budgets, ["rl"], tmp_path / "none", 1.0, [1, 2, 16], overheads=o)
    assert p["overheads"] == o
    assert p["wall_h"]["2"] == round((30 + 4 * (work + 15)) / 3600, 3)
    assert p["wall_h"]["16"] == round((30 + work + 15) / 3600, 3)
    assert p["speedup"]["2"] == round(8 * work / (30 + 4 * (work + 15)), 2) < 2.0
    assert p["efficiency"]["16"] == round(8 * work / (30 + work + 15) / 16, 3)


def test_plan_reads_the_overheads_from_the_bench_file_and_refuses_bad_ones(tmp_path, capsys):
    bench = tmp_path / "bench.json"
    o = {"chunk_s": 0.004, "backend_build_s": 0.001, "worker_start_s": 1.5, "chunk_work_s": 0.01, "repeats": 3}
    bench.write_text(json.dumps({"kinematic_robot_steps_per_s_N5000": 1e6, "executor_overheads": {"kinematic": o}}))
    args = ["plan", "--backend", "kinematic", "--runs", "2", "--only", "rl", "--bench", str(bench), "--cores", "4"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "0.005 s per chunk" in text and "1.50 s to start each core's worker" in text and "efficiency" in text
    bench.write_text(json.dumps({"kinematic_robot_steps_per_s_N5000": 1e6}))  # an older bench: not counted
    assert main(args) == 0 and "overheads: not counted" in capsys.readouterr().out
    for bad in (-0.1, "fast", True):
        o2 = o | {"worker_start_s": bad}
        bench.write_text(json.dumps({"kinematic_robot_steps_per_s_N5000": 1e6, "executor_overheads": {"kinematic": o2}}))
        cmd = [sys.executable, "-m", "memetic_mj.cli", *args]
        r = subprocess.run(cmd, capture_output=True, text=True)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and "executor_overheads.kinematic.worker_start_s" in lines[0], r.stderr


def test_a_mujoco_plan_takes_the_study_chunks_measured_pace(tmp_path, capsys):
    """On MuJoCo the bench's study chunk sets one core's speed (not the 200-rig closed loop),
    and its two-worker pace slows every projection with more than one core by that factor; a
    bench without it (an older one) falls back to the closed loop, and a broken one is ignored."""
    from memetic_mj.tools.plan import overheads_from_bench, rate_from_bench

    bench = tmp_path / "bench.json"
    o = {"chunk_s": 0.0, "backend_build_s": 0.0, "worker_start_s": 0.0, "chunk_work_s": 1.0, "repeats": 3}
    chunk = {"one_process": 50_000.0, "per_worker_of_2": 40_000.0, "parallel_efficiency": 0.8}
    data = {"mujoco_threads1": {"closed_loop": 65_000.0}, "executor_overheads": {"mujoco": o, "kinematic": o}}
    bench.write_text(json.dumps(data | {"mujoco_study_chunk": chunk}))
    assert rate_from_bench(bench, "mujoco") == 50_000.0
    got = overheads_from_bench(bench, "mujoco")
    assert got["parallel_efficiency"] == 0.8 and "parallel_efficiency" not in overheads_from_bench(bench, "kinematic")
    budgets = {"trials_rl": 4}
    p = plan(STUDY, "kinematic", 8, 0, Config(), budgets, ["rl"], tmp_path / "none", 1.0, [1, 2, 4], overheads=got)
    work = 4 * 150
    assert p["wall_h"]["1"] == round(8 * work / 3600, 3)  # one core: one process's own pace
    assert p["wall_h"]["2"] == round(4 * work / 0.8 / 3600, 3) and p["efficiency"]["4"] == 0.8
    args = ["plan", "--backend", "mujoco", "--runs", "2", "--only", "rl", "--bench", str(bench), "--cores", "2"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "speed 50,000 physics steps/s per core" in text and "0.80 of one process's speed" in text
    bench.write_text(json.dumps(data))  # an older bench: the closed loop, one process's pace on every core
    assert rate_from_bench(bench, "mujoco") == 65_000.0
    assert "parallel_efficiency" not in overheads_from_bench(bench, "mujoco")
    for key, bad in (("one_process", -1.0), ("parallel_efficiency", "fast"), ("parallel_efficiency", True)):
        bench.write_text(json.dumps(data | {"mujoco_study_chunk": chunk | {key: bad}}))
        r = subprocess.run([sys.executable, "-m", "memetic_mj.cli", *args], capture_output=True, text=True)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and f"mujoco_study_chunk.{key}" in lines[0], r.stderr


def _reference(folder, name, length):
    (folder / name).mkdir(parents=True)
    np.savez_compressed(folder / name / "runs.npz", length=length, outcome=np.ones(length.shape, dtype=np.int8))


STUDY = load_study()


def test_work_is_trials_times_lengths_times_substeps(tmp_path):
    # a reference study: RL trials of 100 steps then 200; GA k=5 generations of mean 50 steps
    _reference(tmp_path, "rl", np.tile(np.array([100, 200], np.uint16)[None, :, None, None], (3, 1, 1, 1)))
    _reference(tmp_path, "ga_k5", np.full((2, 4, 50, 5), 50, np.uint16))
    import mujoco

    cfg = Config()
    sub = round(cfg.task.control_period_s / mujoco.MjModel.from_xml_path(str(cfg.task.model_file)).opt.timestep)
    assert sub > 1
    budgets = {"trials_rl": 3, "trials_pop": 25}
    p = plan(STUDY, "mujoco", 4, 0, cfg, budgets, ["rl", "ga_k5"], tmp_path, rate=1000.0, cores=[1, 2, 8])
    rl, ga = p["experiments"]
    # RL: 3 trials per run (100, 200, then the last 10 steps' mean 150) x the rig's substeps per decision
    assert rl["sim_steps"] == 4 * (100 + 200 + 150) * sub
    assert rl["mean_trial_steps"] == 150.0 and "extended" in rl["lengths_from"]
    # GA k=5, 25 trials per robot: 5 generations of 50 robots x 5 trials x 50 steps x substeps
    assert ga["sim_steps"] == 4 * 5 * 50 * 5 * 50 * sub
    assert ga["core_hours"] == round(ga["sim_steps"] / 1000 / 3600, 2)
    per_run = [(100 + 200 + 150) * sub] * 4 + [5 * 50 * 5 * 50 * sub] * 4
    assert p["wall_h"] == {str(c): round(makespan(per_run, c) / 1000 / 3600, 3) for c in (1, 2, 8)}
    assert p["wall_h"]["1"] > p["wall_h"]["2"] > p["wall_h"]["8"]
    # the kinematic backend has one step per decision; a missing reference is charged 150 steps
    k = plan(STUDY, "kinematic", 1, 0, Config(), budgets, ["rl"], tmp_path / "none", rate=1.0, cores=[1])
    assert k["experiments"][0]["sim_steps"] == 3 * 150
    # a claims report's extra runs replace the run count, per experiment
    x = plan(STUDY, "kinematic", 1, 0, Config(), budgets, None, tmp_path / "none", 1.0, [1], {"rl": 7, "ga_k5": 0})
    assert [(e["experiment"], e["runs"]) for e in x["experiments"]] == [("rl", 7)] and x["sim_steps"] == 7 * 3 * 150


def test_plan_from_a_claims_report_counts_only_the_missing_runs(tmp_path, capsys):
    from memetic_mj.tools.plan import extra_runs_from_claims

    f = tmp_path / "claims.json"
    need = {"per_experiment": {"rl": 40, "ga_k1": 8}, "extra_runs": 30, "unresolvable": []}
    f.write_text(json.dumps({"claims": [], "experiments": {"rl": {"runs": 10}, "ga_k1": {"runs": 10}}, "runs_needed": need}))
    assert extra_runs_from_claims(f) == {"rl": 30}  # ga_k1 already has more than it needs
    assert main(["plan", "--claims", str(f), "--rate", "1e6", "--cores", "4", "--trials-rl", "10"]) == 0
    out = capsys.readouterr().out
    assert "the extra runs the unresolved checks of" in out and "\nrl " in out and "ga_k1" not in out
    f.write_text(json.dumps({"claims": []}))
    assert main(["plan", "--claims", str(f), "--rate", "1e6"]) == 2


def test_plan_command_prints_and_writes_json(tmp_path, capsys):
    out = tmp_path / "plan.json"
    args = ["plan", "--runs", "2", "--only", "rl,memetic", "--rate", "5e4", "--cores", "16,64", "--json", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "on   16 cores" in text and "on   64 cores" in text and "memetic" in text
    p = json.loads(out.read_text())
    assert set(p["wall_h"]) == {"16", "64"} and [e["experiment"] for e in p["experiments"]] == ["rl", "memetic"]


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--cores", "0,16"], "--cores takes a comma list of positive integers"),
        (["--cores", "many"], "--cores takes a comma list"),
        (["--rate", "-3"], "--rate must be a positive number"),
        (["--only", "rl,nope"], "--only: no experiment 'nope'"),
        (["--only", ""], "--only takes a comma list"),
        (["--budget", "trials_rl"], "--budget takes NAME=N"),
        (["--budget", "nope=3", "--rate", "1"], "unknown budget nope"),
        (["--study", "{tmp}/none.toml"], "study file not found"),
        (["--bench", "{tmp}/missing.json"], "no such file"),
        (["--rate", "1e4", "--json", "{tmp}"], "is a folder"),
    ],
)
def test_plan_bad_input_is_one_line_and_exit_2(tmp_path, args, needle):
    cmd = [sys.executable, "-m", "memetic_mj.cli", "plan", *[a.format(tmp=tmp_path) for a in args]]
    r = subprocess.run(cmd, capture_output=True, text=True)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith("memetic-mj: error:") and needle in lines[0], lines[0]


def test_lengths_follow_the_speed_and_a_warm_start_begins_where_its_source_ended(tmp_path):
    """Lengths measured at 0.5 m/s are halved at 1 m/s; a warm start with no reference of its
    own is charged its source's last ten steps; an experiment pinned to another backend is
    listed as left out, not costed at this backend's rate."""
    ref = tmp_path / "ref"
    assert main(["train", "rl", "--runs", "1", "--trials", "14", "--out", str(ref / "rl"), "--no-progress"]) == 0
    own = np.load(ref / "rl" / "runs.npz")["length"].reshape(14).astype(float)
    study = tmp_path / "s.toml"
    study.write_text(
        f"""
[study]
name = "s"
[budgets.b]
default = 4
[[experiments]]
name = "rl"
learner = "rl"
budget = "b"
config.regime = {{ speed_mps = 1.0 }}
[[experiments]]
name = "warm"
learner = "rl"
budget = "b"
init_from = "{(ref / "rl").as_posix()}"
config.regime = {{ speed_mps = 1.0 }}
[[experiments]]
name = "kin"
learner = "rl"
budget = "b"
backend = "kinematic"
"""
    )
    p = plan(load_study(study), "mujoco", 1, 0, Config(), None, None, ref, rate=1.0, cores=[1])
    rows = {r["experiment"]: r for r in p["experiments"]}
    assert set(rows) == {"rl", "warm"} and p["left_out"] == {"kin": "kinematic"}
    assert rows["rl"]["mean_trial_steps"] == round(own[:4].mean() / 2, 1) and "x 0.5/1 m/s" in rows["rl"]["lengths_from"]
    assert rows["warm"]["mean_trial_steps"] == round(own[-10:].mean() / 2, 1) and "warm start" in rows["warm"]["lengths_from"]
    # at the reference's own speed nothing is scaled; a missing reference is 150 steps at 0.5 m/s
    same = plan(STUDY, "kinematic", 1, 0, Config(), {"trials_rl": 2}, ["rl"], ref, rate=1.0, cores=[1])
    assert same["experiments"][0]["sim_steps"] == own[:2].sum() and "left_out" not in same
    task = Config().task
    fast = dataclasses.replace(Config(), task=dataclasses.replace(task, speed_mps=1.5))
    k = plan(STUDY, "kinematic", 1, 0, fast, {"trials_rl": 2}, ["rl"], tmp_path / "none", rate=1.0, cores=[1])
    assert k["experiments"][0]["mean_trial_steps"] == 50
