"""Plots of learning curves with 95% confidence bands (matplotlib, headless Agg)."""

from __future__ import annotations

import functools
import io
import threading
from pathlib import Path

from memetic_mj.results_io import atomic_write_bytes

_LOCK = threading.RLock()


def one_at_a_time(plot):
    """Decorator of every function that draws: matplotlib is not thread-safe, and ``reproduce``
    and ``ablate`` save experiments from several threads at once."""

    @functools.wraps(plot)
    def locked(*args, **kwargs):
        with _LOCK:
            return plot(*args, **kwargs)

    return locked


def pyplot():
    """matplotlib.pyplot on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@one_at_a_time
def plot_curves(path: Path, series: list[dict], xlabel: str, title: str, ylabel: str = "success rate") -> None:
    """``series``: dicts with ``x``, ``y``, ``lo``, ``hi``, ``label`` and optional ``marker``."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    for s in series:
        (line,) = ax.plot(s["x"], s["y"], marker=s.get("marker"), markersize=3, label=s["label"])
        ax.fill_between(s["x"], s["lo"], s["hi"], color=line.get_color(), alpha=0.2, linewidth=0)
    _success_axes(ax, xlabel, ylabel, title, loc="lower right")
    save_figure(fig, path)


def _success_axes(ax, xlabel: str, ylabel: str, title: str, **legend) -> None:
    """Labels, the [0, 1] success range with its 0.9 line, a grid, the title and the legend."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 1)
    ax.axhline(0.9, color="gray", linewidth=0.6, linestyle=":")
    ax.grid(alpha=0.3)
    ax.set_title(title)
    ax.legend(**legend)


@one_at_a_time
def plot_panels(path: Path, panels: list[tuple[list[dict], str, str]], title: str, ylabel: str = "success rate") -> None:
    """Side-by-side panels sharing the y axis; each is (series as for :func:`plot_curves`,
    xlabel, panel title)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(6.2 * len(panels), 4.8), dpi=110, sharey=True, squeeze=False)
    for ax, (series, xlabel, sub) in zip(axes[0], panels, strict=True):
        for s in series:
            (line,) = ax.plot(s["x"], s["y"], marker=s.get("marker"), markersize=3, label=s["label"], markevery=0.05)
            ax.fill_between(s["x"], s["lo"], s["hi"], color=line.get_color(), alpha=0.2, linewidth=0)
        ax.set_xlabel(xlabel)
        ax.set_ylim(0, 1)
        ax.axhline(0.9, color="gray", linewidth=0.6, linestyle=":")
        ax.grid(alpha=0.3)
        ax.set_title(sub, fontsize=10)
        ax.legend(loc="lower right", fontsize=8)
    axes[0][0].set_ylabel(ylabel)
    fig.suptitle(title, fontsize=11)
    save_figure(fig, path)


@one_at_a_time
def plot_sweep(path: Path, lines: list[dict], xlabel: str, title: str, ylabel: str = "success rate") -> None:
    """Success against a setting: ``lines`` of dicts with ``x`` (numbers, or category names
    shown side by side), ``y``, ``lo``, ``hi``, ``label`` and ``marker``; 95% CI error bars."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    names = list(dict.fromkeys(x for line in lines for x in line["x"] if isinstance(x, str)))
    for k, line in enumerate(lines):
        if names:  # categories: one slot each, the lines' points side by side within it
            xs = [names.index(x) + (k - (len(lines) - 1) / 2) * 0.8 / max(len(lines), 1) for x in line["x"]]
        else:
            xs = line["x"]
        err = [
            [y - lo for y, lo in zip(line["y"], line["lo"], strict=True)],
            [hi - y for y, hi in zip(line["y"], line["hi"], strict=True)],
        ]
        ax.errorbar(
            xs,
            line["y"],
            yerr=err,
            marker=line.get("marker"),
            markersize=5,
            capsize=3,
            label=line["label"],
            linestyle="none" if names else "-",
        )
    if names:
        ax.set_xticks(range(len(names)), names)
    import textwrap

    title = "\n".join(textwrap.fill(line, 90) for line in title.split("\n"))
    _success_axes(ax, xlabel, ylabel, title, loc="lower left", fontsize=8)
    ax.title.set_fontsize(10)
    save_figure(fig, path)


def save_figure(fig, path: Path) -> None:
    """Lay out, write as PNG (atomically) and close a figure."""
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    pyplot().close(fig)
    atomic_write_bytes(Path(path), buf.getvalue())


def series_from_rows(rows: list[dict], x_key: str, label: str, marker: str | None = None) -> dict:
    return {
        "x": [r[x_key] for r in rows],
        "y": [r["success_rate"] for r in rows],
        "lo": [r["ci95_low"] for r in rows],
        "hi": [r["ci95_high"] for r in rows],
        "label": label,
        "marker": marker,
    }


@one_at_a_time
def plot_paths(path: Path, claims: list[dict], levels: list[float], looks: list[int], title: str) -> None:
    """A sequential design's checks across its looks, one panel per claim: each row's p value of
    its claimed direction (solid) and of its contradiction (dotted) at each look it was tested
    at, against each look's level (the grey steps); a row is decided where a line crosses them."""
    import math

    plt = pyplot()
    cols = min(4, len(claims)) or 1
    rows_n = math.ceil(len(claims) / cols) or 1
    fig, axes = plt.subplots(rows_n, cols, figsize=(3.6 * cols, 3.0 * rows_n), dpi=100, squeeze=False, sharey=True)
    for ax in axes.ravel()[len(claims) :]:
        ax.axis("off")
    for ax, c in zip(axes.ravel(), claims, strict=False):
        ax.step(looks, levels, where="mid", color="gray", linewidth=1.0)
        for row in c["checks"]:
            steps = row.get("path", [])
            runs = [st["runs"] for st in steps]
            pos = [max(st.get("p", 1.0), 1e-12) for st in steps]
            neg = [max(st.get("p_below_sesoi", st.get("p_reverse", 1.0)), 1e-12) for st in steps]
            if not runs:
                continue
            (line,) = ax.plot(runs, pos, marker="o", markersize=3, linewidth=1)
            ax.plot(runs, neg, marker="x", markersize=3, linewidth=0.8, linestyle=":", color=line.get_color())
        ax.set_yscale("log")
        ax.set_ylim(1e-6, 1.5)
        ax.set_xscale("log")
        ax.set_xticks(looks, [str(n) for n in looks])
        ax.xaxis.set_minor_locator(plt.NullLocator())
        ax.set_title(f"claim {c['id']}: {c['verdict']}", fontsize=9)
        ax.set_xlabel("runs per experiment", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("p (solid: holds; dotted: contradicted)", fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
