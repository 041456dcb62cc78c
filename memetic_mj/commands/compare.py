"""``memetic-mj compare``."""

from __future__ import annotations

from pathlib import Path

from memetic_mj.commands.common import (
    path_arg,
)
from memetic_mj.results_io import (
    check_output_file,
)

NAME = "compare"
ORDER = 60  # its place in --help


def parser_args() -> dict:
    """The keyword arguments of this command's sub-parser (help, description, epilog)."""
    return dict(
        help="the claims of two reproduce folders side by side (e.g. kinematic beside MuJoCo)",
        description="Read the claims.json of two reproduce folders and write one Markdown report: a table of "
        "both studies' verdicts, then every comparison of each claim with its numbers in both (means and p, "
        "or the difference and its 90%% CI), and the waiting fractions. Nothing is recomputed.",
        epilog="example: memetic-mj compare results/kinematic results/mujoco --out results/mujoco/COMPARISON.md",
    )


def add_arguments(p) -> None:
    p.add_argument("a", type=path_arg, metavar="DIR_A", help="a reproduce folder (with claims.json)")
    p.add_argument("b", type=path_arg, metavar="DIR_B", help="another reproduce folder")
    p.add_argument("--out", type=path_arg, metavar="FILE.md", help="write the report here (default: print it)")


def run(a) -> int:
    from memetic_mj.results_io import atomic_write_bytes
    from memetic_mj.tools.compare import compare

    out = check_output_file(a.out, "--out", ".md") if a.out else None
    text = compare(Path(a.a), Path(a.b))
    if out is None:
        print(text, end="")
        return 0
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, text.encode())
    print(f"claims of {a.a} and {a.b} side by side -> {out}")
    return 0
