"""Every file a command reads may be hostile, every output target may be someone's data, and
the Python APIs refuse what their specs forbid: one test (or parametrized family) per class,
each on more than one command where the class spans commands."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from memetic_mj.cli import main

TINY = ["--runs", "2", "--trials", "4", "--no-progress"]


def one_line_exit_2(code, capsys, *needles):
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert code == 2, cap.err
    assert len(err) == 1 and "Traceback" not in cap.err, cap.err
    assert err[0].startswith("memetic-mj: error:"), err[0]
    for needle in needles:
        assert needle in err[0], err[0]
    return err[0]


@pytest.fixture(scope="module")
def exp(tmp_path_factory):
    d = tmp_path_factory.mktemp("exp") / "rl"
    assert main(["train", "rl", *TINY, "--out", str(d)]) == 0
    return d


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """A tiny finished reproduce folder (RL and the GA k = 1)."""
    d = tmp_path_factory.mktemp("study") / "rep"
    args = ["reproduce", "--runs", "2", "--trials-rl", "20", "--trials-pop", "10", "--only", "rl,ga_k1", "--no-progress"]
    assert main([*args, "--out", str(d)]) == 0
    return d


def _copy(src, dst):
    shutil.copytree(src, dst)
    return dst


def _snapshot(folder):
    return {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}


# 1. readable but malformed files: one line naming the file and the field, on every command that reads them
def _set_json(path, edit):
    data = json.loads(path.read_text())
    path.write_text(json.dumps(edit(data)))


@pytest.mark.parametrize(
    "edit,needle",
    [
        (lambda m: [m], "expected a JSON object at the top level, got a list"),
        (lambda m: 7, "expected a JSON object at the top level, got int"),
        (lambda m: m | {"runs": "two"}, "'runs' must be an integer"),
        (lambda m: m | {"backend": "bullet"}, "'backend' must be one of"),
        (lambda m: m | {"config": {"task": {"n_bins": 0}}}, "task.n_bins"),
        (lambda m: {k: v for k, v in m.items() if k != "learner"}, "'learner' is missing"),
    ],
)
@pytest.mark.parametrize("command", ["plot", "render"])
def test_a_malformed_config_json_is_named_with_its_field(exp, tmp_path, capsys, edit, needle, command):
    d = _copy(exp, tmp_path / "e")
    _set_json(d / "config.json", edit)
    if command == "plot":
        code = main(["plot", str(d), "--out", str(tmp_path / "o.png")])
    else:
        code = main(["render", "--policy", str(d), "--size", "64x48", "--episodes", "1", "--out", str(tmp_path / "v.mp4")])
    one_line_exit_2(code, capsys, str(d / "config.json"), needle)
    assert not (tmp_path / "o.png").exists() and not (tmp_path / "v.mp4").exists()


@pytest.mark.parametrize(
    "edit,needle",
    [
        (lambda rows: rows[:1] + [rows[1].replace(rows[1].split(",")[3], "lots", 1)] + rows[2:], "not a number ('lots')"),
        (lambda rows: rows[:1] + [rows[1] + ",1"] + rows[2:], "line 2 has"),
        (lambda rows: [rows[0].replace("success_rate", "rate")] + rows[1:], "no column 'success_rate'"),
        (lambda rows: rows[:1] + [rows[1].replace(rows[1].split(",")[3], "1.5", 1)] + rows[2:], "must be in [0, 1]"),
        (lambda rows: rows[:1] + [rows[1].replace(rows[1].split(",")[3], "nan", 1)] + rows[2:], "must be finite"),
        (lambda rows: [], "is empty"),
    ],
)
def test_a_malformed_curve_csv_is_named_with_its_line_and_column(exp, tmp_path, capsys, edit, needle):
    d = _copy(exp, tmp_path / "e")
    rows = (d / "curve.csv").read_text().splitlines()
    assert rows[0].split(",")[3] == "success_rate"
    (d / "curve.csv").write_text("\n".join(edit(rows)) + "\n")
    one_line_exit_2(main(["plot", str(d), "--out", str(tmp_path / "o.png")]), capsys, "curve.csv", needle)


@pytest.mark.parametrize(
    "arrays,needle",
    [
        (lambda z: z | {"outcome": z["outcome"].astype(float)}, "'outcome' must hold integers"),
        (lambda z: z | {"outcome": z["outcome"][0]}, "'outcome' must have 4 dimensions"),
        (lambda z: z | {"outcome": z["outcome"] + 9}, "outside 0..5"),
        (lambda z: z | {"length": z["length"][:, :1]}, "'length' has shape"),
        (lambda z: {k: v for k, v in z.items() if k != "outcome"}, "'outcome' is missing"),
    ],
)
def test_a_malformed_runs_npz_is_named_by_plan_and_reproduce(study, tmp_path, capsys, arrays, needle):
    d = _copy(study, tmp_path / "rep")
    with np.load(d / "rl" / "runs.npz") as z:
        bad = arrays({k: z[k] for k in z.files})
    np.savez_compressed(d / "rl" / "runs.npz", **bad)
    code = main(["plan", "--backend", "kinematic", "--runs", "2", "--lengths-from", str(d), "--rate", "1e6", "--cores", "2"])
    one_line_exit_2(code, capsys, "rl/runs.npz", needle)
    before = _snapshot(d)
    args = ["reproduce", "--runs", "2", "--trials-rl", "20", "--trials-pop", "10", "--only", "rl,ga_k1", "--no-progress"]
    code = main([*args, "--out", str(d)])
    if code == 0:  # a complete folder whose arrays are unreadable is trained again, never half-used
        assert (d / "rl" / "runs.npz").read_bytes() == (study / "rl" / "runs.npz").read_bytes()
    else:
        one_line_exit_2(code, capsys, "runs.npz")
        assert _snapshot(d) == before


@pytest.mark.parametrize(
    "edit,needle",
    [
        (lambda z: z | {"best": z["best"] + 2}, "an action other than 0 (left) or 1 (right)"),
        (lambda z: z | {"best": z["best"][:, :10]}, "10 states per table, the task 64"),
        (lambda z: z | {"best": z["best"].astype(float)}, "'best' must hold integers"),
        (lambda z: {k: v for k, v in z.items() if k not in ("best", "tables")}, "no policy tables"),
        (lambda z: z | {"best": z["best"][:1]}, "holds 1 runs, its config.json 2"),
    ],
)
def test_a_malformed_policies_npz_is_named_by_render(exp, tmp_path, capsys, edit, needle):
    d = _copy(exp, tmp_path / "e")
    with np.load(d / "policies.npz") as z:
        bad = edit({k: z[k] for k in z.files})
    np.savez_compressed(d / "policies.npz", **bad)
    code = main(["render", "--policy", str(d), "--size", "64x48", "--episodes", "1", "--out", str(tmp_path / "v.mp4")])
    one_line_exit_2(code, capsys, "policies.npz", needle)


@pytest.mark.parametrize(
    "bench,needle",
    [
        ('{"kinematic_robot_steps_per_s_N5000": -5}', "must be a positive number"),
        ('{"kinematic_robot_steps_per_s_N5000": "fast"}', "must be a positive number"),
        ('{"kinematic_robot_steps_per_s_N5000": Infinity}', "Infinity is not JSON"),
        ('["not", "an", "object"]', "expected a JSON object"),
        ('{"kinematic_robot_steps_per_s_N5000": 1e6, "x": {"y": NaN}}', "NaN is not JSON"),
    ],
)
def test_a_malformed_bench_json_is_named_by_plan(tmp_path, capsys, bench, needle):
    f = tmp_path / "bench.json"
    f.write_text(bench)
    code = main(["plan", "--backend", "kinematic", "--runs", "2", "--bench", str(f), "--cores", "2"])
    one_line_exit_2(code, capsys, str(f), needle)


@pytest.mark.parametrize(
    "edit,needle",
    [
        (lambda c: c | {"runs_needed": {"per_experiment": {"rl": -3}}}, "must be at least 0"),
        (lambda c: c | {"runs_needed": {"per_experiment": {"rl": "many"}}}, "must be an integer"),
        (lambda c: c | {"claims": [c["claims"][0] | {"verdict": "maybe"}]}, "verdict must be one of"),
        (lambda c: c | {"experiments": {"rl": {"runs": 0}}}, "experiments.rl.runs' must be at least 1"),
    ],
)
def test_a_malformed_claims_json_is_named_by_plan_and_compare(study, tmp_path, capsys, edit, needle):
    d = _copy(study, tmp_path / "rep")
    _set_json(d / "claims.json", edit)
    one_line_exit_2(main(["plan", "--claims", str(d / "claims.json"), "--rate", "1e6"]), capsys, "claims.json", needle)
    one_line_exit_2(main(["compare", str(study), str(d)]), capsys, "claims.json", needle)


# 2. absurd sizes are refused with an estimate before anything is allocated or written
@pytest.mark.parametrize(
    "args",
    [
        ["validate", "--states", "1000000000000", "--out", "{t}/v"],
        ["validate", "--starts", "1000000000000", "--out", "{t}/v"],
        ["render", "--policy", "left", "--episodes", "1000000000000", "--size", "64x48", "--out", "{t}/v.mp4"],
        ["plan", "--backend", "kinematic", "--runs", "1000000000000000", "--rate", "1e6"],
        ["reproduce", "--runs", "1000000000", "--out", "{t}/r", "--no-progress"],
        ["ablate", "--runs", "1000000000", "--base", "{t}/b", "--out", "{t}/a", "--no-progress"],
    ],
)
def test_absurd_sizes_are_refused_with_an_estimate(tmp_path, capsys, args):
    code = main([a.format(t=tmp_path) for a in args])
    one_line_exit_2(code, capsys, "GiB of memory")
    assert list(tmp_path.iterdir()) == []


def test_a_vector_env_too_large_for_memory_is_refused():
    pytest.importorskip("gymnasium")
    from memetic_mj.envs.gym_env import TruckTrailerVectorEnv

    with pytest.raises(ValueError, match="GiB of memory"):
        TruckTrailerVectorEnv(num_envs=10**12)
    with pytest.raises(ValueError, match="positive integer"):
        TruckTrailerVectorEnv(num_envs=2.5)


# 3. empty and missing things are errors, never "all" or a default
@pytest.mark.parametrize(
    "args,needle",
    [
        (["reproduce", "--only", "", "--out", "{t}/r"], "--only takes a comma list"),
        (["reproduce", "--only", "rl,,ga_k1", "--out", "{t}/r"], "--only takes a comma list"),
        (["ablate", "--variants", "", "--out", "{t}/a"], "--variants takes a comma list"),
        (["ablate", "--variants", " , ", "--out", "{t}/a"], "--variants takes a comma list"),
        (["render", "--policy", "{t}/nowhere", "--size", "64x48", "--out", "{t}/v.mp4"], "--policy {t}/nowhere is neither"),
        (["plot", "{t}/nowhere", "--out", "{t}/p.png"], "{t}/nowhere: no such folder"),
        (["plan", "--lengths-from", "{t}/nowhere", "--rate", "1e6"], "--lengths-from {t}/nowhere: no such folder"),
        (["plan", "--only", "", "--rate", "1e6"], "--only takes a comma list"),
        (["plan", "--cores", "", "--rate", "1e6"], "--cores takes a comma list"),
        (["plan", "--budget", "", "--rate", "1e6"], "--budget takes NAME=N"),
        (["validate", "--learning", "--studies", "{t}/a", "{t}/b", "--out", "{t}/v"], "--studies {t}/a: no such folder"),
        (["compare", "{t}/a", "{t}/b"], "{t}/a: no such folder"),
    ],
)
def test_empty_and_missing_are_errors(tmp_path, capsys, args, needle):
    one_line_exit_2(main([a.format(t=tmp_path) for a in args]), capsys, needle.format(t=tmp_path))
    assert list(tmp_path.iterdir()) == []


# 4. outputs never overwrite inputs, nor land in an experiment folder that is not the command's own
@pytest.mark.parametrize(
    "args,needle",
    [
        (["plot", "{e}", "--out", "{e}/curve.png"], "inside the experiment folder"),
        (["plot", "{e}", "--out", "{e}/overlay.png"], "inside the experiment folder"),
        (["render", "--policy", "{e}", "--size", "64x48", "--episodes", "1", "--out", "{e}/v.mp4"], "inside the experiment"),
        (["render", "--policy", "left", "--size", "64x48", "--out", "{t}/v.mp4", "--still", "{e}/x.png"], "inside the exp"),
        (["bench", "--quick", "--json", "{e}/bench.json"], "inside the experiment folder"),
        (["validate", "--out", "{e}"], "is the experiment folder"),
        (["reproduce", "--out", "{e}", "--runs", "2"], "is the experiment folder"),
        (["ablate", "--out", "{e}/abl", "--runs", "2"], "inside the experiment folder"),
        (["compare", "{s}", "{s}", "--out", "{s}/rl/x.md"], "inside the experiment folder"),
        (["plan", "--claims", "{s}/claims.json", "--rate", "1e6", "--json", "{s}/claims.json"], "the reproduce command's report"),
    ],
)
def test_outputs_never_land_in_someone_elses_experiment(exp, study, tmp_path, capsys, args, needle):
    e, s = _copy(exp, tmp_path / "e"), _copy(study, tmp_path / "s")
    before = {**_snapshot(e), **_snapshot(s)}
    code = main([a.format(e=e, s=s, t=tmp_path) for a in args])
    one_line_exit_2(code, capsys, needle)
    assert {**_snapshot(e), **_snapshot(s)} == before
    assert not (tmp_path / "v.mp4").exists()


def test_an_output_that_names_an_input_is_refused(study, tmp_path, capsys):
    s = _copy(study, tmp_path / "s")
    before = _snapshot(s)
    f = tmp_path / "report.json"  # a claims report under a name of its own (claims.json is reproduce's alone)
    f.write_bytes((s / "claims.json").read_bytes())
    code = main(["plan", "--claims", str(f), "--rate", "1e6", "--json", str(f)])
    one_line_exit_2(code, capsys, "one of this command's inputs")
    assert f.read_bytes() == (s / "claims.json").read_bytes() and _snapshot(s) == before
    # the guard itself, for any writer: a file read through a reader is never replaced
    from memetic_mj import results_io as rio
    from memetic_mj.config import ConfigError
    from memetic_mj.readers import read_claims_json

    rio.reset_guard()
    read_claims_json(f)
    with pytest.raises(ConfigError, match="inputs"):
        rio.write_json(f, {"claims": []})
    rio.reset_guard()


def test_several_outputs_appear_together_or_not_at_all(exp, tmp_path, monkeypatch, capsys):
    import errno

    import memetic_mj.results_io as rio

    real = rio.tempfile.mkstemp

    def full(*args, prefix="", **kw):
        if ".csv." in prefix:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(*args, prefix=prefix, **kw)

    monkeypatch.setattr(rio.tempfile, "mkstemp", full)
    out = tmp_path / "o" / "overlay.png"
    line = one_line_exit_2(main(["plot", str(exp), "--out", str(out)]), capsys, "No space left on device")
    assert str(out.with_suffix(".csv")) in line and ".tmp" not in line  # names the target, not a temporary
    assert not out.exists() and list(out.parent.iterdir()) == []  # neither output, no temporary left
    monkeypatch.setattr(rio.tempfile, "mkstemp", real)
    assert main(["plot", str(exp), "--out", str(out)]) == 0
    assert out.is_file() and out.with_suffix(".csv").is_file()

    # render's video and still: a still that cannot be written leaves no video either
    def read_only(*args, prefix="", **kw):
        if ".png." in prefix:
            raise OSError(errno.EROFS, "Read-only file system")
        return real(*args, prefix=prefix, **kw)

    monkeypatch.setattr(rio.tempfile, "mkstemp", read_only)
    args = ["render", "--policy", "left", "--episodes", "1", "--size", "64x48", "--no-progress"]
    code = main([*args, "--out", str(tmp_path / "v.mp4"), "--still", str(tmp_path / "v.png")])
    one_line_exit_2(code, capsys, "Read-only file system", "v.png")
    assert not (tmp_path / "v.mp4").exists() and not (tmp_path / "v.png").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# 5. messages: stderr on failure is exactly one line; a value read from a file names the file
def test_a_failure_after_progress_leaves_one_line_on_stderr(tmp_path, monkeypatch, capsys):
    import errno

    import memetic_mj.results_io as rio

    write = rio.atomic_write_bytes

    def full(path, data):
        if Path(path).name == "CLAIMS.md":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        write(path, data)

    monkeypatch.setattr(rio, "atomic_write_bytes", full)
    args = ["reproduce", "--runs", "2", "--trials-rl", "20", "--trials-pop", "10", "--only", "rl", "--no-progress"]
    code = main([*args, "--out", str(tmp_path / "r")])
    cap = capsys.readouterr()
    assert code == 2 and cap.err.count("\n") == 1 and "No space left on device" in cap.err and "CLAIMS.md" in cap.err
    assert "claims are not evaluated" in cap.out or "rl" in cap.out  # the progress went to stdout


@pytest.mark.parametrize(
    "toml,needle",
    [
        ("[task]\nn_bins = 0\n", "task.n_bins"),
        ("[rl]\nalpha = -1.0\n", "rl.alpha"),
        ("[nonsense]\n", "unknown section"),
    ],
)
@pytest.mark.parametrize("command", ["train", "reproduce", "render"])
def test_a_bad_value_in_a_config_file_names_the_file(tmp_path, capsys, toml, needle, command):
    f = tmp_path / "c.toml"
    f.write_text(toml)
    args = {
        "train": ["train", "rl", *TINY, "--out", str(tmp_path / "o")],
        "reproduce": ["reproduce", "--runs", "2", "--out", str(tmp_path / "o")],
        "render": ["render", "--policy", "left", "--size", "64x48", "--out", str(tmp_path / "o.mp4")],
    }[command]
    one_line_exit_2(main([*args, "--config", str(f)]), capsys, str(f), needle)


# 6. the Python APIs refuse what their specs forbid
def test_dm_env_refuses_actions_outside_its_spec_and_starts_an_episode_when_stepped_fresh_or_after_the_end():
    from memetic_mj.rig import dmc

    env = dmc.load(seed=0)
    assert env.step(0).first()  # a fresh environment's step starts an episode (dm_env), its action ignored
    env.reset()
    for bad in (2, -1, 0.5, np.array([0, 1]), True, "left"):
        with pytest.raises(ValueError, match="outside the action space"):
            env.step(bad)
    ts = env.step(np.int64(1))
    while not ts.last():
        ts = env.step(1)
    assert env.step(5).first()  # after the last step: a new episode, the (out-of-spec) action ignored
    assert env.step(0).mid() and env.reset().first()
    cont = dmc.load(seed=0, discrete=False)
    cont.reset()
    for bad in (np.zeros(2), np.zeros((1, 1)), 5.0, float("nan"), -1.0):
        with pytest.raises(ValueError, match="outside the action space"):
            cont.step(bad)
    assert cont.step(0.1).reward == 0.0 and cont.step(np.array([-0.2])).reward == 0.0


def test_gymnasium_refuses_bad_render_sizes_and_steps_after_the_end():
    pytest.importorskip("gymnasium")
    from memetic_mj.envs.gym_env import TruckTrailerEnv, TruckTrailerVectorEnv

    for kw in ({"width": 0}, {"height": -16}, {"width": 2.5}, {"width": 100_000}, {"render_mode": "human"}):
        with pytest.raises(ValueError, match="render|width|height"):
            TruckTrailerEnv(render_mode=kw.pop("render_mode", "rgb_array"), **kw)
    with pytest.raises(ValueError, match="width"):
        TruckTrailerVectorEnv(num_envs=2, render_mode="rgb_array", width=0)
    env = TruckTrailerEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    for bad in (2, -1, 0.5, True):
        with pytest.raises(ValueError, match="outside the action space"):
            env.step(bad)
    total, done = 0.0, False
    while not done:
        _, r, term, trunc, _ = env.step(1)
        total, done = total + r, term or trunc
    with pytest.raises(RuntimeError, match="episode has ended"):
        env.step(1)  # no second terminal reward
    env.reset(seed=0)
    assert env.step(1)[1] == 0.0
    venv = TruckTrailerVectorEnv(num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="outside the action space"):
        venv.step(np.array([0.0, 1.0]))
