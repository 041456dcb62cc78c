"""``memetic-mj ablate``: which of the paper's claims survive its own ambiguities.

The paper leaves several mechanisms open and the project has chosen defaults (README, "What the
paper leaves open"). Each *variant* below changes one reading (or a combination). For each, the
claim experiments it affects are rerun at full scale on the kinematic backend; every experiment
a variant does not touch (its learner reads none of the changed settings) is loaded from the
default study (``results/kinematic``), so the default and each variant share those runs. Then
the study's ablation claims (the paper's: claims 1-6, its ``ablation_claims``) are decided as in
``reproduce`` and tabulated side by side.

Variants are readings of the paper, not tuning: none is chosen for its verdicts, and the task
stays calibrated against Figure 2 alone (README).
"""

from __future__ import annotations

import dataclasses
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from memetic_mj.analysis.claims import CONTRADICTED, HOLDS, NOT_EVALUATED, NOT_RESOLVED, evaluate_claims
from memetic_mj.analysis.plotting import one_at_a_time
from memetic_mj.analysis.study import Study, load_study
from memetic_mj.config import ConfigError
from memetic_mj.experiments.context import RunContext
from memetic_mj.experiments.reproduce import experiment_specs, run_all
from memetic_mj.learners import Config
from memetic_mj.report import Doc, Report


def ablation_claims(study: Study) -> tuple[list, list[str]]:
    """The claims the ablation decides (the study's ``ablation_claims``, default all) and the
    experiments their checks use, in the study's order."""
    claims = [c for c in study.claims if study.ablation_claims is None or c.id in study.ablation_claims]
    used = {n for c in claims for ch in c.checks for n in ch.experiments}
    return claims, [n for n in study.experiments if n in used]


@dataclass(frozen=True)
class Variant:
    title: str
    why: str
    overrides: dict = field(default_factory=dict)  # section -> {key: value}
    points: str = "window"


VARIANTS = {
    "default": Variant("the project's defaults", "the reading the committed study uses"),
    "a_on_entry": Variant(
        "(a) eligibility raised only on entering a state",
        'Sec. 3.1.1 raises a trace "when a state is entered": once per entry, not every step spent there',
        {"rl": {"mode": "on_entry"}},
    ),
    "b_imitate_before_flip": Variant(
        "(b) imitation before the score flip",
        "imitation sees the signed scores, so the retention probability max(s, 0) bites; donors weighted max(s, 0) + 0.05",
        {"memetic": {"imitate_before_flip": True}},
    ),
    "c_imitated_donor": Variant(
        "(c) imitated locus takes the donor's score",
        "the paper does not say what score a copied allele carries",
        {"memetic": {"imitated_score": "donor"}},
    ),
    "c_imitated_reset": Variant(
        "(c) imitated locus score reset to 0",
        "the paper does not say what score a copied allele carries",
        {"memetic": {"imitated_score": "reset"}},
    ),
    "d_point_estimates": Variant(
        "(d) claims at single curve points",
        "the figures' curve points may be point estimates at the named positions, not 10-trial window means",
        points="point",
    ),
    "e_on_axle": Variant(
        "(e) the on-axle reference rig",
        "the uncalibrated rig (hitch on the rear axle) instead of the calibrated 0.1 m offset",
        {"task": {"model_path": "truck_trailer_on_axle.xml"}},
    ),
    "f_on_entry_before_flip": Variant(
        "(f) = (a) + (b)",
        "both literal readings of Sec. 3.1.1 and 3.1.3 at once",
        {"rl": {"mode": "on_entry"}, "memetic": {"imitate_before_flip": True}},
    ),
}


def variant_config(cfg: Config, v: Variant) -> Config:
    for section, values in v.overrides.items():
        cfg = dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section), **values)})
    return cfg.validate()


def parse_variants(text: str | None) -> list[str]:
    """Comma list of variant names ("all" or None: every one); the default always comes first.
    An empty list, or an empty name in it, is an error (never "all")."""
    if text is None or text.strip() == "all":
        names = list(VARIANTS)
    else:
        names = [n.strip() for n in text.split(",")]
        if not all(names):
            raise ConfigError(
                f"--variants takes a comma list of variant names, got {text!r} (choose from: {', '.join(VARIANTS)})"
            )
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        raise ConfigError(f"unknown variant(s) {','.join(unknown)} (choose from: {', '.join(VARIANTS)})")
    return ["default"] + [n for n in dict.fromkeys(names) if n != "default"]


