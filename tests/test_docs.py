"""The documentation site: it builds with --strict (a broken link fails it), its generated
reference pages list every subcommand, option and config key, and the README stays short with
every section it gave up on the site."""

import argparse
import dataclasses
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytest.importorskip("mkdocs", reason="the [docs] extra")
pytest.importorskip("mkdocstrings", reason="the [docs] extra")


def _build(config: Path, site: Path):
    return subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(config), "--site-dir", str(site)],
        capture_output=True,
        text=True,
        cwd=config.parent,
        env={"NO_MKDOCS_2_WARNING": "1", "PATH": "/usr/bin:/bin", "HOME": str(site.parent)},
    )


def test_the_site_builds_strictly_with_every_page(tmp_path):
    r = _build(ROOT / "mkdocs.yml", tmp_path / "site")
    assert r.returncode == 0, r.stderr[-3000:]
    site = tmp_path / "site"
    for page in ("index", "getting-started", "tutorials/own-study", "reference/cli", "reference/config", "reference/api"):
        assert (site / f"{page}.html").is_file(), page
    # the results pages are built from results/ as it is: each report, with its figures
    kin = (site / "results/kinematic/CLAIMS.html").read_text()
    claims = (ROOT / "results/kinematic/CLAIMS.md").read_text()
    first_claim = re.search(r"^\| 1 \| [^|]+ \| ([^|]+) \|", claims, re.M).group(1).strip()
    assert first_claim in kin and 'src="fig2.png"' in kin
    assert (site / "results/kinematic/fig2.png").read_bytes() == (ROOT / "results/kinematic/fig2.png").read_bytes()
    index = (site / "results/index.html").read_text()
    assert all(f"{d.name}/CLAIMS.html" in index for d in (ROOT / "results").iterdir() if (d / "claims.json").is_file())
    api = (site / "reference/api.html").read_text()
    assert "memetic_mj.engine.trials" in api and "Told" in api


def test_a_broken_link_fails_the_build(tmp_path):
    copy = tmp_path / "repo"
    copy.mkdir()
    shutil.copytree(ROOT / "docs", copy / "docs")
    shutil.copy(ROOT / "mkdocs.yml", copy / "mkdocs.yml")
    (copy / "results").mkdir()  # the hooks read results/ beside docs/
    (copy / "memetic_mj").symlink_to(ROOT / "memetic_mj")
    page = copy / "docs/getting-started.md"
    page.write_text(page.read_text() + "\nSee [a page that is not there](no/such/page.md).\n")
    r = _build(copy / "mkdocs.yml", tmp_path / "site")
    assert r.returncode != 0
    assert "no/such/page.md" in r.stderr


def _parser_inventory():
    from memetic_mj.cli import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    skip = ("-h", "--help")
    return {name: [s for a in sp._actions for s in a.option_strings if s not in skip] for name, sp in sub.choices.items()}


def test_the_cli_reference_lists_every_subcommand_and_option():
    from memetic_mj.cli import build_parser
    from memetic_mj.tools.reference import cli_reference

    text = cli_reference(build_parser())
    inventory = _parser_inventory()
    assert len(inventory) >= 10
    for name, options in inventory.items():
        section = text.split(f"\n## {name}\n", 1)
        assert len(section) == 2, name
        body = section[1].split("\n## ", 1)[0]
        for opt in options:
            assert f"`{opt}`" in body, (name, opt)
        assert f"usage: memetic-mj {name}" in body


def test_the_config_reference_lists_every_key_with_its_default_and_range():
    from memetic_mj.tools.reference import config_reference, config_sections

    text = config_reference()
    sections = config_sections()
    assert {"task", "regime", "fleet", "rl", "ga", "memetic", "sarsa", "comms"} <= set(sections)
    for section, cls in sections.items():
        body = text.split(f"\n## [{section}]\n", 1)[1].split("\n## ", 1)[0]
        for f in dataclasses.fields(cls):
            if f.default_factory is dataclasses.MISSING:
                assert f"| `{f.name}` |" in body and f"`{f.default!r}`" in body, (section, f.name)
    assert "| `speed_mps` | float | `0.5` | m/s | (0, 10] |" in text  # unit and range, read from validate
    assert "| `n_bins` | int | `8` |  | [2, 64] integer |" in text


