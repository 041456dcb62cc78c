"""The ``memetic-mj`` command line.

Every bad input (unknown learner or backend, non-positive budgets, a bad TOML, an output folder
that holds another experiment, ...) ends with one line ``memetic-mj: error: ...`` and exit code 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import threading
from pathlib import Path

from memetic_mj import __version__
from memetic_mj.config import ConfigError
from memetic_mj.experiments.ablation import VARIANTS
from memetic_mj.experiments.context import EXECUTORS, ExecConfig, RunContext
from memetic_mj.gl import GL_HELP
from memetic_mj.learners import REGISTRY, load_config, with_options, with_regime
from memetic_mj.resources import check_fits
from memetic_mj.results_io import check_output_dir, check_output_file, guard_folder, reset_guard, write_json
from memetic_mj.rig import BACKENDS, DEFAULT_BACKEND

STUDIES = ("results/kinematic", "results/mujoco")  # validate --learning's default --studies

EPILOG_TRAIN = """\
examples:
  memetic-mj train rl --runs 100 --trials 1000 --seed 0 --out results/kinematic/rl
  memetic-mj train rl --config my_task.toml --runs 10 --trials 200
  memetic-mj train rl --backend mujoco --regime friction=0.4,payload_kg=20 --runs 10 --trials 1000

Rerunning the same command after an interruption resumes from the finished chunks in DIR/chunks;
the same seed and config give byte-identical results whatever the executor, workers or chunks.

The TOML file may hold the sections {sections}; every key is optional and unknown keys are
errors (every key: the config reference of the docs site, `make docs`). The output folder receives config.json, curve.csv,
runs.npz, policies.npz and curve.png.

learners:
{learners}
"""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        self.exit(2, f"memetic-mj: error: {message}\n")


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got '{text}'") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def _at_least(lo: int):
    """An argparse type: an integer >= lo."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got '{text}'") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be at least {lo}, got {v}")
        return v

    return parse


def _path(text: str) -> str:
    """An argparse type: a path, not empty."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got '{text}'") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {v}")
    return v


def _source_dir(path, flag: str, what: str) -> Path:
    """A folder the command reads: one that does not exist is an error, never a default."""
    p = Path(path)
    if p.is_file():
        raise ConfigError(f"{flag} {path} is a file, not {what}")
    if not p.is_dir():
        raise ConfigError(f"{flag} {path}: no such folder (expected {what})")
    return p


REGIME_HELP = (
    "physics regime of the MuJoCo rig, KEY=VALUE[,KEY=VALUE]: friction (sliding mu, model 1.5), speed_mps "
    "(backing speed; the kinematic backend honours it), payload_kg (on the trailer bed), tyre_timeconst_s (contact "
    "softness, model 0.02 s), steer_rate_radps (steering servo's top speed); e.g. friction=0.4,payload_kg=20. "
    "Default: the model as it is. Joins a config file's [regime]"
)


def _add_regime_arg(p, extra: str = "") -> None:
    p.add_argument("--regime", metavar="K=V,...", help=REGIME_HELP + extra)


def _regime(a):
    """The command line's --regime as a Regime (None when not given); bad text is one line."""
    from memetic_mj.config import Regime

    return None if getattr(a, "regime", None) is None else Regime.parse(a.regime)


def _add_model_arg(p, default: str) -> None:
    p.add_argument(
        "--model",
        metavar="FILE.xml",
        help=f"the MJCF rig to run on: a path, or a name inside the bundled models/ (default: {default}); e.g. "
        "rig_12p5ms/truck_trailer.xml, the 12.5 ms rig the regimes, fleets_rig and transfer studies ran on",
    )


def _with_model(cfg, a):
    """``cfg`` with the command line's --model as its task's rig (unchanged without one; a missing
    file is one line)."""
    if getattr(a, "model", None) is None:
        return cfg
    return dataclasses.replace(cfg, task=cfg.task.with_model(a.model))


def _add_exec_args(p) -> None:
    g = p.add_argument_group("execution (never changes the results)")
    g.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="local",
        help="local: this process; processes: worker processes; ray: a Ray cluster (pip install 'memetic-mj[ray]')",
    )
    g.add_argument("--workers", type=_positive_int, help="worker processes / concurrent Ray tasks (default: CPU count)")
    g.add_argument(
        "--chunk-runs",
        type=_positive_int,
        metavar="C",
        help="runs per chunk, the unit of work and of checkpoints (default: local all runs, else runs / workers)",
    )
    g.add_argument("--ray-address", metavar="HOST:PORT", help="an existing Ray cluster (default: start a local one)")
    g.add_argument("--threads", type=_positive_int, help="MuJoCo batch threads per chunk (default: all cores; 1 per worker)")
    g.add_argument(
        "--pool-size",
        type=_positive_int,
        metavar="N",
        help="rig slots of the streaming trials engine (default: every run's step at once)",
    )


