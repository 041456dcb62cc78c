"""Study files: the paper's study is one, any study is one. Pinned: the paper's file says what
the second wave's code said (experiments, seeds, budgets, positions), every malformed file is one
error naming the file and the field, and the tutorial's worked example runs as documented."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from memetic_mj.analysis.study import PAPER, load_study
from memetic_mj.config import ConfigError
from memetic_mj.experiments.equivalence import study_positions
from memetic_mj.experiments.reproduce import experiment_specs
from memetic_mj.learners import Config

README = Path(__file__).resolve().parent.parent / "docs" / "tutorials" / "own-study.md"  # the tutorial page


def test_the_paper_study_is_the_papers_experiments_and_claims():
    s = load_study()
    assert s.path == "memetic_mj/studies/paper.toml" and s.sha256 == __import__("hashlib").sha256(PAPER.read_bytes()).hexdigest()
    specs = experiment_specs(s, "kinematic", 100, 0, Config())
    got = {n: (sp.learner, sp.trials, sp.seed, sp.schedule, sp.trials_per_step) for n, sp in specs.items()}
    assert got == {
        "rl": ("rl", 1000, 0, "generational", 1),
        "ga_k1": ("ga", 500, 1, "generational", 1),
        "ga_k5": ("ga", 500, 2, "generational", 5),
        "ga_k10": ("ga", 500, 3, "generational", 10),
        "memetic": ("memetic", 500, 4, "generational", 1),
        "sarsa": ("sarsa", 1000, 5, "generational", 1),
        "ga_k1_async": ("ga", 500, 6, "async", 1),
        "memetic_async": ("memetic", 500, 7, "async", 1),
        "ga_k1_async_matched": ("ga", 500, 8, "async", 1),
    }
    assert specs["ga_k1_async"].config.ga.steady_state == "keep_if_top"
    assert specs["ga_k1_async_matched"].config.ga.steady_state == "matched"
    assert experiment_specs(s, "mujoco", 10, 0, Config())["ga_k1"].trials == 400  # the MuJoCo study's budget
    assert experiment_specs(s, "mujoco", 10, 3, Config(), {"trials_pop": 40})["ga_k5"].trials == 40
    assert experiment_specs(s, "mujoco", 10, 3, Config())["ga_k5"].seed == 5
    assert [c.id for c in s.claims] == [1, 2, 3, 4, 5, 6, 7] and s.ablation_claims == (1, 2, 3, 4, 5, 6)
    assert [f.file for f in s.figures] == ["fig2", "fig3", "fig4", "fig5", "fig6", "fig7"]


def test_validate_takes_each_experiments_positions_from_the_claims():
    pos = study_positions(load_study())
    assert pos["ga_k5"] == [("trials_per_robot", x, 10) for x in (50, 100, 250, 500)] + [
        ("generation", g, 1) for g in (5, 10, 20, 40)
    ]
    assert pos["ga_k1_async_matched"] == [("trials_per_robot", x, 10) for x in (50, 100, 300)] + [
        ("fleet_time_s", t, 150.0) for t in (750, 1500, 3000, 6000)
    ]
    assert ("total_trials", 1000, 100) in pos["rl"] and ("trials_per_robot", 500, 10) in pos["rl"]
    assert "sarsa" not in pos  # no claim names it


GOOD = """
[study]
name = "t"
[budgets.b]
default = 10
[[experiments]]
name = "one"
learner = "rl"
budget = "b"
[[experiments]]
name = "two"
learner = "memetic"
budget = "b"
[[claims]]
id = 1
claim = "words"
[[claims.checks]]
kind = "superiority"
pairs = [["one", "two"]]
axis = "trials_per_robot"
at = [5]
"""


@pytest.mark.parametrize(
    "edit,needle",
    [
        (("", "[surprise]\nx = 1\n"), "unknown key 'the file.surprise'"),
        (('name = "t"', 'name = "t"\nalpha = 0.7'), "[study].alpha must be in (0, 0.5), got 0.7"),
        (('learner = "rl"', 'learner = "rl"\nflavour = 1'), "unknown key 'experiments[0].flavour'"),
        (('budget = "b"\n[[experiments]]', 'budget = "nope"\n[[experiments]]'), "experiments[0].budget names 'nope'"),
        (('name = "two"', 'name = "one"'), "experiments[1].name 'one' is used twice"),
        (('name = "one"', 'name = "../up"'), "experiments[0].name must be a plain folder name"),
        (('pairs = [["one", "two"]]', 'pairs = [["one", "three"]]'), "claims[0].checks[0].pairs names 'three'"),
        (('pairs = [["one", "two"]]', 'pairs = [["one", "one"]]'), "compares 'one' with itself"),
        (('pairs = [["one", "two"]]', 'pairs = ["one"]'), "pairs must be a list of [A, B] pairs"),
        (('kind = "superiority"', 'kind = "better"'), "claims[0].checks[0].kind must be one of threshold"),
        (('axis = "trials_per_robot"', 'axis = "seconds"'), "claims[0].checks[0].axis must be one of"),
        (("at = [5]", "at = []"), "claims[0].checks[0].at must be a non-empty list"),
        (("at = [5]", 'at = ["five"]'), "at must list positive numbers"),
        (("at = [5]", "at = [5]\nmargin = 0.1"), "a superiority check takes no margin"),
        (('kind = "superiority"', 'kind = "equivalence"'), "claims[0].checks[0] lacks 'margin'"),
        (('kind = "superiority"\npairs = [["one", "two"]]', 'kind = "threshold"\nseries = "one"'), "lacks 'threshold'"),
        (("default = 10", "default = 0"), "budgets.b.default must be in [1, 10000000], got 0"),
        (("default = 10", "kinematic = 10"), "budgets.b gives no value for the mujoco backend"),
        (('claim = "words"', 'claim = "words"\nwaiting = ["zero"]'), "claims[0].waiting names 'zero'"),
        (("[[claims]]\nid = 1", "[[claims]]\nid = true"), "claims[0].id must be an integer or a string"),
        (('learner = "rl"', 'learner = "rl"\nbackend = "brax"'), "experiments[0].backend must be one of kinematic, mujoco"),
    ],
)
def test_a_malformed_study_file_is_one_error_naming_the_file_and_field(tmp_path, edit, needle):
    f = tmp_path / "s.toml"
    old, new = edit
    assert old in GOOD
    f.write_text(GOOD.replace(old, new, 1) if old else GOOD + new)
    with pytest.raises(ConfigError) as err:
        study = load_study(f)
        experiment_specs(study, "mujoco", 2, 0, Config())  # budgets are resolved per backend
    assert str(err.value).startswith(f"study file {f}:") or "budgets.b gives no value" in str(err.value)
    assert needle in str(err.value), str(err.value)


def test_bad_study_input_through_the_cli_is_one_line_and_nothing_is_written(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(GOOD.replace('learner = "rl"', 'learner = "qlearning"'))
    for args in (
        ["reproduce", "--study", str(f)],
        ["reproduce", "--study", str(tmp_path / "none.toml")],
        ["reproduce", "--study", str(tmp_path)],
        ["reproduce", "--budget", "trials_pop"],
        ["reproduce", "--budget", "nope=3"],
        ["reproduce", "--trials-pop", "3", "--only", "ga_k10"],
    ):
        r = subprocess.run(
            [sys.executable, "-m", "memetic_mj.cli", *args, "--out", str(tmp_path / "o")], capture_output=True, text=True
        )
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, (args, r.stderr)
        assert not (tmp_path / "o").exists()


def _readme_study() -> str:
    text = README.read_text()
    m = re.search(r"<!-- study-example -->\n```toml\n(.*?)```", text, re.S)
    assert m, "the tutorial lacks the worked study example"
    return m.group(1)


def _readme_command() -> list[str]:
    m = re.search(r"<!-- study-command -->\n```(?:bash)?\n(.*?)```", README.read_text(), re.S)
    assert m, "the tutorial lacks the study example's command"
    line = m.group(1).strip().splitlines()[0]
    assert line.startswith("memetic-mj reproduce --study ")
    return line.split()[1:]


def test_the_tutorials_study_example_runs_as_documented(tmp_path):
    """The worked example (two experiments of its own, one figure, two claims) with the
    documented command, at a small size: every claim gets one of the four words and every
    unresolved check its runs needed."""
    (tmp_path / "my_study.toml").write_text(_readme_study())
    study = load_study(tmp_path / "my_study.toml")
    assert len(study.experiments) == 2 and len(study.figures) == 1 and len(study.claims) == 2
    args = [a.replace("my_study.toml", str(tmp_path / "my_study.toml")) for a in _readme_command()]
    args = [a for a in args if not a.startswith("runs/")]
    small = ["--runs", "4", "--budget", "trials=50", "--out", str(tmp_path / "out"), "--no-progress"]
    cmd = [sys.executable, "-m", "memetic_mj.cli", *_drop_opts(args, ("--runs", "--out")), *small]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "out" / "claims.json").read_text())
    assert report["study"]["sha256"] == study.sha256
    for c in report["claims"]:
        assert c["verdict"] in ("holds", "contradicted", "not resolved", "not evaluated")
        for ch in c["checks"]:
            if ch.get("verdict") == "not resolved":
                assert "runs_needed" in ch and (ch["runs_needed"] or ch["runs_needed_why"])
    assert any(ch["evaluated"] for c in report["claims"] for ch in c["checks"])
    fig = study.figures[0].file
    assert (tmp_path / "out" / f"{fig}.png").is_file() and (tmp_path / "out" / f"{fig}.csv").is_file()


def _drop_opts(args: list[str], names: tuple[str, ...]) -> list[str]:
    out, skip = [], False
    for a in args:
        if skip:
            skip = False
            continue
        if a in names:
            skip = True
            continue
        out.append(a)
    return out


def test_an_experiment_may_pin_its_backend(tmp_path):
    """A pinned experiment runs on its own backend whatever the command says, with that
    backend's budget; the report says which ran where, the figure names both backends, and the
    rig's provenance lists only the rig's experiments."""
    f = tmp_path / "mixed.toml"
    f.write_text(
        GOOD.replace("default = 10", "default = 10\nkinematic = 6").replace(
            'name = "two"\nlearner = "memetic"', 'name = "two"\nlearner = "rl"\nbackend = "kinematic"'
        )
        + '[[figures]]\nfile = "f"\ntitle = "t"\naxis = "trials_per_robot"\nevery = 2\nseries = ["one", "two"]\n'
    )
    study = load_study(f)
    specs = experiment_specs(study, "mujoco", 2, 0, Config())
    assert (specs["one"].backend, specs["one"].trials) == ("mujoco", 10)
    assert (specs["two"].backend, specs["two"].trials) == ("kinematic", 6)
    specs = experiment_specs(study, "kinematic", 2, 0, Config())
    assert {s.backend for s in specs.values()} == {"kinematic"}
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "memetic_mj.cli", "reproduce", "--study", str(f), "--backend", "mujoco"]
    r = subprocess.run([*cmd, "--runs", "2", "--out", str(out), "--no-progress"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    report = json.loads((out / "claims.json").read_text())
    assert report["experiments"]["two"]["backend"] == "kinematic" and "backend" not in report["experiments"]["one"]
    assert json.loads((out / "two" / "config.json").read_text())["backend"] == "kinematic"
    assert json.loads((out / "one" / "config.json").read_text())["backend"] == "mujoco"
    assert len(report["provenance"]["rigs"]) == 1
    assert (out / "f.png").is_file() and "two" in (out / "f.csv").read_text()


def test_the_regimes_study_is_nine_experiments_at_2_mps():
    """The shipped regimes study: RL, GA k=1 and memetic learning at 2 m/s, each from scratch
    and warm on the rig and warm on the kinematic model, warm runs from results/kinematic."""
    from memetic_mj.analysis.study import STUDIES_DIR

    study = load_study(STUDIES_DIR / "regimes.toml")
    specs = experiment_specs(study, "mujoco", 10, 0, Config())
    assert len(specs) == 9 and {s.config.task.speed_mps for s in specs.values()} == {2.0}
    for name in ("rl", "ga_k1", "memetic"):
        assert specs[name].init_from is None and specs[name].backend == "mujoco"
        assert specs[f"{name}_warm"].init_from == f"results/kinematic/{name}" and specs[f"{name}_warm"].backend == "mujoco"
        assert specs[f"{name}_warm_kin"].init_from == f"results/kinematic/{name}"
        assert specs[f"{name}_warm_kin"].backend == "kinematic"
    assert specs["ga_k1"].config.ga.fitness_trials == 1 and (specs["rl"].trials, specs["memetic"].trials) == (1000, 300)


def test_the_fleets_study_varies_one_thing_per_experiment_from_the_papers_fleet(tmp_path):
    """The shipped fleet study: its baselines are the paper's fleet (identical robots, everyone
    heard, plain splicing); every other experiment changes the build spread, one channel
    setting, one topology or one splicing variant; its sweeps draw only its experiments, and a
    sweep figure is written with its CSV."""
    from memetic_mj.analysis.study import STUDIES_DIR
    from memetic_mj.learners.comms import CommsConfig
    from memetic_mj.learners.memetic import MemeticConfig

    study = load_study(STUDIES_DIR / "fleets.toml")
    specs = experiment_specs(study, "kinematic", 100, 0, Config())
    for s in specs.values():
        s.validate()
        assert s.trials == 300 and s.backend == "kinematic"
    for name in ("rl_s0", "ga_s0", "mem_s0"):
        c = specs[name].config
        assert c.task.fleet.identical and c.comms == CommsConfig() and c.memetic == MemeticConfig()
    assert specs["mem_s50"].config.task.fleet.trailer_length_spread == 0.5
    assert specs["aware_s50"].config.memetic.build_scale == 0.1
    assert specs["loss50"].config.comms.loss == 0.5 and specs["loss50"].config.task.fleet.identical
    assert specs["ga_ring"].config.comms.topology == "ring" and specs["ga_ring"].config.ga.fitness_trials == 1
    assert len({s.seed for s in specs.values()}) == len(specs)
    assert {n for sw in study.sweeps for n in sw.experiments} <= set(specs)
    kinds = {ch.kind for c in study.claims for ch in c.checks}
    assert "interaction" in kinds


def test_a_sweep_figure_draws_one_point_per_loaded_experiment(cfg, tmp_path):
    from memetic_mj.analysis.loaded import Loaded
    from memetic_mj.experiments.reproduce import sweep_figures

    text = """
