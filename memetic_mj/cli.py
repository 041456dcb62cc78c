"""The ``memetic-mj`` command line.

Every bad input (unknown learner or backend, non-positive budgets, a bad TOML, an output folder
that holds another experiment, ...) ends with one line ``memetic-mj: error: ...`` and exit code 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from memetic_mj import __version__
from memetic_mj.config import ConfigError
from memetic_mj.experiments.ablation import VARIANTS
from memetic_mj.experiments.context import EXECUTORS, ExecConfig, RunContext
from memetic_mj.gl import GL_HELP
from memetic_mj.learners import REGISTRY, load_config, with_options
from memetic_mj.results_io import check_output_dir, check_output_file, write_json
from memetic_mj.rig import BACKENDS, DEFAULT_BACKEND

STUDIES = ("results/kinematic", "results/mujoco")  # validate --learning's default --studies

EPILOG_TRAIN = """\
examples:
  memetic-mj train rl --runs 100 --trials 1000 --seed 0 --out results/kinematic/rl
  memetic-mj train rl --config my_task.toml --runs 10 --trials 200

Rerunning the same command after an interruption resumes from the finished chunks in DIR/chunks;
the same seed and config give byte-identical results whatever the executor, workers or chunks.

The TOML file may hold the sections {sections}; every key is optional and unknown keys are
errors (see README, "Configuration"). The output folder receives config.json, curve.csv,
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


