"""Experiment tracking: ``--track tensorboard:DIR`` and ``--track mlflow:URI`` on ``train`` and
``reproduce``.

A tracked experiment logs, into a run of the tracker:

* its whole config (learner, backend, runs, trials, seed and every config section, flattened to
  ``section.key``) as parameters, and the model's SHA-256 as the tag ``model_sha256``;
* every point of its learning curve as the curve is computed, on each of the learner's axes:
  ``success_rate/trials_per_robot``, ``success_rate/total_trials``, ``success_rate/generation``
  (generational learners) and ``success_rate/fleet_time_ms`` (the fleet clock, in whole
  milliseconds, since a tracker's steps are integers), with ``ci95_low``/``ci95_high`` and
  ``mean_length_steps`` per trials per robot; the curve on the fleet clock's fixed windows
  (``curve_time.csv``) as ``fleet_clock/success_rate`` at each window's end (ms);
* ``trials_done`` as each chunk of runs finishes, to follow a long run;
* ``curve.png`` and ``policy.png`` (TensorBoard: images; MLflow: artifacts).

A ``reproduce`` is one parent run (its study's figures, ``CLAIMS.md`` and each claim's verdict)
with one child run per experiment. Tracking only reads what the experiment writes: results are
byte-identical with and without it.

Which run an output folder is tracked in is kept in the folder's ``.track.json`` (tracker ->
run), so a rerun after Ctrl-C (which resumes from the finished chunks) continues the same run
instead of starting another, and a rerun of a finished folder logs nothing twice.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import threading
from pathlib import Path
from typing import Any

from memetic_mj.config import ConfigError

TRACK_FILE = ".track.json"
KINDS = {"tensorboard": "tensorboard", "mlflow": "mlflow"}  # kind -> the extra that installs it
MLFLOW_EXPERIMENT = "memetic-mj"


def parse_track(value: str | None) -> Tracker | None:
    """The tracker of a ``--track`` value (None: no tracking); one clear error for a malformed
    value or a tracker whose package is not installed."""
    if value is None:
        return None
    kind, sep, where = value.partition(":")
    if kind not in KINDS or not sep or not where.strip():
        raise ConfigError(f"--track must be tensorboard:DIR or mlflow:URI, got {value!r}")
    if kind == "tensorboard":
        try:
            import tensorboardX  # noqa: F401
        except ImportError:
            raise ConfigError("--track tensorboard needs tensorboardX: pip install 'memetic-mj[tensorboard]'") from None
        return TensorBoardTracker(Path(where))
    try:
        import mlflow  # noqa: F401
    except ImportError:
        raise ConfigError("--track mlflow needs MLflow: pip install 'memetic-mj[mlflow]'") from None
    return MlflowTracker(where)


def flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    """Nested dicts as ``a.b.c`` keys; lists and scalars as they are."""
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out |= flatten(v, key + ".")
        else:
            out[key] = v
    return out


def params_of(meta: dict) -> dict[str, str]:
    """An experiment's config.json record as tracker parameters (strings)."""
    keep = {k: meta[k] for k in ("learner", "backend", "runs", "trials", "seed", "population", "generations") if k in meta}
    flat = flatten(keep) | flatten(meta.get("config", {}), "config.") | flatten(meta.get("geometry", {}), "geometry.")
    return {k: json.dumps(v) if not isinstance(v, str) else v for k, v in flat.items()}


def fleet_ms(seconds: float) -> int:
    return int(round(float(seconds) * 1000))


