"""How to run, as opposed to what to run: execution settings and the run context.

:class:`ExecConfig` (executor, workers, chunking, Ray address, MuJoCo threads, engine pool size)
never changes a result. :class:`RunContext` bundles it with progress display and logging, and is
passed once to ``train`` and ``reproduce`` instead of threading each option through every layer.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import sys
import threading
from dataclasses import dataclass, field

from memetic_mj.config import ConfigError


@dataclass(frozen=True)
class ExecConfig:
    """How to run an experiment's chunks; none of it changes the results."""

    executor: str = "local"  # a name of memetic_mj.experiments.execution.EXECUTOR_CLASSES
    workers: int | None = None  # processes / Ray tasks at once (default: CPU count)
    chunk_runs: int | None = None  # runs per chunk (default: local all, else ceil(runs / workers))
    ray_address: str | None = None  # an existing Ray cluster ("host:port"); default: start a local one
    threads: int | None = None  # MuJoCo batch threads per chunk (default: all cores locally, 1 per worker)
    pool_size: int | None = None  # rig slots of the trials engine (default: every run's step at once)

    def validate(self) -> ExecConfig:
        """The settings' numbers; the executor's name is checked where the executors are
        (:func:`memetic_mj.experiments.execution.executor_for`), so that adding one is one file."""
        if not isinstance(self.executor, str):
            raise ConfigError(f"execution setting executor must be a name, got {self.executor!r}")
        for name in ("workers", "chunk_runs", "threads", "pool_size"):
            v = getattr(self, name)
            if v is not None and (not isinstance(v, int) or v < 1):
                raise ConfigError(f"execution setting {name} must be a positive integer, got {v!r}")
        return self

    def n_workers(self) -> int:
        return self.workers or os.cpu_count() or 1


def ray_preflight(ex: ExecConfig) -> None:
    """The Ray executor's checks: Ray installed, the cluster's address answering."""
    try:
        import ray  # noqa: F401
    except ImportError:
        raise ConfigError("the ray executor needs Ray: pip install 'memetic-mj[ray]'") from None
    if ex.ray_address:
        check_ray_address(ex.ray_address)


def check_ray_address(address: str) -> None:
    """Refuse an address where no Ray head answers ("auto": the cluster this machine belongs to,
    which Ray finds itself, as on a cluster's head node)."""
    if address == "auto":
        return
    host, _, port = address.rpartition(":")
    if address.startswith("ray://"):
        host, _, port = address[len("ray://") :].rpartition(":")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=5):
            pass
    except (OSError, ValueError):
        raise ConfigError(f"Ray address {address} does not answer (is a Ray head node running there?)") from None


def _stderr_log(msg: str) -> None:
    print(f"memetic-mj: {msg}", file=sys.stderr)


@dataclass(frozen=True)
class RunContext:
    """Execution settings, progress display (None: only on a terminal) and a logger."""

    ex: ExecConfig = field(default_factory=ExecConfig)
    progress: bool | None = None
    log: object = _stderr_log
    outer: object = None  # an overall progress bar that every bar of this context feeds instead
    pool: object = None  # a shared WorkerPool for the processes executor (reproduce), or None
    track: object = None  # a tracker (memetic_mj.tracking), or the parent run a reproduce passes down

    def validate(self) -> RunContext:
        self.ex.validate()
        return self

    def bar(self, total: int, desc: str, unit: str = "trial"):
        """A progress bar (tqdm), or a view of the overall bar when the context has one."""
        if self.outer is not None:
            return _Feed(self.outer, desc)
        from tqdm.auto import tqdm

        disable = None if self.progress is None else not self.progress  # None: a terminal only
        return tqdm(total=total, desc=desc, unit=unit, disable=disable, leave=False)  # erased when it closes

    def prefixed(self, prefix: str) -> RunContext:
        """The same context, its log lines prefixed (e.g. with an experiment's name)."""
        log = self.log
        return dataclasses.replace(self, log=lambda msg: log(f"{prefix}: {msg}"))

    def with_outer(self, outer) -> RunContext:
        return dataclasses.replace(self, outer=outer)


class _Feed:
    """Counts into an overall bar, under one experiment's name."""

    _lock = threading.Lock()  # experiments may run at once (reproduce), in threads

    def __init__(self, outer, desc: str):
        self.outer, self.desc = outer, desc

    def __enter__(self):
        with self._lock:
            self.outer.set_description_str(self.desc)
        return self

    def __exit__(self, *exc):
        return False

    def update(self, n: int = 1) -> None:
        with self._lock:
            self.outer.update(n)

    def set_postfix_str(self, s: str) -> None:
        with self._lock:
            self.outer.set_postfix_str(s)


class StageBar:
    """A progress bar (with an ETA) over a command's stages, for work counted in stages rather
    than trials (``validate``): each call ``bar(msg)`` starts the next stage, logs ``msg`` as a
    progress line and shows it as the bar's description. The bar shows on a terminal only
    (``progress`` None), never with False, and is erased when it closes."""

    def __init__(self, stages: int, desc: str, log, progress: bool | None = None):
        from tqdm.auto import tqdm

        self.log = log
        disable = None if progress is None else not progress
        self.bar = tqdm(total=stages, desc=desc, unit="stage", disable=disable, leave=False)
        self.started = 0

    def __call__(self, msg: str) -> None:
        if self.started:
            self.bar.update(1)
        self.started += 1
        self.bar.set_postfix_str(msg[:60])
        self.log(msg)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if exc[0] is None and self.started:
            self.bar.update(1)
        self.bar.close()
        return False
