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
import sys
import threading
import time
from pathlib import Path

from memetic_mj.analysis.study import Study, load_study
from memetic_mj.config import ConfigError
from memetic_mj.experiments.context import ExecConfig, RunContext
from memetic_mj.experiments.experiment import is_complete, train
from memetic_mj.experiments.reproduce import experiment_specs
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.learners import load_config
from memetic_mj.results_io import load_json, write_json

LEDGER_EVERY_S = 60.0


def look_dir(out: Path, name: str, look: int) -> Path:
    """The folder of experiment ``name``'s runs added at ``look`` (1-based)."""
    return out / name / f"look{look}"


def needed_trials(study: Study, specs: dict[str, ExperimentSpec], undecided: set[tuple] | None = None) -> dict[str, int]:
    """Per experiment, the trials per robot its undecided checks need (``undecided``: the
    (claim id, check index) pairs still open; None: every check), 0 where it has none. An
    asynchronous experiment needs its whole budget whenever it has one."""
    need = dict.fromkeys(specs, 0)
    for claim in study.claims:
        for j, ch in enumerate(claim.checks):
            if undecided is not None and (claim.id, j) not in undecided:
                continue
            for name in ch.experiments:
                if name not in specs:
                    continue
                spec = specs[name]
                far = spec.trials if not spec.algo.generational else max(ch.axis.trials_for(spec, x) for x in ch.at)
                need[name] = max(need[name], far)
    return need


class Ledger:
    """``OUT/compute.json``: the compute spent, one entry per experiment, look and session."""

    def __init__(self, out: Path):
        self.path = out / "compute.json"
        self.data = load_json(self.path) if self.path.exists() else {"entries": []}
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


class _Meter:
    """Keeps one ledger entry's wall and CPU seconds current while a part trains (saved every
    :data:`LEDGER_EVERY_S` and at the end, so a killed session loses at most that much)."""

    def __init__(self, ledger: Ledger, entry: dict):
        self.ledger, self.entry = ledger, entry
        self.t0, self.c0 = time.perf_counter(), time.process_time()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._beat, daemon=True)

    def _update(self, status: str) -> None:
        self.entry["wall_s"] = round(time.perf_counter() - self.t0, 1)
        self.entry["cpu_s"] = round(time.process_time() - self.c0, 1)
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
    """Train look ``look``'s new runs of every experiment with an undecided check (``undecided``:
    None at the first look, every check) into ``OUT/EXPERIMENT/lookK``, cheapest first; returns
    the folders trained or loaded. Resumes exactly from the checkpointed chunks."""
    design = study.design.on(backend) if study.design else None
    if design is None:
        raise ConfigError(f"{study.path}: the study has no sequential design for the {backend} backend ([design.{backend}])")
    looks, _cap = design
    if not 1 <= look <= len(looks):
        raise ConfigError(f"look must be in 1..{len(looks)} (the design's looks: {list(looks)}), got {look}")
    if look > 1:
        raise ConfigError("adding runs at a later look needs the decisions of the earlier ones (not built yet)")
    n = looks[look - 1]
    cfg = cfg if cfg is not None else load_config(None)
    specs = experiment_specs(study, backend, n, seed, cfg)
    need = needed_trials(study, specs, undecided)
    ledger = Ledger(out)
    folders = {}
    order = sorted((name for name in specs if need[name]), key=lambda m: specs[m].trials_per_run)  # cheapest first
    for name in order:
        spec = dataclasses.replace(specs[name], trials=need[name])
        folder = look_dir(out, name, look)
        folders[name] = folder
        if is_complete(folder, spec.validate().pinned().meta()):
            continue
        entry = ledger.open(look, name, (0, n), spec.trials)
        ctx.log(f"{name}: look {look}, runs 0-{n - 1}, {spec.trials} trials per robot")
        with _Meter(ledger, entry):
            train(spec, folder, ctx.prefixed(name))
    return folders


def main(argv: list[str] | None = None) -> int:
    """``python -m memetic_mj.experiments.sequential``: train one look of a sequential study."""
    p = argparse.ArgumentParser(prog="python -m memetic_mj.experiments.sequential", description=main.__doc__)
    p.add_argument("--study", required=True)
    p.add_argument("--backend", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--look", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--chunk-runs", type=int, default=2)
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args(argv)
    try:
        study = load_study(a.study)
        ctx = RunContext(ex=ExecConfig(executor="local", chunk_runs=a.chunk_runs, threads=a.threads), progress=False)
        train_look(study, a.backend, Path(a.out), a.look, ctx, a.seed)
    except ConfigError as exc:
        print(f"memetic-mj: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