def curve_metrics(rows: list[dict], time_rows: list[dict]) -> list[tuple[str, float, int]]:
    """(key, value, step) of every curve point on every axis (module doc)."""
    out = []
    for r in rows:
        s = float(r["success_rate"])
        tpr = int(r["trials_per_robot"])
        out.append(("success_rate/trials_per_robot", s, tpr))
        out.append(("success_rate/total_trials", s, int(r["total_trials"])))
        if "generation" in r:
            out.append(("success_rate/generation", s, int(r["generation"])))
        if "fleet_time_s" in r:
            out.append(("success_rate/fleet_time_ms", s, fleet_ms(r["fleet_time_s"])))
        for k in ("ci95_low", "ci95_high", "mean_length_steps"):
            out.append((f"{k}/trials_per_robot", float(r[k]), tpr))
    for r in time_rows:
        out.append(("fleet_clock/success_rate", float(r["success_rate"]), fleet_ms(r["fleet_time_s"])))
    return out


def _read_record(folder: Path) -> dict:
    try:
        rec = json.loads((folder / TRACK_FILE).read_text())
    except (OSError, ValueError, RecursionError):
        return {}
    return rec if isinstance(rec, dict) else {}


def _write_record(folder: Path, rec: dict) -> None:
    from memetic_mj.results_io import write_json

    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / TRACK_FILE, rec)


_LOCK = threading.RLock()  # reproduce trains experiments in threads; one tracker call at a time


def _locked(fn):
    def call(*a, **k):
        with _LOCK:
            return fn(*a, **k)

    call.__name__, call.__doc__ = fn.__name__, fn.__doc__
    return call


def _guarded(fn):
    """A tracked run's logging call, one at a time (:data:`_LOCK`). A tracker that fails once its
    run is open (a full disk under a TensorBoard folder, a tracking server gone away) costs one
    warning line on stderr and the rest of the command's tracking; the experiment and its
    results go on unaffected."""

    def call(self, *a, **k):
        with _LOCK:
            if self.tracker.broken:
                return None
            try:
                return fn(self, *a, **k)
            except Exception as exc:  # noqa: BLE001 - whatever the tracker's library raises is one line
                lines = str(exc).strip().splitlines()
                why = f"{type(exc).__name__}: {lines[0] if lines else 'no message'}"
                self.tracker.broken = why
                print(
                    f"memetic-mj: warning: --track {self.tracker.key}: {why}; tracking stops here, the results are not affected",
                    file=sys.stderr,
                )
                return None

    call.__name__, call.__doc__ = fn.__name__, fn.__doc__
    return call


class TrackedRun:
    """One run of a tracker, bound to an output folder (module doc)."""

    def __init__(self, tracker: Tracker, folder: Path, ref: str, state: dict):
        self.tracker, self.folder, self.ref, self.state = tracker, folder, ref, state

    def _save(self) -> None:
        rec = _read_record(self.folder)
        rec[self.tracker.key] = {"run": self.ref, **self.state}
        _write_record(self.folder, rec)

    def done(self, what: str) -> bool:
        return bool(self.state.get(what))

    def mark(self, what: str) -> None:
        self.state[what] = True
        self._save()

    @_guarded
    def start(self, params: dict[str, str], tags: dict[str, str]) -> None:
        if not self.done("params"):
            self.tracker.log_params(self, params, tags)
            self.mark("params")

    @_guarded
    def log_curve(self, rows: list[dict], time_rows: list[dict]) -> None:
        if not self.done("curve"):
            self.tracker.log_metrics(self, curve_metrics(rows, time_rows))
            self.mark("curve")

    @_guarded
    def log_progress(self, trials_done: int) -> None:
        self.tracker.log_metrics(self, [("trials_done", float(trials_done), int(trials_done))])

    @_guarded
    def log_files(self, paths: list[Path], what: str) -> None:
        if not self.done(what):
            self.tracker.log_files(self, [p for p in paths if p.is_file()])
            self.mark(what)

    @_guarded
    def log_tags(self, tags: dict[str, str]) -> None:
        self.tracker.log_tags(self, tags)

    def child(self, folder: Path, name: str) -> TrackedRun:
        run = self._child(folder, name)
        return run if run is not None else TrackedRun(self.tracker, Path(folder), "", {})

    @_guarded
    def _child(self, folder: Path, name: str) -> TrackedRun:
        return self.tracker.open(folder, name, parent=self)

    @_guarded
    def close(self, status: str = "FINISHED") -> None:
        self.tracker.close(self, status)


