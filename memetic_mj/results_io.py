"""Writing results safely: every file goes to a temporary name and is renamed into place, and an
output folder that holds a different experiment is refused rather than mixed into."""

from __future__ import annotations

import contextlib
import contextvars
import csv
import errno
import io
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from memetic_mj.config import ConfigError

# Keys of config.json that do not make two experiments different.
_INCIDENTAL = ("memetic_mj_version", "command", "elapsed_s", "queue_s", "status", "init_from_folder")
"""Keys of config.json that do not identify the results (a warm start's source is identified by
its fingerprint, ``init_from``, wherever its folder is)."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def publish(tmp: str | Path, path: str | Path) -> None:
    """Give a finished temporary file ordinary permissions and rename it into place."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)


# --- what this process read and owns: outputs never overwrite inputs ---------------------------

READ: set[Path] = set()
"""Every file this process has read through a reader (resolved paths): never an output."""
OWN: set[Path] = set()
"""Experiment folders this process writes as its own output (train's --out, reproduce's parts)."""

EXPERIMENT_FILES = ("config.json", "runs.npz", "policies.npz", "curve.csv", "chunks")
"""What marks a folder as an experiment folder (someone's results)."""


def _resolve(path) -> Path:
    return Path(os.path.abspath(Path(path).expanduser())).resolve()


def note_read(path) -> None:
    """Record that ``path`` was read (an input: no output of this process may replace it)."""
    READ.add(_resolve(path))


def own_folder(path) -> None:
    """Declare ``path`` an experiment folder this process writes as its own output."""
    OWN.add(_resolve(path))


def is_experiment_folder(path) -> bool:
    p = Path(path)
    return p.is_dir() and any((p / f).exists() for f in EXPERIMENT_FILES)


REPORTS = {
    "claims.json": "reproduce",
    "CLAIMS.md": "reproduce",
    "looks.json": "reproduce",
    "compute.json": "reproduce",
    "study.json": "reproduce",
    "ablation.json": "ablate",
    "ABLATION.md": "ablate",
    "ablation.png": "ablate",
    "transfer.json": "transfer",
    "TRANSFER.md": "transfer",
    "transfer.csv": "transfer",
    "transfer.png": "transfer",
    "validation.json": "validate",
    "VALIDATION.md": "validate",
}
"""Each command's own report files: no other command may write one (``compare --out
A/CLAIMS.md`` would replace a study's report), and a folder holding one is that command's."""
COMMAND: contextvars.ContextVar[str | None] = contextvars.ContextVar("memetic_mj_command", default=None)
"""The command this process runs (set by the CLI; None from Python: the report rule is off)."""


def reset_guard(command: str | None = None) -> None:
    """Forget what was read and owned (a new command starts); ``command`` is its name."""
    READ.clear()
    OWN.clear()
    COMMAND.set(command)


def guard_report(path, what: str = "output") -> None:
    """Refuse ``path`` where it is another command's report file (:data:`REPORTS`)."""
    owner, command = REPORTS.get(Path(path).name), COMMAND.get()
    if owner is not None and command is not None and owner != command:
        raise ConfigError(
            f"{what} {path}: {Path(path).name} is the {owner} command's report; a report is only ever written by its "
            "own command (choose another name)"
        )


def folder_owner(path) -> str | None:
    """The command whose report files ``path`` holds (None: none)."""
    p = Path(path)
    return next((REPORTS[f.name] for f in sorted(p.iterdir()) if f.name in REPORTS), None) if p.is_dir() else None


def guard_command_folder(path, command: str, what: str = "--out") -> None:
    """Refuse an output folder that holds another command's reports (an ablation's folder as a
    study's, a study's as a transfer's, ...)."""
    owner = folder_owner(path)
    if owner is not None and owner != command:
        raise ConfigError(f"{what} {path} holds the {owner} command's report; {command} writes its own folder (choose another)")


def _in_own(p: Path) -> bool:
    return any(f in OWN for f in (p, *p.parents))


def _experiment_around(p: Path) -> Path | None:
    """The experiment folder ``p`` is or lies in, if any."""
    return next((f for f in (p, *p.parents) if is_experiment_folder(f)), None)


def guard_folder(path, what: str = "output folder") -> None:
    """Refuse an output folder that is, or lies in, an experiment folder that is not this
    process's own output."""
    p = _resolve(path)
    folder = None if _in_own(p) else _experiment_around(p)
    if folder is not None:
        raise ConfigError(
            f"{what} {path} is {'' if folder == p else 'inside '}the experiment folder {folder}, whose files are "
            "that experiment's results (write somewhere else)"
        )


