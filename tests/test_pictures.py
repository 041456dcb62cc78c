"""Pictures users look at: policy.png beside every result, memetic-mj plot over any folders, and
the repair of a missing picture from the saved arrays."""

import csv
import json

import imageio.v3 as iio
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from memetic_mj.analysis.policy_plot import policy_grids
from memetic_mj.cli import main

ARGS = ["--runs", "3", "--no-progress"]


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    d = tmp_path_factory.mktemp("exp")
    out = {}
    runs = {"rl": ["--trials", "20"], "memetic": ["--trials", "6", "--population", "6"], "rl2": ["--trials", "20", "--seed", "4"]}
    for name, extra in runs.items():
        learner = name.rstrip("2")
        assert main(["train", learner, *ARGS, *extra, "--out", str(d / name)]) == 0
        out[name] = d / name
    return out


def _png(path):
    img = iio.imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 400
    assert img[..., :3].std() > 10  # not blank
    return img


def test_train_writes_a_policy_picture_from_the_saved_arrays(folders):
    for f in folders.values():
        _png(f / "policy.png")
    pol = np.load(folders["rl"] / "policies.npz")
    g = policy_grids(pol["best"], pol["scores"][:, 0], pol["visits"], 8)
    assert_array_equal(g["run0_left"].ravel(), pol["best"][0] == 0)
    assert_allclose(g["left_fraction"].ravel(), (pol["best"] == 0).mean(axis=0))
    lengths = np.load(folders["rl"] / "runs.npz")["length"]
    assert pol["visits"].sum() == lengths.sum()  # one visit per decision
    assert g["visit_share"].sum() == pytest.approx(1.0)


def test_missing_picture_is_made_again_and_nothing_else_is_touched(folders, capsys):
    f = folders["rl"]
    before = {p.name: p.stat().st_mtime_ns for p in f.iterdir()}
    (f / "policy.png").unlink()
    assert main(["train", "rl", *ARGS, "--trials", "20", "--out", str(f)]) == 0
    assert "repaired policy.png" in capsys.readouterr().out  # a progress line: stdout
    _png(f / "policy.png")
    after = {p.name: p.stat().st_mtime_ns for p in f.iterdir() if p.name != "policy.png"}
    assert after == {k: v for k, v in before.items() if k != "policy.png"}
    # a rerun with nothing to do writes nothing
    assert main(["train", "rl", *ARGS, "--trials", "20", "--out", str(f)]) == 0
    assert {p.name: p.stat().st_mtime_ns for p in f.iterdir() if p.name != "policy.png"} == after


def test_plot_on_the_fleet_clock_reads_the_time_windows(folders, tmp_path):
    out = tmp_path / "time.png"
    assert main(["plot", str(folders["rl2"]), "--x", "fleet_time_s", "--out", str(out)]) == 0
    with open(out.with_suffix(".csv")) as f:
        rows = list(csv.DictReader(f))
    for name in ("rl2",):
        with open(folders[name] / "curve_time.csv") as f:
            want = [(r["fleet_time_s"], r["success_rate"]) for r in csv.DictReader(f)]
        got = [(r["fleet_time_s"], r["success_rate"]) for r in rows if r["folder"] == str(folders[name])]
        assert got == want and got


def test_plot_overlays_folders_with_legends_and_the_csv_behind(folders, tmp_path):
    out = tmp_path / "cmp.png"
    assert main(["plot", str(folders["rl"]), str(folders["rl2"]), str(folders["memetic"]), "--out", str(out)]) == 0
    _png(out)
    with open(out.with_suffix(".csv")) as f:
        rows = list(csv.DictReader(f))
    labels = list(dict.fromkeys(r["label"] for r in rows))
    assert len(labels) == 3 and labels[0].startswith("rl, kinematic") and labels[2].startswith("memetic")
    assert "seed=0" in labels[0] and "seed=4" in labels[1]  # the setting that differs is named
    for name in ("rl", "rl2", "memetic"):
        with open(folders[name] / "curve.csv") as f:
            curve = list(csv.DictReader(f))
        mine = [r for r in rows if r["folder"] == str(folders[name])]
        assert [(r["trials_per_robot"], r["success_rate"], r["ci95_low"], r["ci95_high"]) for r in mine] == [
            (c["trials_per_robot"], c["success_rate"], c["ci95_low"], c["ci95_high"]) for c in curve
        ]


@pytest.mark.parametrize(
    "args,needle",
    [
        (["plot", "/nonexistent"], "no such folder"),
        (["plot", "{tmp}"], "no curve.csv"),
        (["plot", "{rl}", "--x", "generation"], "no 'generation' axis"),
        (["plot", "{memetic}", "--x", "fleet_time_s"], "no fleet-time window"),
        (["plot", "{rl}", "--out", "{tmp}/x.jpg"], ".png"),
    ],
)
def test_plot_bad_input_is_one_clear_error(folders, tmp_path, capsys, args, needle):
    args = [a.format(tmp=tmp_path, rl=folders["rl"], memetic=folders["memetic"]) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    json.dumps(err)


def test_plots_drawn_from_several_threads_at_once_all_succeed(tmp_path):
    """reproduce and ablate save experiments from threads; matplotlib's mathtext is not
    thread-safe, so every drawing function takes one lock (without it this fails reliably)."""
    import threading

    from memetic_mj.analysis.plotting import plot_curves

    errors = []
    series = [{"x": [1, 2, 3], "y": [0.1, 0.5, 0.9], "lo": [0, 0.4, 0.8], "hi": [0.2, 0.6, 1.0], "label": r"SARSA($\lambda$)"}]

    def work(i):
        try:
            for k in range(3):
                plot_curves(tmp_path / f"{i}_{k}.png", series, xlabel=rf"$x_{{{k}}}$", title=rf"$\delta^{{{i}}}$")
        except Exception as exc:  # noqa: BLE001 - any failure of a thread is the finding
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(list(tmp_path.glob("*.png"))) == 24