def learner_options() -> dict[str, tuple[type, str, tuple | None]]:
    """Every learner's command-line options (``Learner.options``, plug-ins included): option ->
    (type, help, choices), the type and choices from the params field of the first learner that
    takes it, the help from that field's docstring and the settings it sets."""
    import dataclasses as dc

    from memetic_mj.config import field_docs
    from memetic_mj.learners import SECTIONS

    first: dict[str, tuple[type, str, tuple | None]] = {}
    sets: dict[str, list[str]] = {}
    for lrn in REGISTRY.values():
        for opt, (section, key) in lrn.options.items():
            sets.setdefault(opt, [])
            if f"{section}.{key}" not in sets[opt]:
                sets[opt].append(f"{section}.{key}")
            if opt not in first:
                f = {x.name: x for x in dc.fields(SECTIONS[section])}[key]
                first[opt] = (type(f.default), field_docs(SECTIONS[section]).get(key, ""), f.metadata.get("choices"))
    return {o: (t, f"{doc} (sets {', '.join(sets[o])})".strip(), c) for o, (t, doc, c) in first.items()}


def _add_learner_options(p) -> None:
    g = p.add_argument_group(
        "learner options (from each learner's Learner.options; an option a learner does not take is an error)"
    )
    for opt, (typ, help_text, choices) in learner_options().items():
        kind = {int: _positive_int, float: float, str: str}.get(typ, str)
        if typ is bool:
            g.add_argument("--" + opt.replace("_", "-"), dest=opt, action="store_true", default=None, help=help_text)
        else:
            g.add_argument("--" + opt.replace("_", "-"), dest=opt, type=kind, choices=choices, default=None, help=help_text)


def _add_study_args(p, study_help: str) -> None:
    """--study and the budgets (--budget NAME=N and the paper's --trials-rl / --trials-pop)."""
    p.add_argument("--study", type=_path, metavar="FILE.toml", help=study_help)
    p.add_argument(
        "--budget",
        action="append",
        metavar="NAME=N",
        help="trials per robot of one of the study's budgets, for every backend (repeatable; default: the study file's)",
    )
    p.add_argument("--trials-rl", type=_positive_int, help="the paper's study: --budget trials_rl=N (default 1000)")
    p.add_argument("--trials-pop", type=_positive_int, help="the paper's study: --budget trials_pop=N (default 500; MuJoCo 400)")


def progress_line(prefix: str):
    """A logger of progress lines, on stdout: stderr holds nothing but the one error line of a
    command that fails (progress bars, on a terminal only, are erased when they close)."""

    def log(msg: str) -> None:
        with _LOG_LOCK:  # whole lines: experiments log from threads at once (reproduce)
            sys.stdout.write(f"{prefix}: {msg}\n")
            sys.stdout.flush()

    return log


_LOG_LOCK = threading.Lock()


def _context(a) -> RunContext:
    from memetic_mj.tracking import parse_track

    ex = ExecConfig(a.executor, a.workers, a.chunk_runs, a.ray_address, a.threads, a.pool_size)
    track = parse_track(getattr(a, "track", None))
    return RunContext(ex, progress=False if a.no_progress else None, log=progress_line("memetic-mj"), track=track).validate()


