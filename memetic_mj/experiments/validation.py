"""Hold the MuJoCo rig against the kinematic baseline, with numbers (``memetic-mj validate``).

1. Short horizons: >= 200 full MuJoCo states are sampled from real closed-loop trials (random
   policy tables, random start states, a random step of each trial). From each, both backends
   apply the same open-loop sequence of left/right commands for the horizon (default 1.0 s);
   the kinematic model starts from the planar pose MuJoCo is in. Reported: RMS hitch and goal
   angle differences at the horizon (deg) and the trailer-rear position error over the path
   length; and the same errors against the horizon length (plot).
2. Closed loop: >= 10 policy tables (random, and learned by RL on the kinematic backend) each
   run from >= 500 shared start states on both backends; |success rate difference| (pp).
3. With ``learning``: RL learning curves of both backends over the same seeds; mean |difference|;
   and with ``studies`` (a kinematic and a MuJoCo ``reproduce`` folder) every learner's curves
   held equivalent at the claims' named positions (:mod:`memetic_mj.experiments.equivalence`).
4. With ``sweep``: the cost and fidelity of other physics settings of the rig, and which keep
   every bound (:mod:`memetic_mj.experiments.physics_sweep`).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from memetic_mj.analysis.curves import rl_curve
from memetic_mj.analysis.plotting import plot_curves, pyplot, save_figure, series_from_rows
from memetic_mj.engine.trials import run_trials
from memetic_mj.experiments.driver import run_learner
from memetic_mj.experiments.equivalence import MARGIN, curve_equivalence, plot_equivalence
from memetic_mj.experiments.spec import ExperimentSpec
from memetic_mj.experiments.validation_report import document
from memetic_mj.learners import REFERENCE_LEARNER, Config
from memetic_mj.learners.base import random_tables
from memetic_mj.report import Report
from memetic_mj.rig.kinematic import KinematicBackend, kinematic_step
from memetic_mj.rig.mujoco_backend import MujocoBackend
from memetic_mj.rig.task import Outcome, Pose, observe, sample_start, steer_command, trailer_rear_xy, wrap_angle
from memetic_mj.rng import RunRngs

VALIDATION_FILES = (
    "validation.json",
    "VALIDATION.md",
    "error_vs_horizon.png",
    "success_agreement.png",
    "trajectories.png",
    "rl_curves.png",
    "curve_equivalence.png",
    "physics_sweep.csv",
    "physics_frontier.png",
)


@dataclass(frozen=True)
class ValidationConfig:
    seed: int = 0
    horizon_s: float = 1.0
    n_states: int = 256
    n_tables: int = 12
    n_starts: int = 600
    learning: bool = False
    learning_runs: int = 20
    learning_trials: int = 1000
    threads: int | None = None
    studies: tuple[str, str] | None = None  # (kinematic, MuJoCo) reproduce folders for curve_equivalence
    sweep: bool = False  # also the physics cost/fidelity sweep (memetic_mj.experiments.physics_sweep)


def memory_bytes(vc: ValidationConfig, cfg: Config) -> int:
    """A generous estimate of the validation's memory: the MuJoCo rigs it holds at once (twice
    the states while sampling them, the start states of one table, the learning runs), the
    sampled states and their per-step errors, and the learning runs' trials."""
    from memetic_mj.resources import MUJOCO_RIG_BYTES

    task = cfg.task
    rigs = max(2 * vc.n_states, vc.n_starts, vc.learning_runs if vc.learning else 0)
    states = vc.n_states * (2 * 64 * 8 + 3 * task.max_steps * 8) + 2 * vc.n_states * (task.n_states + 64)
    learning = 2 * vc.learning_runs * vc.learning_trials * 80 if vc.learning else 0
    return rigs * (MUJOCO_RIG_BYTES + 2 * task.n_states + 256) + states + vc.n_tables * vc.n_starts * 16 + learning


def train_rl(backend, cfg: Config, seed: int, runs: int, trials: int) -> dict[str, np.ndarray]:
    """The paper's RL trained on ``backend`` (runs of a seeded experiment)."""
    spec = ExperimentSpec(REFERENCE_LEARNER, backend.name, runs, trials, seed, cfg)
    return run_learner(spec, backend, RunRngs.from_seed(seed, runs))


LEARNING = "learning"  # validate --learning's experiment folders: out/learning/<backend>


