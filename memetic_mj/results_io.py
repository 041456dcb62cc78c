"""Writing results safely: every file goes to a temporary name and is renamed into place, and an
output folder that holds a different experiment is refused rather than mixed into."""

from __future__ import annotations

import csv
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
_INCIDENTAL = ("memetic_mj_version", "command", "elapsed_s", "status")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def publish(tmp: str | Path, path: str | Path) -> None:
    """Give a finished temporary file ordinary permissions and rename it into place."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename; a file that already
    holds exactly these bytes is left untouched (a rerun with nothing to do changes nothing)."""
    path = Path(path)
    try:
        if path.is_file() and path.stat().st_size == len(data) and path.read_bytes() == data:
            return
    except OSError:
        pass
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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


def identity(meta: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in meta.items() if k not in _INCIDENTAL}


def check_out_dir(out: Path, meta: dict[str, Any]) -> None:
    """Refuse an output folder that holds anything but this same experiment."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"output path {out} exists and is not a folder")
    if not out.exists() or not any(out.iterdir()):
        return
    cfg = out / "config.json"
    if not cfg.is_file():
        raise ConfigError(f"output folder {out} is not empty and holds no experiment config; choose another output folder")
    try:
        old = load_json(cfg)
    except ConfigError:
        raise ConfigError(f"output folder {out} has an unreadable config.json; choose another output folder") from None
    if identity(old) != identity(json.loads(json.dumps(meta))):
        diff = sorted(k for k in set(identity(old)) | set(identity(meta)) if old.get(k) != json.loads(json.dumps(meta)).get(k))
        raise ConfigError(
            f"output folder {out} holds another experiment (differs in: {', '.join(diff)}); choose another output folder"
        )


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
        return json.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{label}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{label} is not readable JSON ({type(exc).__name__}: {str(exc).splitlines()[0]})") from None