def _add_track_arg(p) -> None:
    p.add_argument(
        "--track",
        metavar="KIND:WHERE",
        help="also log the config, every curve point and the plots to a tracker: tensorboard:DIR (pip install "
        "'memetic-mj[tensorboard]'; view with tensorboard --logdir DIR) or mlflow:URI, e.g. mlflow:sqlite:///mlflow.db "
        "(pip install 'memetic-mj[mlflow]'); never changes the results, and a resumed run continues its tracked run",
    )


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="memetic-mj",
        description="Memetic learning, a genetic algorithm and eligibility-trace RL learning to back a "
        "truck with a hinged trailer (after Hougen et al.), on MuJoCo physics or a kinematic model.",
        epilog="Run 'memetic-mj COMMAND --help' for a command's options.",
    )
    p.add_argument("--version", action="version", version=f"memetic-mj {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)

    t = sub.add_parser(
        "train",
        help="train one learner over many independent runs and write its learning curve",
        description="Train one learner for R independent runs (vectorized together) and write "
        "config.json, curve.csv, runs.npz, policies.npz and curve.png to --out.",
        epilog=EPILOG_TRAIN.format(
            sections=", ".join(
                f"[{k}]" for k in ("task", "regime", "fleet", *dict.fromkeys(s for lr in REGISTRY.values() for s in lr.sections))
            ),
            learners="\n".join(f"  {n:<8} {lr.title} (default --trials {lr.default_trials})" for n, lr in REGISTRY.items()),
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    t.add_argument(
        "learner", metavar="LEARNER", help=f"which learner: {', '.join(REGISTRY)} (see 'learners' below; plug-ins included)"
    )
    t.add_argument("--backend", choices=BACKENDS, default=DEFAULT_BACKEND, help=f"simulator (default {DEFAULT_BACKEND})")
    t.add_argument("--runs", type=_positive_int, default=100, help="independent runs (default 100, as in the paper)")
    t.add_argument(
        "--trials",
        type=_positive_int,
        default=None,
        help="trials per robot (default: the learner's, listed below); a step of k trials runs trials // k times",
    )
    _add_learner_options(t)
    t.add_argument("--seed", type=_seed, default=0, help="experiment seed; run i uses SeedSequence(seed).spawn(runs)[i]")
    t.add_argument("--config", metavar="FILE.toml", help="task and learner settings (every key: the docs' config reference)")
    _add_model_arg(t, "--config's task.model_path, else models/truck_trailer.xml")
    _add_regime_arg(t)
    t.add_argument(
        "--init-from",
        type=_path,
        metavar="DIR",
        help="warm start: run r starts from run r of this finished experiment (RL and SARSA from its table or action "
        "values, GA and memetic learning from its population); e.g. a kinematic result trained on further on MuJoCo",
    )
    t.add_argument("--out", type=_path, metavar="DIR", help="output folder (default runs/<learner>-<backend>-seed<S>)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_exec_args(t)
    _add_track_arg(t)

    r = sub.add_parser(
        "reproduce",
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
    _add_study_args(r, "a study file (default: the paper's)")
    r.add_argument("--backend", choices=BACKENDS, default=DEFAULT_BACKEND, help=f"simulator (default {DEFAULT_BACKEND})")
    r.add_argument("--runs", type=_positive_int, default=100, help="independent runs per experiment (default 100)")
    r.add_argument("--seed", type=_seed, default=0, help="each experiment's seed is SEED plus its own (study file)")
    r.add_argument(
        "--only",
        metavar="LIST",
        help="comma list of the study's experiments to run (default all); claims needing a missing one are 'not evaluated'",
    )
    r.add_argument("--config", metavar="FILE.toml", help="task and learner settings")
    _add_model_arg(r, "--config's task.model_path, else models/truck_trailer.xml; a study's experiments may set their own")
    _add_regime_arg(r, " (every experiment; a study's experiments may set their own in config.regime)")
    r.add_argument("--out", type=_path, metavar="DIR", help="output folder (default results/<backend>)")
    r.add_argument(
        "--looks",
        type=_positive_int,
        metavar="N",
        help="a study with a sequential design ([design]): run at most N of its looks in this call (default: all, "
        "up to its cap); the same command goes on from there. Such a study takes its runs from the design, not --runs",
    )
    r.add_argument("--no-progress", action="store_true", help="no progress bars")
    _add_exec_args(r)
    _add_track_arg(r)

    ab = sub.add_parser(
        "ablate",
        help="rerun the claims under other readings of the paper's open points, side by side",
        description="For each variant (a reading of a point the paper leaves open), rerun the claim "
        "experiments it affects at --runs runs on the kinematic backend, load the rest from the default "
        "study (--base), and tabulate every claim's verdict and key numbers next to the default: "
        "ablation.json, ABLATION.md and ablation.png in --out. Variants: "
        + "; ".join(f"{k}: {v.title}" for k, v in VARIANTS.items() if k != "default"),
        epilog="example: memetic-mj ablate --executor processes   # about 8 minutes on 2 cores",
    )
    ab.add_argument("--variants", metavar="LIST", help="comma list of variants (default all)")
    ab.add_argument("--runs", type=_positive_int, default=100, help="independent runs per experiment (default 100)")
    ab.add_argument("--seed", type=_seed, default=0, help="the default study's seed (default 0)")
    _add_study_args(ab, "the study the variants overlay (default: the paper's)")
    ab.add_argument("--config", metavar="FILE.toml", help="the default's task and learner settings")
    ab.add_argument(
        "--base",
        type=_path,
        default=Path("results/kinematic"),
        metavar="DIR",
        help="the default study's folder, reused where a variant changes nothing, trained there where it is missing "
        "(default results/kinematic)",
    )
    ab.add_argument("--out", type=_path, default=Path("results/ablation"), metavar="DIR", help="output folder")
    ab.add_argument("--no-progress", action="store_true", help="no progress bars")
    _add_exec_args(ab)

    d = sub.add_parser(
        "render",
        help="headless MP4 video of trials of a saved or baseline policy on the MuJoCo rig",
        description="Simulate N trials of a policy on the MuJoCo backend (recording every substep) and render "
        "them offscreen (MUJOCO_GL=egl by default, osmesa as the fallback) into an MP4.",
        epilog="examples:\n  memetic-mj render --policy results/kinematic/memetic --episodes 3 --out memetic.mp4\n"
        "  memetic-mj render --policy random --camera both --size 640x480 --out random.mp4",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    d.add_argument(
        "--policy",
        required=True,
        metavar="DIR|random|left|right",
        help="a train/reproduce experiment folder (its best table of --run), or a baseline policy",
    )
    d.add_argument("--run", type=int, default=0, help="which run's policy to show (default 0)")
    d.add_argument(
        "--robot",
        type=int,
        metavar="I",
        help="a population learner's robot I of that run (default: the run's best); in a mixed fleet, on robot I's own build",
    )
    d.add_argument("--episodes", type=_positive_int, default=3, help="trials to show (default 3)")
    d.add_argument("--seed", type=_seed, default=0, help="seed for the start states (and the random policy)")
    d.add_argument(
        "--pick",
        choices=("any", "failure", "success"),
        default="any",
        help="show only trials with that outcome: the first ones among the seed's start states, drawn in turn "
        "(up to 200; the count drawn is printed and shown in the video). Default any: the first --episodes starts",
    )
    d.add_argument("--camera", choices=("follow", "top_down", "both"), default="both", help="default both, side by side")
    d.add_argument("--size", default="640x480", metavar="WxH", help="per-camera frame size, multiples of 16")
    d.add_argument("--fps", type=_positive_int, default=30)
    d.add_argument("--config", metavar="FILE.toml", help="task settings (default: those saved with the policy)")
    _add_model_arg(d, "the policy's saved model, else models/truck_trailer.xml")
    _add_regime_arg(d, " (on top of the policy's own: a kinematic-trained table shown on icy ground)")
    d.add_argument("--out", type=_path, required=True, metavar="FILE.mp4")
    d.add_argument("--still", type=_path, metavar="FILE.png", help="also save one frame (60%% into the first trial) as a PNG")
    d.add_argument("--no-progress", action="store_true")

    pl = sub.add_parser(
        "plot",
        help="overlay the learning curves of experiment folders (yours beside ours)",
        description="Overlay the curve.csv of each experiment folder, each with its 95%% CI band, on one axis. The "
        "legend names each folder's learner and backend (from config.json) and the settings that differ between the "
        "folders. The CSV behind the figure is written beside it (same name, .csv).",
        epilog="example: memetic-mj plot results/kinematic/rl results/kinematic/sarsa runs/mine --x total_trials "
        "--out compare.png",
    )
    pl.add_argument("folders", nargs="+", metavar="DIR", help="experiment folders (each with config.json and curve.csv)")
    pl.add_argument(
        "--x",
        default="trials_per_robot",
        choices=("trials_per_robot", "total_trials", "generation", "fleet_time_s"),
        help="the x axis (default trials_per_robot; generation only for generational learners; fleet_time_s: "
        "success of the trials ending in each 150 s of simulated fleet time, from curve_time.csv)",
    )
    pl.add_argument("--out", type=_path, default="comparison.png", metavar="F.png", help="the figure (default comparison.png)")

    cp = sub.add_parser(
        "compare",
        help="the claims of two reproduce folders side by side (e.g. kinematic beside MuJoCo)",
        description="Read the claims.json of two reproduce folders and write one Markdown report: a table of "
        "both studies' verdicts, then every comparison of each claim with its numbers in both (means and p, "
        "or the difference and its 90%% CI), and the waiting fractions. Nothing is recomputed.",
        epilog="example: memetic-mj compare results/kinematic results/mujoco --out results/mujoco/COMPARISON.md",
    )
    cp.add_argument("a", type=_path, metavar="DIR_A", help="a reproduce folder (with claims.json)")
    cp.add_argument("b", type=_path, metavar="DIR_B", help="another reproduce folder")
    cp.add_argument("--out", type=_path, metavar="FILE.md", help="write the report here (default: print it)")

    pn = sub.add_parser(
        "plan",
        help="what a reproduce study costs in simulated steps, and its wall time on 16, 64 and 256 cores",
        description="Project a reproduce study: each experiment's simulated steps (trials x mean trial length "
        "x substeps per decision, mean lengths per step from a finished study), the core-hours at the bench's "
        "speed per core, and the wall time on N cores with one run per chunk placed largest first. "
        "Nothing is trained.",
        epilog="example: memetic-mj plan --backend mujoco --runs 100   (then: deploy/README.md runs it on a Ray cluster)",
    )
    pn.add_argument("--backend", choices=BACKENDS, default="mujoco", help="default mujoco")
    pn.add_argument("--runs", type=_positive_int, default=100)
    pn.add_argument("--seed", type=_seed, default=0)
    _add_study_args(pn, "a study file (default: the paper's)")
    pn.add_argument("--only", metavar="A,B", help="a comma list of the study's experiments (default: all)")
    pn.add_argument(
        "--claims",
        type=_path,
        metavar="FILE",
        help="a reproduce claims.json: plan only the extra runs its unresolved checks need (runs_needed)",
    )
    pn.add_argument("--config", metavar="FILE.toml", help="task and learner settings")
    _add_model_arg(pn, "--config's task.model_path, else models/truck_trailer.xml; a study's experiments may set their own")
    _add_regime_arg(pn)
    pn.add_argument(
        "--lengths-from",
        type=_path,
        default=None,
        metavar="DIR",
        help="a finished study whose per-step mean trial lengths are used (default results/kinematic where it exists, "
        "else 150 steps per trial); a folder that does not exist is an error",
    )
    pn.add_argument("--bench", type=_path, default="results/bench.json", metavar="FILE", help="bench --json output")
    pn.add_argument("--rate", type=float, help="simulated steps per second on one core (instead of --bench)")
    pn.add_argument("--cores", default=None, metavar="N,N", help="core counts to project (default: this machine's, 16, 64, 256)")
    pn.add_argument("--json", type=_path, metavar="FILE", help="also write the plan as JSON")

    b = sub.add_parser(
        "bench",
        help="measure the project's performance figures on this machine",
        description="Kinematic robot-steps/s at N=5,000; MuJoCo closed-loop vs open-loop Batch.step vs a dm-control "
        "env.step loop (1 and 2 threads); trials/s per learner and backend; the processes executor's speed-up; "
        "memory of a 5,000-rig MuJoCo batch. Takes a few minutes.",
    )
    b.add_argument("--json", type=_path, metavar="FILE", help="also write the numbers as JSON")
    b.add_argument("--quick", action="store_true", help="smaller measurements (a smoke test, not for quoting)")

    tr = sub.add_parser(
        "transfer",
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
    tr.add_argument(
        "folders", nargs="+", type=_path, metavar="DIR", help="experiment folders, or reproduce folders (each experiment in it)"
    )
    g = tr.add_mutually_exclusive_group()
    g.add_argument("--grid", type=_path, metavar="FILE.toml", help="a [grid] table: setting = [values, mild to harsh]")
    g.add_argument(
        "--values",
        metavar="K=V,V;K=V",
        help="the grid on the command line (default: friction=1,0.6,0.3,0.15;speed_mps=0.75,1,1.5,2;payload_kg=10,25,50,100)",
    )
    tr.add_argument(
        "--starts", type=_positive_int, default=100, help="start states per table, shared by every table and regime (default 100)"
    )
    tr.add_argument("--seed", type=_seed, default=0, help="seed of the start states")
    _add_model_arg(tr, "the one each source's config.json names")
    tr.add_argument(
        "--out", type=_path, default="results/transfer", metavar="DIR", help="output folder (default results/transfer)"
    )
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")
    tr.add_argument(
        "--plan",
        action="store_true",
        help="only project the grid's cost (core-hours, wall time on 1, this machine's and 16-256 cores) from --bench",
    )
    tr.add_argument("--bench", type=_path, default="results/bench.json", metavar="FILE", help="bench --json output (with --plan)")
    _add_exec_args(tr)

    v = sub.add_parser(
        "validate",
        help="hold the MuJoCo rig against the kinematic model and report how far apart they are",
        description="Compare the MuJoCo backend with the kinematic baseline: angle and position errors after "
        "a short horizon from states sampled in closed-loop trials, and success-rate agreement of random and "
        "learned tables on shared start states. Writes validation.json, VALIDATION.md (every number against "
        "its bound) and plots to --out.",
    )
    v.add_argument(
        "--out", type=_path, metavar="DIR", default="results/validation", help="output folder (default results/validation)"
    )
    v.add_argument("--config", metavar="FILE.toml", help="task settings")
    _add_model_arg(v, "--config's task.model_path, else models/truck_trailer.xml")
    _add_regime_arg(v, " (the rig in it is held against the kinematic model; only the speed changes the latter)")
    v.add_argument("--seed", type=_seed, default=0)
    v.add_argument("--states", type=_at_least(200), default=256, help="closed-loop states for the horizon test (>= 200)")
    v.add_argument("--tables", type=_at_least(10), default=12, help="policy tables for the success test (>= 10)")
    v.add_argument("--starts", type=_at_least(500), default=600, help="shared start states per table (>= 500)")
    v.add_argument("--learning", action="store_true", help="also compare RL learning curves on both backends (long)")
    v.add_argument("--learning-runs", type=_positive_int, default=20)
    v.add_argument("--learning-trials", type=_positive_int, default=1000)
    v.add_argument(
        "--studies",
        nargs=2,
        metavar=("KIN_DIR", "MJ_DIR"),
        help="with --learning: a kinematic and a MuJoCo reproduce folder whose every learner's curves are tested "
        "for equivalence (TOST, margin 5 pp) at the claims' positions (default results/kinematic results/mujoco)",
    )
    v.add_argument(
        "--sweep",
        action="store_true",
        help="also sweep the physics settings (timestep, wheel armature, drive servo): cost per control step vs "
        "fidelity, into physics_sweep.csv and physics_frontier.png (about 2 min per variant)",
    )
    v.add_argument("--threads", type=_positive_int, help="MuJoCo batch threads (default: all cores)")
    v.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _cmd_train(a) -> int:
    from memetic_mj.experiments.experiment import train
    from memetic_mj.experiments.spec import ExperimentSpec
    from memetic_mj.learners import get_learner

    learner = get_learner(a.learner)
    try:
        cfg = with_options(load_config(a.config), learner, **{opt: getattr(a, opt) for opt in learner_options()})
    except ConfigError as exc:
        raise ConfigError(f"--{exc}" if "does not apply" in str(exc) else str(exc)) from None
    cfg = _with_model(with_regime(cfg, _regime(a)), a)
    trials = a.trials if a.trials is not None else learner.default_trials
    spec = ExperimentSpec(a.learner, a.backend, a.runs, trials, a.seed, cfg, init_from=a.init_from)
    out = Path(a.out) if a.out else Path("runs") / f"{a.learner}-{a.backend}-seed{a.seed}"
    if a.init_from is not None and Path(a.init_from).resolve() == out.resolve():
        raise ConfigError("--init-from and --out name the same folder: a warm start cannot overwrite its source")
    rows = train(spec, out, _context(a))
    best = max(rows, key=lambda r: r["success_rate"])
    print(
        f"{a.learner}/{a.backend}: {a.runs} runs x {trials} trials per robot -> {out}/ ; final success "
        f"{rows[-1]['success_rate']:.3f} (best {best['success_rate']:.3f} at trial {best['trials_per_robot']})"
    )
    return 0


def _cmd_compare(a) -> int:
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


def _cmd_plan(a) -> int:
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
    extra = extra_runs_from_claims(Path(a.claims)) if a.claims else None
    rate = a.rate if a.rate is not None else rate_from_bench(Path(a.bench), a.backend)
    if a.lengths_from is not None:
        lengths = _source_dir(a.lengths_from, "--lengths-from", "a finished reproduce folder")
    else:
        lengths = Path("results/kinematic") if Path("results/kinematic").is_dir() else None
    n_chunks = a.runs * len(only or study.experiments)
    check_fits(24 * n_chunks, f"planning {n_chunks:,} chunks (--runs {a.runs})", "plan fewer runs")
    cfg = _with_model(with_regime(load_config(a.config), _regime(a)), a)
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


def parse_budgets(items: list[str] | None, trials_rl: int | None = None, trials_pop: int | None = None) -> dict[str, int]:
    """--budget NAME=N (repeatable) and the paper's --trials-rl / --trials-pop as one dict."""
    budgets: dict[str, int] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        try:
            n = int(value)
        except ValueError:
            n = 0
        if not sep or not name.strip() or n < 1:
            raise ConfigError(f"--budget takes NAME=N with N a positive integer, got {item!r}")
        budgets[name.strip()] = n
    for name, v in (("trials_rl", trials_rl), ("trials_pop", trials_pop)):
        if v is not None:
            budgets[name] = v
    return budgets


def parse_only(text: str | None, known) -> list[str] | None:
    """A comma list of experiment names (None: all); empty or unknown names are errors."""
    if text is None:
        return None
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise ConfigError(f"--only takes a comma list of experiment names, got {text!r}")
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ConfigError(f"--only: no experiment '{unknown[0]}' in the study (its experiments: {','.join(known)})")
    return list(dict.fromkeys(names))


def _cmd_reproduce(a) -> int:
    from memetic_mj.analysis.study import PAPER, load_study
    from memetic_mj.experiments.reproduce import budget_floor, experiment_specs, reproduce

    study = load_study(a.study or PAPER)
    cfg = _with_model(with_regime(load_config(a.config), _regime(a)), a)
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
    ctx = _context(a)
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
    ctx = dataclasses.replace(_context(a), log=progress_line("reproduce"))
    state = run_design(study, a.backend, out, ctx, a.seed, cfg, a.looks)
    claims = write_design_report(study, a.backend, out, state)
    for c in claims:
        print(f"claim {c['id']} ({c['figure']}): {c['verdict']} - {c['claim']}")
    print(f"{state['status']} after look {state['look']} -> {out}/CLAIMS.md")
    return 0


def _cmd_ablate(a) -> int:
    from memetic_mj.experiments.ablation import ablate, parse_variants

    names = parse_variants(a.variants)
    cfg = load_config(a.config)
    out, base = Path(a.out), Path(a.base)  # a --base that does not exist yet: the default study is trained there
    check_output_dir(out, "--out")
    guard_folder(out, "--out")
    check_output_dir(base, "--base")
    ctx = _context(a)
    ctx = dataclasses.replace(ctx, log=progress_line("ablate"))
    ctx.ex.preflight()
    from memetic_mj.analysis.study import PAPER, load_study

    study = load_study(a.study or PAPER)
    budgets = parse_budgets(a.budget, a.trials_rl, a.trials_pop)
    result = ablate(names, a.runs, a.seed, cfg, base, out, ctx, budgets, study)
    for name in result["order"]:
        print(f"{name:24s} " + "; ".join(f"{c['id']}: {c['verdict']}" for c in result["variants"][name]["claims"]))
    print(f"-> {out}/ABLATION.md")
    return 0


def _cmd_plot(a) -> int:
    from memetic_mj.tools.plot import plot_experiments

    out = check_output_file(a.out, "--out", ".png")
    check_output_file(out.with_suffix(".csv"), "--out (its table)")
    rows = plot_experiments([Path(f) for f in a.folders], a.x, out)
    print(f"{len(a.folders)} curves, {len(rows)} points -> {out} and {out.with_suffix('.csv')}")
    return 0


def _cmd_render(a) -> int:
    import time

    import numpy as np

    from memetic_mj.resources import MUJOCO_RIG_BYTES
    from memetic_mj.rig.physics import model_layout_geometry
    from memetic_mj.tools.render import check_frame_size, load_policy, parse_size, render_video, simulate_picked

    width, height = parse_size(a.size)
    check_output_file(a.out, "--out", ".mp4")
    if a.still and Path(a.still).resolve() == Path(a.out).resolve():
        raise ConfigError("--still and --out name the same file")
    if a.still:
        check_output_file(a.still, "--still", ".png")
    task = load_config(a.config).task if a.config else None
    rng = np.random.default_rng(a.seed)
    table, task, label, build = load_policy(a.policy, a.run, task, rng, a.robot, a.model)
    regime = _regime(a)
    if regime is not None and not regime.nominal:
        task = task.in_regime(regime)
        label = f"{label} | regime {task.regime.label()}"
    model = model_layout_geometry(task)[0]
    check_frame_size(model, width, height)
    per_episode = task.max_steps * round(task.control_period_s / model.opt.timestep) * (model.nq + 3) * 8
    check_fits(
        a.episodes * (per_episode + MUJOCO_RIG_BYTES), f"--episodes {a.episodes} (recorded substeps)", "render fewer episodes"
    )
    episodes, drawn = simulate_picked(task, table, a.episodes, rng, a.pick, build=build)
    if a.pick != "any":
        label = f"{label} | {a.pick}s picked: the first {a.episodes} of {drawn} starts"
    t0 = time.perf_counter()
    n = render_video(
        episodes,
        task,
        Path(a.out),
        width,
        height,
        a.camera,
        a.fps,
        label,
        progress=False if a.no_progress else None,
        still=Path(a.still) if a.still else None,
        build=build,
    )
    dt = time.perf_counter() - t0
    from memetic_mj.rig.task import Outcome

    outcomes = ", ".join(Outcome(e.outcome).name.lower() for e in episodes)
    picked = f" (the first {len(episodes)} of {drawn} start states with that outcome)" if a.pick != "any" else ""
    print(f"{n} frames ({a.camera}, {a.size}) in {dt:.1f} s = {n / dt:.1f} frames/s -> {a.out}; outcomes: {outcomes}{picked}")
    return 0


def _cmd_bench(a) -> int:
    from memetic_mj.learners import Config
    from memetic_mj.results_io import write_json
    from memetic_mj.tools.bench import format_table, run_bench

    if a.json:
        check_output_file(a.json, "--json")
    r = run_bench(Config().validate(), quick=a.quick, log=progress_line("bench"))
    print(format_table(r))
    if a.json:
        write_json(Path(a.json), r)
    return 0


def _cmd_transfer(a) -> int:
    from memetic_mj.tools.transfer import DEFAULT_GRID, TRANSFER_FILES, check_grid, parse_grid, read_grid, transfer

    grid = read_grid(a.grid) if a.grid else parse_grid(a.values) if a.values is not None else check_grid(DEFAULT_GRID, "grid")
    out = check_output_dir(a.out, "--out")
    guard_folder(out, "--out")
    for name in TRANSFER_FILES:
        check_output_file(out / name, "--out")
    for f in a.folders:
        _source_dir(f, "transfer", "an experiment or reproduce folder")
    if a.plan:
        from memetic_mj.tools.plan import default_cores
        from memetic_mj.tools.transfer import plan_transfer

        p = plan_transfer(a.folders, grid, a.starts, a.chunk_runs or 10, Path(a.bench), [1, *default_cores()], a.model)
        print(f"transfer grid: {p['jobs']} jobs, {p['trials']:,} trials; mean trial steps {p['mean_trial_steps']}")
        print(f"{p['core_hours']:.2f} core-hours; " + "; ".join(f"on {c} cores {h:.2f} h" for c, h in p["wall_h"].items()))
        if p["overheads"] is None:
            print(f"overheads: not counted ({a.bench} does not hold the executor's measured overheads)")
        return 0
    ctx = _context(a)
    ex = ctx.ex if ctx.ex.chunk_runs else dataclasses.replace(ctx.ex, chunk_runs=10)  # resumable in small pieces
    ctx.ex.preflight()
    summary = transfer(a.folders, grid, a.starts, a.seed, out, ex, ctx.bar, progress_line("transfer"), a.model)
    for b in summary["boundaries"]:
        where = "none within the grid" if b["boundary"] is None else f"{b['boundary']:g} (drop {b['drop_pp']:+.1f} pp)"
        print(f"{b['source']:>14s} {b['parameter']:>16s}: {where}")
    print(f"-> {out}/TRANSFER.md")
    return 0


def _cmd_validate(a) -> int:
    from memetic_mj.analysis.equivalence import check_studies
    from memetic_mj.tools.validation import VALIDATION_FILES, ValidationConfig, memory_bytes, validate

    cfg = _with_model(with_regime(load_config(a.config), _regime(a)), a)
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
            _source_dir(d, "--studies", "a reproduce folder (run reproduce for both backends first)")
        check_studies(*vc.studies)
    out = check_output_dir(a.out, "--out")
    guard_folder(out, "--out")
    for name in VALIDATION_FILES:  # each target checked before minutes of simulation
        check_output_file(out / name, "--out")
    check_fits(
        memory_bytes(vc, cfg),
        f"validate ({vc.n_states} states, {vc.n_tables} tables x {vc.n_starts} starts)",
        "use fewer --states, --tables or --starts",
    )
    from memetic_mj.experiments.context import StageBar
    from memetic_mj.tools.physics_sweep import SWEEP

    stages = 3 + vc.learning + (len(SWEEP) if vc.sweep else 0) + bool(vc.learning and vc.studies)
    with StageBar(stages, "validate", progress_line("validate"), None if not a.no_progress else False) as bar:
        r = validate(cfg, out, vc, progress=bar)
    keys = [k for k in r if k.startswith(("horizon_", "success_rate_diff", "rl_curve_diff"))]
    print("\n".join(f"{k} = {r[k]:.4g}" for k in keys))
    print(f"-> {out}/validation.json")
    return 0


def _import_mujoco() -> None:
    """MuJoCo loads its OpenGL backend (MUJOCO_GL) when imported; a broken one is a setup error."""
    import os

    try:
        import mujoco  # noqa: F401
    except Exception as exc:
        gl = os.environ.get("MUJOCO_GL", "")
        raise ConfigError(
            f"MuJoCo could not load its OpenGL backend (MUJOCO_GL={gl!r}: {type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''}); {GL_HELP}"
        ) from None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    reset_guard()
    try:
        _import_mujoco()
        cmds = {
            "train": _cmd_train,
            "reproduce": _cmd_reproduce,
            "ablate": _cmd_ablate,
            "render": _cmd_render,
            "validate": _cmd_validate,
            "bench": _cmd_bench,
            "plot": _cmd_plot,
            "plan": _cmd_plan,
            "compare": _cmd_compare,
            "transfer": _cmd_transfer,
        }
        return cmds[args.command](args)
    except ConfigError as exc:
        print(f"memetic-mj: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a full disk, a missing or read-only folder, ...: one line, exit 2
        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"memetic-mj: error: {exc.strerror or exc}{where} (nothing already saved was changed)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("memetic-mj: interrupted; nothing partial was written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
