"""Every failure is one clear line with exit code 2, and nothing on disk is left inconsistent:
one test (or a parametrized family) per class of failure."""

import errno
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from memetic_mj.cli import main

TINY = ["--runs", "2", "--trials", "4", "--no-progress"]


def cli(*args):
    return subprocess.run([sys.executable, "-m", "memetic_mj", *args], capture_output=True, text=True, timeout=300)


def one_line_exit_2(r, needle):
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith("memetic-mj: error:") and needle in lines[0], lines[0]


@pytest.fixture(scope="module")
def exp(tmp_path_factory):
    d = tmp_path_factory.mktemp("exp") / "rl"
    assert main(["train", "rl", *TINY, "--out", str(d)]) == 0
    return d


# 1. OS errors and output targets, checked before the work starts
@pytest.mark.parametrize(
    "make,args,needle",
    [
        ("file", ["train", "rl", *TINY, "--out", "{f}/sub"], "is a file, not a folder"),
        ("link", ["train", "rl", *TINY, "--out", "{link}"], "dangling symbolic link"),
        ("dir", ["render", "--policy", "left", "--episodes", "1", "--size", "64x48", "--out", "{d}.mp4"], "is a folder"),
        ("dir", ["render", "--policy", "left", "--size", "64x48", "--out", "{t}/v.mp4", "--still", "{d}.png"], "is a folder"),
        ("dir", ["bench", "--quick", "--json", "{d}.mp4"], "is a folder"),
        ("file", ["validate", "--out", "{f}/v"], "is a file, not a folder"),
        ("dir", ["validate", "--out", "{t}"], "is a folder"),  # validation.json is a folder there
        ("file", ["reproduce", "--runs", "1", "--out", "{f}/r"], "is a file, not a folder"),
        ("none", ["train", "rl", *TINY, "--out", ""], "must not be empty"),
    ],
)
def test_output_targets_are_checked_before_any_work(tmp_path, make, args, needle):
    f, link, d = tmp_path / "plain", tmp_path / "link", tmp_path / "x"
    if make == "file":
        f.write_text("a file")
    elif make == "link":
        link.symlink_to(tmp_path / "missing" / "target")
    elif make == "dir":
        d.with_suffix(".mp4").mkdir()
        d.with_suffix(".png").mkdir()
        (tmp_path / "validation.json").mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    r = cli(*[a.format(f=f, link=link, d=d, t=tmp_path) for a in args])
    one_line_exit_2(r, needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_a_full_disk_is_one_line_and_the_folder_is_not_marked_complete(tmp_path, monkeypatch, capsys):
    import memetic_mj.analysis.plotting as plotting
    import memetic_mj.results_io as rio

    real = rio.atomic_write_bytes

    def full(path, data):
        if path.name == "curve.png":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, data)

    out = tmp_path / "e"
    monkeypatch.setattr(plotting, "atomic_write_bytes", full)  # the figures are where the disk fills up
    assert main(["train", "rl", *TINY, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0]
    assert '"status": "running"' in (out / "config.json").read_text()  # the marker is the last write
    monkeypatch.setattr(plotting, "atomic_write_bytes", real)  # space freed: the rerun completes the folder
    assert main(["train", "rl", *TINY, "--out", str(out)]) == 0
    assert (out / "curve.png").is_file() and '"status": "complete"' in (out / "config.json").read_text()
    assert not (out / "chunks").exists()


# 2. a rerun with nothing to do changes nothing, a missing part is repaired
def test_reproduce_rerun_changes_nothing(tmp_path):
    args = ["reproduce", "--runs", "2", "--trials-rl", "20", "--trials-pop", "10", "--only", "rl,ga_k1", "--no-progress"]
    out = tmp_path / "rep"
    assert main([*args, "--out", str(out)]) == 0
    stamp = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.rglob("*") if p.is_file()}
    assert main([*args, "--out", str(out)]) == 0
    assert {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.rglob("*") if p.is_file()} == stamp
    (out / "rl" / "curve.csv").unlink()
    assert main([*args, "--out", str(out)]) == 0
    assert (out / "rl" / "curve.csv").read_bytes() == stamp[out / "rl" / "curve.csv"][1]


def test_a_folder_from_before_the_fleet_clock_is_brought_up_to_date_without_training(tmp_path, capsys):
    args = ["train", "ga", "--runs", "2", "--trials", "6", "--population", "6", "--no-progress"]
    new, old = tmp_path / "new", tmp_path / "old"
    assert main([*args, "--out", str(new)]) == 0
    shutil.copytree(new, old)
    # what the first wave wrote: runs.npz without the clock, curve.csv without fleet_time_s
    with np.load(old / "runs.npz") as z:
        np.savez_compressed(old / "runs.npz", outcome=z["outcome"], length=z["length"])
    rows = [r.split(",") for r in (old / "curve.csv").read_text().splitlines()]
    col = rows[0].index("fleet_time_s")
    (old / "curve.csv").write_text("".join(",".join(r[:col] + r[col + 1 :]) + "\n" for r in rows))
    (old / "curve_time.csv").unlink()
    policies = (old / "policies.npz").read_bytes()
    capsys.readouterr()
    assert main([*args, "--out", str(old)]) == 0
    assert "repaired runs.npz, curve.csv, curve_time.csv" in capsys.readouterr().out  # a progress line: stdout
    for f in ("runs.npz", "curve.csv", "curve_time.csv", "config.json"):
        assert (old / f).read_bytes() == (new / f).read_bytes(), f
    assert (old / "policies.npz").read_bytes() == policies