def plan(names: list[str], runs: int, seed: int, cfg: Config, base: Path, out: Path, budgets: dict | None, study: Study):
    """For each variant: experiment name -> (spec, folder). A variant's experiment whose
    settings equal the default's is the default's own folder (under ``base``)."""
    claims, experiments = ablation_claims(study)
    if not claims:
        raise ConfigError(
            f"study file {study.path} has no claims: ablate decides a study's claims under each reading of the "
            "paper's open points, so it has nothing to decide (add [[claims]], or run the study with reproduce)"
        )
    default = experiment_specs(study, "kinematic", runs, seed, cfg, budgets)
    plans = {}
    for name in names:
        specs = experiment_specs(study, "kinematic", runs, seed, variant_config(cfg, VARIANTS[name]), budgets)
        plans[name] = {e: (specs[e], base / e if specs[e].meta() == default[e].meta() else out / name / e) for e in experiments}
    return plans


def _key_numbers(claim: dict) -> str:
    """One claim's checks in a line: each comparison's means at its position (x: fails)."""
    parts = []
    for c in claim["checks"]:
        if not c.get("evaluated"):
            continue
        at = re.search(r"[\d.]+", c["at"]).group()
        ok = {HOLDS: "", CONTRADICTED: " x", NOT_RESOLVED: " ?"}[c["verdict"]]
        if "mean_a" in c:
            parts.append(f"{c['comparison']} @{at}: {c['mean_a']:.3f} vs {c['mean_b']:.3f}{ok}")
        elif "diff" in c:
            parts.append(
                f"{c['comparison']} @{at}: {c['diff']:+.3f} ({c['ci_level']:.0%} CI {c['ci'][0]:+.3f}, {c['ci'][1]:+.3f}){ok}"
            )
        elif "mean" in c:
            bounds = f"bounds {c['lower_bound']:.3f}, {c['upper_bound']:.3f}"
            parts.append(f"{c['comparison'].split(' ')[0]} @{at}: {c['mean']:.3f} ({bounds}){ok}")
    return "; ".join(parts)


def ablate(
    names: list[str],
    runs: int,
    seed: int,
    cfg: Config,
    base: Path,
    out: Path,
    ctx: RunContext,
    budgets: dict | None = None,
    study: Study | None = None,
) -> dict:
    """Train (or load) every variant's experiments, decide the claims under each, and write
    ``ablation.json``, ``ABLATION.md`` and ``ablation.png`` to ``out``."""
    from memetic_mj.experiments.reproduce import study_of_folder
    from memetic_mj.results_io import guard_command_folder

    study = study or load_study()
    guard_command_folder(out, "ablate")
    guard_command_folder(base, "reproduce", "--base")
    held = study_of_folder(base)
    if held is not None and held.get("name") != study.name:
        raise ConfigError(
            f"--base {base} holds the study '{held.get('name')}', not '{study.name}': its experiments would be mixed "
            "into another study's folder (give --base a folder of this study)"
        )
    plans = plan(names, runs, seed, cfg, base, out, budgets, study)
    ids = [c.id for c in ablation_claims(study)[0]]
    folders: dict[Path, object] = {}
    for p in plans.values():
        for spec, folder in p.values():
            folders.setdefault(folder, spec)
    jobs = {str(folder): spec for folder, spec in folders.items()}
    loaded_all = run_all(jobs, out, ctx, dirs={k: Path(k) for k in jobs})
    table = {name: _variant(name, plans[name], loaded_all, study, ids, base) for name in names}
    result = {
        "runs": runs,
        "seed": seed,
        "backend": "kinematic",
        "study": study.provenance(),
        "order": names,
        "variants": table,
    }
    Report(  # the report, its data and its figure appear together, or none of them
        data=result,
        json="ablation.json",
        doc=document(result),
        md="ABLATION.md",
        figures={"ablation.png": lambda path: plot_ablation(path, result)},
    ).write(out)
    return result


