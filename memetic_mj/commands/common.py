"""What the commands share: argument types and groups, the run context, progress lines and
the parsing of budgets and experiment lists."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import threading
from pathlib import Path

from memetic_mj.config import ConfigError, regime_help
from memetic_mj.experiments.context import ExecConfig, RunContext
from memetic_mj.experiments.execution import EXECUTORS
from memetic_mj.learners import REGISTRY


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        self.exit(2, f"memetic-mj: error: {message}\n")


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got '{text}'") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def at_least(lo: int):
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


def path_arg(text: str) -> str:
    """An argparse type: a path, not empty."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text


def seed_arg(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got '{text}'") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {v}")
    return v


def source_dir(path, flag: str, what: str) -> Path:
    """A folder the command reads: one that does not exist is an error, never a default."""
    p = Path(path)
    if p.is_file():
        raise ConfigError(f"{flag} {path} is a file, not {what}")
    if not p.is_dir():
        raise ConfigError(f"{flag} {path}: no such folder (expected {what})")
    return p


REGIME_HELP = regime_help()
"""``--regime``'s help, generated from the regime settings' declarations (memetic_mj.config)."""


def add_regime_arg(p, extra: str = "") -> None:
    p.add_argument("--regime", metavar="K=V,...", help=REGIME_HELP + extra)


def regime_of(a):
    """The command line's --regime as a Regime (None when not given); bad text is one line."""
    from memetic_mj.config import Regime

    return None if getattr(a, "regime", None) is None else Regime.parse(a.regime)


def add_model_arg(p, default: str) -> None:
    p.add_argument(
        "--model",
        metavar="FILE.xml",
        help=f"the MJCF rig to run on: a path, or a name inside the bundled models/ (default: {default}); e.g. "
        "rig_12p5ms/truck_trailer.xml, the 12.5 ms rig the regimes, fleets_rig and transfer studies ran on",
    )


def with_model(cfg, a):
    """``cfg`` with the command line's --model as its task's rig (unchanged without one; a missing
    file is one line)."""
    if getattr(a, "model", None) is None:
        return cfg
    return dataclasses.replace(cfg, task=cfg.task.with_model(a.model))


def add_exec_args(p) -> None:
    g = p.add_argument_group("execution (never changes the results)")
    g.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="local",
        help="local: this process; processes: worker processes; ray: a Ray cluster (pip install 'memetic-mj[ray]')",
    )
    g.add_argument("--workers", type=positive_int, help="worker processes / concurrent Ray tasks (default: CPU count)")
    g.add_argument(
        "--chunk-runs",
        type=positive_int,
        metavar="C",
        help="runs per chunk, the unit of work and of checkpoints (default: local all runs, else runs / workers)",
    )
    g.add_argument("--ray-address", metavar="HOST:PORT", help="an existing Ray cluster (default: start a local one)")
    g.add_argument("--threads", type=positive_int, help="MuJoCo batch threads per chunk (default: all cores; 1 per worker)")
    g.add_argument(
        "--pool-size",
        type=positive_int,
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


def add_learner_options(p) -> None:
    g = p.add_argument_group(
        "learner options (from each learner's Learner.options; an option a learner does not take is an error)"
    )
    for opt, (typ, help_text, choices) in learner_options().items():
        kind = {int: positive_int, float: float, str: str}.get(typ, str)
        if typ is bool:
            g.add_argument("--" + opt.replace("_", "-"), dest=opt, action="store_true", default=None, help=help_text)
        else:
            g.add_argument("--" + opt.replace("_", "-"), dest=opt, type=kind, choices=choices, default=None, help=help_text)


def add_study_args(p, study_help: str) -> None:
    """--study and the budgets (--budget NAME=N and the paper's --trials-rl / --trials-pop)."""
    p.add_argument("--study", type=path_arg, metavar="FILE.toml", help=study_help)
    p.add_argument(
        "--budget",
        action="append",
        metavar="NAME=N",
        help="trials per robot of one of the study's budgets, for every backend (repeatable; default: the study file's)",
    )
    p.add_argument("--trials-rl", type=positive_int, help="the paper's study: --budget trials_rl=N (default 1000)")
    p.add_argument("--trials-pop", type=positive_int, help="the paper's study: --budget trials_pop=N (default 500; MuJoCo 400)")


def progress_line(prefix: str):
    """A logger of progress lines, on stdout: stderr holds nothing but the one error line of a
    command that fails (progress bars, on a terminal only, are erased when they close)."""

    def log(msg: str) -> None:
        with _LOG_LOCK:  # whole lines: experiments log from threads at once (reproduce)
            sys.stdout.write(f"{prefix}: {msg}\n")
            sys.stdout.flush()

    return log


_LOG_LOCK = threading.Lock()


def context(a) -> RunContext:
    from memetic_mj.tracking import parse_track

    ex = ExecConfig(a.executor, a.workers, a.chunk_runs, a.ray_address, a.threads, a.pool_size)
    tracks = getattr(a, "track", None) or []
    if len(tracks) > 1:
        raise ConfigError(f"--track is given {len(tracks)} times ({', '.join(tracks)}): an experiment logs to one tracker")
    track = parse_track(tracks[0] if tracks else None)
    return RunContext(ex, progress=False if a.no_progress else None, log=progress_line("memetic-mj"), track=track).validate()


def add_track_arg(p) -> None:
    p.add_argument(
        "--track",
        metavar="KIND:WHERE",
        action="append",
        help="also log the config, every curve point and the plots to a tracker: tensorboard:DIR (pip install "
        "'memetic-mj[tensorboard]'; view with tensorboard --logdir DIR) or mlflow:URI, e.g. mlflow:sqlite:///mlflow.db "
        "(pip install 'memetic-mj[mlflow]'); never changes the results, and a resumed run continues its tracked run",
    )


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