def _context(a) -> RunContext:
    ex = ExecConfig(a.executor, a.workers, a.chunk_runs, a.ray_address, a.threads, a.pool_size)
    return RunContext(ex, progress=False if a.no_progress else None).validate()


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
            sections=", ".join(f"[{k}]" for k in ("task", *dict.fromkeys(s for lr in REGISTRY.values() for s in lr.sections))),
            learners="\n".join(f"  {n:<8} {lr.title} (default --trials {lr.default_trials})" for n, lr in REGISTRY.items()),
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    t.add_argument("learner", choices=list(REGISTRY), help="which learner (see 'learners' below)")
    t.add_argument("--backend", choices=BACKENDS, default=DEFAULT_BACKEND, help=f"simulator (default {DEFAULT_BACKEND})")
    t.add_argument("--runs", type=_positive_int, default=100, help="independent runs (default 100, as in the paper)")
    t.add_argument(
        "--trials",
        type=_positive_int,
        default=None,
        help="trials per robot (default: the learner's, listed below); a step of k trials runs trials // k times",
    )
    t.add_argument(
        "--fitness-trials",
        type=_positive_int,
        metavar="K",
        help="GA: trials per fitness evaluation (overrides ga.fitness_trials; the paper compares 1, 5, 10)",
    )
    t.add_argument("--population", type=_positive_int, help="GA / memetic population (default 50)")
    t.add_argument(
        "--schedule",
        choices=("generational", "async"),
        help="GA / memetic: 'generational' (default, the paper's: every robot waits for its generation) or "
        "'async' (each robot learns as its own trial ends, on the fleet clock; GA: steady state)",
    )
    t.add_argument("--seed", type=_seed, default=0, help="experiment seed; run i uses SeedSequence(seed).spawn(runs)[i]")
    t.add_argument("--config", metavar="FILE.toml", help="task and learner settings (defaults: README table)")
    t.add_argument("--out", type=_path, metavar="DIR", help="output folder (default runs/<learner>-<backend>-seed<S>)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_exec_args(t)

    r = sub.add_parser(
        "reproduce",
        help="regenerate the paper's Figures 2-6 and a report of which of its claims hold",
        description="Run RL, the GA with 1-, 5- and 10-trial fitness, and memetic learning (each R runs, "
        "vectorized), then write fig2..fig6 (PNG + CSV), claims.json and CLAIMS.md to --out. Experiments whose "
        "sub-folder already holds complete results are loaded instead of rerun.",
        epilog="example: memetic-mj reproduce --backend kinematic --runs 100 --executor processes   # under 2 minutes on 2 cores",
    )
    r.add_argument("--backend", choices=BACKENDS, default=DEFAULT_BACKEND, help=f"simulator (default {DEFAULT_BACKEND})")
    r.add_argument("--runs", type=_positive_int, default=100, help="independent runs per experiment (default 100)")
    r.add_argument("--seed", type=_seed, default=0, help="rl uses SEED, ga_k1/k5/k10 SEED+1..3, memetic SEED+4")
    r.add_argument("--trials-rl", type=_positive_int, default=1000, help="RL trials (default 1000)")
    r.add_argument(
        "--trials-pop", type=_positive_int, default=500, help="trials per robot for the GA and memetic learning (default 500)"
    )
    r.add_argument(
        "--only",
        metavar="LIST",
        help="comma list of experiments to run (default all: "
        "rl,ga_k1,ga_k5,ga_k10,memetic,sarsa; rl is required); claims needing a missing one are 'not evaluated'",
    )
    r.add_argument("--config", metavar="FILE.toml", help="task and learner settings")
    r.add_argument("--out", type=_path, metavar="DIR", help="output folder (default results/<backend>)")
    r.add_argument("--no-progress", action="store_true", help="no progress bars")
    _add_exec_args(r)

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
    ab.add_argument("--trials-rl", type=_positive_int, default=1000, help="RL trials (default 1000)")
    ab.add_argument("--trials-pop", type=_positive_int, default=500, help="trials per robot, GA and memetic (default 500)")
    ab.add_argument("--config", metavar="FILE.toml", help="the default's task and learner settings")
    ab.add_argument(
        "--base",
        type=_path,
        default=Path("results/kinematic"),
        metavar="DIR",
        help="the default study's folder, reused where a variant changes nothing (default results/kinematic)",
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
    d.add_argument("--episodes", type=_positive_int, default=3, help="trials to show (default 3)")
    d.add_argument("--seed", type=_seed, default=0, help="seed for the start states (and the random policy)")
    d.add_argument("--camera", choices=("follow", "top_down", "both"), default="both", help="default both, side by side")
    d.add_argument("--size", default="640x480", metavar="WxH", help="per-camera frame size, multiples of 16")
    d.add_argument("--fps", type=_positive_int, default=30)
    d.add_argument("--config", metavar="FILE.toml", help="task settings (default: those saved with the policy)")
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
    pn.add_argument("--trials-rl", type=_positive_int, default=1000)
    pn.add_argument("--trials-pop", type=_positive_int, default=500)
    pn.add_argument("--only", metavar="A,B", help="a comma list of reproduce's experiments (default: all)")
    pn.add_argument("--config", metavar="FILE.toml", help="task and learner settings")
    pn.add_argument(
        "--lengths-from",
        type=_path,
        default="results/kinematic",
        metavar="DIR",
        help="a finished study whose per-step mean trial lengths are used (default results/kinematic)",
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
    return p


def _cmd_train(a) -> int:
    from memetic_mj.experiments.experiment import train
    from memetic_mj.experiments.spec import ExperimentSpec

    learner = REGISTRY[a.learner]
    try:
        cfg = with_options(
            load_config(a.config), learner, population=a.population, fitness_trials=a.fitness_trials, schedule=a.schedule
        )
    except ConfigError as exc:
        raise ConfigError(f"--{exc}" if "does not apply" in str(exc) else str(exc)) from None
    trials = a.trials if a.trials is not None else learner.default_trials
    spec = ExperimentSpec(a.learner, a.backend, a.runs, trials, a.seed, cfg)
    out = Path(a.out) if a.out else Path("runs") / f"{a.learner}-{a.backend}-seed{a.seed}"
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
    from memetic_mj.experiments.reproduce import EXPERIMENTS
    from memetic_mj.tools.plan import default_cores, format_plan, plan, rate_from_bench

    only = a.only.split(",") if a.only else None
    if only and set(only) - set(EXPERIMENTS):
        raise ConfigError(f"--only takes a comma list of {','.join(EXPERIMENTS)}; got {a.only}")
    try:
        cores = [int(c) for c in a.cores.split(",")] if a.cores else default_cores()
    except ValueError:
        raise ConfigError(f"--cores takes a comma list of positive integers, got {a.cores!r}") from None
    if any(c < 1 for c in cores):
        raise ConfigError(f"--cores takes a comma list of positive integers, got {a.cores!r}")
    if a.rate is not None and not (0 < a.rate < float("inf")):
        raise ConfigError(f"--rate must be a positive number, got {a.rate}")
    if a.json:
        check_output_file(a.json, "--json", ".json")
    rate = a.rate if a.rate is not None else rate_from_bench(Path(a.bench), a.backend)
    lengths = Path(a.lengths_from) if Path(a.lengths_from).is_dir() else None
    p = plan(a.backend, a.runs, a.seed, load_config(a.config), a.trials_rl, a.trials_pop, only, lengths, rate, cores)
    print(format_plan(p))
    if a.json:
        write_json(Path(a.json), p)
    return 0


def _cmd_reproduce(a) -> int:
    from memetic_mj.experiments.reproduce import EXPERIMENTS, budget_floor, experiment_specs, reproduce

    cfg = load_config(a.config)
    out = Path(a.out) if a.out else Path("results") / a.backend
    only = a.only.split(",") if a.only else None
    if only and (set(only) - set(EXPERIMENTS) or "rl" not in only):
        raise ConfigError(f"--only takes a comma list of {','.join(EXPERIMENTS)} including rl; got {a.only}")
    specs = experiment_specs(a.backend, a.runs, a.seed, cfg, a.trials_rl, a.trials_pop)
    for budget, floor in budget_floor({k: v for k, v in specs.items() if not only or k in only}).items():
        if getattr(a, budget) < floor:
            flag = "--" + budget.replace("_", "-")
            raise ConfigError(f"{flag} must be at least {floor} (one step of every experiment), got {getattr(a, budget)}")
    check_output_dir(out, "--out")
    ctx = _context(a)
    ctx = RunContext(ctx.ex, ctx.progress, lambda msg: print(f"reproduce: {msg}", file=sys.stderr))
    claims = reproduce(a.backend, a.runs, out, a.seed, cfg, a.trials_rl, a.trials_pop, ctx=ctx, only=only)
    word = {True: "holds", False: "does not hold", None: "not evaluated"}
    for c in claims:
        print(f"claim {c['id']} ({c['figure']}): {word[c['holds']]} - {c['claim']}")
    print(f"-> {out}/CLAIMS.md")
    return 0


def _cmd_ablate(a) -> int:
    from memetic_mj.experiments.ablation import ablate, parse_variants

    names = parse_variants(a.variants)
    cfg = load_config(a.config)
    out, base = Path(a.out), Path(a.base)
    check_output_dir(out, "--out")
    check_output_dir(base, "--base")
    ctx = _context(a)
    ctx = dataclasses.replace(ctx, log=lambda msg: print(f"ablate: {msg}", file=sys.stderr))
    ctx.ex.preflight()
    result = ablate(names, a.runs, a.seed, cfg, base, out, ctx, a.trials_rl, a.trials_pop)
    word = {True: "holds", False: "fails", None: "n/e"}
    for name in result["order"]:
        print(f"{name:24s} " + " ".join(f"{c['id']}:{word[c['holds']]}" for c in result["variants"][name]["claims"]))
    print(f"-> {out}/ABLATION.md")
    return 0


def _cmd_plot(a) -> int:
    from memetic_mj.tools.plot import plot_experiments

    out = check_output_file(a.out, "--out", ".png")
    rows = plot_experiments([Path(f) for f in a.folders], a.x, out)
    print(f"{len(a.folders)} curves, {len(rows)} points -> {out} and {out.with_suffix('.csv')}")
    return 0


def _cmd_render(a) -> int:
    import time

    import numpy as np

    from memetic_mj.rig.physics import model_layout_geometry
    from memetic_mj.tools.render import check_frame_size, load_policy, parse_size, render_video, simulate

    width, height = parse_size(a.size)
    check_output_file(a.out, "--out", ".mp4")
    if a.still:
        check_output_file(a.still, "--still", ".png")
    task = load_config(a.config).task if a.config else None
    rng = np.random.default_rng(a.seed)
    table, task, label = load_policy(a.policy, a.run, task, rng)
    check_frame_size(model_layout_geometry(task)[0], width, height)
    episodes = simulate(task, table, a.episodes, rng)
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
    )
    dt = time.perf_counter() - t0
    from memetic_mj.rig.task import Outcome

    outcomes = ", ".join(Outcome(e.outcome).name.lower() for e in episodes)
    print(f"{n} frames ({a.camera}, {a.size}) in {dt:.1f} s = {n / dt:.1f} frames/s -> {a.out}; outcomes: {outcomes}")
    return 0


def _cmd_bench(a) -> int:
    from memetic_mj.learners import Config
    from memetic_mj.results_io import write_json
    from memetic_mj.tools.bench import format_table, run_bench

    if a.json:
        check_output_file(a.json, "--json")
    r = run_bench(Config().validate(), quick=a.quick, log=lambda m: print(f"bench: {m}", file=sys.stderr))
    print(format_table(r))
    if a.json:
        write_json(Path(a.json), r)
    return 0


def _cmd_validate(a) -> int:
    from memetic_mj.tools.equivalence import check_studies
    from memetic_mj.tools.validation import VALIDATION_FILES, ValidationConfig, validate

    cfg = load_config(a.config)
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
            if not Path(d).is_dir():
                raise ConfigError(f"--studies: {d} is not a folder (run reproduce for both backends first)")
        check_studies(*vc.studies)
    out = check_output_dir(a.out, "--out")
    for name in VALIDATION_FILES:  # each target checked before minutes of simulation
        check_output_file(out / name, "--out")
    r = validate(cfg, out, vc, progress=lambda msg: print(f"validate: {msg}", file=sys.stderr))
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
