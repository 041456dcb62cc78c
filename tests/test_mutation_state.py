"""benchmarks/mutation_state.py: a mutation run's verdicts survive a fresh checkout, and a
hostile or broken archive is refused with one line and exit 2, writing nothing."""

from __future__ import annotations

import gzip
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "mutation_state.py"


def run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=cwd, capture_output=True, text=True)


def meta(codes: dict[str, int | None]) -> dict:
    return {
        "exit_code_by_key": codes,
        "hash_by_function_name": {"f": "abc"},
        "type_check_error_by_key": {},
        "durations_by_key": {k: 0.5 for k in codes},
        "estimated_durations_by_key": {},
        "source_span_by_key": {k: [1, 2] for k in codes},
        "removed_span_by_key": {},
    }


def test_save_then_restore_gives_the_same_state_and_drops_stale_mutated_copies(tmp_path):
    a = tmp_path / "a"
    (a / "mutants/pkg/sub").mkdir(parents=True)
    m1 = meta({"pkg.sub.x.x_f__mutmut_1": 1, "pkg.sub.x.x_f__mutmut_2": None})
    m2 = meta({"pkg.y.x_g__mutmut_1": 0})
    (a / "mutants/pkg/sub/x.py.meta").write_text(json.dumps(m1))
    (a / "mutants/pkg/y.py.meta").write_text(json.dumps(m2))
    stats = {"tests_by_mangled_function_name": {"pkg.y.x_g": ["tests/t.py::test"]}, "stats_time": 1.0}
    (a / "mutants/mutmut-stats.json").write_text(json.dumps(stats))
    r = run("save", cwd=a)
    assert r.returncode == 0, r.stderr
    assert "2 of 3 mutants have a verdict" in r.stdout
    blob = (a / "results/mutation/state.json.gz").read_bytes()
    assert run("save", cwd=a).returncode == 0
    assert (a / "results/mutation/state.json.gz").read_bytes() == blob  # same state, same bytes

    b = tmp_path / "b"
    (b / "results/mutation").mkdir(parents=True)
    (b / "results/mutation/state.json.gz").write_bytes(blob)
    (b / "mutants/pkg").mkdir(parents=True)
    (b / "mutants/pkg/y.py").write_text("# a mutated copy from an older source\n")
    r = run("restore", cwd=b)
    assert r.returncode == 0, r.stderr
    assert json.loads((b / "mutants/pkg/sub/x.py.meta").read_text()) == m1
    assert json.loads((b / "mutants/pkg/y.py.meta").read_text()) == m2
    assert json.loads((b / "mutants/mutmut-stats.json").read_text()) == stats
    assert not (b / "mutants/pkg/y.py").exists()  # regenerated from today's source by mutmut


def write_state(path: Path, files: object) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(gzip.compress(json.dumps(files).encode()))


