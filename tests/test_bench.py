"""The bench's side-by-side comparisons (their numbers are timings, so only their shape and
consistency are checked here)."""

import numpy as np
import pytest

from memetic_mj.learners import POPULATION_LEARNER, Config
from memetic_mj.tools import bench


def test_each_async_experiment_is_timed_beside_its_generational_twin():
    cfg = Config().validate()
    got = bench.async_pairs_trials_per_s(cfg, 1, 2, 1)
    assert got["runs"] == 1 and got["trials_per_robot"] == 2
    pairs = {"memetic_async": "memetic", "ga_k1_async_matched": "ga_k1"}
    assert set(got["async_over_generational"]) == set(pairs)
    assert set(got["trials_per_s"]) == set(pairs) | set(pairs.values())
    for a, g in pairs.items():
        assert got["trials_per_s"][a] > 0 and got["trials_per_s"][g] > 0
        assert got["async_over_generational"][a] == pytest.approx(got["trials_per_s"][a] / got["trials_per_s"][g])


def test_the_executors_overheads_are_measured_as_plan_reads_them(tmp_path):
    """executor_overheads gives the seconds plan reads (chunk_s, backend_build_s, worker_start_s),
    none negative, beside the chunk's own time; a bench file holding them passes the reader."""
    import json

    from memetic_mj.readers import read_bench_json
    from memetic_mj.tools.plan import overheads_from_bench

    got = bench.executor_overheads(Config().validate(), "kinematic", repeats=1, warm_chunks=1)
    assert set(got) == {"chunk_s", "backend_build_s", "worker_start_s", "chunk_work_s", "repeats"}
    assert min(got["chunk_s"], got["backend_build_s"], got["worker_start_s"]) >= 0 and got["chunk_work_s"] > 0
    f = tmp_path / "bench.json"
    f.write_text(json.dumps({"executor_overheads": {"kinematic": got}}))
    read_bench_json(f)
    o = overheads_from_bench(f, "kinematic")
    assert {k: o[k] for k in ("chunk_s", "backend_build_s", "worker_start_s")} == {
        k: got[k] for k in ("chunk_s", "backend_build_s", "worker_start_s")
    }
    assert overheads_from_bench(f, "mujoco") is None


def test_the_two_rigs_are_timed_side_by_side(monkeypatch):
    """Each of bench.RIGS is timed on its own model (the committed 25 ms rig first) and the speed-up is the
    12.5 ms rig's time over the 25 ms rig's."""
    from memetic_mj.experiments import physics_sweep

    seen = []

    def cost(task, rigs, control_steps, repeats):
        seen.append((task.model_path, rigs, control_steps, repeats))
        return {"truck_trailer.xml": 60.0, "rig_12p5ms/truck_trailer.xml": 102.0}[task.model_path]

    monkeypatch.setattr(physics_sweep, "cost_us_per_step", cost)
    got = bench.rig_control_step_us(Config().validate(), 5, 200, 300)
    assert seen == [(m, 200, 300, 5) for m in bench.RIGS] and bench.RIGS[0] == "truck_trailer.xml"
    assert got["us"] == {"truck_trailer.xml": 60.0, "rig_12p5ms/truck_trailer.xml": 102.0}
    assert got["speedup"] == pytest.approx(1.7)
    assert bench.rig_row(got)[1] == "60.0 us on the 25 ms rig, 102.0 us on the 12.5 ms rig (1.70x cheaper)"


