"""Carry a mutation run's verdicts from one checkout to the next (``make mutants-resume``).

A whole ``mutmut run`` of the selection takes longer here than one working session, and
``mutants/`` is not committed. mutmut keeps its verdicts in ``mutants/**/*.py.meta`` (per
mutant: exit code; per function: a hash of its source) and ``mutants/mutmut-stats.json``
(which tests reach which function, their durations and the hashes of the test files). This
script packs those files into one committed archive and unpacks them into a fresh ``mutants/``.
mutmut then does what it does within one checkout: it regenerates the mutants from the
sources, keeps the verdict of every mutant whose function's source hash is unchanged, and
retests the rest (and, for edited test files, every function they covered).

    python benchmarks/mutation_state.py save     # mutants/ -> results/mutation/state.json.gz
    python benchmarks/mutation_state.py restore  # results/mutation/state.json.gz -> mutants/
    python benchmarks/mutation_state.py retry-timeouts  # timeouts in mutants/ back to unchecked

Why ``retry-timeouts``: mutmut's wall-clock timeout checker keeps the deadlines of workers that
have already exited and, when one comes due, sends SIGXCPU to its process id. Once the system's
process ids wrap (``kernel.pid_max`` 32,768 here; a run forks tens of thousands of workers), that
id can belong to a later mutant's worker, which then reads as a timeout (killed) whatever its
tests say; equivalent mutants were seen "timing out" that way. With ``pid_max`` raised
(``make mutants`` and ``make mutants-resume`` raise it where they may) ids do not wrap within a
deadline; this action sends every timeout verdict back to unchecked, so that the next ``mutmut
run`` decides them again.
"""

from __future__ import annotations

import argparse
import ast
import gzip
import json
import os
import sys
import time
import tomllib
from pathlib import Path

STATE = Path("results/mutation/state.json.gz")
MUTANTS = Path("mutants")
UNMUTATED = "unmutated"  # not a file: the functions mutmut had no mutant of when the state was saved


def _read(path: Path) -> object:
    """A JSON file that a running ``mutmut run`` may be rewriting in place: read it again until
    it parses (mutmut writes each file whole, so the next read is complete)."""
    for _ in range(50):
        try:
            return json.loads(path.read_text())
        except ValueError:
            time.sleep(0.1)
    print(f"mutation_state: {path} does not parse as JSON (is a paused mutmut run writing it?)", file=sys.stderr)
    raise SystemExit(2)


def _write(path: Path, data: object) -> None:
    """A file of mutmut's state, as mutmut writes it, replaced whole (a temporary name, then renamed)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=4))
    os.replace(tmp, path)


def new_functions(files: dict[str, object], root: Path = Path(".")) -> list[str]:
    """Functions of the mutated sources (pyproject's ``[tool.mutmut] only_mutate``, read under
    ``root``) that the saved state has no hash of: added since mutmut generated its mutants, or
    never mutated (one whose lines a pragma excludes; :data:`UNMUTATED` lists those). Names as
    mutmut gives them: ``x_f`` for a module's function, ``xǁCǁm`` for a method; decorated ones
    are not mutated, and mutmut's own copies in ``mutants/`` (``…__mutmut_…``) are skipped."""
    project = Path("pyproject.toml")
    cfg = tomllib.loads(project.read_text()).get("tool", {}).get("mutmut", {}) if project.is_file() else {}
    new = []
    for src in cfg.get("only_mutate", []):
        meta, path = files.get(f"{src}.meta"), root / src
        if not path.is_file() or not isinstance(meta, dict):
            continue
        known = meta.get("hash_by_function_name", {})
        for node in ast.parse(path.read_text()).body:
            defs = [(f"x_{node.name}", node)] if isinstance(node, ast.FunctionDef) else []
            if isinstance(node, ast.ClassDef):
                defs = [(f"x\u01c1{node.name}\u01c1{f.name}", f) for f in node.body if isinstance(f, ast.FunctionDef)]
            new += [
                f"{src}:{name}" for name, f in defs if not f.decorator_list and "__mutmut_" not in f.name and name not in known
            ]
    return new


def pack(mutants: Path) -> dict[str, object]:
    files: dict[str, object] = {}
    for meta in sorted(mutants.rglob("*.py.meta")):
        files[meta.relative_to(mutants).as_posix()] = _read(meta)
    stats = mutants / "mutmut-stats.json"
    if stats.is_file():
        files[stats.name] = _read(stats)
    # judged on mutmut's copies of the sources it mutated, not today's (which may have gained
    # functions since the run began): none of these had a mutant
    files[UNMUTATED] = {"functions": new_functions(files, mutants)}
    return files