# the README's sections before the site took them (each must be a heading on the site)
MOVED = [
    "The trials engine",
    "Using the task and the engine from your own code",
    "Gymnasium",
    "Write your own study",
    "A learner from another package",
    "Layout",
    "What the paper leaves open, and what we chose",
    "Calibration (Figure 2 only)",
    "Kinematic backend, 100 runs (`make reproduce`)",
    "Learning without generations (Sec. 4: Figure 7, claim 7)",
    "Which claims survive the paper's ambiguities (`make ablate`)",
    "What was learned (`policy.png` beside every result)",
    "MuJoCo backend: the paper's study on the physics rig, 10 runs (`make mujoco`)",
    "The statistics behind the verdicts",
    "The kinematic model and its exact step",
    "Physics: the MuJoCo rig and how closely it follows the kinematic model",
    "Physics: cost and fidelity (`validate --sweep`)",
    "Physics regimes and warm starts",
    "Learning where kinematics fails: the regimes study (`make regimes`)",
    "Fleets that differ and talk imperfectly",
    "The fleet study (`make fleets`)",
    "Videos",
    "Beyond one machine: the 100-run physics study on a cluster",
    "Performance",
    "Configuration",
    "Development",
    "Regenerating `results/`",
]


def test_the_readme_is_short_and_what_it_gave_up_is_on_the_site():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 200
    headings = {
        m.group(1).strip() for p in (ROOT / "docs").rglob("*.md") for m in re.finditer(r"^#{1,6} (.+)$", p.read_text(), re.M)
    }
    missing = [t for t in MOVED if t not in headings]
    assert not missing
    # the quickstart's two commands, still first
    assert "make reproduce" in readme and "make test" in readme


def test_the_committed_reference_pages_are_what_the_code_writes():
    """docs/reference/cli.md and config.md are committed (readable in the repository, linked from
    the README); a change to an option or a config key without ``make reference`` fails here."""
    from memetic_mj.cli import build_parser
    from memetic_mj.tools.reference import pages

    for name, text in pages(build_parser()).items():
        committed = (ROOT / "docs" / "reference" / name).read_text()
        assert committed == text, f"docs/reference/{name} drifted from the code: run make reference"


def _links(path: Path):
    text = path.read_text()
    text = re.sub(r"```.*?```", "", text, flags=re.S)  # code blocks hold no links
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"^[a-z]+:|^#", target):  # a URL or an anchor on the page
            continue
        yield target.split("#", 1)[0]


def test_every_relative_link_of_the_readme_and_the_docs_resolves_in_the_repository():
    """A link from the README or a docs page names a file that is in the repository (a results
    page of the site is generated from results/, so a link into docs/results/ names a report
    there)."""
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        from hooks import result_pages
    finally:
        sys.path.pop(0)
    generated = {"results/index.md", *result_pages()}
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    broken = []
    for page in pages:
        for target in _links(page):
            resolved = (page.parent / target).resolve()
            if resolved.exists() or (target.startswith("results/") and (ROOT / target).exists()):
                continue  # the hooks resolve a link written from the root (results/...) on every page
            rel = resolved.relative_to(ROOT / "docs").as_posix() if resolved.is_relative_to(ROOT / "docs") else None
            if rel is not None and (rel in generated or rel.startswith("results/")):
                continue
            broken.append(f"{page.relative_to(ROOT)} -> {target}")
    assert not broken, broken


def test_the_study_format_page_documents_every_key_the_loader_reads():
    """own-study.md has one table per table of the format (marked ``<!-- keys: PATH -->``) whose
    first column is exactly the keys the loader accepts there, and an axes table with every
    axis's default window and label."""
    from memetic_mj.analysis.axis import AXES
    from memetic_mj.analysis.study import KEYS, check_keys

    text = (ROOT / "docs" / "tutorials" / "own-study.md").read_text()
    documented = {}
    for path, body in re.findall(r"<!-- keys: (\S+) -->\n(.*?)(?:\n\n(?!\|)|\Z)", text, flags=re.S):
        rows = [line for line in body.splitlines() if line.startswith("| `")]
        documented["" if path == "(top)" else path] = tuple(re.match(r"\| `([^`]+)`", r).group(1) for r in rows)
    expected = dict(KEYS) | {"claims.checks": check_keys()}
    assert set(documented) == set(expected)
    for path, keys in expected.items():
        assert sorted(documented[path]) == sorted(keys), path
    for name, ax in AXES.items():
        assert f"| `{name}` | {ax.window:g} | `{ax.at_label}` |" in text, name
