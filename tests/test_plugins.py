"""A learner from another installed package: found through the ``memetic_mj.learners`` entry
point, trained with ``train`` (its options as flags) and run in a study, with no edit here.

The package is installed as a real distribution: a ``.dist-info`` folder with its metadata and
entry points beside the module, on the path of fresh interpreters (what ``pip install`` leaves
in site-packages)."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parent.parent / "docs" / "tutorials" / "own-learner.md"
PLUGIN = DOC.read_text().split("```python\n", 1)[1].split("```", 1)[0]  # the tutorial's learner, as it is written there

STUDY = """
[study]
name = "plugin"

[budgets.trials]
default = 12

[[experiments]]
name = "search"
learner = "random_search"
budget = "trials"
seed = 0
short = "search"
options = { population = 6 }

[[experiments]]
name = "ml"
learner = "memetic"
budget = "trials"
seed = 1
short = "memetic"
options = { population = 6 }

[[figures]]
file = "both"
title = "random search beside memetic learning"
axis = "trials_per_robot"
every = 2
series = ["search", "ml"]

[[claims]]
id = 1
claim = "memetic learning beats random search at 10 trials per robot"
[[claims.checks]]
kind = "superiority"
pairs = [["ml", "search"]]
axis = "trials_per_robot"
at = [10]
window = 4
"""


def _install(site, name="rs_plugin", value="rs_plugin:LEARNER", source=PLUGIN):
    (site / name).mkdir(parents=True)
    (site / name / "__init__.py").write_text(textwrap.dedent(source))
    info = site / f"{name}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name.replace('_', '-')}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[memetic_mj.learners]\nrandom_search = {value}\n")
    (info / "RECORD").write_text("")


def _run(site, *args):
    env = dict(os.environ, PYTHONPATH=str(site))
    return subprocess.run([sys.executable, "-m", "memetic_mj.cli", *args], capture_output=True, text=True, env=env)


@pytest.fixture
def site(tmp_path):
    s = tmp_path / "site"
    _install(s)
    return s


def test_a_plugin_learner_trains_with_its_own_options(site, tmp_path):
    r = _run(site, "train", "--help")
    assert "random_search" in r.stdout and "random_search.population" in r.stdout
    out = tmp_path / "rs"
    r = _run(
        site, "train", "random_search", "--runs", "2", "--trials", "5", "--population", "3", "--out", str(out), "--no-progress"
    )
    assert r.returncode == 0, r.stderr
    meta = json.loads((out / "config.json").read_text())
    assert meta["learner"] == "random_search" and meta["config"]["random_search"] == {"population": 3}
    assert (out / "runs.npz").is_file() and (out / "policies.npz").is_file()
    # its settings come from TOML like any other section, and are checked by its validate()
    bad = tmp_path / "bad.toml"
    bad.write_text("[random_search]\npopulation = 0\n")
    r = _run(site, "train", "random_search", "--config", str(bad), "--out", str(tmp_path / "b"))
    assert r.returncode == 2 and "random_search.population must be in [1, 10000], got 0" in r.stderr


def test_a_plugin_learner_runs_in_a_study(site, tmp_path):
    f = tmp_path / "study.toml"
    f.write_text(STUDY)
    out = tmp_path / "study"
    r = _run(site, "reproduce", "--study", str(f), "--runs", "4", "--out", str(out), "--no-progress", "--executor", "processes")
    assert r.returncode == 0, r.stderr
    report = json.loads((out / "claims.json").read_text())
    assert report["experiments"]["search"]["learner"] == "random_search"
    (claim,) = report["claims"]
    assert claim["verdict"] in ("holds", "contradicted", "not resolved")
    assert (out / "both.png").is_file() and (out / "search" / "curve.csv").is_file()


def test_a_broken_plugin_is_named_when_asked_for_and_breaks_nothing_else(tmp_path):
    site = tmp_path / "site"
    _install(site, value="rs_plugin:NOT_THERE")
    r = _run(site, "train", "random_search", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "learner 'random_search': the plug-in rs_plugin:NOT_THERE (package rs-plugin) failed to load" in r.stderr
    r = _run(site, "train", "rl", "--runs", "1", "--trials", "2", "--out", str(tmp_path / "rl"), "--no-progress")
    assert r.returncode == 0, r.stderr
    # a plug-in that takes a built-in's name is left out, with its reason
    clash = tmp_path / "clash"
    _install(clash, source=PLUGIN.replace('name = "random_search"', 'name = "rl"'))
    r = _run(clash, "train", "random_search", "--out", str(tmp_path / "y"))
    assert r.returncode == 2 and "its name 'rl' is empty or already taken" in r.stderr


def test_the_tutorials_package_installs_with_pip_and_trains(tmp_path):
    """The tutorial's pyproject.toml is complete: pip builds and installs the package it
    describes (the tutorial's module as my_package/learner.py; offline, with the build backend
    the dev extra installs), and the learner then trains from its entry point."""
    text = DOC.read_text()
    pyproject = text.split("<!-- plugin-pyproject -->\n```toml\n", 1)[1].split("```", 1)[0]
    pkg = tmp_path / "my-package"
    (pkg / "my_package").mkdir(parents=True)
    (pkg / "pyproject.toml").write_text(pyproject)
    (pkg / "my_package" / "__init__.py").write_text("")
    (pkg / "my_package" / "learner.py").write_text(textwrap.dedent(PLUGIN))
    site = tmp_path / "site"
    pip = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation", "--no-index"]
    r = subprocess.run([*pip, "--target", str(site), str(pkg)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    (info,) = site.glob("my_package-0.1.0.dist-info")
    assert "random_search = my_package.learner:LEARNER" in (info / "entry_points.txt").read_text()
    out = tmp_path / "rs"
    r = _run(
        site, "train", "random_search", "--runs", "2", "--trials", "4", "--population", "3", "--out", str(out), "--no-progress"
    )
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "config.json").read_text())["learner"] == "random_search"