class Tracker:
    """Base of the two trackers: :meth:`open` finds or starts a folder's run."""

    key: str
    broken: str | None = None
    """Why tracking stopped, once a call of an open run failed (:func:`_guarded`)."""

    @_locked
    def open(self, folder: Path, name: str, parent: TrackedRun | None = None) -> TrackedRun:
        folder = Path(folder)
        entry = _read_record(folder).get(self.key)
        if isinstance(entry, dict) and isinstance(entry.get("run"), str) and self.exists(entry["run"]):
            run = TrackedRun(self, folder, entry["run"], {k: v for k, v in entry.items() if k != "run"})
            self.resume(run)
            return run
        run = TrackedRun(self, folder, self.new(name, parent), {})
        run._save()
        return run

    # the tracker's own side
    def exists(self, ref: str) -> bool:
        raise NotImplementedError

    def new(self, name: str, parent: TrackedRun | None) -> str:
        raise NotImplementedError

    def resume(self, run: TrackedRun) -> None:
        pass

    def log_params(self, run, params, tags) -> None:
        raise NotImplementedError

    def log_metrics(self, run, metrics) -> None:
        raise NotImplementedError

    def log_tags(self, run, tags) -> None:
        raise NotImplementedError

    def log_files(self, run, paths) -> None:
        raise NotImplementedError

    def close(self, run, status) -> None:
        pass


class EventFile:
    """A TensorBoard event file written in the caller's thread (tensorboardX's event and summary
    protocol buffers, without ``SummaryWriter``'s writer thread): a write that fails (a full
    disk, a vanished folder) raises here, where the tracker turns it into one line, instead of
    killing a background thread with a traceback and leaving its queue to block."""

    def __init__(self, folder: Path):
        from tensorboardX.event_file_writer import EventsWriter

        folder.mkdir(parents=True, exist_ok=True)
        self._w = EventsWriter(str(folder / "events"))

    def _add(self, summary, step: int) -> None:
        import time

        from tensorboardX.proto import event_pb2

        self._w.write_event(event_pb2.Event(summary=summary, step=int(step), wall_time=time.time()))

    def add_scalar(self, tag: str, value: float, step: int) -> None:
        from tensorboardX.summary import scalar

        self._add(scalar(tag, float(value)), step)

    def add_text(self, tag: str, text: str, step: int) -> None:
        from tensorboardX.summary import text as text_summary

        self._add(text_summary(tag, text), step)

    def add_image(self, tag: str, img, step: int, dataformats: str) -> None:
        from tensorboardX.summary import image

        self._add(image(tag, img, dataformats=dataformats), step)

    def flush(self) -> None:
        self._w.flush()

    def close(self) -> None:
        self._w.close()


