"""Are the learning curves the same on both backends? A TOST at the claims' named positions.

For every experiment of a study (default: the paper's) present in both a kinematic and a MuJoCo
study folder with the same settings (learner, seed, config; the backend, run count and budget may
differ: a run's first trials do not depend on how many follow), the
MuJoCo runs are paired with the kinematic runs of the same index: run i of both draws from
``SeedSequence(seed).spawn(runs)[i]``, whatever the run count. At each position the study's
claims use for that experiment (every check and report naming it; within both budgets), the
per-run value is the same window as in the claim (:func:`study_positions`). The mean of the paired
differences (MuJoCo - kinematic) is tested for equivalence with a margin of 5 percentage points:
two one-sided tests at alpha = 0.05, i.e. its 90% bootstrap interval (10,000 resamples of the
pairs, fixed seed) must lie within (-0.05, +0.05).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from memetic_mj.analysis.claims import value
from memetic_mj.analysis.stats import bootstrap_paired
from memetic_mj.analysis.study import AXES, Study, load_study
from memetic_mj.config import ConfigError
from memetic_mj.experiments.experiment import load_experiment
from memetic_mj.readers import read_experiment_config
from memetic_mj.results_io import identity

MARGIN = 0.05
MIN_RUNS = 10


def study_positions(study: Study) -> dict[str, list[tuple[str, float, float]]]:
    """Per experiment of the study, the (axis, x, window) positions its claims' checks and
    reports use, by axis then x; an experiment no claim names has none."""
    out: dict[str, set] = {n: set() for n in study.experiments}
    for claim in study.claims:
        for ch in claim.checks:
            for name in ch.experiments:
                out[name] |= {(ch.axis, x, ch.window) for x in ch.at}
        for rp in claim.report:
            for name in dict.fromkeys(n for p in rp.pairs for n in p):
                out[name] |= {(rp.axis, x, rp.window) for x in rp.at}
    return {n: sorted(v, key=lambda p: (AXES.index(p[0]), p[1], p[2])) for n, v in out.items() if v}


def _same_experiment(a: dict, b: dict) -> bool:
    """Equal settings apart from the backend (and settings only one backend has), the run count
    and the budget: a run's first trials do not depend on how many follow."""

    def strip(m):
        m = identity(m) | {"backend": None, "runs": None, "trials": None, "generations": None, "model_sha256": None}
        m["config"] = {k: dict(v) for k, v in m["config"].items()}
        m["config"]["task"].pop("kinematic_integrator", None)
        return m

    return strip(a) == strip(b)


def _require_same(kdir: Path, mdir: Path, kmeta: dict, mmeta: dict) -> None:
    if not _same_experiment(kmeta, mmeta):
        raise ConfigError(f"{kdir} and {mdir} are not the same experiment on two backends (settings differ)")


def check_studies(kinematic: Path, mujoco: Path, study: Study | None = None) -> list[str]:
    """Before minutes of simulation: the experiments both study folders hold (started or finished),
    each the same experiment on the two backends. Raises ConfigError when they share none (e.g. a
    single experiment's folder, or two folders of one backend's study) or when one differs."""
    names = list((study or load_study()).experiments)
    common = []
    for name in names:
        kdir, mdir = Path(kinematic) / name, Path(mujoco) / name
        if not ((kdir / "config.json").is_file() and (mdir / "config.json").is_file()):
            continue
        kmeta, mmeta = read_experiment_config(kdir / "config.json"), read_experiment_config(mdir / "config.json")
        for d, meta, backend in ((kdir, kmeta, "kinematic"), (mdir, mmeta, "mujoco")):
            if meta.get("backend") != backend:
                raise ConfigError(f"--studies: {d} ran on the {meta.get('backend')} backend, not {backend}")
        _require_same(kdir, mdir, kmeta, mmeta)
        common.append(name)
    if not common:
        raise ConfigError(
            f"--studies: {kinematic} and {mujoco} hold no experiment in common (each must be a `reproduce` --out "
            f"folder, with subfolders such as {', '.join(names[:3])})"
        )
    return common


