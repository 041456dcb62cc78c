"""The one report writer (memetic_mj.report): Markdown from typed blocks, and a result's files
written together or not at all."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from memetic_mj.report import Doc, Report, Table

ROOT = Path(__file__).resolve().parents[1]


def test_doc_renders_blocks_one_blank_line_apart_and_ends_in_one_newline():
    doc = Doc("Title").para("one", "two").bullets(["a", "b"]).heading("Part", 3).table(["x", "y"], [[1, 2.5]])
    assert doc.markdown() == "# Title\n\none\ntwo\n\n- a\n- b\n\n### Part\n\n| x | y |\n|---|---|\n| 1 | 2.5 |\n"


def test_empty_blocks_add_nothing():
    doc = Doc("T").bullets([]).para("").para("", "").table(["a"], []).para("end")
    # a table without rows keeps its header; empty lists and paragraphs vanish
    assert doc.markdown() == "# T\n\n| a |\n|---|\n\nend\n"


def test_a_cell_keeps_its_pipes_inside_the_cell():
    lines = Table.of(["comparison", "|A - B|"], [["|GA k=10 - GA k=5| small", "x"]]).lines()
    assert lines[0] == "| comparison | \\|A - B\\| |"
    assert lines[2] == "| \\|GA k=10 - GA k=5\\| small | x |"
    # every row splits into as many cells as the header on unescaped pipes
    for line in lines:
        assert len(re.split(r"(?<!\\)\|", line)) == 4


def test_a_row_of_the_wrong_width_is_refused():
    with pytest.raises(ValueError, match="2 cells, its header 3"):
        Table.of(["a", "b", "c"], [[1, 2]])


def test_heading_levels():
    assert Doc().heading("h", 6).markdown() == "###### h\n"
    for bad in (0, 7):
        with pytest.raises(ValueError, match="level"):
            Doc().heading("h", bad)


def test_extend_appends_the_other_docs_blocks():
    a = Doc("A").para("x")
    a.extend(Doc().heading("B").para("y"))
    assert a.markdown() == "# A\n\nx\n\n## B\n\ny\n"


def test_report_writes_every_file(tmp_path):
    def draw(path):
        path.write_bytes(b"png")

    r = Report(
        data={"b": 1, "a": [1, 2]},
        json="r.json",
        doc=Doc("R").para("p"),
        md="R.md",
        csv_rows=[{"x": 1, "y": "z"}],
        csv="r.csv",
        figures={"r.png": draw},
    )
    written = r.write(tmp_path / "out")
    assert sorted(p.name for p in written) == ["R.md", "r.csv", "r.json", "r.png"]
    assert json.loads((tmp_path / "out" / "r.json").read_text()) == {"a": [1, 2], "b": 1}
    assert (tmp_path / "out" / "R.md").read_text() == "# R\n\np\n"
    assert (tmp_path / "out" / "r.csv").read_text().splitlines() == ["x,y", "1,z"]


def test_a_failing_figure_publishes_nothing_and_keeps_the_old_files(tmp_path):
    out = tmp_path / "out"
    Report(data={"v": 1}, json="r.json", doc=Doc("old"), md="R.md").write(out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def broken(path):
        raise RuntimeError("the figure failed")

    with pytest.raises(RuntimeError, match="figure failed"):
        Report(data={"v": 2}, json="r.json", doc=Doc("new"), md="R.md", figures={"r.png": broken}).write(out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no temporary left, nothing replaced


def test_data_and_file_name_come_together():
    with pytest.raises(ValueError, match="doc and its file name"):
        Report(doc=Doc("x"))
    with pytest.raises(ValueError, match="data and its file name"):
        Report(json="x.json")


def test_the_module_example_runs(tmp_path, monkeypatch):
    import memetic_mj.report as report

    code = report.__doc__.split("::")[1].split('"""')[0]
    code = "\n".join(line[4:] for line in code.splitlines())
    monkeypatch.chdir(tmp_path)
    exec(code, {"Doc": Doc, "Report": Report, "result": {"ok": True}, "out": tmp_path})
    assert (tmp_path / "VALIDATION.md").read_text().startswith("# Validation")
    assert json.loads((tmp_path / "validation.json").read_text()) == {"ok": True}


def test_no_report_builds_a_markdown_table_by_hand():
    """Every command's report goes through memetic_mj.report; the docs generator (tools/reference.py)
    writes the reference pages, not a result's report."""
    offenders = []
    for path in sorted((ROOT / "memetic_mj").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if rel in ("memetic_mj/report.py", "memetic_mj/tools/reference.py"):
            continue
        if re.search(r"[\"']\|---", path.read_text()):
            offenders.append(rel)
    assert offenders == []
