"""Running an experiment's runs in chunks: in this process, in worker processes, or on Ray.

Independent runs are the unit of work. The runs are split into contiguous chunks; each chunk is
streamed through the trials engine inside (every run x population rig at once) and draws run i's numbers from
``SeedSequence(seed).spawn(runs)[i]``, so results do not depend on the chunking, the number of
workers or the thread count. Each finished chunk is written atomically to ``DIR/chunks/`` with a
fingerprint of the experiment; a rerun of the same command loads the chunks that are there and
valid and computes only the rest. A corrupt or foreign chunk file is recomputed (and said so);
a chunk whose worker died is resubmitted. When every chunk is in, the merged results are written
and the chunk files removed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np

from memetic_mj.config import ConfigError
from memetic_mj.experiments.context import ExecConfig, ray_preflight
from memetic_mj.experiments.driver import run_chunk
from memetic_mj.results_io import located, write_npz_uncompressed

MAX_RETRIES = 3


def chunk_bounds(runs: int, chunk_runs: int) -> list[tuple[int, int]]:
    return [(a, min(a + chunk_runs, runs)) for a in range(0, runs, chunk_runs)]


class Checkpoints:
    """Finished chunks of one experiment in ``out/chunks``."""

    def __init__(self, out: Path, meta: dict):
        self.dir = out / "chunks"
        self.key = hashlib.sha256(json.dumps(located(json.loads(json.dumps(meta))), sort_keys=True).encode()).hexdigest()

    def path(self, a: int, b: int) -> Path:
        return self.dir / f"runs_{a:06d}_{b:06d}.npz"

    def load(self, a: int, b: int, log) -> dict[str, np.ndarray] | None:
        p = self.path(a, b)
        if not p.exists():
            return None
        try:
            with np.load(p) as z:
                if str(z["_key"]) != self.key:
                    log(f"chunk {p.name} belongs to another experiment; recomputing it")
                    return None
                arrays = {k: z[k] for k in z.files if not k.startswith("_")}
            if not arrays or any(v.shape[0] != b - a for v in arrays.values()):
                raise ValueError("wrong run count")
            return arrays
        except Exception as exc:  # truncated, corrupt, unreadable
            log(f"chunk {p.name} is corrupt ({type(exc).__name__}); recomputing it")
            return None

    def save(self, a: int, b: int, arrays: dict[str, np.ndarray]) -> None:
        write_npz_uncompressed(self.path(a, b), _key=np.array(self.key), **arrays)

    def clear(self) -> None:
        if self.dir.is_dir():
            for p in self.dir.glob("*.npz"):
                p.unlink()
            for p in self.dir.glob(".*.tmp"):
                p.unlink()
            try:
                self.dir.rmdir()
            except OSError:
                pass


def _trials(spec, a: int, b: int) -> int:
    return (b - a) * spec.trials_per_run


def execute(
    spec, out: Path, ex: ExecConfig, meta: dict, bar, log, shared=None, spans: list | None = None
) -> dict[str, np.ndarray]:
    """Compute (or load) every chunk of ``spec`` and return the merged per-run arrays, on the
    executor ``ex`` names (:func:`executor_for`; with the processes executor, in the
    :class:`WorkerPool` ``shared`` if given). ``spans``, if given, receives each computed chunk's
    (start, end) wall-clock time where it ran (:func:`busy_seconds` turns them into the
    training time)."""
    runner = executor_for(ex.validate())
    bounds = chunk_bounds(spec.runs, runner.chunk_runs(spec.runs))
    ck = Checkpoints(out, meta)
    results: dict[tuple[int, int], dict] = {}
    for ab in bounds:
        got = ck.load(*ab, log)
        if got is not None:
            results[ab] = got
            bar.update(_trials(spec, *ab))
    missing = [ab for ab in bounds if ab not in results]
    if results and missing:
        log(f"resuming: {len(results)} of {len(bounds)} chunks already done")

    def finished(ab, arrays, span):
        if spans is not None:
            spans.append(span)
        ck.save(*ab, arrays)
        results[ab] = arrays
        if hasattr(bar, "set_postfix_str"):
            bar.set_postfix_str(f"chunks {len(results)}/{len(bounds)}")

    runner.run(spec, missing, bar, finished, log, shared)
    return _merge(results, bounds)


class Executor:
    """Where an experiment's chunks run: each executor owns its chunk policy, how many chunks
    are in flight at once (for the memory check), the pool or session several experiments share,
    and the running of the chunks. :func:`executor_for` makes the one an :class:`ExecConfig`
    names; nothing about it changes the results."""

    name: str
    shares = False
    """Whether several experiments run at once through one shared pool or session (reproduce)."""

    def __init__(self, ex: ExecConfig):
        self.ex = ex

    def chunk_runs(self, runs: int) -> int:
        """Runs per chunk: the setting's, else this executor's default."""
        return self.ex.chunk_runs or self.default_chunk_runs(runs)

    def default_chunk_runs(self, runs: int) -> int:
        return math.ceil(runs / self.ex.n_workers())

    def concurrent(self) -> int:
        """Chunks in flight at once."""
        return self.ex.n_workers()

    def study_chunk_runs(self, spec, experiments: int) -> int | None:
        """Runs per chunk when ``experiments`` share this executor (None: the default)."""
        return None

    def session(self):
        """The pool or session that experiments (or a transfer's jobs) running through this
        executor share (a context manager; what it yields is passed on as ``shared``)."""
        return contextlib.nullcontext()

    def preflight(self) -> None:
        """Checks that need the outside world, before anything is written (none here)."""

    def run(self, spec, missing, bar, finished, log, shared=None) -> None:
        raise NotImplementedError


class LocalExecutor(Executor):
    """This process, one chunk after another (by default one chunk of every run)."""

    name = "local"

    def default_chunk_runs(self, runs: int) -> int:
        return runs

    def concurrent(self) -> int:
        return 1

    def run(self, spec, missing, bar, finished, log, shared=None) -> None:
        for ab in missing:
            t0 = time.time()
            arrays = run_chunk(spec, *ab, self.ex, progress=bar.update)
            finished(ab, arrays, (t0, time.time()))


class ProcessesExecutor(Executor):
    """Worker processes (spawned, one thread each by default), in this process's own
    :class:`WorkerPool` or in one several experiments share."""

    name = "processes"
    shares = True

    def study_chunk_runs(self, spec, experiments: int) -> int | None:
        """A single robot's runs form one chunk (its time is its sequential control steps, which
        splitting its runs does not shorten); a population learner's runs are split only when
        there are more workers than experiments, since every chunk pays the engine's
        per-control-step cost again."""
        if self.ex.chunk_runs is not None:
            return None
        chunks = 1 if spec.population == 1 else max(1, self.ex.n_workers() // experiments)
        return -(-spec.runs // chunks)

    def session(self):
        return WorkerPool(self.ex.n_workers())

    def run(self, spec, missing, bar, finished, log, shared=None) -> None:
        _run_processes(spec, missing, _one_thread(self.ex), bar, finished, log, shared)


class RayExecutor(Executor):
    """Ray tasks (one CPU each), on a cluster at ``ray_address`` or a local Ray instance."""

    name = "ray"
    shares = True

    def session(self):
        return ray_session(self.ex)

    def preflight(self) -> None:
        ray_preflight(self.ex)

    def run(self, spec, missing, bar, finished, log, shared=None) -> None:
        _run_ray(spec, missing, _one_thread(self.ex), bar, finished, log)


EXECUTOR_CLASSES: dict[str, type[Executor]] = {c.name: c for c in (LocalExecutor, ProcessesExecutor, RayExecutor)}
"""The executors by name (``--executor`` offers these): adding an executor is its class here and
its name in this dict."""
EXECUTORS = tuple(EXECUTOR_CLASSES)


def executor_for(ex: ExecConfig) -> Executor:
    """The executor ``ex`` names (an unknown name is a ConfigError naming the choices)."""
    ex.validate()
    if ex.executor not in EXECUTOR_CLASSES:
        raise ConfigError(f"unknown executor '{ex.executor}' (choose from: {', '.join(EXECUTORS)})")
    return EXECUTOR_CLASSES[ex.executor](ex)


def preflight(ex: ExecConfig) -> None:
    """The executor's checks that need the outside world (Ray installed, its address
    answering), before anything is written."""
    executor_for(ex.validate()).preflight()


def _one_thread(ex: ExecConfig) -> ExecConfig:
    return ex if ex.threads is not None else dataclasses.replace(ex, threads=1)  # one core per worker or Ray task


def _timed(fn, *args):
    """``fn(*args)`` in a worker, with the (start, end) wall-clock time it ran."""
    t0 = time.time()
    out = fn(*args)
    return out, (t0, time.time())


def busy_seconds(spans: list[tuple[float, float]]) -> float:
    """How long at least one of the chunks was running: the length of the union of their
    (start, end) spans (chunks of one experiment run side by side on several workers, and wait
    in a shared pool's queue behind another experiment's)."""
    total, end = 0.0, -math.inf
    for a, b in sorted(spans):
        if b > end:
            total += b - max(a, end)
            end = b
    return total


def _merge(results: dict, bounds: list[tuple[int, int]]) -> dict[str, np.ndarray]:
    """Chunks' arrays concatenated along the run axis, in run order."""
    return {k: np.concatenate([results[ab][k] for ab in bounds], axis=0) for k in results[bounds[0]]}


