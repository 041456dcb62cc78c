"""Group-sequential studies: runs added look by look, only where a check is still undecided.

A study file with a ``[design]`` (:class:`~memetic_mj.analysis.study.Design`) names the looks
(runs per experiment) at which its checks are decided, and a cap on the compute. At look k
every experiment with an undecided check gets the runs from the previous look's count up to
look k's, trained into ``OUT/EXPERIMENT/lookK/`` (an ordinary experiment folder: its
config.json, runs.npz, curves), and run i of an experiment is always the same run, whatever the
look: it draws from ``SeedSequence(seed).spawn(...)[i]``. A generational experiment's new runs
are trained only as far as the furthest position its undecided checks need (a shorter
generational run is a prefix of a longer one); an asynchronous experiment's always to its
fixed budget, since a shorter asynchronous run is not a prefix.

The compute is recorded in ``OUT/compute.json`` (a ledger, written atomically every
:data:`LEDGER_EVERY_S` seconds and at every end): wall and CPU seconds per experiment and look,
for each session that trained, interrupted ones included, so the cap counts what was spent.
Every part trains in chunks of runs checkpointed to its folder, so an interrupted look resumes
exactly where it stopped when the same command runs again, in this or a later session.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import threading
import time
from pathlib import Path

import numpy as np

from memetic_mj.analysis.study import Study, load_study
from memetic_mj.config import ConfigError
from memetic_mj.experiments.context import ExecConfig, RunContext
from memetic_mj.experiments.experiment import check_train, is_complete, train
from memetic_mj.experiments.reproduce import experiment_specs
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.learners import load_config
from memetic_mj.results_io import write_json

LEDGER_EVERY_S = 60.0


def look_dir(out: Path, name: str, look: int) -> Path:
    """The folder of experiment ``name``'s runs added at ``look`` (1-based)."""
    return out / name / f"look{look}"


def row_keys(study: Study) -> list[tuple]:
    """Every row of every claim, in the order :func:`~memetic_mj.analysis.claims.evaluate_claims`
    writes them: (claim id, check index, position index, pair index)."""
    return [
        (claim.id, j, xi, pi)
        for claim in study.claims
        for j, ch in enumerate(claim.checks)
        for xi in range(len(ch.at))
        for pi in range(len(ch.pairs) or 1)
    ]


def needed_trials(study: Study, specs: dict[str, ExperimentSpec], undecided: set[tuple] | None = None) -> dict[str, int]:
    """Per experiment, the trials per robot its undecided rows need (``undecided``: the row keys
    of :func:`row_keys` still open, or (claim id, check index) for a whole check; None: every
    row), 0 where it has none. An asynchronous experiment needs its whole budget whenever it has
    one (a shorter asynchronous run is not a prefix of a longer one)."""
    need = dict.fromkeys(specs, 0)
    for claim in study.claims:
        for j, ch in enumerate(claim.checks):
            for xi, x in enumerate(ch.at):
                for pi, pair in enumerate(ch.pairs or ((ch.series,),)):
                    if undecided is not None and not {(claim.id, j), (claim.id, j, xi, pi)} & undecided:
                        continue
                    for name in pair:
                        if name in specs:
                            spec = specs[name]
                            far = ch.axis.trials_for(spec, x) if spec.schedule == "generational" else spec.trials
                            need[name] = max(need[name], far)
    return need


