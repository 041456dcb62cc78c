"""Headless video of trials (``memetic-mj render``): offscreen ``mujoco.Renderer`` -> MP4.

Trials are simulated first by the same engine and MuJoCo backend as training, recording the
full qpos after every physics substep (stepping one substep per ``Batch.step`` call gives the
same trajectory as the engine's ``nstep`` calls: a test pins it). Frames then replay those
states into the renderer, so the video shows exactly the trajectory the engine computed.
In the picture: the goal marker, the trailer-rear path so far, and an overlay with the trial,
time, hitch and goal angles, the 64-state cell and the action, and the outcome, held for a
second at the end of each trial. ``camera='both'`` puts the following and top-down cameras side
by side.
"""

from __future__ import annotations

import os
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from memetic_mj.config import ConfigError, TaskConfig
from memetic_mj.engine.trials import run_trials
from memetic_mj.learners import best_policies
from memetic_mj.learners.base import random_tables
from memetic_mj.readers import experiment_config, read_policies_npz
from memetic_mj.results_io import adopt, atomic_write_bytes, staged
from memetic_mj.rig.frames import FrameMaker, check_frame_size, make_renderer, overlay
from memetic_mj.rig.mujoco_backend import MujocoBackend
from memetic_mj.rig.observers import BackendObserver
from memetic_mj.rig.physics import model_layout_geometry
from memetic_mj.rig.task import LEFT, Outcome, observe, sample_start

__all__ = ["FrameMaker", "check_frame_size", "make_renderer", "overlay", "render_video", "simulate", "load_policy"]

CAMERAS = ("follow", "top_down", "both")
OUTCOME_TEXT = {
    Outcome.SUCCESS: "SUCCESS",
    Outcome.JACKKNIFE: "JACKKNIFE",
    Outcome.MISSED_GOAL: "MISSED GOAL",
    Outcome.CAPPED: "STEP CAP",
    Outcome.DIVERGED: "DIVERGED",
}


@dataclass
class Episode:
    """One recorded trial: qpos and trailer-rear xy after every substep, decisions per control step."""

    qpos: np.ndarray  # (substeps + 1, nq)
    rear_xy: np.ndarray  # (substeps + 1, 2)
    decisions: list = field(default_factory=list)  # (t, state, action, hitch, goal) per control step
    outcome: int = Outcome.RUNNING


