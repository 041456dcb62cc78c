"""``memetic-mj ablate``."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from memetic_mj.commands.common import (
    add_exec_args,
    add_study_args,
    context,
    parse_budgets,
    path_arg,
    positive_int,
    progress_line,
    seed_arg,
)
from memetic_mj.experiments.ablation import VARIANTS
from memetic_mj.experiments.execution import preflight
from memetic_mj.learners import load_config
from memetic_mj.results_io import (
    check_output_dir,
    guard_folder,
)

NAME = "ablate"
ORDER = 30  # its place in --help


def parser_args() -> dict:
    """The keyword arguments of this command's sub-parser (help, description, epilog)."""
    return dict(
        help="rerun the claims under other readings of the paper's open points, side by side",
        description="For each variant (a reading of a point the paper leaves open), rerun the claim "
        "experiments it affects at --runs runs on the kinematic backend, load the rest from the default "
        "study (--base), and tabulate every claim's verdict and key numbers next to the default: "
        "ablation.json, ABLATION.md and ablation.png in --out. Variants: "
        + "; ".join(f"{k}: {v.title}" for k, v in VARIANTS.items() if k != "default"),
        epilog="example: memetic-mj ablate --executor processes   # about 8 minutes on 2 cores",
    )


def add_arguments(p) -> None:
    p.add_argument("--variants", metavar="LIST", help="comma list of variants (default all)")
    p.add_argument("--runs", type=positive_int, default=100, help="independent runs per experiment (default 100)")
    p.add_argument("--seed", type=seed_arg, default=0, help="the default study's seed (default 0)")
    add_study_args(p, "the study the variants overlay (default: the paper's)")
    p.add_argument("--config", metavar="FILE.toml", help="the default's task and learner settings")
    p.add_argument(
        "--base",
        type=path_arg,
        default=Path("results/kinematic"),
        metavar="DIR",
        help="the default study's folder, reused where a variant changes nothing, trained there where it is missing "
        "(default results/kinematic)",
    )
    p.add_argument("--out", type=path_arg, default=Path("results/ablation"), metavar="DIR", help="output folder")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_exec_args(p)


def run(a) -> int:
    from memetic_mj.experiments.ablation import ablate, parse_variants

    names = parse_variants(a.variants)
    cfg = load_config(a.config)
    out, base = Path(a.out), Path(a.base)  # a --base that does not exist yet: the default study is trained there
    check_output_dir(out, "--out")
    guard_folder(out, "--out")
    check_output_dir(base, "--base")
    ctx = context(a)
    ctx = dataclasses.replace(ctx, log=progress_line("ablate"))
    preflight(ctx.ex)
    from memetic_mj.analysis.study import PAPER, load_study

    study = load_study(a.study or PAPER)
    budgets = parse_budgets(a.budget, a.trials_rl, a.trials_pop)
    result = ablate(names, a.runs, a.seed, cfg, base, out, ctx, budgets, study)
    for name in result["order"]:
        print(f"{name:24s} " + "; ".join(f"{c['id']}: {c['verdict']}" for c in result["variants"][name]["claims"]))
    print(f"-> {out}/ABLATION.md")
    return 0