class Ledger:
    """``OUT/compute.json``: the compute spent, one entry per experiment, look and session."""

    def __init__(self, out: Path):
        self.path = out / "compute.json"
        self.data = {"entries": []}
        if self.path.exists():  # read directly: the ledger is this command's own record, which it goes on writing
            try:
                self.data = json.loads(self.path.read_text())
            except (ValueError, UnicodeDecodeError, RecursionError):
                raise ConfigError(f"{self.path}: not a compute ledger (not JSON)") from None
        if not isinstance(self.data, dict) or not isinstance(self.data.get("entries"), list):
            raise ConfigError(f"{self.path}: not a compute ledger (an object with a list 'entries')")
        self.lock = threading.Lock()

    def spent_core_s(self) -> float:
        return sum(float(e.get("cpu_s", 0.0)) for e in self.data["entries"])

    def open(self, look: int, name: str, runs: tuple[int, int], trials: int) -> dict:
        entry = {"look": look, "experiment": name, "runs": list(runs), "trials": trials, "wall_s": 0.0, "cpu_s": 0.0}
        with self.lock:
            self.data["entries"].append(entry)
        return entry

    def save(self) -> None:
        with self.lock:
            write_json(self.path, self.data)


def _cpu_s() -> float:
    """CPU seconds of this process and of its finished child processes: the processes
    executor's workers count once their pool closes at the end of a part (Ray's workers are not
    this process's children, so a design on Ray counts only its driver)."""
    import resource

    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


class _Meter:
    """Keeps one ledger entry's wall and CPU seconds current while a part trains (saved every
    :data:`LEDGER_EVERY_S` and at the end, so a killed session loses at most that much)."""

    def __init__(self, ledger: Ledger, entry: dict):
        self.ledger, self.entry = ledger, entry
        self.t0, self.c0 = time.perf_counter(), _cpu_s()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._beat, daemon=True)

    def _update(self, status: str) -> None:
        self.entry["wall_s"] = round(time.perf_counter() - self.t0, 1)
        self.entry["cpu_s"] = round(_cpu_s() - self.c0, 1)
        self.entry["status"] = status
        self.ledger.save()

    def _beat(self) -> None:
        while not self.stop.wait(LEDGER_EVERY_S):
            self._update("running")

    def __enter__(self):
        self._update("running")
        self.thread.start()
        return self

    def __exit__(self, kind, *_):
        self.stop.set()
        self.thread.join()
        self._update("complete" if kind is None else "interrupted")
        return False


def _design(study: Study, backend: str) -> tuple[tuple[int, ...], float]:
    design = study.design.on(backend) if study.design else None
    if design is None:
        raise ConfigError(f"{study.path}: the study has no sequential design for the {backend} backend ([design.{backend}])")
    return design


def look_specs(study: Study, backend: str, look: int, seed: int, cfg, undecided: set | None) -> dict[str, ExperimentSpec]:
    """The parts look ``look`` trains: per experiment with an undecided row, its runs from the
    previous look's count up to this one's (``first_run``), each trained only as far as its
    undecided rows need."""
    looks, _ = _design(study, backend)
    if not 1 <= look <= len(looks):
        raise ConfigError(f"look must be in 1..{len(looks)} (the design's looks: {list(looks)}), got {look}")
    first, n = (looks[look - 2] if look > 1 else 0), looks[look - 1]
    specs = experiment_specs(study, backend, n, seed, cfg)
    need = needed_trials(study, specs, undecided)
    return {
        name: dataclasses.replace(spec, runs=n - first, first_run=first, trials=need[name])
        for name, spec in specs.items()
        if need[name]
    }


def train_look(
    study: Study,
    backend: str,
    out: Path,
    look: int,
    ctx: RunContext,
    seed: int = 0,
    cfg=None,
    undecided: set[tuple] | None = None,
) -> dict[str, Path]:
    """Train look ``look``'s new runs of every experiment with an undecided row (``undecided``:
    None at the first look, every row) into ``OUT/EXPERIMENT/lookK``, cheapest first; returns
    the folders trained or loaded. Resumes exactly from the checkpointed chunks."""
    cfg = cfg if cfg is not None else load_config(None)
    parts = look_specs(study, backend, look, seed, cfg, undecided)
    ledger = Ledger(out)
    folders = {}
    for name in sorted(parts, key=lambda m: parts[m].trials_per_run):  # cheapest first
        spec = parts[name]
        folder = look_dir(out, name, look)
        folders[name] = folder
        if is_complete(folder, spec.validate().pinned().meta()):
            continue
        a, b = spec.first_run, spec.first_run + spec.runs
        check_train(spec, folder, ctx)  # a part refused before it starts books nothing in the ledger
        entry = ledger.open(look, name, (a, b), spec.trials)
        ctx.log(f"{name}: look {look}, runs {a}-{b - 1}, {spec.trials} trials per robot")
        with _Meter(ledger, entry):
            train(spec, folder, ctx.prefixed(name))
    return folders