def learning_experiments(cfg: Config, vc: ValidationConfig, out: Path) -> dict[str, dict[str, np.ndarray]]:
    """validate --learning's RL runs: one experiment per backend in ``out/learning/<backend>``,
    trained like any experiment (:func:`memetic_mj.experiments.experiment.train`): config.json,
    curve.csv and runs.npz beside its plots, resumed from its finished chunks after an
    interruption, and loaded instead of trained again when complete. Per backend, its per-run
    arrays (those of :func:`train_rl` with the same seed: run i is always the same run)."""
    from memetic_mj.experiments.context import ExecConfig, RunContext
    from memetic_mj.experiments.experiment import load_arrays, train

    ctx = RunContext(ExecConfig(threads=vc.threads), progress=False, log=lambda msg: None)
    got = {}
    for backend in ("kinematic", "mujoco"):
        spec = ExperimentSpec(REFERENCE_LEARNER, backend, vc.learning_runs, vc.learning_trials, vc.seed, cfg)
        folder = out / LEARNING / backend
        train(spec, folder, ctx)
        got[backend] = load_arrays(folder, spec.validate().pinned().meta())
    return got


def sample_states(mj: MujocoBackend, cfg: Config, n: int, rng: np.random.Generator):
    """Full MuJoCo states (qpos, qvel) from closed-loop trials under random tables."""
    task = cfg.task
    qpos, qvel = [], []
    while len(qpos) < n:
        m = 2 * n
        tables = random_tables(rng, (m, task.n_states))
        when = rng.integers(0, 40, size=m)
        g, h = sample_start(rng, (m,), task)
        got = np.zeros(m, dtype=bool)

        def grab(t, ids, states, actions, when=when, got=got):
            pick = ids[(when[ids] == t) & ~got[ids]]
            if pick.size:
                qpos.extend(mj.qpos(pick))
                qvel.extend(mj.qvel(pick))
                got[pick] = True

        run_trials(mj, tables, g, h, task, on_step=grab)
    return np.array(qpos[:n]), np.array(qvel[:n])


def horizon_errors(mj: MujocoBackend, cfg: Config, qpos, qvel, steps: int, rng: np.random.Generator):
    """Per-state errors after each of ``steps`` control steps: (hitch_deg, goal_deg, rear_m) (steps, n)."""
    task, geom = cfg.task, mj.geom
    n = len(qpos)
    ids = np.arange(n)
    mj.allocate(n)
    mj.set_state(ids, qpos, qvel)
    rear, y0, y1 = mj.observe(ids)
    axle = mj.rear_axle_xy(ids)
    kin = np.concatenate([axle, y0[:, None], y1[:, None]], axis=1)
    actions = rng.integers(0, 2, size=(steps, n))
    errs = np.zeros((3, steps, n))
    for k in range(steps):
        steer = steer_command(actions[k], task)
        mj.step(ids, steer)
        kin = kinematic_step(
            kin, steer, -task.speed_mps, task.control_period_s, geom, task.kinematic_substeps, task.kinematic_integrator
        )
        rear_m, y0m, y1m = mj.observe(ids)
        hm, gm, _ = observe(rear_m, y0m, y1m)
        pose = Pose(kin[:, :2], kin[:, 2], kin[:, 3])
        rear_k = trailer_rear_xy(pose, geom)
        hk, gk, _ = observe(rear_k, kin[:, 2], kin[:, 3])
        errs[0, k] = np.degrees(wrap_angle(hm - hk))
        errs[1, k] = np.degrees(wrap_angle(gm - gk))
        errs[2, k] = np.hypot(*(rear_m - rear_k).T)
    return errs


def success_agreement(mj, kin, cfg: Config, tables: np.ndarray, n_starts: int, rng: np.random.Generator):
    """Success rate of each table on the same start states, on both backends, and how many of
    the MuJoCo trials diverged."""
    task = cfg.task
    g, h = sample_start(rng, (n_starts,), task)
    rates = np.zeros((2, len(tables)))
    diverged = 0
    for i, table in enumerate(tables):
        rep = np.repeat(table[None], n_starts, axis=0)
        for j, be in enumerate((mj, kin)):
            res = run_trials(be, rep, g, h, task)
            rates[j, i] = res.success.mean()
            diverged += int((res.outcome == Outcome.DIVERGED).sum()) if be is mj else 0
    return rates, diverged


