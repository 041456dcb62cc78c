"""memetic-mj compare: two studies' claims side by side, every number from their claims.json."""

import json

import pytest

from memetic_mj.cli import main
from memetic_mj.tools.compare import compare


def _study(folder, backend, runs, claims):
    folder.mkdir(parents=True)
    (folder / "claims.json").write_text(json.dumps({"backend": backend, "runs": runs, "claims": claims}))
    return folder


def _claim(cid, verdict, checks, **extra):
    c = {"id": cid, "figure": f"Fig. {cid}", "claim": f"claim {cid}", "test": "a test", "checks": checks, "verdict": verdict}
    return c | extra


def _write(folder, claims):
    (folder / "claims.json").write_text(json.dumps({"claims": claims}))


BEATS = {"comparison": "A > B", "at": "50 trials per robot", "evaluated": True, "mean_a": 0.91234, "mean_b": 0.8, "p": 0.0001}
LATE = {"comparison": "A > B", "at": "500 trials per robot"}
LATE_NUMBERS = {"mean_a": 0.97, "mean_b": 0.9, "p": 0.002}
EQUIV = {"comparison": "|A - B| small", "at": "generation 5", "evaluated": True, "diff": 0.0132, "ci": [-0.0094, 0.0358]}


@pytest.fixture
def two(tmp_path):
    a = _study(
        tmp_path / "kin",
        "kinematic",
        100,
        [
            _claim(3, "holds", [BEATS | {"verdict": "holds"}, LATE | {"evaluated": True, "verdict": "holds"} | LATE_NUMBERS]),
            _claim(
                2,
                "contradicted",
                [EQUIV | {"verdict": "contradicted"}],
                waiting_fraction={"ga_k1": {"mean": 0.255, "ci95": [0.245, 0.266]}},
            ),
        ],
    )
    b = _study(
        tmp_path / "mj",
        "mujoco",
        10,
        [
            _claim(
                3, "not resolved", [BEATS | {"verdict": "not resolved", "p": 0.2}, LATE | {"evaluated": False}], dropped=["x"]
            ),
            _claim(2, "not evaluated", [EQUIV | {"evaluated": False}]),
        ],
    )
    return a, b


def test_verdicts_and_every_comparison_side_by_side(two):
    a, b = two
    text = compare(a, b)
    lines = text.splitlines()
    assert f"A: kinematic, 100 runs (`{a}`). B: mujoco, 10 runs (`{b}`)." in text
    assert "| 3 | claim 3 | **holds** | not resolved |" in lines
    assert "| 2 | claim 2 | **contradicted** | not evaluated |" in lines
    first, second = "| 3 | claim 3 | **holds** | not resolved |", "| 2 | claim 2 | **contradicted** | not evaluated |"
    assert lines.index(first) < lines.index(second)  # in claims.json's order
    assert "| A > B | 50 trials per robot | 0.912 vs 0.800, p = 0.0001: holds | 0.912 vs 0.800, p = 0.2: not resolved |" in lines
    # outside B's budget: dropped where B's claim was decided without it, else not evaluated
    assert "| A > B | 500 trials per robot | 0.970 vs 0.900, p = 0.002: holds | dropped (outside the budget) |" in lines
    assert (
        "| \\|A - B\\| small | generation 5 | +0.013 [-0.009, +0.036]: contradicted | not evaluated (outside the budget) |"
        in lines
    )
    assert "| ga_k1 | 25.5 % [24.5, 26.6] | — |" in lines


def test_a_claim_only_one_study_has(two, tmp_path):
    a, _ = two
    c = _study(tmp_path / "other", "mujoco", 10, [_claim(7, "holds", [BEATS | {"verdict": "holds"}])])
    lines = compare(a, c).splitlines()
    assert "| 7 | claim 7 | — | **holds** |" in lines and "| 3 | claim 3 | **holds** | — |" in lines
    assert "| A > B | 50 trials per robot | — | 0.912 vs 0.800, p = 0.0001: holds |" in lines