def test_the_study_chunk_is_timed_alone_and_two_side_by_side(monkeypatch):
    """The study's chunk (GA k = 1, 2 runs of the population) is timed in this process and as two
    chunks at once in two workers; the per-worker pace is both chunks' physics steps over the
    wall time of the pair, per worker, and the efficiency its ratio to one process's."""
    from concurrent.futures import Future

    from memetic_mj.experiments import driver, execution

    calls = []

    class Pool:  # the workers, in this process: each task runs when submitted
        def __init__(self, workers):
            assert workers == 2

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def submit(self, fn, *args):
            f = Future()
            f.set_result(fn(*args))
            return None, f

    def fake_chunk(spec, a, b, ex=None, progress=None):
        calls.append((spec.learner, spec.backend, spec.runs, spec.trials, a, b, ex.threads))
        starts.append(spec.init_from)
        return {"length": np.full((b - a, 1, spec.population, 1), 7, np.uint16)}

    monkeypatch.setattr(driver, "run_chunk", fake_chunk)
    monkeypatch.setattr(execution, "WorkerPool", Pool)
    starts = []
    got = bench.study_chunk_rate(Config().validate(), generations=3, repeats=1, warm_from=None)
    assert got["warm_from"] is None and set(starts) == {None}  # from random tables
    timed = [c for c in calls if c[3] == 3]
    # a first chunk this process does not count, the chunk alone, then the pair
    assert timed == [(POPULATION_LEARNER, "mujoco", 4, 3, a, b, 1) for a, b in ((0, 1), (0, 2), (0, 2), (2, 4))]
    assert all(c[2:4] == (1, 1) for c in calls if c[3] != 3)  # the warm-ups: one run of one trial
    assert got["rigs"] == 100 and got["substeps"] == 4
    assert got["one_process"] > 0 and got["per_worker_of_2"] > 0
    assert got["parallel_efficiency"] == pytest.approx(got["per_worker_of_2"] / got["one_process"])
    # from the committed study's learned populations, where they are (every chunk, in every worker)
    from pathlib import Path

    study = Path(__file__).resolve().parents[1] / "results/mujoco"
    calls.clear(), starts.clear()
    got = bench.study_chunk_rate(Config().validate(), generations=3, repeats=1, warm_from=str(study))
    src = study / POPULATION_LEARNER
    assert got["warm_from"] == str(src) and set(starts) == {str(src)} and len(starts) == 6
    got = bench.study_chunk_rate(Config().validate(), generations=3, repeats=1, warm_from=str(study / "nowhere"))
    assert got["warm_from"] is None


def test_a_ratio_is_the_median_of_interleaved_pairs_in_alternating_order():
    """paired_ratio runs the two sides in turns (A B, B A, A B, ...), so a host that slows down
    over the pairs hits both sides of each, and reports the median of the per-pair ratios with
    their range."""
    calls, clock = [], [0]

    def rate(side, base):
        def f():
            clock[0] += 1
            calls.append(side)
            return base / clock[0]  # the host gets slower at every call

        return f

    p = bench.paired_ratio(rate("a", 2.0), rate("b", 1.0), pairs=5)
    assert calls == ["a", "b", "b", "a", "a", "b", "b", "a", "a", "b"]
    assert p["pairs"] == 5 and len(p["ratios"]) == 5
    # each pair's two calls are adjacent: a slow-down between pairs cancels, within one it is one step
    assert p["ratios"] == pytest.approx([2 * 2 / 1, 2 * 3 / 4, 2 * 6 / 5, 2 * 7 / 8, 2 * 10 / 9])
    assert p["median"] == pytest.approx(np.median(p["ratios"])) and p["low"] == min(p["ratios"]) and p["high"] == max(p["ratios"])
    assert p["best_a"] == pytest.approx(2.0) and p["best_b"] == pytest.approx(1.0 / 2)
    assert "median of 5 interleaved pairs; range" in bench.ratio_words(p)


def test_render_frames_are_timed_as_render_makes_them():
    got = bench.render_frames_per_s(Config().validate(), frames=2)
    assert got["frames_per_s"] > 0 and (got["width"], got["height"], got["cameras"]) == (640, 480, 2)
    assert got["offsamples"] == 4  # the model's multisampling, which render uses as it is


def test_each_encoding_is_timed_beside_the_grid_and_reported():
    """bench times every built-in encoding but the grid on the same engine and rigs, and its
    table gives each one's rate and its paired ratio to the grid."""
    from memetic_mj.encoding import BUILTIN
    from memetic_mj.learners import Config
    from memetic_mj.tools.bench import bench_encodings, format_table, kinematic_steps_per_s

    kinds = [e.kind for e in bench_encodings()]
    assert kinds == [k for k in BUILTIN if k != "grid"]
    cfg = Config().validate()
    for enc in bench_encodings():
        assert kinematic_steps_per_s(cfg, 50, 1, encoding=enc) > 0
    rows = {"encoding_over_grid": {"tiles": 0.61}, "kinematic_robot_steps_per_s_N5000_tiles": 1.5e6}
    rows["encoding_over_grid_pairs"] = {"tiles": {"pairs": 5, "low": 0.55, "high": 0.89, "median": 0.61}}
    table = format_table(_minimal_bench() | rows)
    assert "meme encoding tiles" in table and "1,500,000" in table and "0.61 x the paper's grid" in table


def _minimal_bench() -> dict:
    """The committed bench's numbers (results/bench.json), which format_table reads."""
    import json
    from pathlib import Path

    return json.loads((Path(__file__).resolve().parent.parent / "results" / "bench.json").read_text())