class TensorBoardTracker(Tracker):
    """Event files written by tensorboardX's ``SummaryWriter``: a run is a folder under DIR (a
    reproduce's experiments are sub-folders of its run); ``tensorboard --logdir DIR`` shows them."""

    def __init__(self, root: Path):
        from memetic_mj.results_io import guard_output

        self.root = Path(root).resolve()
        guard_output(self.root / "events", "--track tensorboard folder")
        self.key = f"tensorboard:{self.root}"
        self._writers: dict[str, Any] = {}

    def exists(self, ref: str) -> bool:
        return (self.root / ref).is_dir()

    def new(self, name: str, parent: TrackedRun | None) -> str:
        base = f"{parent.ref}/{name}" if parent is not None else name
        ref, i = base, 1
        while (self.root / ref).exists():  # another folder's run of the same name
            i += 1
            ref = f"{base}-{i}"
        (self.root / ref).mkdir(parents=True)
        return ref

    def _writer(self, run: TrackedRun):
        if run.ref not in self._writers:
            self._writers[run.ref] = EventFile(self.root / run.ref)
        return self._writers[run.ref]

    def log_params(self, run, params, tags) -> None:
        w = self._writer(run)
        table = "| parameter | value |\n|---|---|\n" + "".join(f"| {k} | {v} |\n" for k, v in sorted(params.items()))
        w.add_text("config", table, 0)
        for k, v in tags.items():
            w.add_text(k, str(v), 0)
        w.flush()

    def log_metrics(self, run, metrics) -> None:
        w = self._writer(run)
        for key, value, step in metrics:
            w.add_scalar(key, value, step)
        w.flush()

    def log_tags(self, run, tags) -> None:
        w = self._writer(run)
        for k, v in tags.items():
            w.add_text(k, str(v), 0)
        w.flush()

    def log_files(self, run, paths) -> None:
        import imageio.v3 as iio

        w = self._writer(run)
        for p in paths:
            if p.suffix == ".png":
                img = iio.imread(p)
                w.add_image(p.stem, img[..., :3] if img.ndim == 3 else img, 0, "HWC" if img.ndim == 3 else "HW")
            else:
                w.add_text(p.name, p.read_text(), 0)
        w.flush()

    def close(self, run, status) -> None:
        w = self._writers.pop(run.ref, None)
        if w is not None:
            w.close()


class MlflowTracker(Tracker):
    """Runs of the MLflow experiment ``memetic-mj`` at a tracking URI: a local ``sqlite:///FILE``
    or ``file:DIR`` store needs no server; ``http://HOST:PORT`` is a team's ``mlflow server``.
    A reproduce's experiments are nested runs (tag ``mlflow.parentRunId``)."""

    def __init__(self, uri: str):
        self.uri = uri
        self.key = f"mlflow:{uri}"
        self._client = None

    @property
    def client(self):
        """The store's client, opened on first use (so a command refused for another reason
        creates no store)."""
        if self._client is None:
            quiet_mlflow()
            from mlflow.tracking import MlflowClient

            try:
                probe_server(self.uri)
                with _http_limits():  # a server that answers no request fails in bounded time, not after minutes of retries
                    client = MlflowClient(tracking_uri=self.uri)
                    exp = client.get_experiment_by_name(MLFLOW_EXPERIMENT)
                    if exp is None:
                        self.experiment_id = client.create_experiment(MLFLOW_EXPERIMENT, artifact_location=self._artifacts())
                    else:
                        self.experiment_id = exp.experiment_id
            except Exception as exc:  # noqa: BLE001 - any failure to reach the store is one line
                lines = str(exc).strip().splitlines()
                why = f"{type(exc).__name__}: {lines[0] if lines else 'no message'}"
                raise ConfigError(f"--track mlflow:{self.uri}: cannot open the tracking store ({why})") from None
            self._client = client
        return self._client

    def _artifacts(self) -> str | None:
        """Beside a local SQLite store, its artifacts (a folder ``mlflow-artifacts``); elsewhere
        the store's default."""
        if self.uri.startswith("sqlite:///"):
            return (Path(self.uri[len("sqlite:///") :]).resolve().parent / "mlflow-artifacts").as_uri()
        return None

    def exists(self, ref: str) -> bool:
        try:
            self.client.get_run(ref)
        except Exception:  # noqa: BLE001 - deleted, or another store's
            return False
        return True

    def new(self, name: str, parent: TrackedRun | None) -> str:
        tags = {"mlflow.parentRunId": parent.ref} if parent is not None else {}
        client = self.client
        return client.create_run(self.experiment_id, run_name=name, tags=tags).info.run_id

    def resume(self, run) -> None:
        self.client.update_run(run.ref, status="RUNNING")

    def log_params(self, run, params, tags) -> None:
        from mlflow.entities import Param, RunTag

        p = [Param(k, v[:6000]) for k, v in sorted(params.items())]
        for i in range(0, len(p), 100):
            self.client.log_batch(run.ref, params=p[i : i + 100])
        self.client.log_batch(run.ref, tags=[RunTag(k, str(v)) for k, v in tags.items()])

    def log_metrics(self, run, metrics) -> None:
        import time

        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        m = [Metric(k, v, now, s) for k, v, s in metrics]
        for i in range(0, len(m), 1000):
            self.client.log_batch(run.ref, metrics=m[i : i + 1000])

    def log_tags(self, run, tags) -> None:
        from mlflow.entities import RunTag

        self.client.log_batch(run.ref, tags=[RunTag(k, str(v)) for k, v in tags.items()])

    def log_files(self, run, paths) -> None:
        for p in paths:
            self.client.log_artifact(run.ref, str(p))

    def close(self, run, status) -> None:
        self.client.set_terminated(run.ref, status=status)