def curve_equivalence(kinematic: Path, mujoco: Path, study: Study | None = None) -> dict:
    """Per experiment found in both study folders: the TOST at each of its positions (module doc)."""
    out = {}
    for name, positions in study_positions(study or load_study()).items():
        kdir, mdir = Path(kinematic) / name, Path(mujoco) / name
        if not ((kdir / "runs.npz").is_file() and (mdir / "runs.npz").is_file()):
            continue
        mmeta, m = load_experiment(mdir)
        kmeta, _ = load_experiment(kdir)
        unfinished = [str(d) for d, meta in ((kdir, kmeta), (mdir, mmeta)) if meta.get("status") != "complete"]
        if unfinished:
            out[name] = {"runs": None, "equivalent": None, "why": f"not finished: {', '.join(unfinished)}", "positions": []}
            continue
        _require_same(kdir, mdir, kmeta, mmeta)
        n = min(mmeta["runs"], kmeta["runs"])
        if n < MIN_RUNS:
            out[name] = {"runs": n, "equivalent": None, "why": f"fewer than {MIN_RUNS} runs on a backend", "positions": []}
            continue
        _, k = load_experiment(kdir, n)
        _, m = load_experiment(mdir, n)
        rows = []
        for axis, x, window in positions:
            a, b = value(m, axis, x, window), value(k, axis, x, window)
            row = {"axis": axis, "at": x, "window": window, "evaluated": a is not None and b is not None}
            if row["evaluated"]:
                t = bootstrap_paired(a - b)
                lo, hi = t["ci"]
                row |= {
                    "mujoco": round(float(a.mean()), 4),
                    "kinematic": round(float(b.mean()), 4),
                    "diff": round(t["diff"], 4),
                    "ci90": [round(lo, 4), round(hi, 4)],
                    "equivalent": bool(-MARGIN < lo and hi < MARGIN),
                }
            rows.append(row)
        done = [r for r in rows if r["evaluated"]]
        out[name] = {
            "runs": n,
            "seed": mmeta["seed"],
            "equivalent": all(r["equivalent"] for r in done) if done else None,
            "positions": rows,
        }
    return out


def plot_equivalence(path: Path, eq: dict, title: str) -> None:
    """One panel per experiment: MuJoCo - kinematic at each position with its 90% interval,
    and the +-5 pp margin."""
    from memetic_mj.analysis.plotting import one_at_a_time, pyplot, save_figure

    @one_at_a_time
    def draw():
        names = [n for n, v in eq.items() if any(r["evaluated"] for r in v["positions"])]
        plt = pyplot()
        fig, axes = plt.subplots(1, max(len(names), 1), figsize=(3.4 * max(len(names), 1), 3.8), dpi=110)
        axes = np.atleast_1d(axes)
        for ax, name in zip(axes, names, strict=False):
            rows = [r for r in eq[name]["positions"] if r["evaluated"]]
            y = np.arange(len(rows))
            d = np.array([100 * r["diff"] for r in rows])
            lo = np.array([100 * r["ci90"][0] for r in rows])
            hi = np.array([100 * r["ci90"][1] for r in rows])
            ok = np.array([r["equivalent"] for r in rows])
            ax.errorbar(d, y, xerr=[d - lo, hi - d], fmt="none", ecolor="gray", capsize=2)
            ax.scatter(d[ok], y[ok], color="C2", zorder=3, label="equivalent")
            ax.scatter(d[~ok], y[~ok], color="C3", zorder=3, label="not shown equivalent")
            for m in (-100 * MARGIN, 100 * MARGIN):
                ax.axvline(m, color="black", linestyle=":", linewidth=0.8)
            ax.axvline(0, color="gray", linewidth=0.5)
            short = {"trials_per_robot": "tpr", "generation": "gen", "total_trials": "total", "fleet_time_s": "s"}
            ax.set_yticks(y, [f"{short[r['axis']]} {r['at']:g}" for r in rows], fontsize=7)
            ax.set_title(f"{name} ({eq[name]['runs']} runs)", fontsize=9)
            ax.set_xlabel("MuJoCo - kinematic (pp)", fontsize=8)
            ax.grid(alpha=0.3)
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, fontsize=7, loc="upper right", ncol=2)
        fig.suptitle(title, fontsize=10)
        save_figure(fig, path)

    draw()
