"""``memetic-mj transfer``."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from memetic_mj.commands.common import (
    add_exec_args,
    add_model_arg,
    context,
    path_arg,
    positive_int,
    progress_line,
    seed_arg,
    source_dir,
)
from memetic_mj.experiments.execution import preflight
from memetic_mj.results_io import (
    check_output_dir,
    check_output_file,
    guard_command_folder,
    guard_folder,
)

NAME = "transfer"
ORDER = 90  # its place in --help


def parser_args() -> dict:
    """The keyword arguments of this command's sub-parser (help, description, epilog)."""
    return dict(
        help="drive saved policies on the MuJoCo rig across physics regimes, against the kinematic model",
        description="Each run's best table of each source experiment, on the MuJoCo rig in every regime of a grid "
        "(one setting at a time from the nominal rig) and on the kinematic model, from the same start states: the "
        "success with its 95%% interval over runs, the drop from kinematic, and per source and setting the boundary "
        "(the first value where success falls more than 5 pp below kinematic). Writes transfer.json, TRANSFER.md, "
        "transfer.csv and transfer.png; chunked and resumable like reproduce.",
        epilog="examples:\n  memetic-mj transfer results/kinematic --executor processes   # every learner, the default grid\n"
        "  memetic-mj transfer results/kinematic/rl --values 'friction=1,0.5,0.2;speed_mps=1,2' --starts 200 --out runs/t",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def add_arguments(p) -> None:
    p.add_argument(
        "folders",
        nargs="+",
        type=path_arg,
        metavar="DIR",
        help="experiment folders, or reproduce folders (each experiment in it)",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--grid", type=path_arg, metavar="FILE.toml", help="a [grid] table: setting = [values, mild to harsh]")
    g.add_argument(
        "--values",
        metavar="K=V,V;K=V",
        help="the grid on the command line (default: friction=1,0.6,0.3,0.15;speed_mps=0.75,1,1.5,2;payload_kg=10,25,50,100)",
    )
    p.add_argument(
        "--starts", type=positive_int, default=100, help="start states per table, shared by every table and regime (default 100)"
    )
    p.add_argument("--seed", type=seed_arg, default=0, help="seed of the start states")
    add_model_arg(p, "the one each source's config.json names")
    p.add_argument(
        "--out", type=path_arg, default="results/transfer", metavar="DIR", help="output folder (default results/transfer)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--plan",
        action="store_true",
        help="only project the grid's cost (core-hours, wall time on 1, this machine's and 16-256 cores) from --bench",
    )
    p.add_argument(
        "--bench", type=path_arg, default="results/bench.json", metavar="FILE", help="bench --json output (with --plan)"
    )
    add_exec_args(p)


def run(a) -> int:
    from memetic_mj.experiments.transfer import DEFAULT_GRID, TRANSFER_FILES, check_grid, parse_grid, read_grid, transfer

    grid = read_grid(a.grid) if a.grid else parse_grid(a.values) if a.values is not None else check_grid(DEFAULT_GRID, "grid")
    out = check_output_dir(a.out, "--out")
    guard_folder(out, "--out")
    guard_command_folder(out, "transfer")
    for name in TRANSFER_FILES:
        check_output_file(out / name, "--out")
    for f in a.folders:
        source_dir(f, "transfer", "an experiment or reproduce folder")
    if a.plan:
        from memetic_mj.tools.plan import default_cores, plan_transfer

        p = plan_transfer(a.folders, grid, a.starts, a.chunk_runs or 10, Path(a.bench), [1, *default_cores()], a.model)
        print(f"transfer grid: {p['jobs']} jobs, {p['trials']:,} trials; mean trial steps {p['mean_trial_steps']}")
        print(f"{p['core_hours']:.2f} core-hours; " + "; ".join(f"on {c} cores {h:.2f} h" for c, h in p["wall_h"].items()))
        if p["overheads"] is None:
            print(f"overheads: not counted ({a.bench} does not hold the executor's measured overheads)")
        return 0
    ctx = context(a)
    ex = ctx.ex if ctx.ex.chunk_runs else dataclasses.replace(ctx.ex, chunk_runs=10)  # resumable in small pieces
    preflight(ctx.ex)
    summary = transfer(a.folders, grid, a.starts, a.seed, out, ex, ctx.bar, progress_line("transfer"), a.model)
    for b in summary["boundaries"]:
        where = "none within the grid" if b["boundary"] is None else f"{b['boundary']:g} (drop {b['drop_pp']:+.1f} pp)"
        print(f"{b['source']:>14s} {b['parameter']:>16s}: {where}")
    print(f"-> {out}/TRANSFER.md")
    return 0