# 3. non-finite and out-of-range values name the key and show the value
@pytest.mark.parametrize(
    "toml,needle",
    [
        ("[task]\nspeed_mps = inf\n", "task.speed_mps' must be a finite number, got inf"),
        ("[task]\nstart_distance_m = nan\n", "must be a finite number, got nan"),
        ("[ga]\nfitness_bonus = inf\n", "got inf"),
        ("[task]\ngoal_radius_m = -1.0\n", "task.goal_radius_m must be in (0, 1000], got -1.0"),
        ("[sarsa]\nepsilon = 1.5\n", "sarsa.epsilon must be in [0, 1], got 1.5"),
        ("[rl]\nmode = 'often'\n", "got 'often'"),
    ],
)
def test_bad_values_name_key_and_value(tmp_path, toml, needle):
    f = tmp_path / "c.toml"
    f.write_text(toml)
    one_line_exit_2(cli("train", "rl", "--config", str(f), *TINY, "--out", str(tmp_path / "o")), needle)
    assert not (tmp_path / "o").exists()


def test_config_json_is_strict_json(exp):
    text = (exp / "config.json").read_text()
    assert "Infinity" not in text and "NaN" not in text
    from memetic_mj.results_io import write_json

    with pytest.raises(ValueError):
        write_json(exp / "x.json", {"a": float("inf")})
    assert not (exp / "x.json").exists()


# 4. files that cannot be decoded are named, and how
def test_undecodable_files_are_named(tmp_path, exp):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes("[task]\n# caf\xe9\n".encode("latin-1"))
    one_line_exit_2(cli("train", "rl", "--config", str(bad), *TINY), "not UTF-8")
    for name, content, needle in (
        ("policies.npz", (exp / "policies.npz").read_bytes()[:200], "not a readable .npz file"),  # truncated
        ("policies.npz", b"garbage" * 50, "not a readable .npz file"),
        ("config.json", b"{not json", "not readable JSON"),
    ):
        d = tmp_path / f"copy_{name}_{len(content)}"
        d.mkdir()
        for f in ("policies.npz", "config.json"):
            (d / f).write_bytes((exp / f).read_bytes())
        (d / name).write_bytes(content)
        r = cli("render", "--policy", str(d), "--size", "64x48", "--out", str(tmp_path / "v.mp4"))
        one_line_exit_2(r, needle)
        assert name in r.stderr and "allow_pickle" not in r.stderr


# 5. unbounded work is refused with an estimate, before anything is written
def test_an_experiment_that_cannot_fit_in_memory_is_refused(tmp_path):
    out = tmp_path / "huge"
    r = cli("train", "rl", "--runs", "1000000000", "--out", str(out))
    one_line_exit_2(r, "GiB of memory")
    assert not out.exists()


# 6. messages that do not mislead
def test_messages_say_what_is_wrong(tmp_path):
    one_line_exit_2(cli("train", "rl", "--config", str(tmp_path), *TINY), "is a folder")
    one_line_exit_2(cli("reproduce", "--trials-pop", "4", "--out", str(tmp_path / "r")), "--trials-pop must be at least 10")
    one_line_exit_2(cli("validate", "--states", "10", "--out", str(tmp_path / "v")), "must be at least 200")
    r = cli("render", "--policy", "left", "--size", "100000x100000", "--out", str(tmp_path / "v.mp4"))
    one_line_exit_2(r, "offscreen buffer")
    model = tmp_path / "broken.xml"
    xml = "<mujoco>\n<worldbody>\n<body name='b'>\n<geom type='sphere'/>\n</body>\n<nonsense/>\n</worldbody>\n</mujoco>\n"
    model.write_text(xml)
    f = tmp_path / "m.toml"
    f.write_text(f"[task]\nmodel_path = '{model}'\n")
    r = cli("train", "rl", "--config", str(f), *TINY, "--out", str(tmp_path / "o"))
    one_line_exit_2(r, "does not compile")
    assert "line" in r.stderr.lower()
    assert not (tmp_path / "o").exists()


def test_no_file_is_left_half_written_when_a_write_fails(tmp_path, monkeypatch):
    from memetic_mj import results_io as rio

    target = tmp_path / "a.json"
    rio.write_json(target, {"old": 1})

    def broken(fd, mode):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fdopen", broken)
    with pytest.raises(OSError):
        rio.write_json(target, {"new": 2})
    assert target.read_text().strip().startswith("{") and '"old"' in target.read_text()
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]  # no temporary left behind