def save(mutants: Path, state: Path) -> int:
    files = pack(mutants)
    if not any(k.endswith(".meta") for k in files):
        print(f"mutation_state: no mutmut results under {mutants}/ (run `mutmut run` first)", file=sys.stderr)
        return 2
    blob = json.dumps(files, sort_keys=True, separators=(",", ":")).encode()
    state.parent.mkdir(parents=True, exist_ok=True)
    tmp = state.with_name(state.name + ".tmp")
    with gzip.GzipFile(tmp, "wb", mtime=0) as f:  # mtime=0: the same state gives the same bytes
        f.write(blob)
    os.replace(tmp, state)
    checked = sum(v is not None for k, d in files.items() if k.endswith(".meta") for v in d["exit_code_by_key"].values())
    total = sum(len(d["exit_code_by_key"]) for k, d in files.items() if k.endswith(".meta"))
    print(f"{checked} of {total} mutants have a verdict -> {state}")
    return 0


def restore(mutants: Path, state: Path) -> int:
    if not state.is_file():
        print(f"mutation_state: {state} does not exist (nothing to resume; run `make mutants`)", file=sys.stderr)
        return 2
    try:
        files = json.loads(gzip.decompress(state.read_bytes()))
    except (OSError, ValueError) as e:
        print(f"mutation_state: {state} is not a saved mutation state ({e})", file=sys.stderr)
        return 2
    if not isinstance(files, dict) or not all(isinstance(k, str) and isinstance(v, dict) for k, v in files.items()):
        print(f"mutation_state: {state} is not a saved mutation state (expected an object of files)", file=sys.stderr)
        return 2
    unmutated = files.pop(UNMUTATED, {}).get("functions", [])
    unmutated = unmutated if isinstance(unmutated, list) else []
    for rel, data in files.items():
        path = (mutants / rel).resolve()
        if mutants.resolve() not in path.parents or not (rel.endswith(".py.meta") or rel == "mutmut-stats.json"):
            print(f"mutation_state: {state} names a file outside {mutants}/: {rel!r}", file=sys.stderr)
            return 2
        if rel.endswith(".meta") and not isinstance(data.get("exit_code_by_key"), dict):
            print(f"mutation_state: {state}: {rel} has no exit_code_by_key object", file=sys.stderr)
            return 2
    added = [f for f in new_functions(files) if f not in unmutated]
    stats = files.get("mutmut-stats.json")
    if added and isinstance(stats, dict):
        # a function added since the save is not in mutmut's map of which tests reach which
        # function (its mutants would read "no tests"): with no test known, mutmut maps every
        # test again (a full stats pass) and retries the survivors; its kills stay
        stats["duration_by_test"] = {}
        shown = ", ".join(added[:3]) + (f" and {len(added) - 3} more" if len(added) > 3 else "")
        print(f"{len(added)} function(s) new since the save ({shown}): mutmut maps every test again")
    for rel, data in files.items():
        path = mutants / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        mutant_source = path.with_suffix("") if rel.endswith(".meta") else None
        if mutant_source is not None and mutant_source.exists():
            mutant_source.unlink()  # regenerate it from today's source, so the hashes are compared
        _write(path, data)
    print(f"restored {len(files)} files of mutmut state from {state} into {mutants}/")
    return 0


def retry_timeouts(mutants: Path) -> int:
    from mutmut.stats import status_by_exit_code  # mutmut's own reading of each exit code

    metas = sorted(mutants.rglob("*.py.meta")) if mutants.is_dir() else []
    if not metas:
        print(f"mutation_state: no mutmut results under {mutants}/ (run `mutmut run` first)", file=sys.stderr)
        return 2
    count = 0
    for meta in metas:
        data = _read(meta)
        codes = data.get("exit_code_by_key") if isinstance(data, dict) else None
        if not isinstance(codes, dict):
            print(f"mutation_state: {meta} has no exit_code_by_key object", file=sys.stderr)
            return 2
        hit = [k for k, v in codes.items() if v is not None and status_by_exit_code[v] == "timeout"]
        if hit:
            for k in hit:
                codes[k] = None
            _write(meta, data)
            count += len(hit)
    print(f"{count} timeout verdict(s) sent back to unchecked under {mutants}/ (the next mutmut run decides them)")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("action", choices=("save", "restore", "retry-timeouts"))
    ap.add_argument("--state", type=Path, default=STATE, help=f"the archive (default {STATE})")
    ap.add_argument("--mutants", type=Path, default=MUTANTS, help=f"mutmut's folder (default {MUTANTS}/)")
    a = ap.parse_args()
    if a.action == "retry-timeouts":
        return retry_timeouts(a.mutants)
    return save(a.mutants, a.state) if a.action == "save" else restore(a.mutants, a.state)


if __name__ == "__main__":
    raise SystemExit(main())
