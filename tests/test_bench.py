"""The bench's side-by-side comparisons (their numbers are timings, so only their shape and
consistency are checked here)."""

import pytest

from memetic_mj.learners import Config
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
    """Each of bench.RIGS is timed on its own model (the 25 ms rig first) and the speed-up is the
    12.5 ms rig's time over the 25 ms rig's."""
    from memetic_mj.tools import physics_sweep

    seen = []

    def cost(task, rigs, control_steps, repeats):
        seen.append((task.model_path, rigs, control_steps, repeats))
        return {"rig_25ms/truck_trailer.xml": 60.0, "rig_12p5ms/truck_trailer.xml": 102.0}[task.model_path]

    monkeypatch.setattr(physics_sweep, "cost_us_per_step", cost)
    got = bench.rig_control_step_us(Config().validate(), 5, 200, 300)
    assert seen == [(m, 200, 300, 5) for m in bench.RIGS] and bench.RIGS[0] == "rig_25ms/truck_trailer.xml"
    assert got["us"] == {"rig_25ms/truck_trailer.xml": 60.0, "rig_12p5ms/truck_trailer.xml": 102.0}
    assert got["speedup"] == pytest.approx(1.7)
    assert bench.rig_row(got)[1] == "60.0 us on the 25 ms rig, 102.0 us on the 12.5 ms rig (1.70x cheaper)"
