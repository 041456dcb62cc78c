"""``memetic-mj plot``: overlay the learning curves of any experiment folders.

Each folder's ``curve.csv`` becomes one curve with its 95% band (on the fleet-time axis its
``curve_time.csv``: the success of the trials ending in each window of simulated time); its legend names the learner
and backend from ``config.json``, and the settings that differ between the folders (seed,
runs, a config key, ...). The CSV behind the figure is written beside it.
"""

from __future__ import annotations

import json
from pathlib import Path

from memetic_mj.analysis.plotting import plot_curves
from memetic_mj.config import ConfigError
from memetic_mj.readers import read_curve_csv, read_experiment_config
from memetic_mj.results_io import staged, write_csv

X_AXES = ("trials_per_robot", "total_trials", "generation", "fleet_time_s")
_IGNORED = (
    "command",
    "elapsed_s",
    "queue_s",
    "status",
    "memetic_mj_version",
    "outcome_codes",
    "learner",
    "backend",
    "generations",
)


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        out |= _flat(v, key + ".") if isinstance(v, dict) else {key: v}
    return out


def read_experiment(folder: Path, x: str = "trials_per_robot") -> tuple[dict, list[dict]]:
    """(config.json, rows of the curve for axis ``x``) of an experiment folder: curve.csv, or
    curve_time.csv for ``fleet_time_s`` where the folder has one; each through its reader."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(f"{folder}: not a folder" if folder.exists() else f"{folder}: no such folder")
    cfg_file, curve_file = folder / "config.json", folder / "curve.csv"
    if not curve_file.is_file():
        raise ConfigError(f"{folder}: no curve.csv (not a finished experiment folder)")
    if not cfg_file.is_file():
        raise ConfigError(f"{folder}: no config.json beside curve.csv")
    meta = read_experiment_config(cfg_file)
    if x == "fleet_time_s" and (folder / "curve_time.csv").is_file():
        curve_file = folder / "curve_time.csv"
    rows = read_curve_csv(curve_file)
    if not rows:
        if curve_file.name == "curve_time.csv":
            raise ConfigError(f"{curve_file}: no fleet-time window (the experiment ends before its first 150 s)")
        raise ConfigError(f"{curve_file}: no curve rows")
    return meta, rows


def labels(metas: list[dict]) -> list[str]:
    """Learner and backend of each experiment, and the settings that differ between them."""
    flats = [_flat({k: v for k, v in m.items() if k not in _IGNORED}) for m in metas]
    shared = sorted(set.intersection(*(set(f) for f in flats)))  # keys of one learner's section only: no
    differ = [k for k in shared if len({json.dumps(f[k], sort_keys=True) for f in flats}) > 1]
    out = []
    for m, f in zip(metas, flats, strict=True):
        extra = ", ".join(f"{k.removeprefix('config.')}={f.get(k)}" for k in differ)
        out.append(f"{m.get('learner', '?')}, {m.get('backend', '?')}" + (f", {extra}" if extra else ""))
    return out


def plot_experiments(folders: list[Path], x: str, out: Path) -> list[dict]:
    """Overlay the curves of ``folders`` on the axis ``x``; write ``out`` (PNG) and the CSV beside it."""
    if x not in X_AXES:
        raise ConfigError(f"--x must be one of {', '.join(X_AXES)}, got '{x}'")
    if Path(out).suffix.lower() != ".png":
        raise ConfigError(f"--out {out}: the figure must be a .png file")
    read = [read_experiment(Path(f), x) for f in folders]
    for f, (meta, rows) in zip(folders, read, strict=True):
        if x not in rows[0]:
            have = ", ".join(k for k in X_AXES if k in rows[0])
            raise ConfigError(f"{f}: its curve has no '{x}' axis ({meta.get('learner', '?')}: {have})")
    names = labels([m for m, _ in read])
    series, table = [], []
    for folder, name, (_, rows) in zip(folders, names, read, strict=True):
        pts = [(r[x], float(r["success_rate"]), float(r["ci95_low"]), float(r["ci95_high"]), r["runs"]) for r in rows]
        xs, ys, lo, hi = ([p[i] for p in pts] for i in range(4))
        series.append({"x": xs, "y": ys, "lo": lo, "hi": hi, "label": name})
        keys = (x, "success_rate", "ci95_low", "ci95_high", "runs")
        table += [{"folder": str(folder), "label": name} | dict(zip(keys, p, strict=True)) for p in pts]
    xlabel = "fleet time (simulated s)" if x == "fleet_time_s" else x.replace("_", " ")
    with staged():  # the figure and its table appear together, or neither
        plot_curves(Path(out), series, xlabel=xlabel, title=f"{len(series)} experiments (mean over runs, 95% CI)")
        write_csv(Path(out).with_suffix(".csv"), table)
    return table
