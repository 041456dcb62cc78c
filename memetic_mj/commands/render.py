"""``memetic-mj render``."""

from __future__ import annotations

import argparse
from pathlib import Path

from memetic_mj.commands.common import (
    add_model_arg,
    add_regime_arg,
    path_arg,
    positive_int,
    regime_of,
    seed_arg,
)
from memetic_mj.config import ConfigError
from memetic_mj.learners import load_config
from memetic_mj.resources import check_fits
from memetic_mj.results_io import (
    check_output_file,
)

NAME = "render"
ORDER = 40  # its place in --help


def parser_args() -> dict:
    """The keyword arguments of this command's sub-parser (help, description, epilog)."""
    return dict(
        help="headless MP4 video of trials of a saved or baseline policy on the MuJoCo rig",
        description="Simulate N trials of a policy on the MuJoCo backend (recording every substep) and render "
        "them offscreen (MUJOCO_GL=egl by default, osmesa as the fallback) into an MP4.",
        epilog="examples:\n  memetic-mj render --policy results/kinematic/memetic --episodes 3 --out memetic.mp4\n"
        "  memetic-mj render --policy random --camera both --size 640x480 --out random.mp4",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def add_arguments(p) -> None:
    p.add_argument(
        "--policy",
        required=True,
        metavar="DIR|random|left|right",
        help="a train/reproduce experiment folder (its best table of --run), or a baseline policy",
    )
    p.add_argument("--run", type=int, default=0, help="which run's policy to show (default 0)")
    p.add_argument(
        "--robot",
        type=int,
        metavar="I",
        help="a population learner's robot I of that run (default: the run's best); in a mixed fleet, on robot I's own build",
    )
    p.add_argument("--episodes", type=positive_int, default=3, help="trials to show (default 3)")
    p.add_argument("--seed", type=seed_arg, default=0, help="seed for the start states (and the random policy)")
    p.add_argument(
        "--pick",
        choices=("any", "failure", "success"),
        default="any",
        help="show only trials with that outcome: the first ones among the seed's start states, drawn in turn "
        "(up to 200; the count drawn is printed and shown in the video). Default any: the first --episodes starts",
    )
    p.add_argument("--camera", choices=("follow", "top_down", "both"), default="both", help="default both, side by side")
    p.add_argument("--size", default="640x480", metavar="WxH", help="per-camera frame size, multiples of 16")
    p.add_argument("--fps", type=positive_int, default=30)
    p.add_argument("--config", metavar="FILE.toml", help="task settings (default: those saved with the policy)")
    add_model_arg(p, "the policy's saved model, else models/truck_trailer.xml")
    add_regime_arg(p, " (on top of the policy's own: a kinematic-trained table shown on icy ground)")
    p.add_argument("--out", type=path_arg, required=True, metavar="FILE.mp4")
    p.add_argument("--still", type=path_arg, metavar="FILE.png", help="also save one frame (60%% into the first trial) as a PNG")
    p.add_argument("--no-progress", action="store_true")


def run(a) -> int:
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
    table, votes, task, label, build = load_policy(a.policy, a.run, task, rng, a.robot, a.model)
    regime = regime_of(a)
    if regime is not None and not regime.nominal:
        task = task.in_regime(regime)
        label = f"{label} | regime {task.regime.label()}"
    model = model_layout_geometry(task)[0]
    check_frame_size(model, width, height)
    per_episode = task.max_steps * round(task.control_period_s / model.opt.timestep) * (model.nq + 3) * 8
    check_fits(
        a.episodes * (per_episode + MUJOCO_RIG_BYTES), f"--episodes {a.episodes} (recorded substeps)", "render fewer episodes"
    )
    episodes, drawn = simulate_picked(task, table, a.episodes, rng, a.pick, build=build, votes=votes)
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