def guard_output(path, what: str = "output") -> None:
    """Refuse an output file that would replace a file this process read, or that lies in an
    experiment folder that is not this process's own output (a file of this process's own
    experiment folder may be rewritten: resuming and repairing do so)."""
    p = _resolve(path)
    if _in_own(p.parent):
        return
    if p in READ:
        raise ConfigError(f"{what} {path} is one of this command's inputs; writing it would overwrite it (choose another name)")
    guard_report(path, what)
    folder = _experiment_around(p.parent)
    if folder is not None:
        raise ConfigError(
            f"{what} {path} is inside the experiment folder {folder}, whose files are that experiment's "
            "results (write it somewhere else)"
        )


# --- staging several outputs so that they appear together or not at all ---------------------

_STAGE: contextvars.ContextVar[list | None] = contextvars.ContextVar("memetic_mj_stage", default=None)


@contextlib.contextmanager
def staged():
    """Within the block every :func:`atomic_write_bytes` goes to a temporary file; at its end all
    of them are renamed into place together. If anything fails, none of them is published and
    every temporary file is removed."""
    outer = _STAGE.get()
    if outer is not None:  # nested: the outer stage publishes
        yield
        return
    files: list[tuple[str, Path]] = []
    token = _STAGE.set(files)
    try:
        yield
        _STAGE.reset(token)
        token = None
        for tmp, path in files:
            publish(tmp, path)
    finally:
        if token is not None:
            _STAGE.reset(token)
        for tmp, _ in files:
            if os.path.exists(tmp):
                os.unlink(tmp)


def adopt(tmp: str | Path, path: Path) -> None:
    """Publish a finished temporary file (written by another library, e.g. a video encoder) as
    ``path``: guarded like every output, and inside :func:`staged` renamed with the others."""
    path = Path(path)
    guard_output(path)
    _place(tmp, path)


def _named(exc: OSError, path: Path) -> OSError:
    """``exc`` as an OSError naming the target ``path`` (not a temporary file)."""
    return OSError(exc.errno or errno.EIO, exc.strerror or str(exc), str(path))