def test_cli_writes_the_report_or_prints_it(two, tmp_path, capsys):
    a, b = two
    out = tmp_path / "report" / "COMPARISON.md"
    assert main(["compare", str(a), str(b), "--out", str(out)]) == 0
    assert out.read_text() == compare(a, b)
    capsys.readouterr()
    assert main(["compare", str(a), str(b)]) == 0
    assert capsys.readouterr().out == compare(a, b)


@pytest.mark.parametrize(
    "setup,needle",
    [
        (lambda d: None, "has no claims.json"),
        (lambda d: (d / "claims.json").write_text("{not json"), "is not readable JSON (JSONDecodeError"),
        (lambda d: (d / "claims.json").write_text("[1, 2]"), "expected a JSON object at the top level, got a list"),
        (lambda d: (d / "claims.json").write_text('{"runs": 3}'), "'claims' is missing (not a claims report)"),
        (lambda d: (d / "claims.json").write_text('{"claims": {}}'), "'claims' must be a list of claims"),
        (lambda d: (d / "claims.json").write_text('{"claims": [{"id": 1}]}'), "claims[0].figure is missing"),
        (lambda d: _write(d, [_claim(1, "holds", [{"comparison": "x", "at": "y", "evaluated": True}])]), "has no numbers"),
        (
            lambda d: _write(d, [_claim(1, "holds", [BEATS | {"verdict": "holds", "p": "small"}])]),
            "checks[0].p' must be a number",
        ),
        (
            lambda d: _write(d, [_claim(1, "holds", [BEATS | {"verdict": "holds", "p": 3.0}])]),
            "checks[0].p' must be in [0.0, 1.0]",
        ),
        (
            lambda d: (d / "claims.json").write_text(
                json.dumps({"claims": [_claim(1, "holds", [BEATS | {"verdict": "holds", "p": float("nan")}])]})
            ),
            "NaN is not JSON",
        ),
        (lambda d: _write(d, [_claim(1, "yes", [])]), "claims[0].verdict must be one of holds, contradicted"),
        (lambda d: _write(d, [_claim(1, "holds", [BEATS])]), "has no numbers"),  # a check without its verdict
        (
            lambda d: _write(d, [{k: v for k, v in _claim(1, "holds", []).items() if k != "verdict"} | {"holds": True}]),
            "predates",
        ),
    ],
)
def test_a_folder_without_a_claims_report_is_one_line(two, tmp_path, capsys, setup, needle):
    a, _ = two
    bad = tmp_path / "bad"
    bad.mkdir()
    setup(bad)
    assert main(["compare", str(a), str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("memetic-mj: error:") and needle in err[0]


def test_the_output_must_be_markdown_and_is_checked_first(two, tmp_path, capsys):
    a, b = two
    assert main(["compare", str(a), str(b), "--out", str(tmp_path / "x.txt")]) == 2
    assert "must be a .md file" in capsys.readouterr().err
    assert not (tmp_path / "x.txt").exists()


def test_two_rigs_are_named_and_a_difference_is_said(two, tmp_path):
    a, b = two
    rig = {"model": "truck_trailer.xml", "model_sha256": "a" * 64, "timestep_s": 0.0125, "substeps": 8, "steer_kp": [100.0]}
    for folder, sha in ((a, "a" * 64), (b, "b" * 64)):
        data = json.loads((folder / "claims.json").read_text())
        data["provenance"] = {"rigs": [rig | {"model_sha256": sha}]}
        (folder / "claims.json").write_text(json.dumps(data))
    text = compare(a, b)
    assert "**The two studies ran on different rigs**" in text and "timestep_s 0.0125, substeps 8" in text
    data = json.loads((b / "claims.json").read_text())
    data["provenance"] = {"rigs": [rig]}
    (b / "claims.json").write_text(json.dumps(data))
    assert "different rigs" not in compare(a, b)