def trajectory_overlay(path: Path, mj, kin, cfg: Config, table: np.ndarray, rng: np.random.Generator, n: int = 6):
    task = cfg.task
    g, h = sample_start(rng, (n,), task)
    tracks = {}
    for be in (mj, kin):
        pts = []
        run_trials(
            be,
            np.repeat(table[None], n, axis=0),
            g,
            h,
            task,
            on_step=lambda t, ids, s, a, be=be, pts=pts: pts.append((ids.copy(), be.observe(ids)[0].copy())),
        )
        tr = [[] for _ in range(n)]
        for ids, xy in pts:
            for i, p in zip(ids, xy, strict=True):
                tr[i].append(p)
        tracks[be.name] = [np.array(t) for t in tr]
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    for i in range(n):
        (line,) = ax.plot(*tracks["mujoco"][i].T, linewidth=2, alpha=0.6, label="MuJoCo" if i == 0 else None)
        ax.plot(*tracks["kinematic"][i].T, "--", color=line.get_color(), linewidth=1, label="kinematic" if i == 0 else None)
    ax.add_patch(plt.Circle((0, 0), task.goal_radius_m, color="green", alpha=0.2))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("trailer-rear paths, same table and start states (solid MuJoCo, dashed kinematic)")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    save_figure(fig, path)


def _fidelity(cfg: Config, vc: ValidationConfig, progress=print):
    """Horizon errors and success agreement: (the metrics, what the plots need)."""
    task = cfg.task
    rng = np.random.default_rng(vc.seed)
    mj = MujocoBackend(task, threads=vc.threads)
    kin = KinematicBackend(task, mj.geom)
    steps = int(round(vc.horizon_s / task.control_period_s))
    max_steps = 2 * steps

    progress(f"sampling {vc.n_states} states from closed-loop MuJoCo trials")
    qpos, qvel = sample_states(mj, cfg, vc.n_states, rng)
    progress(f"horizon errors over {max_steps} control steps")
    errs = horizon_errors(mj, cfg, qpos, qvel, max_steps, rng)
    rms = np.sqrt((errs[:2] ** 2).mean(axis=2))
    path_m = task.speed_mps * task.control_period_s * np.arange(1, max_steps + 1)
    rear_rel = errs[2].mean(axis=1) / path_m

    progress(f"success agreement: {vc.n_tables} tables x {vc.n_starts} start states")
    n_learned = vc.n_tables // 2
    learned = train_rl(kin, cfg, vc.seed + 1, n_learned, 300)["best"]
    tables = np.concatenate([random_tables(rng, (vc.n_tables - n_learned, task.n_states)), learned])
    rates, diverged = success_agreement(mj, kin, cfg, tables, vc.n_starts, rng)
    diff_pp = 100 * np.abs(rates[0] - rates[1])

    result = {
        "horizon_s": vc.horizon_s,
        "n_states": int(len(qpos)),
        "horizon_hitch_rms_deg": float(rms[0, steps - 1]),
        "horizon_goal_rms_deg": float(rms[1, steps - 1]),
        "horizon_rear_err_rel": float(rear_rel[steps - 1]),
        "horizon_rear_err_m": float(errs[2, steps - 1].mean()),
        "n_tables": int(len(tables)),
        "n_learned_tables": int(n_learned),
        "n_start_states": vc.n_starts,
        "success_rate_mujoco": rates[0].round(4).tolist(),
        "success_rate_kinematic": rates[1].round(4).tolist(),
        "success_rate_diff_pp_mean": float(diff_pp.mean()),
        "success_rate_diff_pp_max": float(diff_pp.max()),
        "diverged_trials_mujoco": diverged,
    }
    extra = {"rng": rng, "mj": mj, "kin": kin, "rms": rms, "rear_rel": rear_rel, "rates": rates, "learned": learned}
    extra |= {"tables": tables, "n_learned": n_learned, "max_steps": max_steps, "qpos": qpos}
    return result, extra


def fidelity(cfg: Config, vc: ValidationConfig = ValidationConfig(), progress=lambda msg: None) -> dict:
    """The validation's numbers for ``cfg``'s rig (no files): horizon errors and success agreement."""
    return _fidelity(cfg, vc, progress)[0]


