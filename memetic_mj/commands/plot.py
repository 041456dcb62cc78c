"""``memetic-mj plot``."""

from __future__ import annotations

from pathlib import Path

from memetic_mj.commands.common import (
    path_arg,
)
from memetic_mj.results_io import (
    check_output_file,
)

NAME = "plot"
ORDER = 50  # its place in --help


def parser_args() -> dict:
    """The keyword arguments of this command's sub-parser (help, description, epilog)."""
    return dict(
        help="overlay the learning curves of experiment folders (yours beside ours)",
        description="Overlay the curve.csv of each experiment folder, each with its 95%% CI band, on one axis. The "
        "legend names each folder's learner and backend (from config.json) and the settings that differ between the "
        "folders. The CSV behind the figure is written beside it (same name, .csv).",
        epilog="example: memetic-mj plot results/kinematic/rl results/kinematic/sarsa runs/mine --x total_trials "
        "--out compare.png",
    )


def add_arguments(p) -> None:
    p.add_argument("folders", nargs="+", metavar="DIR", help="experiment folders (each with config.json and curve.csv)")
    p.add_argument(
        "--x",
        default="trials_per_robot",
        choices=("trials_per_robot", "total_trials", "generation", "fleet_time_s"),
        help="the x axis (default trials_per_robot; generation only for generational learners; fleet_time_s: "
        "success of the trials ending in each 150 s of simulated fleet time, from curve_time.csv)",
    )
    p.add_argument("--out", type=path_arg, default="comparison.png", metavar="F.png", help="the figure (default comparison.png)")


def run(a) -> int:
    from memetic_mj.tools.plot import plot_experiments

    out = check_output_file(a.out, "--out", ".png")
    check_output_file(out.with_suffix(".csv"), "--out (its table)")
    rows = plot_experiments([Path(f) for f in a.folders], a.x, out)
    print(f"{len(a.folders)} curves, {len(rows)} points -> {out} and {out.with_suffix('.csv')}")
    return 0