def _place(tmp: str | Path, path: Path) -> None:
    """Rename a finished temporary file to ``path``, or leave it to the enclosing :func:`staged`."""
    stage = _STAGE.get()
    if stage is not None:
        stage.append((str(tmp), path))
        return
    try:
        publish(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise _named(exc, path) from None
        raise


def _write_tmp(path: Path, data: bytes) -> str:
    """``data`` in a new temporary file beside ``path``; a failure names ``path``, not the temporary."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
    except BaseException as exc:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise _named(exc, path) from None
        raise
    return tmp


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename; a file that already
    holds exactly these bytes is left untouched (a rerun with nothing to do changes nothing).
    The target is checked by :func:`guard_output` first; inside :func:`staged` the rename waits
    for the end of the block."""
    path = Path(path)
    guard_output(path)
    try:
        if path.is_file() and path.stat().st_size == len(data) and path.read_bytes() == data:
            return
    except OSError:
        pass
    _place(_write_tmp(path, data), path)


def write_json(path: Path, obj: Any) -> None:
    """JSON, strictly: a non-finite number is an error, never written as ``Infinity``."""
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n").encode())


def write_csv(path: Path, rows: list[dict[str, Any]], fields: list[str] | None = None) -> None:
    """Rows as CSV (floats to 6 decimals); ``fields`` names the columns of a table that may be empty."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else list(fields or ()), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6f}" if isinstance(v, float) else v) for k, v in r.items()})
    atomic_write_bytes(path, buf.getvalue().encode())


def write_npz(path: Path, **arrays: np.ndarray) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def write_npz_uncompressed(path: Path, **arrays: np.ndarray) -> None:
    """:func:`write_npz` without zlib: for files that are read back soon and then deleted (a
    finished chunk: about 0.2 s less in the main process per 50 runs of a population learner,
    whose outcomes and lengths barely compress)."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def identity(meta: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in meta.items() if k not in _INCIDENTAL}


def located(meta: dict[str, Any]) -> dict[str, Any]:
    """:func:`identity` without the model file's path: the model is identified by what it holds
    (the geometry, and on MuJoCo the SHA-256 over the MJCF and its includes), wherever it lies. So
    results that ran on a rig before it moved (``models/rig_12p5ms/``) are still the experiment
    that names it there, and a chunk saved before a rig moved resumes after it
    (:class:`memetic_mj.experiments.execution.Checkpoints` keys chunks by it)."""
    out = identity(meta)
    task = out.get("config", {}).get("task")
    if isinstance(task, dict) and "model_path" in task:
        out = out | {"config": out["config"] | {"task": {k: v for k, v in task.items() if k != "model_path"}}}
    return out


def same_experiment(old: dict[str, Any], meta: dict[str, Any]) -> bool:
    """Whether a saved config.json (``old``) records the experiment ``meta`` describes."""
    return located(old) == located(json.loads(json.dumps(meta)))


def check_out_dir(out: Path, meta: dict[str, Any]) -> None:
    """Refuse an output folder that holds anything but this same experiment; a folder that
    passes is this process's own output (:func:`own_folder`)."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"output path {out} exists and is not a folder")
    if not out.exists() or not any(out.iterdir()):
        own_folder(out)
        return
    cfg = out / "config.json"
    if not cfg.is_file():
        raise ConfigError(f"output folder {out} is not empty and holds no experiment config; choose another output folder")
    try:
        old = load_json(cfg)
    except ConfigError:
        raise ConfigError(f"output folder {out} has an unreadable config.json; choose another output folder") from None
    if not same_experiment(old, meta):
        was, new = located(old), located(json.loads(json.dumps(meta)))
        diff = sorted(k for k in set(was) | set(new) if was.get(k) != new.get(k))
        raise ConfigError(
            f"output folder {out} holds another experiment (differs in: {', '.join(diff)}); choose another output folder"
        )
    own_folder(out)


def _first_existing(path: Path) -> Path:
    for p in (path, *path.parents):
        if p.exists() or p.is_symlink():
            return p
    return Path(".")


def _check_path(path, what: str) -> Path:
    if path is None or str(path).strip() == "":
        raise ConfigError(f"{what} must not be empty")
    path = Path(path)
    if path.is_symlink() and not path.exists():
        raise ConfigError(f"{what} {path} is a dangling symbolic link")
    anc = _first_existing(path.parent)
    if anc.is_symlink() and not anc.exists():
        raise ConfigError(f"{what} {path}: {anc} is a dangling symbolic link")
    if not anc.is_dir():
        raise ConfigError(f"{what} {path}: {anc} is a file, not a folder")
    if not os.access(anc, os.W_OK):
        raise ConfigError(f"{what} {path}: {anc} is not writable")
    return path


def check_output_dir(path, what: str = "output folder") -> Path:
    """A folder results can be written into (existing or to be made), checked before any work."""
    path = _check_path(path, what)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{what} {path} exists and is not a folder")
    if path.is_dir() and not os.access(path, os.W_OK):
        raise ConfigError(f"{what} {path} is not writable")
    return path


def check_output_file(path, what: str = "output file", suffix: str | None = None) -> Path:
    """A file path a result can be written to (its folder may be made), checked before any work."""
    path = _check_path(path, what)
    if path.is_dir():
        raise ConfigError(f"{what} {path} is a folder, not a file")
    if suffix and path.suffix.lower() != suffix:
        raise ConfigError(f"{what} {path} must be a {suffix} file")
    guard_output(path, what)
    return path


def check_writable(out: Path) -> None:
    check_output_dir(out)


def load_npz(path: Path, what: str = "") -> dict[str, np.ndarray]:
    """Every array of an .npz file (no pickles); a missing, truncated or foreign file is a
    :class:`ConfigError` that names it."""
    path = Path(path)
    label = f"{what} {path}".strip()
    if path.is_dir():
        raise ConfigError(f"{label} is a folder, not an .npz file")
    if not path.is_file():
        raise ConfigError(f"{label}: no such file")
    note_read(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise ConfigError(f"{label} is not a readable .npz file (truncated or corrupt: {type(exc).__name__})") from None


def load_json(path: Path, what: str = "") -> Any:
    """A JSON file's content; a missing or undecodable file is a :class:`ConfigError` naming it."""
    path = Path(path)
    label = f"{what} {path}".strip()
    if path.is_dir():
        raise ConfigError(f"{label} is a folder, not a JSON file")
    try:
        data = json.loads(path.read_bytes().decode("utf-8"), parse_constant=_no_constant)
        note_read(path)
        return data
    except FileNotFoundError:
        raise ConfigError(f"{label}: no such file") from None
    except RecursionError:
        raise ConfigError(f"{label} is not readable JSON (it nests its arrays or objects too deeply)") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(f"{label} is not readable JSON ({type(exc).__name__}: {str(exc).splitlines()[0]})") from None


def _no_constant(name: str):
    raise ValueError(f"{name} is not JSON (non-finite numbers are not written by memetic-mj)")