def fidelity_plots(out: Path, cfg: Config, vc: ValidationConfig, x: dict) -> None:
    """The fidelity's figures: the error against the horizon, the success agreement of every
    table, and trajectories on both backends under one learned table."""
    task = cfg.task
    rng, mj, kin, rms, rear_rel, rates = x["rng"], x["mj"], x["kin"], x["rms"], x["rear_rel"], x["rates"]
    learned, tables, n_learned, max_steps, qpos = x["learned"], x["tables"], x["n_learned"], x["max_steps"], x["qpos"]
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    t_axis = task.control_period_s * np.arange(1, max_steps + 1)
    ax.plot(t_axis, rms[0], "o-", markersize=3, label="hitch angle RMS (deg)")
    ax.plot(t_axis, rms[1], "s-", markersize=3, label="goal angle RMS (deg)")
    ax.plot(t_axis, 100 * rear_rel, "^-", markersize=3, label="trailer-rear error / path (%)")
    ax.axvline(vc.horizon_s, color="gray", linestyle=":")
    ax.set_xlabel("horizon (s)")
    ax.set_title(f"MuJoCo vs kinematic from {len(qpos)} closed-loop states, same open-loop commands")
    ax.legend()
    ax.grid(alpha=0.3)
    save_figure(fig, out / "error_vs_horizon.png")
    fig, ax = plt.subplots(figsize=(5, 5), dpi=110)
    ax.scatter(rates[1, n_learned * 0 :], rates[0], c=["C0"] * (len(tables) - n_learned) + ["C1"] * n_learned)
    ax.plot([0, 1], [0, 1], color="gray", linewidth=0.8)
    ax.set_xlabel("success rate, kinematic")
    ax.set_ylabel("success rate, MuJoCo")
    ax.set_title(f"{len(tables)} tables x {vc.n_starts} shared starts (blue random, orange learned)", fontsize=9)
    ax.grid(alpha=0.3)
    save_figure(fig, out / "success_agreement.png")
    trajectory_overlay(out / "trajectories.png", mj, kin, cfg, learned[0], rng)


def validate(cfg: Config, out: Path, vc: ValidationConfig = ValidationConfig(), progress=print) -> dict:
    """Run the validation and write ``validation.json``, its tables (``VALIDATION.md``) and plots to ``out``."""
    t0 = time.perf_counter()
    task = cfg.task
    result, x = _fidelity(cfg, vc, progress)
    from memetic_mj import __version__
    from memetic_mj.rig.physics import physics_values

    result |= {"config": cfg.to_dict(), "validation": dataclasses.asdict(vc)}
    result["provenance"] = {"memetic_mj_version": __version__, "rig": physics_values(task)}
    fidelity_plots(out, cfg, vc, x)

    if vc.learning:
        progress(f"RL learning curves on both backends: {vc.learning_runs} runs x {vc.learning_trials} trials")
        curves = {}
        for backend, res in learning_experiments(cfg, vc, out).items():
            curves[backend] = rl_curve(res["outcome"], res["length"])
        a = np.array([r["success_rate"] for r in curves["mujoco"]])
        b = np.array([r["success_rate"] for r in curves["kinematic"]])
        result["rl_curve_diff_pp"] = float(100 * np.abs(a - b).mean())
        result["rl_curve_runs"] = vc.learning_runs
        result["rl_curve_trials"] = vc.learning_trials
        plot_curves(
            out / "rl_curves.png",
            [series_from_rows(curves[k], "trials_per_robot", k) for k in ("kinematic", "mujoco")],
            xlabel="trials",
            title=f"RL on both backends, same seeds ({vc.learning_runs} runs)",
        )
    if vc.sweep:
        from memetic_mj.experiments.physics_sweep import run_sweep, write_sweep

        smallest = ValidationConfig(seed=vc.seed, n_states=200, n_tables=10, n_starts=500, threads=vc.threads)
        rows = run_sweep(cfg, lambda c: fidelity(c, smallest), progress=progress)
        write_sweep(out, rows)
        result["physics_sweep"] = rows
    if vc.learning and vc.studies:
        kin_dir, mj_dir = (Path(d) for d in vc.studies)
        progress(f"curve equivalence of every learner: {kin_dir} vs {mj_dir}")
        eq = curve_equivalence(kin_dir, mj_dir)
        result["curve_equivalence"] = eq
        result["curve_equivalence_studies"] = [str(kin_dir), str(mj_dir)]
        plot_equivalence(
            out / "curve_equivalence.png",
            eq,
            f"learning curves, MuJoCo vs kinematic, same seeds: 90% CI of the mean paired difference, margin {100 * MARGIN:g} pp",
        )
    result["elapsed_s"] = round(time.perf_counter() - t0, 1)
    report = Report(data=result, json="validation.json", doc=document(result, 100 * MARGIN), md="VALIDATION.md")
    report.write(out)  # the data and its tables appear together, or neither
    return result
