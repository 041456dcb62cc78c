"""One reader per kind of file the commands read, each validating its schema.

Every file a command reads may be hostile: truncated, hand-edited, written by another program or
by an older version. Each reader here checks what its callers rely on (the top-level type, the
fields and their types, array shapes and dtypes, finiteness, ranges) and raises one
:class:`~memetic_mj.config.ConfigError` that names the file and the field, so a command ends
with one line and exit code 2 instead of a traceback deep inside the analysis.

=====================  ==============================================================
file                   reader
=====================  ==============================================================
``config.json``        :func:`read_experiment_config` (an experiment folder's record)
``curve.csv``          :func:`read_curve_csv` (also ``curve_time.csv``)
``claims.json``        :func:`read_claims_json`
``bench.json``         :func:`read_bench_json`
``runs.npz``           :func:`read_runs_npz`
``policies.npz``       :func:`read_policies_npz`
=====================  ==============================================================

Every reader records the file it read in :data:`READ`, the set the output guard
(:mod:`memetic_mj.results_io`) refuses to write over.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from memetic_mj.config import ConfigError
from memetic_mj.results_io import load_json, load_npz, note_read

OUTCOME_CODES = 6
"""Outcome codes 0..5 (running, success, jackknife, missed goal, capped, diverged)."""


def _fail(path: Path, field: str, problem: str):
    raise ConfigError(f"{path}: {field} {problem}")


def _kind(v: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(v), type(v).__name__
    )


def _int(path: Path, data: dict, key: str, lo: int, required: bool = True, prefix: str = "") -> int | None:
    if key not in data:
        if required:
            _fail(path, f"'{prefix}{key}'", "is missing")
        return None
    v = data[key]
    if isinstance(v, bool) or not isinstance(v, int):
        _fail(path, f"'{prefix}{key}'", f"must be an integer, got {_kind(v)} {v!r}")
    if v < lo:
        _fail(path, f"'{prefix}{key}'", f"must be at least {lo}, got {v}")
    return v


def _number(path: Path, data: dict, key: str, lo: float | None = None, hi: float | None = None, prefix: str = "") -> float:
    if key not in data:
        _fail(path, f"'{prefix}{key}'", "is missing")
    v = data[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        _fail(path, f"'{prefix}{key}'", f"must be a number, got {_kind(v)} {v!r}")
    if not math.isfinite(v):
        _fail(path, f"'{prefix}{key}'", f"must be a finite number, got {v!r}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        _fail(path, f"'{prefix}{key}'", f"must be in [{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}], got {v!r}")
    return float(v)


def _str(path: Path, data: dict, key: str, choices=None, required: bool = True) -> str | None:
    if key not in data:
        if required:
            _fail(path, f"'{key}'", "is missing")
        return None
    v = data[key]
    if not isinstance(v, str) or not v:
        _fail(path, f"'{key}'", f"must be a non-empty string, got {_kind(v)} {v!r}")
    if choices is not None and v not in choices:
        _fail(path, f"'{key}'", f"must be one of {', '.join(choices)}, got {v!r}")
    return v


def read_object(path, what: str = "") -> dict:
    """A JSON file whose top level is an object."""
    data = load_json(path, what)
    if not isinstance(data, dict):
        raise ConfigError(f"{f'{what} ' if what else ''}{path}: expected a JSON object at the top level, got {_kind(data)}")
    return data


# --- config.json of an experiment folder -------------------------------------------------------


def read_experiment_config(path, what: str = "") -> dict:
    """An experiment folder's ``config.json`` (as ``train`` writes it), validated: learner,
    backend, runs, trials, seed, population and the config sections (every value in range, as
    a TOML file's would be). Returns the record as read."""
    from memetic_mj.learners import config_from_dict
    from memetic_mj.rig import BACKENDS

    path = Path(path)
    meta = read_object(path, what)
    _str(path, meta, "learner")
    _str(path, meta, "backend", BACKENDS)
    for key, lo, required in (("runs", 1, True), ("trials", 1, True), ("seed", 0, True), ("population", 1, False)):
        _int(path, meta, key, lo, required)
    _str(path, meta, "status", ("running", "complete"), required=False)
    for key in ("elapsed_s", "queue_s"):
        if meta.get(key) is not None:
            _number(path, meta, key, lo=0.0)
    if "config" not in meta:
        _fail(path, "'config'", "is missing")
    try:
        config_from_dict(meta["config"])
    except ConfigError as exc:
        raise ConfigError(f"{path}: config: {exc}") from None
    if "geometry" in meta:
        geo = meta["geometry"]
        if not isinstance(geo, dict):
            _fail(path, "'geometry'", f"must be an object, got {_kind(geo)}")
        for k in geo:
            _number(path, geo, k, prefix="geometry.")
    return meta


def experiment_config(path, what: str = ""):
    """(record, :class:`~memetic_mj.learners.Config`) of an experiment folder's ``config.json``."""
    from memetic_mj.learners import config_from_dict

    meta = read_experiment_config(path, what)
    return meta, config_from_dict(meta["config"])


# --- curve.csv / curve_time.csv ------------------------------------------------------------------

CURVE_COLUMNS = ("success_rate", "ci95_low", "ci95_high", "runs")
_FRACTIONS = ("success_rate", "ci95_low", "ci95_high")
_COUNTS = ("runs", "trials_per_robot", "total_trials", "generation", "capped", "diverged")


def read_curve_csv(path, what: str = "") -> list[dict[str, float | int]]:
    """The rows of a learning curve (``curve.csv`` or ``curve_time.csv``) with every cell a
    finite number: success and its CI in [0, 1], counts non-negative integers; at least one row.
    Integers stay integers (as they were written)."""
    path = Path(path)
    label = f"{what} {path}".strip()
    if path.is_dir():
        raise ConfigError(f"{label} is a folder, not a CSV file")
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{label}: no such file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{label} is not UTF-8 text (byte {exc.start})") from None
    note_read(path)
    try:
        table = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise ConfigError(f"{label} is not a CSV table ({exc})") from None
    if not table or not table[0]:
        raise ConfigError(f"{label} is empty (no header row)")
    header = [h.strip() for h in table[0]]
    missing = [c for c in CURVE_COLUMNS if c not in header]
    if missing:
        raise ConfigError(f"{label}: no column '{missing[0]}' (columns: {', '.join(header)})")
    if len(set(header)) != len(header):
        raise ConfigError(f"{label}: a column name appears twice in the header")
    rows = []
    for line, cells in enumerate(table[1:], start=2):
        if not cells:
            continue
        if len(cells) != len(header):
            raise ConfigError(f"{label}: line {line} has {len(cells)} cells, the header {len(header)}")
        row: dict[str, float | int] = {}
        for col, cell in zip(header, cells, strict=True):
            try:
                v: float | int = int(cell)
            except ValueError:
                try:
                    v = float(cell)
                except ValueError:
                    raise ConfigError(f"{label}: line {line}, column '{col}': not a number ({cell!r})") from None
            if not math.isfinite(v):
                raise ConfigError(f"{label}: line {line}, column '{col}': must be finite, got {cell!r}")
            if col in _FRACTIONS and not 0.0 <= v <= 1.0:
                raise ConfigError(f"{label}: line {line}, column '{col}': must be in [0, 1], got {cell}")
            if col in _COUNTS and (not isinstance(v, int) or v < 0):
                raise ConfigError(f"{label}: line {line}, column '{col}': must be a non-negative integer, got {cell!r}")
            row[col] = v
        if not row["ci95_low"] <= row["success_rate"] <= row["ci95_high"]:
            raise ConfigError(f"{label}: line {line}: success_rate is outside its CI [ci95_low, ci95_high]")
        if row["runs"] < 1:
            raise ConfigError(f"{label}: line {line}, column 'runs': must be at least 1, got {row['runs']}")
        rows.append(row)
    return rows


# --- claims.json ---------------------------------------------------------------------------------

VERDICTS = ("holds", "contradicted", "not resolved", "not evaluated")
_CLAIM_KEYS = ("id", "figure", "claim", "test", "checks", "verdict")
_CHECK_KEYS = ("comparison", "at", "evaluated")
_NUMBERS = (("mean_a", "mean_b", "p"), ("diff", "ci"), ("mean", "lower_bound", "upper_bound"))


def _numbers_of(path: Path, where: str, row: dict) -> tuple[str, ...] | None:
    """The numbers an evaluated row must carry: its kind's (a row that names one), else those of
    the first set of :data:`_NUMBERS` it has (a report from before rows named their kind)."""
    from memetic_mj.analysis.checks import KINDS

    if "kind" in row:
        if row["kind"] not in KINDS:
            _fail(path, f"{where}.kind", f"must be one of {', '.join(KINDS)}, got {row['kind']!r}")
        keys = KINDS[row["kind"]].numbers
        return keys if set(keys) <= set(row) else None
    return next((ks for ks in _NUMBERS if set(ks) <= set(row)), None)


def _check_row(path: Path, cw: str, ch) -> None:
    """One comparison of a claims report: its keys, and an evaluated one's finite numbers."""
    if not isinstance(ch, dict):
        _fail(path, cw, f"must be an object, got {_kind(ch)}")
    for k in _CHECK_KEYS:
        if k not in ch:
            _fail(path, f"{cw}.{k}", "is missing")
    if not isinstance(ch["evaluated"], bool):
        _fail(path, f"{cw}.evaluated", f"must be true or false, got {ch['evaluated']!r}")
    if not ch["evaluated"]:
        return
    keys = _numbers_of(path, cw, ch)
    if keys is None or "verdict" not in ch:
        _fail(path, cw, "is evaluated but has no numbers (means and p, a difference and its CI, or bounds)")
    for k in keys:
        if k == "ci":
            ci = ch["ci"]
            if not (isinstance(ci, list) and len(ci) == 2):
                _fail(path, f"{cw}.ci", f"must be a list of two numbers, got {ci!r}")
            for e in range(2):
                _number(path, {"": ci[e]}, "", prefix=f"{cw}.ci[{e}]")
        else:
            _number(path, ch, k, *((0.0, 1.0) if k == "p" else (None, None)), prefix=f"{cw}.")


def read_claims_json(path, what: str = "claims report") -> dict:
    """A ``reproduce`` folder's ``claims.json``: a ``claims`` list whose every claim has its
    keys and one of the four verdicts, and whose every evaluated comparison carries finite
    numbers (means and p, or a difference and its CI, or a mean and its bounds); where present,
    ``runs_needed.per_experiment`` maps experiments to non-negative integers."""
    path = Path(path)
    data = read_object(path, what)
    claims = data.get("claims")
    if not isinstance(claims, list):
        _fail(path, "'claims'", "must be a list of claims" if "claims" in data else "is missing (not a claims report)")
    for i, c in enumerate(claims):
        where = f"claims[{i}]"
        if not isinstance(c, dict):
            _fail(path, where, f"must be an object, got {_kind(c)}")
        if "holds" in c and "verdict" not in c:
            raise ConfigError(f"{path} predates the four verdict words (rerun reproduce on its folder to rewrite it)")
        for k in _CLAIM_KEYS:
            if k not in c:
                _fail(path, f"{where}.{k}", "is missing")
        if c["verdict"] not in VERDICTS:
            _fail(path, f"{where}.verdict", f"must be one of {', '.join(VERDICTS)}, got {c['verdict']!r}")
        if not isinstance(c["checks"], list):
            _fail(path, f"{where}.checks", f"must be a list, got {_kind(c['checks'])}")
        for j, ch in enumerate(c["checks"]):
            _check_row(path, f"{where}.checks[{j}]", ch)
    need = data.get("runs_needed")
    if need is not None:
        per = need.get("per_experiment") if isinstance(need, dict) else None
        if not isinstance(per, dict):
            _fail(path, "'runs_needed.per_experiment'", "must be an object of experiment -> runs")
        for k in per:
            _int(path, per, k, 0, prefix="runs_needed.per_experiment.")
    exps = data.get("experiments")
    if exps is not None:
        if not isinstance(exps, dict):
            _fail(path, "'experiments'", f"must be an object, got {_kind(exps)}")
        for name, m in exps.items():
            if not isinstance(m, dict):
                _fail(path, f"'experiments.{name}'", f"must be an object, got {_kind(m)}")
            _int(path, m, "runs", 1, required=False, prefix=f"experiments.{name}.")
    return data


# --- bench.json ----------------------------------------------------------------------------------


def read_bench_json(path, what: str = "bench results") -> dict:
    """``bench --json`` output: an object whose every number (at any depth) is finite, whose
    speeds ``plan`` reads (``kinematic_robot_steps_per_s_N5000``, ``mujoco_threads1.closed_loop``,
    ``mujoco_study_chunk.one_process``) and the study chunk's ``parallel_efficiency``, where
    present, are positive, and whose executor overheads (``executor_overheads.<backend>``'s
    ``worker_start_s``, ``chunk_s`` and ``backend_build_s``), where present, are seconds >= 0."""
    path = Path(path)
    data = read_object(path, what)

    def walk(v, where):
        if isinstance(v, dict):
            for k, x in v.items():
                walk(x, f"{where}.{k}" if where else str(k))
        elif isinstance(v, list):
            for i, x in enumerate(v):
                walk(x, f"{where}[{i}]")
        elif isinstance(v, float) and not math.isfinite(v):
            _fail(path, f"'{where}'", f"must be a finite number, got {v!r}")

    walk(data, "")

    def at(where):
        node = data
        for part in where.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        return node

    speed = "a positive number of steps per second"
    positive = {
        "kinematic_robot_steps_per_s_N5000": speed,
        "mujoco_threads1.closed_loop": speed,
        "mujoco_study_chunk.one_process": speed,
        "mujoco_study_chunk.parallel_efficiency": "a positive number",
    }
    for where, what in positive.items():
        node = at(where)
        if node is not None and (isinstance(node, bool) or not isinstance(node, (int, float)) or node <= 0):
            _fail(path, f"'{where}'", f"must be {what}, got {node!r}")
    for backend in ("kinematic", "mujoco"):
        for key in ("worker_start_s", "chunk_s", "backend_build_s"):
            where = f"executor_overheads.{backend}.{key}"
            node = at(where)
            if node is not None and (isinstance(node, bool) or not isinstance(node, (int, float)) or node < 0):
                _fail(path, f"'{where}'", f"must be a number of seconds >= 0, got {node!r}")
    return data


# --- runs.npz and policies.npz -------------------------------------------------------------------


def _array(path: Path, arrays: dict, key: str, kind: str, ndim: int | None = None, required: bool = True):
    if key not in arrays:
        if required:
            _fail(path, f"array '{key}'", "is missing")
        return None
    a = arrays[key]
    ok = {"int": np.issubdtype(a.dtype, np.integer), "float": np.issubdtype(a.dtype, np.floating)}[kind] or (
        kind == "float" and np.issubdtype(a.dtype, np.integer)
    )
    if not ok:
        _fail(path, f"array '{key}'", f"must hold {'integers' if kind == 'int' else 'numbers'}, got dtype {a.dtype}")
    if ndim is not None and a.ndim != ndim:
        _fail(path, f"array '{key}'", f"must have {ndim} dimensions, got shape {a.shape}")
    if kind == "float" and not np.isfinite(a).all():
        _fail(path, f"array '{key}'", "holds a non-finite value")
    return a


def read_runs_npz(path, meta: dict | None = None, what: str = "") -> dict[str, np.ndarray]:
    """An experiment's ``runs.npz``: ``outcome`` (runs, steps, population, k) of outcome codes
    0..5 and ``length`` of the same shape (control steps, >= 0); ``start_s`` and ``end_s``, where
    present, finite and of that shape. With the folder's ``config.json`` record ``meta``, the runs
    and population must match it."""
    path = Path(path)
    arrays = load_npz(path, what)
    outcome = _array(path, arrays, "outcome", "int", 4)
    length = _array(path, arrays, "length", "int", 4)
    if length.shape != outcome.shape:
        _fail(path, "array 'length'", f"has shape {length.shape}, 'outcome' {outcome.shape}")
    if outcome.size and (outcome.min() < 0 or outcome.max() >= OUTCOME_CODES):
        _fail(path, "array 'outcome'", f"holds a code outside 0..{OUTCOME_CODES - 1}")
    if length.size and length.min() < 0:
        _fail(path, "array 'length'", "holds a negative trial length")
    if 0 in outcome.shape:
        _fail(path, "array 'outcome'", f"is empty (shape {outcome.shape})")
    for key in ("start_s", "end_s"):
        a = _array(path, arrays, key, "float", 4, required=False)
        if a is not None and a.shape != outcome.shape:
            _fail(path, f"array '{key}'", f"has shape {a.shape}, 'outcome' {outcome.shape}")
    if meta is not None:
        if outcome.shape[0] != meta["runs"]:
            _fail(path, "array 'outcome'", f"holds {outcome.shape[0]} runs, its config.json {meta['runs']}")
        if "population" in meta and outcome.shape[2] != meta["population"]:
            _fail(path, "array 'outcome'", f"holds {outcome.shape[2]} robots per run, its config.json {meta['population']}")
    return arrays


def read_policies_npz(path, meta: dict | None = None, n_states: int | None = None, what: str = "") -> dict[str, np.ndarray]:
    """An experiment's ``policies.npz``: ``best`` (runs, states) and, where present, ``tables``
    (runs, population, states), both of actions 0 or 1; ``visits`` non-negative integers;
    ``fitness`` and ``scores`` finite. At least one of ``best`` and ``tables``. ``meta`` (the
    folder's config.json record) fixes the runs; ``n_states`` the states."""
    path = Path(path)
    arrays = load_npz(path, what)
    best = _array(path, arrays, "best", "int", 2, required=False)
    tables = _array(path, arrays, "tables", "int", 3, required=False)
    if best is None and tables is None:
        _fail(path, "arrays 'best' and 'tables'", "are both missing (no policy tables)")
    for key, a in (("best", best), ("tables", tables)):
        if a is None:
            continue
        if 0 in a.shape:
            _fail(path, f"array '{key}'", f"is empty (shape {a.shape})")
        if not np.isin(a, (0, 1)).all():
            _fail(path, f"array '{key}'", "holds an action other than 0 (left) or 1 (right)")
        if n_states is not None and a.shape[-1] != n_states:
            _fail(path, f"array '{key}'", f"has {a.shape[-1]} states per table, the task {n_states}")
        if meta is not None and a.shape[0] != meta["runs"]:
            _fail(path, f"array '{key}'", f"holds {a.shape[0]} runs, its config.json {meta['runs']}")
    visits = _array(path, arrays, "visits", "int", required=False)
    if visits is not None and visits.size and visits.min() < 0:
        _fail(path, "array 'visits'", "holds a negative count")
    for key in ("fitness", "scores", "q"):
        _array(path, arrays, key, "float", required=False)
    return arrays