class SubstepRecorder(BackendObserver):
    """Records every simulation's qpos and trailer-rear xy at its reset and after every physics
    substep (the MuJoCo backend then steps one substep per ``Batch.step`` call, the same
    trajectory; divergence checks stay on)."""

    substeps = True

    def __init__(self):
        self.snapshots = []

    def on_reset(self, backend, ids):
        self.snapshots.append((ids.copy(), backend.qpos(ids), backend.trailer_rear_xy(ids)))

    def on_substep(self, backend, ids):
        self.snapshots.append((ids.copy(), backend.qpos(ids), backend.trailer_rear_xy(ids)))

    def trajectory(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, trailer rear xy) of rig ``i`` at its reset and after every substep it took."""
        qpos, rear = [], []
        for ids, q, r in self.snapshots:
            k = np.searchsorted(ids, i)
            if k < len(ids) and ids[k] == i:
                qpos.append(q[k])
                rear.append(r[k])
        return np.array(qpos), np.array(rear)


def simulate(
    task: TaskConfig, table: np.ndarray, episodes: int, rng: np.random.Generator, threads=1, build: int = 0, votes=None
) -> list[Episode]:
    """Run ``episodes`` trials of one policy table from sampled start states, recorded, on the
    rig of the fleet's build ``build`` (0 for identical robots); ``votes`` (S,): its memes'
    signed votes, under an encoding that votes (default: equal votes). A decision's state is
    its meme (an int), or the tuple of its active memes."""
    be = MujocoBackend(task, threads=threads)
    rec = be.add_observer(SubstepRecorder())
    g, h = sample_start(rng, (episodes,), task)
    log = []

    def on_step(t, ids, states, actions):
        hitch, goal, _ = observe(*be.observe(ids))
        log.append((t, ids.copy(), states.copy(), actions.copy(), hitch, goal))

    builds = np.full(episodes, build) if len(be.builds) > 1 else None
    votes = None if votes is None else np.repeat(np.asarray(votes, float)[None], episodes, axis=0)
    res = run_trials(be, np.repeat(table[None], episodes, axis=0), g, h, task, on_step=on_step, builds=builds, votes=votes)
    out = []
    for i in range(episodes):  # unpacking the recording, once per episode
        decisions = [
            (t, int(s[k]) if s.ndim == 1 else tuple(s[k].tolist()), int(a[k]), float(hh[k]), float(gg[k]))
            for t, ids, s, a, hh, gg in log
            for k in np.flatnonzero(ids == i)
        ]
        qpos, rear = rec.trajectory(i)
        out.append(Episode(qpos, rear, decisions, int(res.outcome[i])))
    return out


PICKS = ("any", "failure", "success")


def simulate_picked(
    task: TaskConfig,
    table: np.ndarray,
    episodes: int,
    rng: np.random.Generator,
    pick: str,
    max_starts: int = 200,
    build: int = 0,
    votes=None,
) -> tuple[list[Episode], int]:
    """``episodes`` recorded trials whose outcome is ``pick`` (a failure: anything but success),
    from the start states ``rng`` draws in turn, batch by batch (at most ``max_starts``), and how
    many starts were drawn. ``any`` is :func:`simulate`."""
    if pick == "any":
        return simulate(task, table, episodes, rng, build=build, votes=votes), episodes
    if pick not in PICKS:
        raise ConfigError(f"--pick must be one of {', '.join(PICKS)}, got {pick!r}")
    kept: list[Episode] = []
    drawn = 0
    while len(kept) < episodes and drawn < max_starts:
        batch = min(max(2 * episodes, 8), max_starts - drawn)
        eps = simulate(task, table, batch, rng, build=build, votes=votes)
        drawn += batch
        want = [e for e in eps if (e.outcome == Outcome.SUCCESS) == (pick == "success")]
        kept += want[: episodes - len(kept)]
    if len(kept) < episodes:
        raise ConfigError(
            f"--pick {pick}: only {len(kept)} of {drawn} start states end in {pick} for this policy "
            f"(asked for {episodes}); ask for fewer episodes or another --seed"
        )
    return kept, drawn


def load_policy(
    policy: str, run: int, task: TaskConfig | None, rng: np.random.Generator, robot: int | None = None, model: str | None = None
):
    """(table, votes, task, label, build) for ``policy``: a train output folder, 'random', 'left'
    or 'right'; ``votes`` (S,) are its memes' signed votes under an encoding that votes (as the
    learner acts on them; None: equal votes, or an encoding of one meme a step). ``robot``: that
    individual's table of a population learner's run (default: the run's best), on its own build
    of a mixed fleet (robot i drives build i % the fleet's size; a single-robot learner's run r
    drives build r % size). ``model``: the MJCF rig to show it on (default: the task's); a
    MuJoCo-trained policy shown on a rig other than its own (by SHA-256)
    is said on stderr."""
    table, votes, task, label, build, trained_on = _load_policy(policy, run, task, rng, robot)
    if model is not None:
        task = task.with_model(model)
    if trained_on is not None:
        from memetic_mj.rig.geometry import model_fingerprint

        if model_fingerprint(task.model_file) != trained_on:
            print(
                f"render: note: {policy} was trained on a rig with SHA-256 {trained_on[:12]}…, not {task.model_path}'s "
                f"(give --model the rig it ran on to see it there)",
                file=sys.stderr,
            )
    return table, votes, task, label, build


def _load_policy(policy: str, run: int, task: TaskConfig | None, rng: np.random.Generator, robot: int | None):
    """:func:`load_policy`'s (table, votes, task, label, build) and the SHA-256 of the rig a MuJoCo
    result trained on (None for a baseline or a kinematic result)."""
    if policy in ("random", "left", "right"):
        if robot is not None:
            raise ConfigError(f"--robot applies to a saved population, not the {policy} policy")
        task = (task or TaskConfig()).validate()
        if policy == "random":
            table = random_tables(rng, (task.n_states,))
        else:
            table = np.full(task.n_states, LEFT if policy == "left" else 1 - LEFT, dtype=np.int8)
        return table, None, task, f"{policy} policy", 0, None
    d = Path(policy)
    if not d.is_dir():
        what = "is a file, not" if d.exists() else "is neither random, left, right nor"
        raise ConfigError(f"--policy {policy} {what} a train output folder")
    pf, cf = d / "policies.npz", d / "config.json"
    if not pf.exists() or not cf.exists():
        raise ConfigError(f"--policy {policy}: expected a train output folder with policies.npz and config.json")
    meta, saved = experiment_config(cf, "--policy")
    saved_task = saved.task
    if task is not None and task.n_states != saved_task.n_states:
        raise ConfigError(f"--policy {policy}: tables have {saved_task.n_states} states, the --config task has {task.n_states}")
    task = task or saved_task
    arrays = read_policies_npz(pf, meta, task.n_states, "--policy")
    tables, all_votes = best_policies(task, meta.get("learner", ""), arrays)
    if not 0 <= run < tables.shape[0]:
        raise ConfigError(f"--run {run} is out of range: {policy} holds runs 0..{tables.shape[0] - 1}")
    label = f"{meta.get('learner', '?')} run {run} ({meta.get('backend', '?')})"
    population = arrays["tables"].shape[1]
    if robot is None:
        table, index = tables[run], run if population == 1 else None
    else:
        if population == 1:
            raise ConfigError(f"--robot: {policy} is a single-robot learner's (its run {run} is one robot); leave --robot out")
        if not 0 <= robot < population:
            raise ConfigError(f"--robot {robot} is out of range: {policy} has robots 0..{population - 1}")
        table, index = arrays["tables"][run, robot], robot
        label += f" robot {robot}"
    build = 0
    if not task.fleet.identical:
        if index is None:  # a run's best individual: which robot it is, is not saved
            raise ConfigError(f"--policy {policy} is a mixed fleet: name the robot to show with --robot I (its build is I's)")
        build = index % task.fleet.size
        from memetic_mj.rig.geometry import build_geometries

        g = build_geometries(task)[build]
        label += f", build {build}: trailer {g.trailer_length_m:.2f} m, hitch {g.hitch_offset_m:.2f} m"
        label += f", wheelbase {g.wheelbase_m:.2f} m"
    votes = None if all_votes is None or robot is not None else all_votes[run]  # the run's best, as the learner acts on it
    if task.memes_per_step > 1 and robot is not None and "scores" in arrays:  # one robot's own table and scores
        votes = task.encoding.vote_weights(table, arrays["scores"][run, robot])
    return table.astype(np.int8), votes, task, label, build, meta.get("model_sha256")


def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"--size must look like 640x480, got '{text}'") from None
    if w <= 0 or h <= 0 or w % 16 or h % 16:
        raise ConfigError(f"--size {w}x{h}: width and height must be positive multiples of 16")
    return w, h


def frame_plan(episodes: list[Episode], fps: int, dt_s: float) -> list[tuple[int, int, bool]]:
    """(episode, substep index, hold) of every frame: real time, then one second held per trial."""
    plan = []
    for e, ep in enumerate(episodes):
        n_sub = len(ep.qpos) - 1
        duration = n_sub * dt_s
        n = int(np.floor(duration * fps)) + 1
        for i in range(n):
            plan.append((e, min(n_sub, int(round(i / fps / dt_s))), False))
        plan += [(e, n_sub, True)] * fps
    return plan


def meme_text(task: TaskConfig, state) -> str:
    """The overlay's words for a decision's active memes: the paper's cell and its bins; a
    meme's plane and cell; or, with several a step, each tiling's meme and that they vote."""
    nb = task.n_bins
    if task.encoding.default:
        return f"cell {state:2d} (hitch bin {state // nb}, goal bin {state % nb})"
    if isinstance(state, tuple):
        return f"memes {' '.join(str(s) for s in state)} (vote of {len(state)} tilings)"
    for plane in reversed(task.encoding.planes(task)):
        if state >= plane.base:
            i, j = divmod(state - plane.base, plane.shape[1])
            where = f"{plane.label}, " if plane.label else ""
            return f"meme {state:3d} ({where}hitch cell {i}, goal cell {j})"
    return f"meme {state}"


def caption(task: TaskConfig, ep: Episode, step: int, t_s: float, head: str) -> list[str]:
    """A frame's three lines of text: the trial and its time, the two angles the robot sees, and
    the meme it acts on with its steering, at decision ``step`` (the last one past the end)."""
    _, state, action, hitch, goal = ep.decisions[min(step, len(ep.decisions) - 1)]
    steer = "left" if action == LEFT else "right"
    return [
        f"{head}  t = {t_s:5.1f} s",
        f"hitch {np.degrees(hitch):+6.1f} deg   goal {np.degrees(goal):+6.1f} deg",
        f"{meme_text(task, state)}  steer {steer}",
    ]


def _rig_of(task: TaskConfig, build: int):
    """(MjModel, layout) of the fleet's build ``build`` (the one model of an identical fleet)."""
    model, layout, geom = model_layout_geometry(task)
    if not task.fleet.identical:
        from memetic_mj.rig.physics import build_models

        model = build_models(task, geom)[build]
    return model, layout


def _video_folder(out: Path) -> Path:
    """The folder a video ``out`` is written in; an ``out`` that is not an .mp4 in a writable
    folder is a ConfigError."""
    if out.suffix.lower() != ".mp4":
        raise ConfigError(f"--out {out}: the video must be an .mp4 file")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise ConfigError(f"--out {out}: folder {parent} does not exist or is not writable")
    return parent


def render_video(
    episodes: list[Episode],
    task: TaskConfig,
    out: Path,
    width: int,
    height: int,
    camera: str,
    fps: int,
    label: str = "",
    progress: bool | None = None,
    frame_hook=None,
    still: Path | None = None,
    build: int = 0,
) -> int:
    """Render ``episodes`` to ``out`` (MP4, written to a temporary name first), and one frame to
    ``still`` (PNG) if given; the rig is the fleet's build ``build``. Returns the frame count."""
    import imageio.v2 as imageio
    from tqdm.auto import tqdm

    model, layout = _rig_of(task, build)
    dt = model.opt.timestep
    plan = frame_plan(episodes, fps, dt)
    out = Path(out)
    parent = _video_folder(out)
    still_png = None
    still_at = next((i for i, (e, k, hold) in enumerate(plan) if e == 0 and k * dt >= 0.6 * (len(episodes[0].qpos) - 1) * dt), 0)
    maker = FrameMaker(model, width, height, camera)
    fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{out.stem}.", suffix=".mp4")
    os.close(fd)
    try:
        writer = imageio.get_writer(
            tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264", quality=6, macro_block_size=16, ffmpeg_log_level="error"
        )
        try:
            bar = tqdm(plan, desc="rendering", unit="frame", disable=None if progress is None else not progress, leave=False)
            for i, (e, k, hold) in enumerate(bar):
                ep = episodes[e]
                raw = maker.frame(ep.qpos[k], ep.rear_xy[: k + 1])
                big = OUTCOME_TEXT.get(Outcome(ep.outcome)) if hold else None
                img = overlay(raw, caption(task, ep, k // layout.nsub, k * dt, f"{label}  trial {e + 1}/{len(episodes)}"), big)
                if frame_hook is not None:
                    frame_hook(raw, img, ep.qpos[k], maker.data.qpos.copy())
                writer.append_data(img)
                if still is not None and i == still_at:
                    import imageio.v3 as iio

                    still_png = iio.imwrite("<bytes>", img, extension=".png")
        finally:
            writer.close()
        with staged():  # the video and its still appear together, or neither
            if still is not None:
                atomic_write_bytes(Path(still), still_png)
            adopt(tmp, out)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    finally:
        maker.close()
    return len(plan)
