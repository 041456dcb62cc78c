"""Chunked execution: same numbers for every executor, resume after a kill, corrupt chunks, Ray."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from memetic_mj.cli import main

BASE = ["train", "memetic", "--runs", "4", "--trials", "6", "--population", "10", "--no-progress"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "local"
    assert main([*BASE, "--out", str(out)]) == 0
    return (out / "curve.csv").read_bytes(), np.load(out / "runs.npz")["outcome"]


def test_processes_executor_matches_local(tmp_path, reference):
    out = tmp_path / "proc"
    assert main([*BASE, "--out", str(out), "--executor", "processes", "--workers", "2", "--chunk-runs", "1"]) == 0
    assert (out / "curve.csv").read_bytes() == reference[0]
    assert not (out / "chunks").exists()  # merged, checkpoints removed


def test_chunking_does_not_change_results(tmp_path, reference):
    out = tmp_path / "chunks3"
    assert main([*BASE, "--out", str(out), "--chunk-runs", "3"]) == 0
    assert (out / "curve.csv").read_bytes() == reference[0]


@pytest.mark.parametrize("learner", ["ga", "memetic"])
def test_async_schedule_does_not_depend_on_executor_chunks_or_pool(tmp_path, learner):
    args = ["train", learner, "--schedule", "async", "--runs", "3", "--trials", "6", "--population", "8", "--no-progress"]
    ways = {
        "local": [],
        "processes": ["--executor", "processes", "--workers", "2", "--chunk-runs", "1"],
        "pool": ["--pool-size", "5", "--chunk-runs", "2"],
    }
    for name, extra in ways.items():
        assert main([*args, "--out", str(tmp_path / name), *extra]) == 0
    for f in ("runs.npz", "policies.npz", "curve.csv", "curve_time.csv"):
        ref = (tmp_path / "local" / f).read_bytes()
        assert all((tmp_path / name / f).read_bytes() == ref for name in ways), f


def test_dead_worker_is_recomputed(tmp_path, reference, monkeypatch):
    out = tmp_path / "dead"
    monkeypatch.setenv("MEMETIC_MJ_FAULT_KILL_CHUNK", f"2:{tmp_path / 'marker'}")
    assert main([*BASE, "--out", str(out), "--executor", "processes", "--workers", "2", "--chunk-runs", "1"]) == 0
    assert (tmp_path / "marker").exists()  # the worker running chunk 2 did die
    assert (out / "curve.csv").read_bytes() == reference[0]


def test_resume_after_kill_is_byte_identical(tmp_path):
    args = ["train", "memetic", "--runs", "6", "--trials", "40", "--population", "20", "--chunk-runs", "1", "--no-progress"]
    ref = tmp_path / "ref"
    assert main([*args, "--out", str(ref)]) == 0
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "memetic_mj.cli", *args, "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / "chunks").glob("runs_*.npz"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = sorted(p.name for p in (out / "chunks").glob("runs_*.npz"))
    assert 2 <= len(done_before) < 6 and not (out / "curve.csv").exists()
    # a corrupt chunk is recomputed, not trusted
    (out / "chunks" / done_before[0]).write_bytes(b"garbage")
    r = subprocess.run([sys.executable, "-m", "memetic_mj.cli", *args, "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "resuming" in r.stdout and "corrupt" in r.stdout and r.stderr == ""  # progress lines: stdout
    assert (out / "curve.csv").read_bytes() == (ref / "curve.csv").read_bytes()
    # a changed config with the same folder is refused, not mixed in
    r = subprocess.run(
        [sys.executable, "-m", "memetic_mj.cli", *args[:-1], "--seed", "5", "--out", str(out)], capture_output=True, text=True
    )
    assert r.returncode == 2 and "holds another experiment" in r.stderr


def test_ray_executor_on_a_real_local_instance(tmp_path, reference):
    pytest.importorskip("ray", reason="the [ray] extra is not installed (.ci/run installs it)")
    out = tmp_path / "ray"
    assert main([*BASE, "--out", str(out), "--executor", "ray", "--workers", "2", "--chunk-runs", "2"]) == 0
    assert (out / "curve.csv").read_bytes() == reference[0]


def test_a_study_on_a_two_node_ray_cluster_uses_both_and_matches_local(tmp_path, capsys):
    pytest.importorskip("ray", reason="the [ray] extra is not installed (.ci/run installs it)")
    from ray.cluster_utils import Cluster

    study = ["reproduce", "--runs", "4", "--trials-rl", "20", "--trials-pop", "10", "--only", "rl,ga_k1", "--no-progress"]
    assert main([*study, "--out", str(tmp_path / "local")]) == 0
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        capsys.readouterr()
        args = [*study, "--out", str(tmp_path / "ray"), "--executor", "ray", "--ray-address", cluster.address]
        assert main([*args, "--chunk-runs", "1"]) == 0
        nodes = {line.rsplit(" ", 1)[1] for line in capsys.readouterr().out.splitlines() if "done on Ray node" in line}
        assert len(nodes) == 2  # the chunks ran on both nodes of the cluster
    finally:
        cluster.shutdown()
    for f in ("rl/runs.npz", "rl/curve.csv", "ga_k1/runs.npz", "ga_k1/policies.npz", "fig6.csv", "fig4.csv"):
        assert (tmp_path / "ray" / f).read_bytes() == (tmp_path / "local" / f).read_bytes(), f


def test_ray_address_that_does_not_answer(tmp_path):
    out = tmp_path / "noray"
    r = subprocess.run(
        [sys.executable, "-m", "memetic_mj.cli", *BASE, "--out", str(out), "--executor", "ray", "--ray-address", "127.0.0.1:9"],
        capture_output=True,
        text=True,
        env=dict(os.environ),
    )
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "does not answer" in r.stderr or "needs Ray" in r.stderr
    assert not out.exists()


def _children(pid: int) -> set[int]:
    kids = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.add(int(stat.parent.name))
    return kids


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_workers_do_not_outlive_a_killed_run(tmp_path):
    args = ["train", "memetic", "--runs", "4", "--trials", "3000", "--population", "20", "--no-progress"]
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "memetic_mj.cli",
            *args,
            "--out",
            str(tmp_path / "o"),
            "--executor",
            "processes",
            "--workers",
            "2",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline, workers = time.time() + 60, set()
    while time.time() < deadline and len(workers) < 2:
        time.sleep(0.2)
        workers = {k for k in _children(proc.pid) if "multiprocessing" in Path(f"/proc/{k}/cmdline").read_text(errors="replace")}
    assert len(workers) >= 2, "the workers did not start"
    proc.send_signal(signal.SIGKILL)  # at once: a worker still starting up must notice too
    proc.wait()
    deadline = time.time() + 15
    alive = workers
    while time.time() < deadline and alive:
        time.sleep(0.2)
        alive = {w for w in workers if _state(w) != "Z"}
    for w in alive:  # a regression must not leave them computing
        os.kill(w, signal.SIGKILL)
    assert not alive


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "Z"


def _started_at(delay: float) -> float:
    """A worker's task: sleeps ``delay`` s, returns when it started (the machine's monotonic clock)."""
    t = time.monotonic()
    time.sleep(delay)
    return t


def test_worker_pool_runs_queued_chunks_by_priority_then_submission():
    from memetic_mj.experiments.execution import WorkerPool

    with WorkerPool(1) as pool:
        first = pool.submit(_started_at, 0.5, priority=9)[1]  # the one worker takes it at once
        late = pool.at(5).submit(_started_at, 0.0)[1]
        urgent_a = pool.submit(_started_at, 0.0, priority=1)[1]
        urgent_b = pool.at(1).submit(_started_at, 0.0)[1]
        starts = [f.result(timeout=60) for f in (first, urgent_a, urgent_b, late)]
    assert starts == sorted(starts)  # 9 (running), then 1, 1 in submission order, then 5


def test_worker_pool_fails_queued_chunks_of_a_broken_pool_so_their_owner_resubmits():
    from concurrent.futures.process import BrokenProcessPool

    from memetic_mj.experiments.execution import WorkerPool

    with WorkerPool(1) as pool:
        p, running = pool.submit(_started_at, 0.5)
        _, queued = pool.submit(_started_at, 0.0)
        pool.broken(p)  # as when a worker died: the pool is replaced
        assert running.result(timeout=60) > 0  # what had started ends as it would
        with pytest.raises(BrokenProcessPool):
            queued.result(timeout=60)  # queued for the old pool: its owner resubmits it
        p2, again = pool.submit(_started_at, 0.0)  # a fresh pool
        assert p2 is not p and again.result(timeout=60) > 0


def test_each_executor_is_one_object_with_its_own_chunk_policy():
    """--executor names one of the executor classes; each owns its default chunk size, its chunks
    in flight (the memory check) and whether experiments share it."""
    from memetic_mj.config import ConfigError
    from memetic_mj.experiments.context import ExecConfig
    from memetic_mj.experiments.execution import EXECUTOR_CLASSES, EXECUTORS, executor_for, preflight

    assert tuple(EXECUTOR_CLASSES) == EXECUTORS == ("local", "processes", "ray")
    for bad in (lambda: executor_for(ExecConfig("dask")), lambda: preflight(ExecConfig("dask"))):
        with pytest.raises(ConfigError, match="unknown executor 'dask' \\(choose from: local, processes, ray\\)"):
            bad()
    local, procs, ray = (executor_for(ExecConfig(name, workers=4)) for name in EXECUTORS)
    assert (local.chunk_runs(10), local.concurrent(), local.shares) == (10, 1, False)
    assert (procs.chunk_runs(10), procs.concurrent(), procs.shares) == (3, 4, True)
    assert (ray.chunk_runs(10), ray.concurrent(), ray.shares) == (3, 4, True)
    assert executor_for(ExecConfig("local", chunk_runs=4)).chunk_runs(10) == 4  # the setting wins
