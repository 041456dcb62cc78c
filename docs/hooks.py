"""MkDocs hooks: the pages generated at every build of the site (so they cannot drift).

(``reference/cli.md`` and ``reference/config.md`` are committed pages, written by ``make
reference`` from :mod:`memetic_mj.tools.reference`; a test fails when they drift from the code.)

* ``results/``: every study folder's ``CLAIMS.md`` (and the other reports: ``VALIDATION.md``,
  ``ABLATION.md``, ``TRANSFER.md``, ``COMPARISON.md``, ``SIZE.md``) as a page, followed by a
  gallery of that folder's figures and videos, and the figures, videos and tables themselves,
  all read from the repository's ``results/`` as it is;
* links written from the repository's root (``results/...``, as in the README) resolved from
  each page's own place.
"""

from __future__ import annotations

import posixpath
import re
from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
ASSETS = (".png", ".mp4", ".gif", ".csv", ".json")
REPORTS = ("CLAIMS.md", "VALIDATION.md", "ABLATION.md", "TRANSFER.md", "COMPARISON.md", "SIZE.md")
LINK = re.compile(r"(\]\()(results/[^)\s]+)(\))")


def _gallery(folder: Path) -> str:
    figs = sorted(folder.glob("*.png"))
    videos = sorted(folder.glob("*.mp4"))
    out = []
    if figs:
        out += ["", "## Figures in this folder", ""]
        out += [f"![{f.stem}]({f.name})" + "{ loading=lazy }" + "\n" for f in figs]
    if videos:
        out += ["", "## Videos in this folder", ""]
        out += [f'<video controls width="480" src="{v.name}"></video>' + "\n" for v in videos]
    subs = sorted(d for d in folder.iterdir() if d.is_dir() and (d / "curve.png").is_file())
    if subs:
        out += ["", "## Experiments", "", "Each experiment's learning curve and learned policy (`curve.png`, `policy.png`).", ""]
        for d in subs:
            out += [f"### {d.name}", "", f"![{d.name} curve]({d.name}/curve.png){{ loading=lazy }}"]
            if (d / "policy.png").is_file():
                out += [f"![{d.name} policy]({d.name}/policy.png){{ loading=lazy }}"]
            out.append("")
    return "\n".join(out) + "\n"


def result_pages() -> dict[str, str]:
    """src_uri -> markdown of each report page under results/."""
    pages = {}
    for report in sorted(RESULTS.rglob("*.md")):
        if report.name not in REPORTS:
            continue
        uri = "results/" + report.relative_to(RESULTS).as_posix()
        text = report.read_text()
        if report.name in ("CLAIMS.md", "VALIDATION.md", "TRANSFER.md", "ABLATION.md"):
            text += _gallery(report.parent)
        pages[uri] = text
    return pages


def results_index() -> str:
    """The Results overview: every study folder's claims and verdicts, read from its claims.json."""
    import json

    out = [
        "# Results",
        "",
        "Built from the repository's `results/` at every build of this site: each study's claims with the verdicts "
        "its committed runs give (from its `claims.json`), linked to its full report with the figures, the numbers "
        "behind every check and each experiment's curve and policy. "
        "[What the results say](../explanations/findings.md) discusses them.",
        "",
    ]
    for claims_json in sorted(RESULTS.glob("*/claims.json")):
        d = json.loads(claims_json.read_text())
        folder = claims_json.parent.name
        study = d.get("study", {}).get("name", folder)
        out += [f"## [{folder}]({folder}/CLAIMS.md)", ""]
        out += [f"Study `{study}` on the {d.get('backend')} backend, {d.get('runs')} runs per experiment.", ""]
        out += ["| # | claim | verdict |", "|---|---|---|"]
        for c in d.get("claims", []):
            claim = str(c.get("claim", "")).replace("|", "\\|")
            v = c.get("verdict", "")
            out.append(f"| {c.get('id')} | {claim} | {'**' + v + '**' if v in ('holds', 'contradicted') else v} |")
        out.append("")
    others = [p for p in sorted(RESULTS.rglob("*.md")) if p.name in REPORTS and p.name != "CLAIMS.md"]
    if others:
        out += ["## Other reports", ""]
        out += [f"- [{p.relative_to(RESULTS).as_posix()}]({p.relative_to(RESULTS).as_posix()})" for p in others]
        out.append("")
    return "\n".join(out) + "\n"


def on_files(files, config):
    files.append(File.generated(config, "results/index.md", content=results_index()))
    for uri, text in result_pages().items():
        files.append(File.generated(config, uri, content=text))
    for path in sorted(RESULTS.rglob("*")):
        if path.suffix in ASSETS and path.is_file() and "chunks" not in path.parts:
            uri = "results/" + path.relative_to(RESULTS).as_posix()
            if files.get_file_from_path(uri) is None:
                files.append(File.generated(config, uri, abs_src_path=str(path)))
    return files


def on_page_markdown(markdown, page, config, files):
    """Root-relative links to results/ (as the README writes them), from this page's folder."""
    here = posixpath.dirname(page.file.src_uri)

    def fix(m):
        return m.group(1) + posixpath.relpath(m.group(2), here or ".") + m.group(3)

    return LINK.sub(fix, markdown)
