"""Writing results safely: every file goes to a temporary name and is renamed into place, and an
output folder that holds a different experiment is refused rather than mixed into."""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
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
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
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
        raise ConfigError(f"output folder {out} is not empty and holds no experiment config; choose another --out")
    try:
        old = json.loads(cfg.read_text())
    except (OSError, json.JSONDecodeError):
        raise ConfigError(f"output folder {out} has an unreadable config.json; choose another --out") from None
    if identity(old) != identity(json.loads(json.dumps(meta))):
        diff = sorted(k for k in set(identity(old)) | set(identity(meta)) if old.get(k) != json.loads(json.dumps(meta)).get(k))
        raise ConfigError(f"output folder {out} holds another experiment (differs in: {', '.join(diff)}); choose another --out")


def check_writable(out: Path) -> None:
    parent = out if out.exists() else next((p for p in out.parents if p.exists()), Path("."))
    if not os.access(parent, os.W_OK):
        raise ConfigError(f"output path {out} is not writable")
