"""``memetic-mj reproduce``."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from memetic_mj.commands.common import (
    add_exec_args,
    add_model_arg,
    add_regime_arg,
    add_study_args,
    add_track_arg,
    context,
    parse_budgets,
    parse_only,
    path_arg,
    positive_int,
    progress_line,
    regime_of,
    seed_arg,
    with_model,
)
from memetic_mj.config import ConfigError
from memetic_mj.learners import load_config, with_regime
from memetic_mj.results_io import (
    check_output_dir,
    guard_folder,
)
from memetic_mj.rig import BACKENDS, DEFAULT_BACKEND

NAME = "reproduce"
ORDER = 20  # its place in --help


def parser_args() -> dict:
    """The keyword arguments of this command's sub-parser (help, description, epilog)."""
    return dict(
        help="run a study (default: the paper's) and report which of its claims hold",
        description="Run every experiment of a study file (default: the paper's, memetic_mj/studies/paper.toml: RL, "
        "the GA with 1-, 5- and 10-trial fitness, memetic learning, SARSA and the asynchronous variants; each R runs, "
        "vectorized), then write its figures (PNG + CSV), claims.json and CLAIMS.md to --out. Every claim gets one "
        "of four verdicts: holds, contradicted, not resolved (with the runs that would resolve it) or not evaluated. "
        "Experiments whose sub-folder already holds complete results are loaded instead of rerun.",
        epilog="examples:\n  memetic-mj reproduce --backend kinematic --runs 100 --executor processes   # the paper, "
        "minutes on 2 cores\n  memetic-mj reproduce --study my_study.toml --runs 10 --out runs/mine   # your own study "
        "(docs/tutorials/own-study.md)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def add_arguments(p) -> None:
    add_study_args(p, "a study file (default: the paper's)")
    p.add_argument("--backend", choices=BACKENDS, default=DEFAULT_BACKEND, help=f"simulator (default {DEFAULT_BACKEND})")
    p.add_argument("--runs", type=positive_int, default=100, help="independent runs per experiment (default 100)")
    p.add_argument("--seed", type=seed_arg, default=0, help="each experiment's seed is SEED plus its own (study file)")
    p.add_argument(
        "--only",
        metavar="LIST",
        help="comma list of the study's experiments to run (default all); claims needing a missing one are 'not evaluated'",
    )
    p.add_argument("--config", metavar="FILE.toml", help="task and learner settings")
    add_model_arg(p, "--config's task.model_path, else models/truck_trailer.xml; a study's experiments may set their own")
    add_regime_arg(p, " (every experiment; a study's experiments may set their own in config.regime)")
    p.add_argument("--out", type=path_arg, metavar="DIR", help="output folder (default results/<backend>)")
    p.add_argument(
        "--looks",
        type=positive_int,
        metavar="N",
        help="a study with a sequential design ([design]): run at most N of its looks in this call (default: all, "
        "up to its cap); the same command goes on from there. Such a study takes its runs from the design, not --runs",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_exec_args(p)
    add_track_arg(p)


def run(a) -> int:
    from memetic_mj.analysis.study import PAPER, load_study
    from memetic_mj.experiments.reproduce import budget_floor, experiment_specs, reproduce

    study = load_study(a.study or PAPER)
    cfg = with_model(with_regime(load_config(a.config), regime_of(a)), a)
    out = (
        Path(a.out) if a.out else (Path("results") / a.backend if a.study is None else Path("runs") / f"{study.name}-{a.backend}")
    )
    budgets = parse_budgets(a.budget, a.trials_rl, a.trials_pop)
    if study.design is not None and study.design.on(a.backend) is not None:
        return _reproduce_design(a, study, cfg, out, budgets)
    if a.looks is not None:
        raise ConfigError(f"--looks needs a study with a sequential design for the {a.backend} backend ({study.path} has none)")
    only = parse_only(a.only, list(study.experiments))
    specs = experiment_specs(study, a.backend, a.runs, a.seed, cfg, budgets)
    for budget, floor in budget_floor(study, {k: v for k, v in specs.items() if not only or k in only}).items():
        value = study.budget(budget, a.backend, budgets)
        if value < floor:
            flag = "--" + budget.replace("_", "-")
            where = (
                flag
                if getattr(a, budget, None) is not None
                else f"--budget {budget}"
                if budget in budgets
                else f"{study.path}: budgets.{budget}"
            )
            raise ConfigError(f"{where} must be at least {floor} (one step of every experiment), got {value}")
    check_output_dir(out, "--out")
    guard_folder(out, "--out")
    ctx = context(a)
    ctx = dataclasses.replace(ctx, log=progress_line("reproduce"))
    claims = reproduce(a.backend, a.runs, out, a.seed, cfg, budgets, ctx=ctx, only=only, study=study)
    for c in claims:
        extra = f" (runs needed: {c['runs_needed']})" if c.get("runs_needed") else ""
        print(f"claim {c['id']} ({c['figure']}): {c['verdict']}{extra} - {c['claim']}")
    print(f"-> {out}/CLAIMS.md")
    return 0


def _reproduce_design(a, study, cfg, out: Path, budgets: dict) -> int:
    """``reproduce`` of a study with a sequential design: look by look (memetic_mj.experiments.sequential)."""
    from memetic_mj.experiments.sequential import run_design, write_design_report

    if budgets or a.only:
        raise ConfigError("a sequential design's budgets and experiments are its study file's: drop --budget / --only")
    check_output_dir(out, "--out")
    guard_folder(out, "--out")
    ctx = dataclasses.replace(context(a), log=progress_line("reproduce"))
    state = run_design(study, a.backend, out, ctx, a.seed, cfg, a.looks)
    claims = write_design_report(study, a.backend, out, state)
    for c in claims:
        print(f"claim {c['id']} ({c['figure']}): {c['verdict']} - {c['claim']}")
    print(f"{state['status']} after look {state['look']} -> {out}/CLAIMS.md")
    return 0
