"""``policy.png``: what a learner learned, as pictures of the 8 x 8 state table.

Three panels over the (hitch bin, goal bin) grid of the paper's 64 states:

1. run 0's best policy: left / right by colour, the learner's confidence in the action (its
   score, |Q(left) - Q(right)| for SARSA; none for the GA) by shade;
2. across runs, the fraction of best policies choosing "left" in each cell;
3. how often each cell was visited: the share of all decisions of the training taken there.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from memetic_mj.analysis.plotting import one_at_a_time, pyplot, save_figure
from memetic_mj.rig.task import LEFT, RIGHT


def policy_grids(best: np.ndarray, confidence: np.ndarray | None, visits: np.ndarray | None, n_bins: int) -> dict:
    """The arrays behind the three panels, each (n_bins, n_bins) with rows = hitch bins."""
    shape = (n_bins, n_bins)
    out = {
        "run0_left": (best[0] == LEFT).reshape(shape),
        "run0_confidence": (np.ones(best.shape[1]) if confidence is None else confidence[0]).reshape(shape),
        "left_fraction": (best == LEFT).mean(axis=0).reshape(shape),
    }
    if visits is not None:
        v = visits.sum(axis=0).astype(float)
        out["visit_share"] = (v / max(v.sum(), 1)).reshape(shape)
    return out


def _panels(g: dict, shade: np.ndarray, runs: int, shade_words: str, visit_words: str, **imshow):
    """The three panels both policy figures draw (a figure and its axes): run 0's best policy
    (blue left, red right, ``shade`` its alpha), the fraction of ``runs`` choosing left, and the
    share of decisions, from ``g`` (``run0_left``, ``left_fraction`` and ``visit_share`` where
    recorded); ``imshow``: the images' extent and interpolation."""
    plt = pyplot()
    from matplotlib.colors import LogNorm

    fig, axes = plt.subplots(1, 3, figsize=(13.5, 4.6), dpi=100)
    rgba = np.zeros((*g["run0_left"].shape, 4))
    rgba[..., :3] = np.where(g["run0_left"][..., None], [0.13, 0.4, 0.85], [0.85, 0.2, 0.15])
    rgba[..., 3] = 0.15 + 0.85 * np.clip(shade, 0, 1)
    panels = [
        (rgba, None, f"run 0's best policy\n(blue left, red right; shade = {shade_words})"),
        (g["left_fraction"], dict(cmap="coolwarm_r", vmin=0, vmax=1), f"fraction of {runs} runs choosing left"),
    ]
    if "visit_share" in g:
        share = np.maximum(g["visit_share"], 1e-6)
        panels.append((share, dict(cmap="viridis", norm=LogNorm(vmin=1e-5, vmax=1)), visit_words))
    for ax, (img, kw, name) in zip(axes, panels, strict=False):
        im = ax.imshow(img, origin="lower", **imshow, **(kw or {}))
        if kw is not None:
            fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
        ax.set_title(name, fontsize=9)
    return fig, axes


@one_at_a_time
def plot_policy(path: Path, best, confidence, visits, n_bins: int, title: str) -> None:
    g = policy_grids(best, confidence, visits, n_bins)
    edges = np.linspace(-90, 90, n_bins + 1)
    ticks = np.arange(n_bins + 1) - 0.5
    fig, axes = _panels(g, g["run0_confidence"], len(best), "confidence", "share of all decisions per cell")
    if "visit_share" not in g:
        axes[2].text(0.5, 0.5, "visits not recorded\n(results older than this figure)", ha="center", va="center")
    for ax in axes:
        ax.set_xticks(ticks, [f"{e:.0f}" for e in edges], fontsize=7)
        ax.set_yticks(ticks, [f"{e:.0f}" for e in edges], fontsize=7)
        ax.set_xlabel("goal angle (deg)")
        ax.set_ylabel("hitch angle (deg)")
    fig.suptitle(title, fontsize=10)
    save_figure(fig, path)


def encoded_maps(best: np.ndarray, votes: np.ndarray, visits: np.ndarray | None, task, step_deg: float = 2.0):
    """The arrays behind :func:`plot_encoded_policy`, on a fine (hitch, goal) grid of
    ``step_deg`` (rows = hitch) at the task's reference distance (half the start distance): run
    0's action and the strength of its vote, the fraction of runs choosing left, and the share
    of decisions taken at each point's memes (their mean over the tilings). ``best`` (R, S):
    each run's best table; ``votes`` (R, S): its memes' signed votes
    (:meth:`~memetic_mj.learners.base.Learner.saved_votes`)."""
    from memetic_mj.rig.task import encode

    deg = np.arange(-90 + step_deg / 2, 90, step_deg)
    hh, gg = np.meshgrid(np.radians(deg), np.radians(deg), indexing="ij")
    memes = encode(hh.ravel(), gg.ravel(), 0.5 * task.start_distance_m, task)  # (P, k)
    vote = np.zeros((len(best), len(memes)))
    for q in range(memes.shape[1]):  # + right, - left
        vote += votes[:, memes[:, q]]
    first = best[:, memes[:, 0]]
    right = np.where(vote > 0, True, np.where(vote < 0, False, first == RIGHT))
    shape = hh.shape
    strength = np.abs(vote[0]) / max(np.abs(vote[0]).max(), 1e-12)
    out = {
        "deg": deg,
        "run0_left": (~right[0]).reshape(shape),
        "run0_strength": strength.reshape(shape),
        "left_fraction": (~right).mean(axis=0).reshape(shape),
    }
    if visits is not None:
        v = visits.sum(axis=0).astype(float)
        share = v / max(v.sum(), 1)
        out["visit_share"] = share[memes].mean(axis=1).reshape(shape)
    return out


@one_at_a_time
def plot_encoded_policy(path: Path, best, votes, visits, task, title: str) -> None:
    """``policy.png`` under an encoding other than the paper's grid: the same three panels as
    :func:`plot_policy`, drawn as maps over the angles (each point's action is the vote of the
    memes active there; one meme: its action), at half the start distance."""
    g = encoded_maps(best, votes, visits, task)
    fig, axes = _panels(
        g, g["run0_strength"], len(best), "strength of the vote", "share of decisions per meme (mean of the active)",
        extent=(-90, 90, -90, 90), interpolation="nearest",
    )  # fmt: skip
    if "visit_share" not in g:
        axes[2].text(0.5, 0.5, "visits not recorded", ha="center", va="center", transform=axes[2].transAxes)
    for plane in task.encoding.planes(task)[:1]:  # the first plane's cell edges, faintly
        for e in np.degrees(plane.hitch_edges[1:-1]):
            axes[0].axhline(e, color="k", lw=0.3, alpha=0.3)
        for e in np.degrees(plane.goal_edges[1:-1]):
            axes[0].axvline(e, color="k", lw=0.3, alpha=0.3)
    for ax in axes:
        ax.set_xlabel("goal angle (deg)")
        ax.set_ylabel("hitch angle (deg)")
    fig.suptitle(f"{title}\nencoding {task.encoding.label()}, at {0.5 * task.start_distance_m:g} m from the goal", fontsize=10)
    save_figure(fig, path)
