"""A report's pre-registration line, read from git when the report is written.

A study's claims count as pre-registered only as far as git shows it: the first commit that
holds the study file, against the first commit that holds anything under the results folder.
:func:`history` reads both (and whether the file has uncommitted edits, or is outside any git
repository); :func:`sentence` says what they show, never more.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

GIT_TIMEOUT_S = 15


def _git(cwd: Path, *args: str) -> str | None:
    try:
        r = subprocess.run(["git", "-C", str(cwd), *args], capture_output=True, text=True, timeout=GIT_TIMEOUT_S)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def history(study_file: Path, results: Path) -> dict:
    """What git shows of ``study_file`` and the folder ``results``: ``repo`` (False outside a
    repository or without git), ``study_commit`` / ``study_date`` (the first commit holding the
    file), ``dirty`` (uncommitted edits to it), ``results_commit`` / ``results_date`` (the first
    commit holding anything under ``results``; None before any)."""
    study_file, results = Path(study_file).resolve(), Path(results).resolve()
    root = _git(study_file.parent, "rev-parse", "--show-toplevel")
    if not root:
        return {"repo": False}
    out: dict = {"repo": True}
    first = _git(Path(root), "log", "--follow", "--diff-filter=A", "--format=%h %cs", "--", str(study_file))
    if first:
        out["study_commit"], out["study_date"] = first.splitlines()[-1].split()
    out["dirty"] = bool(_git(Path(root), "status", "--porcelain", "--", str(study_file)))
    inside = results == Path(root) or Path(root) in results.parents
    if inside:
        res = _git(Path(root), "log", "--reverse", "--format=%h %cs", "--", str(results))
        if res:
            out["results_commit"], out["results_date"] = res.splitlines()[0].split()
    out["results_in_repo"] = inside
    if "study_commit" in out and "results_commit" in out:
        ancestor = _git(Path(root), "merge-base", "--is-ancestor", out["study_commit"], out["results_commit"])
        out["study_first"] = ancestor is not None
    return out


def sentence(h: dict, study_path: str, results_label: str) -> str:
    """The report's line on what git shows (module doc)."""
    if not h.get("repo"):
        return f"`{study_path}` is not in a git repository here, so nothing shows when its claims were written."
    if "study_commit" not in h:
        return f"`{study_path}` is not committed, so git does not show when its claims were written."
    text = f"git: `{study_path}` was first committed in {h['study_commit']} ({h['study_date']})"
    if h.get("dirty"):
        text += "; it has uncommitted edits, so these claims may differ from the committed ones"
    if not h.get("results_in_repo"):
        text += f"; `{results_label}` is outside that repository"
    elif "results_commit" not in h:
        text += f"; no commit holds anything under `{results_label}` yet"
    else:
        text += f"; the first commit under `{results_label}` is {h['results_commit']} ({h['results_date']})"
        if h["study_commit"] == h["results_commit"]:
            text += ", the same commit: git does not show that the claims came first"
        elif h.get("study_first"):
            text += ", after the study file"
        else:
            text += (
                ": the results predate this file, so its claims are not pre-registered by it "
                "(docs/explanations/statistics.md gives the study's history)"
            )
    return text + "."