def _die_with_parent(parent: int) -> None:
    """Worker initializer: a watchdog thread ends the worker once the process that started it
    (pid ``parent``, passed in rather than read here, so that a parent killed while the worker was
    still starting up is noticed too) is gone: a killed ``reproduce`` or ``train`` leaves no
    worker computing a chunk for nobody."""
    if os.getppid() != parent:
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


class WorkerPool:
    """Worker processes that several experiments' chunks share: ``reproduce`` runs its
    experiments at once through one pool, so no core idles while one experiment finishes.

    Chunks wait in a priority queue (lowest ``priority`` first, then in order of submission)
    and go to the workers one at a time as workers free up, so the order of work is the
    queue's whatever thread submitted first (``reproduce`` gives its experiments their order,
    largest first, through :meth:`at`). A pool that breaks (a worker died) is replaced: its
    chunks in flight fail with ``BrokenProcessPool`` and are resubmitted by their owner."""

    def __init__(self, workers: int):
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None
        self._lock = threading.RLock()
        self._queue: list = []  # heap of (priority, seq, fn, args, future)
        self._seq = 0
        self._busy = 0

    def at(self, priority: float) -> _Ranked:
        """This pool, with every chunk submitted through the view at ``priority``."""
        return _Ranked(self, priority)

    def submit(self, fn, *args, priority: float = 0.0):
        """(the pool it went to, its future): ``fn(*args)`` queued at ``priority``."""
        import heapq
        from concurrent.futures import Future

        fut: Future = Future()
        with self._lock:
            pool = self._executor()
            heapq.heappush(self._queue, (priority, self._seq, fn, args, fut, pool))
            self._seq += 1
            self._dispatch()
        return pool, fut

    def _executor(self) -> ProcessPoolExecutor:
        import multiprocessing as mp

        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=mp.get_context("spawn"),
                initializer=_die_with_parent,
                initargs=(os.getpid(),),
            )
        return self._pool

    def _dispatch(self) -> None:
        """Hand queued chunks to the workers while one is free (holding the lock)."""
        import heapq

        while self._busy < self.workers and self._queue:
            *_, fn, args, fut, pool = heapq.heappop(self._queue)
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                inner = pool.submit(fn, *args)
            except Exception as exc:  # noqa: BLE001 - queued on a pool that broke since (shut down): its owner resubmits
                fut.set_exception(exc if isinstance(exc, BrokenProcessPool) else BrokenProcessPool(str(exc)))
                continue
            self._busy += 1
            inner.add_done_callback(lambda f, fut=fut: self._done(f, fut))

    def _done(self, inner, fut) -> None:
        with self._lock:
            self._busy -= 1
            self._dispatch()
        if inner.cancelled():
            fut.set_exception(BrokenProcessPool("the chunk was cancelled"))
        elif inner.exception() is not None:
            fut.set_exception(inner.exception())
        else:
            fut.set_result(inner.result())

    def broken(self, pool: ProcessPoolExecutor) -> None:
        with self._lock:
            if self._pool is pool:
                self._pool = None
        pool.shutdown(wait=False, cancel_futures=True)

    def close(self) -> None:
        with self._lock:
            pool, self._pool = self._pool, None
            queued, self._queue = self._queue, []
        for *_, fut, _pool in queued:
            fut.cancel()
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Ranked:
    """A view of a :class:`WorkerPool` that submits at one priority."""

    def __init__(self, pool: WorkerPool, priority: float):
        self.pool, self.priority = pool, priority

    def submit(self, fn, *args):
        return self.pool.submit(fn, *args, priority=self.priority)

    def broken(self, pool) -> None:
        self.pool.broken(pool)


