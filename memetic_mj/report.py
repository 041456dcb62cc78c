"""One report writer for every command that writes a report.

``reproduce`` (``claims.json`` / ``CLAIMS.md``), ``ablate``, ``transfer``, ``validate`` and
``compare`` each hold their result as data and describe its Markdown as typed blocks: a
:class:`Doc` of headings, paragraphs, bullet lists and :class:`Table` s. One renderer turns a
Doc into Markdown (blocks apart by one blank line, a table's cells with their pipes escaped), and
:class:`Report` writes a result's files together (JSON, Markdown, CSV and figures), through
temporary names and one rename each inside :func:`memetic_mj.results_io.staged`: they appear
together, or none of them does, and a file already holding the same bytes is left untouched.

A new report is a function from its result to a :class:`Doc`::

    doc = Doc("Validation: the MuJoCo rig against the kinematic model")
    doc.para("Written by `memetic-mj validate` from `validation.json`.")
    doc.table(["metric", "value"], [["hitch RMS (deg)", "0.41"]])
    Report(data=result, json="validation.json", doc=doc, md="VALIDATION.md").write(out)
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


def cell(text: Any) -> str:
    """A table cell's text: its pipes escaped, so that a comparison such as |A - B| stays one cell."""
    return str(text).replace("|", "\\|")


@dataclass(frozen=True)
class Table:
    """A Markdown table: its header and its rows, each a sequence of cells (any value; shown
    with ``str``, pipes escaped)."""

    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...] = ()

    @classmethod
    def of(cls, columns: Iterable[Any], rows: Iterable[Iterable[Any]] = ()) -> Table:
        columns = tuple(cell(c) for c in columns)
        rows = tuple(tuple(cell(c) for c in r) for r in rows)
        for r in rows:
            if len(r) != len(columns):
                raise ValueError(f"a table row has {len(r)} cells, its header {len(columns)}: {r!r}")
        return cls(columns, rows)

    def lines(self) -> list[str]:
        head = "| " + " | ".join(self.columns) + " |"
        return [head, "|" + "---|" * len(self.columns)] + ["| " + " | ".join(r) + " |" for r in self.rows]


@dataclass
class Doc:
    """A Markdown document as blocks; :meth:`markdown` renders it. Each adder returns the Doc, so
    that a report reads top to bottom."""

    title: str | None = None
    blocks: list[list[str]] = field(default_factory=list)

    def __post_init__(self):
        if self.title is not None and not self.blocks:
            self.heading(self.title, 1)

    def _add(self, lines: list[str]) -> Doc:
        if lines:  # an empty list or table body adds nothing (no double blank line)
            self.blocks.append(lines)
        return self

    def heading(self, text: str, level: int = 2) -> Doc:
        if not 1 <= level <= 6:
            raise ValueError(f"a Markdown heading's level is 1 to 6, not {level}")
        return self._add(["#" * level + " " + text])

    def para(self, *lines: str) -> Doc:
        """One paragraph, its lines as given (a line break inside a paragraph is kept)."""
        return self._add([ln for ln in lines if ln])

    def bullets(self, items: Iterable[str]) -> Doc:
        return self._add([f"- {x}" for x in items])

    def table(self, columns: Iterable[Any], rows: Iterable[Iterable[Any]] = ()) -> Doc:
        return self.add(Table.of(columns, rows))

    def add(self, table: Table) -> Doc:
        return self._add(table.lines())

    def extend(self, other: Doc) -> Doc:
        """Another Doc's blocks after this one's (its title, if any, as its first heading)."""
        self.blocks.extend(list(b) for b in other.blocks)
        return self

    def markdown(self) -> str:
        return "\n\n".join("\n".join(b) for b in self.blocks) + "\n"


@dataclass
class Report:
    """A command's result as the files it writes: ``data`` as ``json``, ``doc`` as ``md``,
    ``csv_rows`` as ``csv`` (columns ``csv_fields``, else the first row's keys) and each figure
    as its file (a function drawing to a path). ``write(out)`` writes those that are given."""

    data: Any = None
    json: str | None = None
    doc: Doc | None = None
    md: str | None = None
    csv_rows: Sequence[dict] | None = None
    csv: str | None = None
    csv_fields: list[str] | None = None
    figures: dict[str, Callable[[Path], None]] = field(default_factory=dict)

    def __post_init__(self):
        given = (("data", self.json, self.data), ("doc", self.md, self.doc), ("csv_rows", self.csv, self.csv_rows))
        for what, name, value in given:
            if (name is None) != (value is None):
                raise ValueError(f"a report's {what} and its file name come together")

    def files(self) -> list[str]:
        return [n for n in (self.json, self.md, self.csv) if n] + list(self.figures)

    def write(self, out: Path) -> list[Path]:
        """Every file of the report in ``out``, together or none (:func:`staged`)."""
        from memetic_mj.results_io import atomic_write_bytes, staged, write_csv, write_json

        out = Path(out)
        with staged():
            if self.json:
                write_json(out / self.json, self.data)
            if self.csv:
                write_csv(out / self.csv, list(self.csv_rows), self.csv_fields)
            if self.md:
                atomic_write_bytes(out / self.md, self.doc.markdown().encode())
            for name, draw in self.figures.items():
                draw(out / name)
        return [out / n for n in self.files()]


__all__ = ["Doc", "Report", "Table", "cell"]