CONNECT_TIMEOUT_S = 5.0
"""How long opening a tracking server's TCP connection may take before ``--track`` fails."""
OPEN_LIMITS = {"MLFLOW_HTTP_REQUEST_TIMEOUT": "5", "MLFLOW_HTTP_REQUEST_MAX_RETRIES": "0"}
"""MLflow's HTTP settings while the store is first opened (a user's own values win): one
request of at most 5 s, so an unreachable or silent server fails within about 15 s."""


def probe_server(uri: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """For an ``http(s)://`` tracking URI, open (and close) a TCP connection to its host within
    ``timeout_s``; an OSError names the host when nothing answers. Other URIs are local stores."""
    import socket
    from urllib.parse import urlsplit

    u = urlsplit(uri)
    if u.scheme not in ("http", "https"):
        return
    port = u.port or (443 if u.scheme == "https" else 80)
    try:
        socket.create_connection((u.hostname or "localhost", port), timeout=timeout_s).close()
    except OSError as exc:
        why = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or type(exc).__name__)
        raise OSError(f"nothing answers at {u.hostname}:{port} within {timeout_s:g} s ({why})") from None


@contextlib.contextmanager
def _http_limits():
    """:data:`OPEN_LIMITS` in the environment for the block, where the user has not set them."""
    added = {k: v for k, v in OPEN_LIMITS.items() if k not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


def quiet_mlflow() -> None:
    """MLflow's store migrations log at INFO on first use; keep stderr to the command's own lines."""
    os.environ.setdefault("MLFLOW_LOGGING_LEVEL", "WARNING")
    import logging

    logging.getLogger("mlflow").setLevel(logging.WARNING)
    logging.getLogger("alembic").setLevel(logging.WARNING)


def open_run(track: Tracker | TrackedRun | None, folder: Path, name: str) -> TrackedRun | None:
    """The run ``folder``'s experiment is tracked in: a run of the tracker, or a child of the
    parent run a reproduce passes down (None: not tracked)."""
    if track is None:
        return None
    if isinstance(track, TrackedRun):
        return track.child(folder, name)
    return track.open(folder, name)


def experiment_tags(spec) -> dict[str, str]:
    from memetic_mj import __version__
    from memetic_mj.rig.geometry import model_fingerprint

    return {"model_sha256": model_fingerprint(spec.config.task.model_file), "memetic_mj_version": __version__}


class TrackedBar:
    """A progress bar that also logs ``trials_done`` to a run, at most every ``every_s`` seconds
    and once at the end."""

    def __init__(self, bar, run: TrackedRun, every_s: float = 5.0):
        import time

        self.bar, self.run, self.every_s, self.n = bar, run, every_s, 0
        self._clock = time.monotonic
        self._last = self._clock()

    def __enter__(self):
        self.bar.__enter__()
        return self

    def __exit__(self, *exc):
        if exc[0] is None:
            self.run.log_progress(self.n)
        return self.bar.__exit__(*exc)

    def update(self, n: int = 1) -> None:
        self.bar.update(n)
        self.n += n
        if self._clock() - self._last >= self.every_s:
            self._last = self._clock()
            self.run.log_progress(self.n)

    def __getattr__(self, name):
        return getattr(self.bar, name)