# -- deciding the looks -------------------------------------------------------------------------


def load_parts(study: Study, out: Path, look: int) -> dict:
    """Every experiment's runs of looks 1..``look`` as one :class:`~memetic_mj.analysis.loaded.Loaded`
    (runs in order; a part trained shorter is padded with NaN success beyond its budget, where
    only rows decided earlier lie)."""
    from memetic_mj.analysis.loaded import Loaded
    from memetic_mj.experiments.experiment import load_experiment

    loaded = {}
    for name in study.experiments:
        parts = [load_experiment(d)[1] for j in range(1, look + 1) if (d := look_dir(out, name, j)).is_dir()]
        if not parts:
            continue
        steps = max(p.success.shape[1] for p in parts)
        longest = max(parts, key=lambda p: p.success.shape[1])

        def pad(a, fill, steps=steps):
            w = [(0, 0)] * a.ndim
            w[1] = (0, steps - a.shape[1])
            return np.pad(a, w, constant_values=fill)

        success = np.concatenate([pad(p.success.astype(float), np.nan) for p in parts])
        outcome = np.concatenate([pad(p.outcome, 0) for p in parts])
        length = np.concatenate([pad(p.length, 0) for p in parts])
        spec = dataclasses.replace(longest.spec, runs=len(success), first_run=0)
        loaded[name] = Loaded(spec, success, outcome, length) if not np.isnan(success).any() else Loaded(spec, success)
    return loaded


def decide_look(study: Study, backend: str, loaded: dict, look: int, previous: dict | None) -> dict:
    """The rows after look ``look``: each row decided at an earlier look kept as it was, every
    other row tested on the runs so far at this look's share of its alpha. Returns ``rows`` (key
    -> row, with ``look`` and its ``path`` over the looks) and ``open`` (the undecided keys)."""
    from memetic_mj.analysis.claims import evaluate_claims
    from memetic_mj.analysis.robust import look_levels

    looks, _ = _design(study, backend)
    prev = (previous or {}).get("rows", {})
    share = lambda check: look_levels(looks, check.alpha, study.design.spending)[look - 1]  # noqa: E731
    claims = evaluate_claims(study, loaded, n_plan=looks[-1], share=share)
    fresh = dict(zip(row_keys(study), (ch for c in claims for ch in c["checks"]), strict=True))
    rows = {}
    for key, row in fresh.items():
        old = prev.get(key)
        if old is not None and old.get("verdict") in ("holds", "contradicted"):
            rows[key] = old
            continue
        step = {"look": look, "runs": row.get("runs"), "verdict": row.get("verdict", "not evaluated")}
        step |= {k: row[k] for k in ("p", "p_reverse", "p_below_sesoi", "p_above_lower", "p_below_upper") if k in row}
        rows[key] = row | {"look": look, "path": [*(old or {}).get("path", []), step]}
    still = {k for k, r in rows.items() if r.get("evaluated") and r.get("verdict") not in ("holds", "contradicted")}
    return {"rows": rows, "open": still}