def report(result: dict) -> str:
    return document(result).markdown()


def _variant(name: str, plan: dict, loaded_all: dict, study: Study, ids: list, base: Path) -> dict:
    """ablation.json's entry of one variant: its reading, its folders and its claims' verdicts."""
    v = VARIANTS[name]
    loaded = {e: loaded_all[str(folder)] for e, (_, folder) in plan.items()}
    claims = [c for c in evaluate_claims(study, loaded, points=v.points) if c["id"] in ids]
    return {
        "title": v.title,
        "why": v.why,
        "overrides": v.overrides,
        "points": v.points,
        "rerun": [e for e, (_, f) in plan.items() if f != base / e],
        "folders": {e: str(f) for e, (_, f) in plan.items()},
        "claims": [
            {"id": c["id"], "claim": c["claim"], "verdict": c["verdict"], "key": _key_numbers(c), "checks": c["checks"]}
            for c in claims
        ],
    }


def document(result: dict) -> Doc:
    """ABLATION.md as a :class:`~memetic_mj.report.Doc`: the verdicts per variant, then each variant."""
    variants, names = result["variants"], result["order"]
    ids = [c["id"] for c in variants[names[0]]["claims"]]
    doc = Doc("Ablation: the paper's claims under each reading of its open points")
    doc.para(
        f"Kinematic backend, {result['runs']} runs per experiment, seed {result['seed']}. Generated by "
        "`memetic-mj ablate` (see README); do not edit. Each variant reruns only the experiments whose "
        "settings it changes and shares the rest with the default."
    )
    doc.table(
        ["claim", *names],
        [
            [f"{cid}. {variants[names[0]]['claims'][i]['claim']}", *(variants[n]["claims"][i]["verdict"] for n in names)]
            for i, cid in enumerate(ids)
        ],
    )
    robust = [cid for i, cid in enumerate(ids) if len({variants[n]["claims"][i]["verdict"] for n in names}) == 1]
    doc.para(
        f"Same verdict under every variant: claims {', '.join(map(str, robust)) or 'none'}. "
        f"Verdict depends on the reading: claims {', '.join(str(c) for c in ids if c not in robust) or 'none'}."
    )
    doc.heading("Variants")
    for n in names:
        v = variants[n]
        rerun = ", ".join(v["rerun"]) or "none (evaluation only, or the default itself)"
        overrides = json.dumps(v["overrides"])
        doc.heading(f"{n}: {v['title']}", 3)
        doc.para(f"{v['why']}. Overrides: `{overrides}`; curve points: {v['points']}; rerun: {rerun}.")
        doc.bullets(f"claim {c['id']}: **{c['verdict']}** - {c['key']}" for c in v["claims"])
    return doc


@one_at_a_time
def plot_ablation(path: Path, result: dict) -> None:
    from matplotlib.colors import ListedColormap

    from memetic_mj.analysis.plotting import pyplot, save_figure

    plt = pyplot()

    variants, names = result["variants"], result["order"]
    ids = [c["id"] for c in variants[names[0]]["claims"]]
    code = {CONTRADICTED: 0, NOT_EVALUATED: 1, NOT_RESOLVED: 2, HOLDS: 3}
    text = {0: "contradicted", 1: "n/e", 2: "not resolved", 3: "holds"}
    grid = np.array([[code[variants[n]["claims"][i]["verdict"]] for n in names] for i in range(len(ids))])
    fig, ax = plt.subplots(figsize=(1.3 * len(names) + 2.5, 0.55 * len(ids) + 1.8))
    ax.imshow(grid, cmap=ListedColormap(["#d9534f", "#cccccc", "#f0ad4e", "#5cb85c"]), vmin=0, vmax=3, aspect="auto")
    for i in range(len(ids)):
        for j in range(len(names)):
            ax.text(j, i, text[grid[i, j]], ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(names)), names, rotation=35, ha="right", fontsize=8)
    ax.set_yticks(range(len(ids)), [f"claim {c}" for c in ids], fontsize=9)
    ax.set_title(f"Claims x readings of the paper (kinematic, {result['runs']} runs)", fontsize=10)
    save_figure(fig, path)
