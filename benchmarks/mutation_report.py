"""Summarize a finished ``mutmut run`` into ``results/mutation/mutation.json`` (``make mutants``).

Counts killed and surviving mutants (a mutant no selected test runs counts as surviving; a
timeout counts as killed, the test noticed, and so does a crash of the test process: a compiled
kernel's mutant that writes out of bounds dies by a signal, which mutmut calls "segfault" or,
for others such as SIGABRT, "suspicious"; those are listed under ``crashed``), the score killed / total, how many mutants have
no verdict yet (a run that has not finished: ``complete`` is false), the modules mutated, and
every survivor with its diff and the reason it survives, from ``tests/mutation_survivors.toml``
(patterns on mutant names; a survivor no pattern explains is listed as "not yet analysed").

    python benchmarks/mutation_report.py [--out results/mutation/mutation.json]
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tomllib
from pathlib import Path

from memetic_mj.results_io import write_json

KILLED = {"killed", "timeout", "segfault", "suspicious"}
CRASHED = {"segfault", "suspicious"}  # the test process died under the mutant (listed by name)
SURVIVED = {"survived", "no tests"}


def mutmut(*args: str) -> str:
    exe = Path(sys.executable).with_name("mutmut")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, check=False).stdout


def diff_lines(name: str) -> list[str]:
    out = mutmut("show", name)
    return [ln for ln in out.splitlines() if ln[:1] in "+-" and not ln.startswith(("+++", "---"))]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/mutation/mutation.json")
    ap.add_argument("--reasons", default="tests/mutation_survivors.toml")
    a = ap.parse_args()
    rows = re.findall(r"^\s*(\S+): (.+)$", mutmut("results", "--all", "true"), re.M)
    if not rows:
        print("mutation_report: no mutmut results (run `mutmut run` first)", file=sys.stderr)
        return 2
    reasons = tomllib.loads(Path(a.reasons).read_text()).get("reasons", {}) if Path(a.reasons).is_file() else {}
    counts: dict[str, int] = {}
    survivors, crashed, modules = [], [], set()
    for name, status in rows:
        counts[status] = counts.get(status, 0) + 1
        module = name.split(".x_")[0].split(".x\u01c1")[0]
        modules.add(module)
        if status in CRASHED:
            crashed.append({"mutant": name, "status": status, "diff": diff_lines(name)})
        if status in SURVIVED:
            why = next((r for pat, r in reasons.items() if re.search(pat, name)), "not yet analysed: a test still to write")
            survivors.append({"mutant": name, "status": status, "diff": diff_lines(name), "why": why})
    killed = sum(counts.get(s, 0) for s in KILLED)
    survived = sum(counts.get(s, 0) for s in SURVIVED)
    total = killed + survived
    unchecked = counts.get("not checked", 0)
    report = {
        "complete": unchecked == 0,
        "not_checked": unchecked,
        "killed": killed,
        "survived": survived,
        "total": total,
        "score": round(killed / total, 4) if total else None,
        "statuses": counts,
        "modules": sorted(modules),
        "survivors": survivors,
        "crashed": crashed,
    }
    write_json(Path(a.out), report)
    left = f"; {unchecked} not checked yet (resume: make mutants-resume)" if unchecked else ""
    print(f"{killed} of {total} mutants killed: score {report['score']}{left} -> {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