[study]
name = "s"
[budgets.trials]
default = 100
[[experiments]]
name = "a"
learner = "rl"
budget = "trials"
[[experiments]]
name = "b"
learner = "rl"
budget = "trials"
seed = 1
[[sweeps]]
file = "sw"
title = "t"
xlabel = "x"
axis = "trials_per_robot"
at = 100
window = 50
[[sweeps.lines]]
label = "L"
points = [[0, "a"], [0.5, "b"]]
[[sweeps]]
file = "cats"
title = "t"
axis = "trials_per_robot"
at = 100
[[sweeps.lines]]
label = "L"
points = [["one", "a"], ["two", "b"]]
"""
    path = tmp_path / "s.toml"
    path.write_text(text)
    study = load_study(path)
    specs = experiment_specs(study, "kinematic", 6, 0, cfg)
    loaded = {n: Loaded(specs[n], np.full((6, specs[n].steps), v)) for n, v in (("a", 0.8), ("b", 0.3))}
    assert sweep_figures(study, loaded, tmp_path, "kinematic") == ["sw", "cats"]
    rows = (tmp_path / "sw.csv").read_text().splitlines()
    assert rows[0].startswith("line,x,experiment,success_rate") and len(rows) == 3
    assert rows[1].split(",")[:4] == ["L", "0", "a", "0.800000"] and rows[2].split(",")[2] == "b"
    assert (tmp_path / "sw.png").stat().st_size > 1000 and (tmp_path / "cats.png").is_file()
    del loaded["b"]
    sweep_figures(study, loaded, tmp_path, "kinematic")
    assert len((tmp_path / "sw.csv").read_text().splitlines()) == 2  # only what is loaded
    bad = text.replace('points = [["one", "a"], ["two", "b"]]', 'points = [["one", "a"], [2, "b"]]')
    path.write_text(bad)
    with pytest.raises(ConfigError, match="mixes numbers and names"):
        load_study(path)


def test_the_fleets_rig_study_is_one_mixed_fleet_on_both_backends():
    from memetic_mj.analysis.study import STUDIES_DIR

    study = load_study(STUDIES_DIR / "fleets_rig.toml")
    specs = experiment_specs(study, "mujoco", 10, 0, Config())
    assert {s.config.task.fleet.trailer_length_spread for s in specs.values()} == {0.3}
    for name in ("ga_s30", "mem_s30", "aware_s30"):
        assert specs[name].backend == "mujoco" and specs[f"{name}_kin"].backend == "kinematic"
        assert specs[name].config == specs[f"{name}_kin"].config and specs[name].trials == 200
    assert specs["aware_s30"].config.memetic.build_scale == 0.1
