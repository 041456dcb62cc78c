"""``memetic-mj bench``."""

from __future__ import annotations

from pathlib import Path

from memetic_mj.commands.common import (
    path_arg,
    progress_line,
)
from memetic_mj.results_io import (
    check_output_file,
)

NAME = "bench"
ORDER = 80  # its place in --help


def parser_args() -> dict:
    """The keyword arguments of this command's sub-parser (help, description, epilog)."""
    return dict(
        help="measure the project's performance figures on this machine",
        description="Kinematic robot-steps/s at N=5,000; MuJoCo closed-loop vs open-loop Batch.step vs a dm-control "
        "env.step loop (1 and 2 threads); trials/s per learner and backend; the processes executor's speed-up; "
        "memory of a 5,000-rig MuJoCo batch. Takes a few minutes.",
    )


def add_arguments(p) -> None:
    p.add_argument("--json", type=path_arg, metavar="FILE", help="also write the numbers as JSON")
    p.add_argument("--quick", action="store_true", help="smaller measurements (a smoke test, not for quoting)")


def run(a) -> int:
    from memetic_mj.learners import Config
    from memetic_mj.report import Report
    from memetic_mj.tools.bench import format_table, run_bench

    if a.json:
        check_output_file(a.json, "--json")
    r = run_bench(Config().validate(), quick=a.quick, log=progress_line("bench"))
    print(format_table(r))
    if a.json:
        Report(data=r, json=Path(a.json).name).write(Path(a.json).parent)
    return 0