def test_a_hostile_or_broken_archive_is_one_line_and_exit_2_writing_nothing(tmp_path):
    cases = {
        "escape": {"../outside.py.meta": meta({})},
        "absolute": {str(tmp_path / "abs.py.meta"): meta({})},
        "other file": {"pkg/evil.sh": {"x": 1}},
        "not an object": [1, 2],
        "a file that is not an object": {"pkg/x.py.meta": [1]},
        "no verdicts": {"pkg/x.py.meta": {"hash_by_function_name": {}}},
    }
    for name, files in cases.items():
        d = tmp_path / name.replace(" ", "_")
        write_state(d / "results/mutation/state.json.gz", files)
        r = run("restore", cwd=d)
        assert r.returncode == 2, (name, r.stdout, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and "state.json.gz" in r.stderr, (name, r.stderr)
        assert not (d / "mutants").exists() and not (tmp_path / "outside.py.meta").exists(), name
    d = tmp_path / "garbage"
    (d / "results/mutation").mkdir(parents=True)
    (d / "results/mutation/state.json.gz").write_bytes(b"not gzip at all")
    r = run("restore", cwd=d)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "not a saved mutation state" in r.stderr
    (tmp_path / "nothing_here").mkdir()
    r = run("restore", cwd=tmp_path / "nothing_here")
    assert r.returncode == 2 and "does not exist" in r.stderr
    e = tmp_path / "empty"
    (e / "mutants").mkdir(parents=True)
    r = run("save", cwd=e)
    assert r.returncode == 2 and "no mutmut results" in r.stderr and not (e / "results").exists()


def test_a_function_added_since_the_save_makes_mutmut_map_the_tests_again(tmp_path):
    """mutmut knows which tests reach a function only from its stats pass: a function added
    since mutmut generated its mutants would have no tests ("no tests" for all its mutants), so
    the restore then forgets the test durations (mutmut maps every test again and retries the
    survivors); with no new function the map is kept as saved. A function that had no mutant in
    mutmut's copy of the source is no alarm; one the source gained while the run went on is."""
    d = tmp_path / "p"
    (d / "pkg").mkdir(parents=True)
    (d / "pyproject.toml").write_text('[tool.mutmut]\nonly_mutate = ["pkg/mod.py"]\n')
    src = "def f(x):\n    return x + 1\n\n\nclass C:\n    def m(self):\n        return 2\n\n"
    src += "    @property\n    def p(self):\n        return 3\n\n    def h(self):\n        pass\n"
    (d / "mutants/pkg").mkdir(parents=True)
    (d / "mutants/pkg/mod.py").write_text(src + "\n\ndef x_f__mutmut_orig(x):\n    return x + 1\n")  # mutmut's copy
    known = meta({"pkg.mod.x_f__mutmut_1": 1})
    known["hash_by_function_name"] = {"x_f": "a", "x\u01c1C\u01c1m": "b"}  # h has no mutant
    (d / "mutants/pkg/mod.py.meta").write_text(json.dumps(known))
    stats = {"duration_by_test": {"tests/t.py::test": 0.5}, "tests_by_mangled_function_name": {}}
    (d / "mutants/mutmut-stats.json").write_text(json.dumps(stats))
    (d / "pkg/mod.py").write_text(src)
    assert run("save", cwd=d).returncode == 0
    r = run("restore", cwd=d)
    assert r.returncode == 0 and "new since the save" not in r.stdout, r.stdout
    assert json.loads((d / "mutants/mutmut-stats.json").read_text())["duration_by_test"] == stats["duration_by_test"]

    (d / "mutants/pkg/mod.py").write_text(src)  # the run began before g was added to the source
    (d / "mutants/pkg/mod.py.meta").write_text(json.dumps(known))
    (d / "mutants/mutmut-stats.json").write_text(json.dumps(stats))
    (d / "pkg/mod.py").write_text(src + "\n\ndef g(y):\n    return y * 2\n")
    assert run("save", cwd=d).returncode == 0
    r = run("restore", cwd=d)
    assert r.returncode == 0 and "1 function(s) new since the save (pkg/mod.py:x_g)" in r.stdout, r.stdout
    assert json.loads((d / "mutants/mutmut-stats.json").read_text())["duration_by_test"] == {}
    assert json.loads((d / "mutants/pkg/mod.py.meta").read_text())["exit_code_by_key"] == known["exit_code_by_key"]


def test_retry_timeouts_sends_every_timeout_back_to_unchecked_and_nothing_else(tmp_path):
    (tmp_path / "mutants/pkg").mkdir(parents=True)
    codes = {"pkg.x.x_f__mutmut_1": -24, "pkg.x.x_f__mutmut_2": 1, "pkg.x.x_f__mutmut_3": 0, "pkg.x.x_f__mutmut_4": 36}
    codes |= {"pkg.x.x_f__mutmut_5": None, "pkg.x.x_f__mutmut_6": -11, "pkg.x.x_f__mutmut_7": 255}
    (tmp_path / "mutants/pkg/x.py.meta").write_text(json.dumps(meta(codes)))
    r = run("retry-timeouts", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "3 timeout verdict(s)" in r.stdout
    got = json.loads((tmp_path / "mutants/pkg/x.py.meta").read_text())["exit_code_by_key"]
    assert got == codes | {"pkg.x.x_f__mutmut_1": None, "pkg.x.x_f__mutmut_4": None, "pkg.x.x_f__mutmut_7": None}
    (tmp_path / "empty").mkdir()
    r = run("retry-timeouts", cwd=tmp_path / "empty")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
