"""``memetic-mj train``."""

from __future__ import annotations

import argparse
from pathlib import Path

from memetic_mj.commands.common import (
    add_exec_args,
    add_learner_options,
    add_model_arg,
    add_regime_arg,
    add_track_arg,
    context,
    learner_options,
    path_arg,
    positive_int,
    regime_of,
    seed_arg,
    with_model,
)
from memetic_mj.config import TASK_SECTIONS, ConfigError
from memetic_mj.learners import REGISTRY, load_config, with_options, with_regime
from memetic_mj.rig import BACKENDS, DEFAULT_BACKEND

EPILOG_TRAIN = """\
examples:
  memetic-mj train rl --runs 100 --trials 1000 --seed 0 --out results/kinematic/rl
  memetic-mj train rl --config my_task.toml --runs 10 --trials 200
  memetic-mj train rl --backend mujoco --regime friction=0.4,payload_kg=20 --runs 10 --trials 1000

Rerunning the same command after an interruption resumes from the finished chunks in DIR/chunks;
the same seed and config give byte-identical results whatever the executor, workers or chunks.

The TOML file may hold the sections {sections}; every key is optional and unknown keys are
errors (every key: docs/reference/config.md). The output folder receives config.json, curve.csv,
runs.npz, policies.npz and curve.png.

learners:
{learners}
"""

NAME = "train"
ORDER = 10  # its place in --help


def parser_args() -> dict:
    """The keyword arguments of this command's sub-parser (help, description, epilog)."""
    return dict(
        help="train one learner over many independent runs and write its learning curve",
        description="Train one learner for R independent runs (vectorized together) and write "
        "config.json, curve.csv, runs.npz, policies.npz and curve.png to --out.",
        epilog=EPILOG_TRAIN.format(
            sections=", ".join(
                f"[{k}]" for k in ("task", *TASK_SECTIONS, *dict.fromkeys(s for lr in REGISTRY.values() for s in lr.sections))
            ),
            learners="\n".join(f"  {n:<8} {lr.title} (default --trials {lr.default_trials})" for n, lr in REGISTRY.items()),
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def add_arguments(p) -> None:
    p.add_argument(
        "learner", metavar="LEARNER", help=f"which learner: {', '.join(REGISTRY)} (see 'learners' below; plug-ins included)"
    )
    p.add_argument("--backend", choices=BACKENDS, default=DEFAULT_BACKEND, help=f"simulator (default {DEFAULT_BACKEND})")
    p.add_argument("--runs", type=positive_int, default=100, help="independent runs (default 100, as in the paper)")
    p.add_argument(
        "--trials",
        type=positive_int,
        default=None,
        help="trials per robot (default: the learner's, listed below); a step of k trials runs trials // k times",
    )
    add_learner_options(p)
    p.add_argument("--seed", type=seed_arg, default=0, help="experiment seed; run i uses SeedSequence(seed).spawn(runs)[i]")
    p.add_argument("--config", metavar="FILE.toml", help="task and learner settings (every key: docs/reference/config.md)")
    add_model_arg(p, "--config's task.model_path, else models/truck_trailer.xml")
    add_regime_arg(p)
    p.add_argument(
        "--init-from",
        type=path_arg,
        metavar="DIR",
        help="warm start: run r starts from run r of this finished experiment (RL and SARSA from its table or action "
        "values, GA and memetic learning from its population); e.g. a kinematic result trained on further on MuJoCo",
    )
    p.add_argument("--out", type=path_arg, metavar="DIR", help="output folder (default runs/<learner>-<backend>-seed<S>)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_exec_args(p)
    add_track_arg(p)


def run(a) -> int:
    from memetic_mj.experiments.experiment import train
    from memetic_mj.experiments.spec import ExperimentSpec
    from memetic_mj.learners import get_learner

    learner = get_learner(a.learner)
    try:
        cfg = with_options(load_config(a.config), learner, **{opt: getattr(a, opt) for opt in learner_options()})
    except ConfigError as exc:
        raise ConfigError(f"--{exc}" if "does not apply" in str(exc) else str(exc)) from None
    cfg = with_model(with_regime(cfg, regime_of(a)), a)
    trials = a.trials if a.trials is not None else learner.default_trials
    spec = ExperimentSpec(a.learner, a.backend, a.runs, trials, a.seed, cfg, init_from=a.init_from)
    out = Path(a.out) if a.out else Path("runs") / f"{a.learner}-{a.backend}-seed{a.seed}"
    if a.init_from is not None and Path(a.init_from).resolve() == out.resolve():
        raise ConfigError("--init-from and --out name the same folder: a warm start cannot overwrite its source")
    rows = train(spec, out, context(a))
    best = max(rows, key=lambda r: r["success_rate"])
    print(
        f"{a.learner}/{a.backend}: {a.runs} runs x {trials} trials per robot -> {out}/ ; final success "
        f"{rows[-1]['success_rate']:.3f} (best {best['success_rate']:.3f} at trial {best['trials_per_robot']})"
    )
    return 0