def _run_processes(spec, missing, ex: ExecConfig, bar, finished, log, shared: WorkerPool | None = None) -> None:
    todo = list(missing)
    retries = 0
    own = shared is None
    pool = shared if shared is not None else WorkerPool(min(ex.n_workers(), len(todo)))
    try:
        while todo:
            futures = {}
            for ab in todo:
                p, f = pool.submit(_timed, run_chunk, spec, *ab, ex)
                futures[f] = (ab, p)
            broken = False
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    ab, p = futures[f]
                    try:
                        arrays, span = f.result()
                    except BrokenProcessPool:
                        broken = True
                        pool.broken(p)
                        continue
                    finished(ab, arrays, span)
                    todo.remove(ab)
                    bar.update(_trials(spec, *ab))
            if broken and todo:
                retries += 1
                if retries > MAX_RETRIES:
                    raise RuntimeError(f"worker processes kept dying; {len(todo)} chunks not computed")
                log(f"a worker process died; recomputing {len(todo)} unfinished chunk(s)")
    finally:
        if own:
            pool.close()


@contextlib.contextmanager
def ray_session(ex: ExecConfig):
    """Connect to Ray (the cluster at ``ex.ray_address``, or a local instance of ``ex.n_workers()``
    CPUs) unless this process already is, and disconnect at the end if it connected here; the
    experiments of one ``reproduce`` share one session."""
    import ray

    ray_preflight(ex)
    started = False
    if not ray.is_initialized():
        kwargs = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
        if ex.ray_address:
            ray.init(address=ex.ray_address, **kwargs)
        else:
            ray.init(num_cpus=ex.n_workers(), **kwargs)
        started = True
    try:
        yield
    finally:
        if started:
            ray.shutdown()