def projected_core_s(ledger: Ledger, parts: dict[str, ExperimentSpec]) -> float:
    """The core-seconds ``parts`` would take at the rates the ledger measured: per experiment,
    the CPU seconds of each finished part (every session that trained it, interrupted ones
    included) per run per trial per robot, the dearest of its parts; a part of an experiment never
    measured counts at the dearest rate of any."""
    spent: dict[tuple, float] = {}
    done: dict[tuple, tuple[int, int]] = {}
    for e in ledger.data["entries"]:
        key = (e["experiment"], e["look"])
        spent[key] = spent.get(key, 0.0) + float(e.get("cpu_s", 0.0))
        if e.get("status") == "complete":
            done[key] = (e["runs"][1] - e["runs"][0], e["trials"])
    rate: dict[str, float] = {}
    for (name, look), (runs, trials) in done.items():
        if spent[(name, look)] > 0:
            rate[name] = max(rate.get(name, 0.0), spent[(name, look)] / (runs * trials))
    top = max(rate.values(), default=0.0)
    return sum(spec.runs * spec.trials * rate.get(name, top) for name, spec in parts.items())


def run_design(
    study: Study, backend: str, out: Path, ctx: RunContext, seed: int = 0, cfg=None, max_looks: int | None = None
) -> dict:
    """Run a study's sequential design on ``backend`` into ``out``: look by look, train the runs
    the undecided rows need (resuming from checkpoints), decide, and stop when every row is
    decided, at the last look, when the next look's projected compute would pass the cap, or
    after ``max_looks`` looks in this call (the next call resumes). Writes ``looks.json`` (each
    look's rows) and returns the state."""

    from memetic_mj.experiments.reproduce import check_study_folder, mark_study_folder

    looks, cap_h = _design(study, backend)
    cfg = cfg if cfg is not None else load_config(None)
    check_study_folder(out, study, backend)
    ledger = Ledger(out)
    state, undecided, status, stopped = None, None, "running", None
    for look in range(1, len(looks) + 1):
        parts = look_specs(study, backend, look, seed, cfg, undecided)
        pending = {n: s for n, s in parts.items() if not is_complete(look_dir(out, n, look), s.validate().pinned().meta())}
        projected = projected_core_s(ledger, pending) if pending and look > 1 else 0.0
        if pending and look > 1 and ledger.spent_core_s() + projected > cap_h * 3600:
            status = "cap"
            # what the look not started would have cost, beside what the cap had left
            stopped = {
                "look": look,
                "experiments": sorted(pending),
                "projected_core_s": round(projected, 1),
                "cap_left_core_s": round(cap_h * 3600 - ledger.spent_core_s(), 1),
            }
            break
        if pending and max_looks is not None and look > max_looks:
            status = "paused"
            break
        if pending:
            mark_study_folder(out, study, backend)
        train_look(study, backend, out, look, ctx, seed, cfg, undecided)
        ledger = Ledger(out)
        state = decide_look(study, backend, load_parts(study, out, look), look, state)
        state["look"] = look
        undecided = state["open"]
        if not undecided:
            status = "decided"
            break
    else:
        status = "last look"
    state = state or {"rows": {}, "open": set(), "look": 0}
    state["status"] = status
    if stopped:
        state["not_started"] = stopped
    rows = [[list(k), r] for k, r in state["rows"].items()]
    record = {"status": status, "look": state["look"], "rows": rows} | ({"not_started": stopped} if stopped else {})
    write_json(out / "looks.json", record)
    return state


def design_claims(study: Study, state: dict) -> list[dict]:
    """The study's claims from a design's rows (:func:`decide_look`), as
    :func:`~memetic_mj.analysis.claims.evaluate_claims` gives them."""
    from memetic_mj.analysis.claims import NOT_EVALUATED, NOT_RESOLVED, TEST, _runs_by_experiment, claim_verdict

    claims = []
    for claim in study.claims:
        checks = [state["rows"][k] for k in row_keys(study) if k[0] == claim.id and k in state["rows"]]
        out = {
            "id": claim.id,
            "figure": claim.figure,
            "claim": claim.claim,
            "test": f"{TEST}; " + "; ".join(dict.fromkeys(ch.checker.describe(ch) for ch in claim.checks)),
            "checks": checks,
        }
        out["verdict"] = claim_verdict(checks, study.min_evaluated) if checks else NOT_EVALUATED
        if out["verdict"] == NOT_RESOLVED:
            out["runs_needed"] = _runs_by_experiment(checks)
        claims.append(out)
    return claims


