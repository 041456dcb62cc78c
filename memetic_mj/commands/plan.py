"""``memetic-mj plan``."""

from __future__ import annotations

from pathlib import Path

from memetic_mj.commands.common import (
    add_model_arg,
    add_regime_arg,
    add_study_args,
    parse_budgets,
    parse_only,
    path_arg,
    positive_int,
    regime_of,
    seed_arg,
    source_dir,
    with_model,
)
from memetic_mj.config import ConfigError
from memetic_mj.learners import load_config, with_regime
from memetic_mj.resources import check_fits
from memetic_mj.results_io import (
    check_output_file,
    write_json,
)
from memetic_mj.rig import BACKENDS

NAME = "plan"
ORDER = 70  # its place in --help


def parser_args() -> dict:
    """The keyword arguments of this command's sub-parser (help, description, epilog)."""
    return dict(
        help="what a reproduce study costs in simulated steps, and its wall time on 16, 64 and 256 cores",
        description="Project a reproduce study: each experiment's simulated steps (trials x mean trial length "
        "x substeps per decision, mean lengths per step from a finished study), the core-hours at the bench's "
        "speed per core, and the wall time on N cores with one run per chunk placed largest first. "
        "Nothing is trained.",
        epilog="example: memetic-mj plan --backend mujoco --runs 100   (then: deploy/README.md runs it on a Ray cluster)",
    )


def add_arguments(p) -> None:
    p.add_argument("--backend", choices=BACKENDS, default="mujoco", help="default mujoco")
    p.add_argument("--runs", type=positive_int, default=100)
    p.add_argument("--seed", type=seed_arg, default=0)
    add_study_args(p, "a study file (default: the paper's)")
    p.add_argument("--only", metavar="A,B", help="a comma list of the study's experiments (default: all)")
    p.add_argument(
        "--claims",
        type=path_arg,
        metavar="FILE",
        help="a reproduce claims.json: plan only the extra runs its unresolved checks need (runs_needed)",
    )
    p.add_argument("--config", metavar="FILE.toml", help="task and learner settings")
    add_model_arg(p, "--config's task.model_path, else models/truck_trailer.xml; a study's experiments may set their own")
    add_regime_arg(p)
    p.add_argument(
        "--lengths-from",
        type=path_arg,
        default=None,
        metavar="DIR",
        help="a finished study whose per-step mean trial lengths are used (default results/kinematic where it exists, "
        "else 150 steps per trial); a folder that does not exist is an error",
    )
    p.add_argument("--bench", type=path_arg, default="results/bench.json", metavar="FILE", help="bench --json output")
    p.add_argument("--rate", type=float, help="simulated steps per second on one core (instead of --bench)")
    p.add_argument("--cores", default=None, metavar="N,N", help="core counts to project (default: this machine's, 16, 64, 256)")
    p.add_argument("--json", type=path_arg, metavar="FILE", help="also write the plan as JSON")


def run(a) -> int:
    from memetic_mj.analysis.study import PAPER, load_study
    from memetic_mj.tools.plan import (
        default_cores,
        extra_runs_from_claims,
        format_plan,
        overheads_from_bench,
        plan,
        rate_from_bench,
    )

    study = load_study(a.study or PAPER)
    only = parse_only(a.only, list(study.experiments))
    budgets = parse_budgets(a.budget, a.trials_rl, a.trials_pop)
    try:
        cores = [int(c) for c in a.cores.split(",")] if a.cores is not None else default_cores()
    except ValueError:
        raise ConfigError(f"--cores takes a comma list of positive integers, got {a.cores!r}") from None
    if any(c < 1 for c in cores):
        raise ConfigError(f"--cores takes a comma list of positive integers, got {a.cores!r}")
    if a.rate is not None and not (0 < a.rate < float("inf")):
        raise ConfigError(f"--rate must be a positive number, got {a.rate}")
    if a.json:
        check_output_file(a.json, "--json", ".json")
    extra = extra_runs_from_claims(Path(a.claims), study) if a.claims else None
    rate = a.rate if a.rate is not None else rate_from_bench(Path(a.bench), a.backend)
    if a.lengths_from is not None:
        lengths = source_dir(a.lengths_from, "--lengths-from", "a finished reproduce folder")
    else:
        lengths = Path("results/kinematic") if Path("results/kinematic").is_dir() else None
    n_chunks = a.runs * len(only or study.experiments)
    check_fits(24 * n_chunks, f"planning {n_chunks:,} chunks (--runs {a.runs})", "plan fewer runs")
    cfg = with_model(with_regime(load_config(a.config), regime_of(a)), a)
    # the executor's measured overheads, from the bench file whenever there is one (also beside --rate)
    overheads = overheads_from_bench(Path(a.bench), a.backend) if Path(a.bench).is_file() else None
    p = plan(study, a.backend, a.runs, a.seed, cfg, budgets, only, lengths, rate, cores, extra, overheads)
    if extra is not None:
        p["claims"] = str(a.claims)
    print(format_plan(p))
    design = study.design.on(a.backend) if study.design is not None else None
    if design is not None:  # a sequential design: its first look, and its most (every run to its budget), against the cap
        looks, cap = design
        first = plan(study, a.backend, looks[0], a.seed, cfg, budgets, only, lengths, rate, cores, None, overheads)
        most = plan(study, a.backend, looks[-1], a.seed, cfg, budgets, only, lengths, rate, cores, None, overheads)
        p["design"] = {
            "looks": list(looks),
            "cap_core_hours": cap,
            "first_look_core_hours": first["core_hours"],
            "max_core_hours": most["core_hours"],
            "max_within_cap_core_hours": min(most["core_hours"], cap),
        }
        print(
            f"sequential design (looks {list(looks)}): the first look costs {first['core_hours']:.2f} core-hours; every "
            f"experiment to the last look at its full budget {most['core_hours']:.2f}; the cap stops it at {cap:g}. What it "
            "spends between depends on how soon its checks are decided (each later look trains only the open ones)."
        )
    if a.json:
        write_json(Path(a.json), p)
    return 0