def _run_ray(spec, missing, ex: ExecConfig, bar, finished, log) -> None:
    import ray

    with ray_session(ex):
        remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(_chunk_on_node)
        refs = {remote.remote(spec, *ab, ex): ab for ab in missing}
        failures = dict.fromkeys(missing, 0)
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for r in done:
                ab = refs[r]
                try:
                    arrays, node, span = ray.get(r)
                except ray.exceptions.RayError as exc:
                    failures[ab] += 1
                    if failures[ab] > MAX_RETRIES:
                        raise RuntimeError(f"chunk {ab} failed {failures[ab]} times on Ray: {exc}") from None
                    log(f"chunk {ab} failed on Ray ({type(exc).__name__}); resubmitting")
                    r2 = remote.remote(spec, *ab, ex)
                    refs[r2] = ab
                    pending.append(r2)
                    continue
                finished(ab, arrays, span)
                log(f"chunk runs {ab[0]}-{ab[1] - 1} done on Ray node {node}")
                bar.update(_trials(spec, *ab))


def _chunk_on_node(spec, a: int, b: int, ex: ExecConfig):
    """A Ray task: :func:`run_chunk`, the id of the node that ran it (for the log) and the
    (start, end) wall-clock time it ran."""
    import ray

    t0 = time.time()
    arrays = run_chunk(spec, a, b, ex)
    return arrays, ray.get_runtime_context().get_node_id(), (t0, time.time())