def write_design_report(study: Study, backend: str, out: Path, state: dict, command: str | None = None) -> list[dict]:
    """``claims.json`` / ``CLAIMS.md`` of a sequential design's state, with its looks, levels,
    status and the compute per experiment and look (from the ledger)."""
    from memetic_mj.analysis.claims import write_claims
    from memetic_mj.analysis.robust import look_levels
    from memetic_mj.experiments.reproduce import STUDY_FILE, provenance

    looks, cap_h = _design(study, backend)
    loaded = load_parts(study, out, max(state["look"], 1))
    claims = design_claims(study, state)
    by: dict[str, dict[str, float]] = {}
    for e in Ledger(out).data["entries"]:
        by.setdefault(e["experiment"], {}).setdefault(f"look{e['look']}", 0.0)
        by[e["experiment"]][f"look{e['look']}"] = round(by[e["experiment"]][f"look{e['look']}"] + e["cpu_s"], 1)
    seq = {
        "looks": list(looks),
        "spending": study.design.spending,
        "levels": [round(v, 6) for v in look_levels(looks, study.alpha, study.design.spending)],
        "look": state["look"],
        "status": state["status"],
        "cap_core_hours": cap_h,
        "core_s": round(sum(sum(v.values()) for v in by.values()), 1),
        "core_s_by_experiment": by,
    } | ({"not_started": state["not_started"]} if state.get("not_started") else {})
    specs = {n: e.spec for n, e in loaded.items()}
    trained = {n: v for n, v in ((n, round(sum(by.get(n, {}).values()), 1)) for n in specs)}
    from memetic_mj.analysis.plotting import plot_paths
    from memetic_mj.experiments.reproduce import figures

    figures(study, load_parts(study, out, 1), out, backend)  # the first look's runs: every one to its full budget
    plot_paths(out / "paths.png", claims, seq["levels"], seq["looks"], f"{study.name} on {backend}: each check across the looks")
    runs = max((s.runs for s in specs.values()), default=0)
    cmd = command or f"memetic-mj reproduce --study {study.path} --backend {backend} --out {out}"
    write_claims(out, claims, backend, runs, specs, seq["core_s"], trained, study, provenance(specs, backend), cmd, seq)
    (out / STUDY_FILE).unlink(missing_ok=True)  # claims.json now says which study the folder holds
    return claims


def main(argv: list[str] | None = None) -> int:
    """``python -m memetic_mj.experiments.sequential``: train one look of a sequential study
    (``--look``), or run its design look by look (``--design``)."""
    p = argparse.ArgumentParser(prog="python -m memetic_mj.experiments.sequential", description=main.__doc__)
    p.add_argument("--study", required=True)
    p.add_argument("--backend", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--look", type=int, default=1)
    p.add_argument("--design", action="store_true", help="run the design look by look (deciding after each)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--chunk-runs", type=int, default=2)
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args(argv)
    try:
        study = load_study(a.study)
        ctx = RunContext(ex=ExecConfig(executor="local", chunk_runs=a.chunk_runs, threads=a.threads), progress=False)
        if a.design:
            state = run_design(study, a.backend, Path(a.out), ctx, a.seed)
            write_design_report(study, a.backend, Path(a.out), state)
            print(f"{state['status']} after look {state['look']}: {len(state['open'])} rows open -> {a.out}/CLAIMS.md")
        else:
            if a.look > 1:
                raise ConfigError("a later look needs the earlier looks' decisions: use --design")
            train_look(study, a.backend, Path(a.out), a.look, ctx, a.seed)
    except ConfigError as exc:
        print(f"memetic-mj: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
