"""``memetic-mj validate``."""

from __future__ import annotations

from memetic_mj.commands.common import (
    add_model_arg,
    add_regime_arg,
    at_least,
    path_arg,
    positive_int,
    progress_line,
    regime_of,
    seed_arg,
    source_dir,
    with_model,
)
from memetic_mj.config import ConfigError
from memetic_mj.learners import load_config, with_regime
from memetic_mj.resources import check_fits
from memetic_mj.results_io import (
    check_output_dir,
    check_output_file,
    guard_command_folder,
    guard_folder,
)

STUDIES = ("results/kinematic", "results/mujoco")  # validate --learning's default --studies

NAME = "validate"
ORDER = 100  # its place in --help


def parser_args() -> dict:
    """The keyword arguments of this command's sub-parser (help, description, epilog)."""
    return dict(
        help="hold the MuJoCo rig against the kinematic model and report how far apart they are",
        description="Compare the MuJoCo backend with the kinematic baseline: angle and position errors after "
        "a short horizon from states sampled in closed-loop trials, and success-rate agreement of random and "
        "learned tables on shared start states. Writes validation.json, VALIDATION.md (every number against "
        "its bound) and plots to --out.",
    )


def add_arguments(p) -> None:
    p.add_argument(
        "--out", type=path_arg, metavar="DIR", default="results/validation", help="output folder (default results/validation)"
    )
    p.add_argument("--config", metavar="FILE.toml", help="task settings")
    add_model_arg(p, "--config's task.model_path, else models/truck_trailer.xml")
    add_regime_arg(p, " (the rig in it is held against the kinematic model; only the speed changes the latter)")
    p.add_argument("--seed", type=seed_arg, default=0)
    p.add_argument("--states", type=at_least(200), default=256, help="closed-loop states for the horizon test (>= 200)")
    p.add_argument("--tables", type=at_least(10), default=12, help="policy tables for the success test (>= 10)")
    p.add_argument("--starts", type=at_least(500), default=600, help="shared start states per table (>= 500)")
    p.add_argument(
        "--learning",
        action="store_true",
        help="also compare RL learning curves on both backends (long): their runs are two experiments, "
        "--out/learning/kinematic and --out/learning/mujoco, resumed from their chunks after an interruption and "
        "loaded when complete",
    )
    p.add_argument("--learning-runs", type=positive_int, default=20)
    p.add_argument("--learning-trials", type=positive_int, default=1000)
    p.add_argument(
        "--studies",
        nargs=2,
        metavar=("KIN_DIR", "MJ_DIR"),
        help="with --learning: a kinematic and a MuJoCo reproduce folder whose every learner's curves are tested "
        "for equivalence (TOST, margin 5 pp) at the claims' positions (default results/kinematic results/mujoco)",
    )
    p.add_argument(
        "--sweep",
        action="store_true",
        help="also sweep the physics settings (timestep, wheel armature, drive servo): cost per control step vs "
        "fidelity, into physics_sweep.csv and physics_frontier.png (about 2 min per variant)",
    )
    p.add_argument("--threads", type=positive_int, help="MuJoCo batch threads (default: all cores)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(a) -> int:
    from memetic_mj.experiments.equivalence import check_studies
    from memetic_mj.experiments.validation import VALIDATION_FILES, ValidationConfig, memory_bytes, validate

    cfg = with_model(with_regime(load_config(a.config), regime_of(a)), a)
    vc = ValidationConfig(
        seed=a.seed,
        n_states=a.states,
        n_tables=a.tables,
        n_starts=a.starts,
        learning=a.learning,
        learning_runs=a.learning_runs,
        learning_trials=a.learning_trials,
        threads=a.threads,
        studies=tuple(a.studies or STUDIES) if a.learning else None,
        sweep=a.sweep,
    )
    if a.studies and not a.learning:
        raise ConfigError("--studies compares learning curves: it needs --learning")
    if vc.studies:
        for d in vc.studies:
            source_dir(d, "--studies", "a reproduce folder (run reproduce for both backends first)")
        check_studies(*vc.studies)
    out = check_output_dir(a.out, "--out")
    guard_folder(out, "--out")
    guard_command_folder(out, "validate")
    for name in VALIDATION_FILES:  # each target checked before minutes of simulation
        check_output_file(out / name, "--out")
    check_fits(
        memory_bytes(vc, cfg),
        f"validate ({vc.n_states} states, {vc.n_tables} tables x {vc.n_starts} starts)",
        "use fewer --states, --tables or --starts",
    )
    from memetic_mj.experiments.context import StageBar
    from memetic_mj.experiments.physics_sweep import SWEEP

    stages = 3 + vc.learning + (len(SWEEP) if vc.sweep else 0) + bool(vc.learning and vc.studies)
    with StageBar(stages, "validate", progress_line("validate"), None if not a.no_progress else False) as bar:
        r = validate(cfg, out, vc, progress=bar)
    keys = [k for k in r if k.startswith(("horizon_", "success_rate_diff", "rl_curve_diff"))]
    print("\n".join(f"{k} = {r[k]:.4g}" for k in keys))
    print(f"-> {out}/validation.json")
    return 0
