"""The fourth wave's study format (a sequential design, a smallest effect of interest), the
trials a look trains, the error spending, and the pre-registration line read from git."""

import subprocess

import numpy as np
import pytest

from memetic_mj.analysis import robust
from memetic_mj.analysis.axis import AXES
from memetic_mj.analysis.preregistration import history, sentence
from memetic_mj.analysis.study import PAPER, load_study
from memetic_mj.config import ConfigError
from memetic_mj.experiments.reproduce import experiment_specs
from memetic_mj.experiments.sequential import needed_trials, row_keys
from memetic_mj.learners import Config

CONFIRM = PAPER.parent / "paper_confirm.toml"


def test_the_confirmatory_study_reads_its_design_and_sesoi():
    s = load_study(CONFIRM)
    assert s.design.spending == "pocock"
    assert s.design.on("mujoco") == ((10, 20, 40, 80), 16.0) and s.design.on("kinematic")[0][-1] == 2000
    sesoi = {(c.id, j): ch.sesoi for c in s.claims for j, ch in enumerate(c.checks)}
    assert sesoi[(4, 0)] == sesoi[(5, 0)] == 0.05 and sesoi[(6, 0)] == 0.02 and sesoi[(1, 0)] == 0.0
    assert load_study(PAPER).design is None


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("looks = [10, 20, 40, 80]", "looks = [10, 10, 40]"), "looks must be increasing integers"),
        (("looks = [10, 20, 40, 80]", "looks = [1, 20]"), "looks must be increasing integers"),
        (("cap_core_hours = 16", "cap_core_hours = 0"), "cap_core_hours must be positive"),
        (('spending = "pocock"', 'spending = "bonferroni"'), "[design].spending must be one of"),
        (("[design.mujoco]", "[design.rig]"), "unknown key '[design].rig'"),
        (("threshold = 0.90", "threshold = 0.90\nsesoi = 0.02"), "a threshold check takes no sesoi"),
        (("margin = 0.05 ", "sesoi = 0.01\nmargin = 0.05 "), "an equivalence check takes no sesoi"),
        (("sesoi = 0.05", "sesoi = 1.5"), "sesoi must be in [0, 1]"),
    ],
)
def test_a_bad_design_or_sesoi_is_one_error_naming_the_field(tmp_path, edit, message):
    text = CONFIRM.read_text()
    assert edit[0] in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(ConfigError, match="study file .*bad.toml") as err:
        load_study(path)
    assert message in str(err.value)


def test_a_look_trains_each_experiment_only_as_far_as_its_open_checks_need():
    s = load_study(CONFIRM)
    specs = experiment_specs(s, "mujoco", 10, 0, Config())
    full = needed_trials(s, specs)
    assert full == {n: sp.trials for n, sp in specs.items()}  # every check open: every budget
    # only claim 6's early checks open: GA k=1 and memetic to 20 trials per robot, nothing else
    assert needed_trials(s, specs, {(6, 0)}) == dict.fromkeys(specs, 0) | {"ga_k1": 20, "memetic": 20}
    # claim 2 on the generation axis: generation 40 of 10 trials each is 400, of 5 each 200
    assert needed_trials(s, specs, {(2, 0)})["ga_k5"] == 200 and needed_trials(s, specs, {(2, 0)})["ga_k10"] == 400
    # claim 4 on total trials: 1000 total is RL's 1000 trials, a population's 20 per robot
    assert needed_trials(s, specs, {(4, 0)}) == dict.fromkeys(specs, 0) | {"rl": 1000, "ga_k1": 20, "memetic": 20}
    # an asynchronous experiment always trains to its fixed budget
    assert needed_trials(s, specs, {(7, 0)})["memetic_async"] == specs["memetic_async"].trials == 300


def test_each_axis_gives_whole_steps_within_the_budget():
    s = load_study(CONFIRM)
    specs = experiment_specs(s, "mujoco", 10, 0, Config())
    k5 = specs["ga_k5"]  # 5 trials per generation
    assert AXES["trials_per_robot"].trials_for(k5, 12) == 15 and AXES["generation"].trials_for(k5, 3) == 15
    assert AXES["total_trials"].trials_for(k5, 251) == 10 and AXES["trials_per_robot"].trials_for(k5, 9999) == 400
    assert AXES["fleet_time_s"].trials_for(k5, 10) == 400


def test_the_spending_shares_add_up_to_alpha_and_pocock_spends_early():
    p = robust.look_levels((10, 20, 40, 80), 0.05, "pocock")
    o = robust.look_levels((10, 20, 40, 80), 0.05, "obrien_fleming")
    assert sum(p) == pytest.approx(0.05) and sum(o) == pytest.approx(0.05)
    assert p[0] > 0.009 and o[0] < 1e-6 and all(x > 0 for x in p)
    assert robust.spent("pocock", 0.5, 0.05) == pytest.approx(0.05 * np.log(1 + (np.e - 1) * 0.5))


def _git(d, *a):
    subprocess.run(["git", "-C", str(d), *a], check=True, capture_output=True)


def test_the_preregistration_line_says_what_git_shows(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    study = repo / "s.toml"
    out = repo / "results" / "s"
    assert "not in a git repository" in sentence(history(study, out), "s.toml", "results/s")
    _git(repo, "init", "-q")
    for k, v in (("user.email", "t@t"), ("user.name", "t")):
        _git(repo, "config", k, v)
    study.write_text("claims\n")
    assert "is not committed" in sentence(history(study, out), "s.toml", "results/s")
    _git(repo, "add", "s.toml")
    _git(repo, "commit", "-qm", "study")
    first = sentence(history(study, out), "s.toml", "results/s")
    assert "first committed in" in first and "no commit holds anything under `results/s` yet" in first
    out.mkdir(parents=True)
    (out / "claims.json").write_text("{}")
    _git(repo, "add", ".")
    _git(repo, "commit", "-qm", "results")
    assert "after the study file" in sentence(history(study, out), "s.toml", "results/s")
    study.write_text("claims, edited\n")
    assert "uncommitted edits" in sentence(history(study, out), "s.toml", "results/s")
    # results committed before the study file: said so, never "pre-registered"
    other = repo / "late.toml"
    other.write_text("x\n")
    _git(repo, "add", "late.toml")
    _git(repo, "commit", "-qm", "late study")
    late = sentence(history(other, out), "late.toml", "results/s")
    assert "the results predate this file" in late


# -- the looks: parts of the same runs, prefixes, decisions that stay, exact resume -------------

TOY = """
[study]
name = "seq_toy"
[design]
spending = "pocock"
[design.kinematic]
looks = [3, 6]
cap_core_hours = 1
[budgets.pop]
default = 10
[budgets.rl]
default = 20
[[experiments]]
name = "rl"
learner = "rl"
budget = "rl"
[[experiments]]
name = "ga"
learner = "ga"
budget = "pop"
seed = 1
[[experiments]]
name = "mem"
learner = "memetic"
budget = "pop"
seed = 2
[[claims]]
id = 1
claim = "pop learners beat RL"
[[claims.checks]]
kind = "superiority"
pairs = [["ga", "rl"], ["mem", "rl"]]
axis = "trials_per_robot"
at = [10]
[[claims]]
id = 2
claim = "memetic beats the GA early"
[[claims.checks]]
kind = "superiority"
pairs = [["mem", "ga"]]
axis = "trials_per_robot"
at = [4]
sesoi = 0.02
"""


@pytest.fixture
def toy(tmp_path):
    path = tmp_path / "toy.toml"
    path.write_text(TOY)
    return load_study(path)


@pytest.mark.parametrize("name", ["ga", "mem", "rl"])
def test_a_later_looks_part_is_the_same_runs_and_a_shorter_run_a_prefix(toy, name):
    """Runs [3, 6) trained as a look's part equal runs 3-5 of one 6-run experiment, bit for bit;
    and a generational run trained to 4 trials per robot is the first 4 of one trained to 10."""
    import dataclasses

    from memetic_mj.experiments.driver import run_chunk

    spec = experiment_specs(toy, "kinematic", 6, 0, Config())[name]
    whole = run_chunk(spec, 0, 6)
    part = run_chunk(dataclasses.replace(spec, runs=3, first_run=3), 0, 3)
    assert all(np.array_equal(whole[k][3:], part[k]) for k in part)
    short = run_chunk(dataclasses.replace(spec, trials=4), 0, 6)
    assert np.array_equal(short["outcome"], whole["outcome"][:, : short["outcome"].shape[1]])
    assert dataclasses.replace(spec, first_run=3).meta()["first_run"] == 3 and "first_run" not in spec.meta()


def test_an_asynchronous_run_is_not_a_prefix_so_it_keeps_its_budget(toy):
    import dataclasses

    from memetic_mj.experiments.driver import run_chunk

    spec = dataclasses.replace(experiment_specs(toy, "kinematic", 3, 0, Config())["mem"], config=Config())
    from memetic_mj.learners import with_options

    spec = dataclasses.replace(spec, config=with_options(spec.config, spec.algo, schedule="async"), trials=40)
    short = run_chunk(dataclasses.replace(spec, trials=20), 0, 3)
    long = run_chunk(spec, 0, 3)
    assert not np.array_equal(short["outcome"], long["outcome"][:, :20])
    assert needed_trials(toy, {"mem": spec}, {(2, 0)})["mem"] == 40  # its whole budget, never 4


def test_a_look_trains_only_the_experiments_with_open_rows(toy):
    from memetic_mj.experiments.sequential import look_specs

    parts = look_specs(toy, "kinematic", 2, 0, Config(), {(2, 0, 0, 0)})
    assert sorted(parts) == ["ga", "mem"]
    assert all((p.first_run, p.runs, p.trials) == (3, 3, 4) for p in parts.values())
    with pytest.raises(ConfigError, match="look must be in 1..2"):
        look_specs(toy, "kinematic", 3, 0, Config(), None)
    with pytest.raises(ConfigError, match="no sequential design for the mujoco backend"):
        look_specs(toy, "mujoco", 1, 0, Config(), None)


def _world(toy, runs, rates):
    from memetic_mj.analysis.loaded import Loaded

    specs = experiment_specs(toy, "kinematic", runs, 0, Config())
    rng = np.random.default_rng(runs)
    return {n: Loaded(s, np.clip(rates[n] + rng.normal(0, 0.02, (runs, s.steps)), 0, 1)) for n, s in specs.items()}


def test_a_decided_row_stays_decided_and_open_rows_carry_their_path(toy):
    from memetic_mj.experiments.sequential import decide_look

    toy = __import__("dataclasses").replace(toy, design=type(toy.design)("pocock", {"kinematic": (40, 80)}, {"kinematic": 1.0}))
    first = decide_look(toy, "kinematic", _world(toy, 40, {"rl": 0.2, "ga": 0.9, "mem": 0.9}), 1, None)
    keys = row_keys(toy)
    assert [first["rows"][k]["verdict"] for k in keys] == ["holds", "holds", "not resolved"]
    assert first["open"] == {(2, 0, 0, 0)}
    # at look 2 the data say the opposite of claim 1: its rows stay as decided at look 1
    second = decide_look(toy, "kinematic", _world(toy, 80, {"rl": 0.95, "ga": 0.1, "mem": 0.1}), 2, first)
    assert [second["rows"][k]["look"] for k in keys] == [1, 1, 2]
    assert second["rows"][keys[0]] == first["rows"][keys[0]]
    assert [s["runs"] for s in second["rows"][keys[2]]["path"]] == [40, 80]


def test_a_design_runs_resumes_and_reports(toy, tmp_path):
    """The whole design on a toy: both looks train the runs they need, the ledger records each
    part, a second call trains nothing more, and the report names its looks and compute."""
    import json

    from memetic_mj.experiments.context import ExecConfig, RunContext
    from memetic_mj.experiments.sequential import run_design, write_design_report

    out = tmp_path / "out"
    ctx = RunContext(ex=ExecConfig(), progress=False)
    state = run_design(toy, "kinematic", out, ctx)
    assert state["status"] in ("last look", "decided") and (out / "ga" / "look1" / "runs.npz").is_file()
    entries = json.loads((out / "compute.json").read_text())["entries"]
    assert {(e["experiment"], e["look"]) for e in entries} >= {("rl", 1), ("ga", 1), ("mem", 1)}
    assert all(e["status"] == "complete" and e["cpu_s"] > 0 for e in entries)
    again = run_design(toy, "kinematic", out, ctx)
    assert json.loads((out / "compute.json").read_text())["entries"] == entries and again["rows"] == state["rows"]
    write_design_report(toy, "kinematic", out, again)
    report = json.loads((out / "claims.json").read_text())
    assert report["sequential"]["looks"] == [3, 6] and report["sequential"]["status"] == again["status"]
    assert abs(sum(report["sequential"]["levels"]) - 0.05) < 1e-9
    assert "## The sequential design" in (out / "CLAIMS.md").read_text()


LEDGER_STUDY = """
[study]
name = "ledger"
[budgets.trials]
default = 600
[[experiments]]
name = "ga"
learner = "ga"
budget = "trials"
[[claims]]
claim = "the GA passes 99 %"
[[claims.checks]]
kind = "threshold"
series = "ga"
axis = "trials_per_robot"
at = [600]
threshold = 0.99
[design]
spending = "pocock"
[design.kinematic]
looks = [6, 12]
cap_core_hours = 1
"""


def test_the_ledger_counts_the_worker_processes_cpu(tmp_path):
    """On the processes executor the training runs in worker processes: the ledger's core-seconds
    count their CPU (once their pool closes), so the cap holds on that executor too."""
    import json
    import resource
    import time

    from memetic_mj.experiments.context import ExecConfig, RunContext
    from memetic_mj.experiments.sequential import look_dir, run_design

    def children_cpu() -> float:
        c = resource.getrusage(resource.RUSAGE_CHILDREN)
        return c.ru_utime + c.ru_stime

    f = tmp_path / "ledger.toml"
    f.write_text(LEDGER_STUDY)
    out = tmp_path / "out"
    own0, kids0 = time.process_time(), children_cpu()
    run_design(load_study(f), "kinematic", out, RunContext(ex=ExecConfig("processes", workers=1), progress=False), max_looks=1)
    own, kids = time.process_time() - own0, children_cpu() - kids0
    (e,) = json.loads((out / "compute.json").read_text())["entries"]
    trained = json.loads((look_dir(out, "ga", 1) / "config.json").read_text())["elapsed_s"]
    assert trained > 2.5  # the worker trains for long enough that its CPU outweighs the parent's
    # CPU, not wall time, so a loaded host (a worker given part of a core) reads the same: the
    # worker did most of the work, and the ledger counts it beside the parent's own
    assert kids > 2 * own, (kids, own)
    assert e["cpu_s"] >= 0.9 * kids, (e, kids, own)
    assert e["cpu_s"] <= own + kids + 0.5, (e, kids, own)


def test_plan_projects_a_designs_first_look_and_its_most_against_the_cap(capsys, monkeypatch):
    from pathlib import Path

    from memetic_mj.cli import main

    monkeypatch.chdir(Path(__file__).resolve().parents[1])
    assert main(["plan", "--study", str(CONFIRM), "--backend", "mujoco", "--runs", "10", "--cores", "2"]) == 0
    text = capsys.readouterr().out
    line = next(x for x in text.splitlines() if x.startswith("sequential design (looks [10, 20, 40, 80])"))
    first = float(line.split("first look costs ")[1].split()[0])
    most = float(line.split("full budget ")[1].split(";")[0])
    assert 0 < first < most and most == pytest.approx(8 * first, rel=0.01) and "the cap stops it at 16" in line


def test_the_add_a_check_kind_example_of_the_development_page_works(tmp_path):
    """The page's worked example, run as written: a new kind in one class, which the loader, the
    claims loop, the report and the reader then take."""
    import json
    from pathlib import Path

    from memetic_mj.analysis import checks
    from memetic_mj.analysis.claims import evaluate_claims, write_claims
    from memetic_mj.analysis.loaded import Loaded
    from memetic_mj.readers import read_claims_json

    page = (Path(__file__).resolve().parents[1] / "docs" / "development.md").read_text()
    code = page.split("<!-- check-kind-example -->")[1].split("```python")[1].split("```")[0]
    try:
        exec(compile(code, "development.md", "exec"), {})
        study_file = tmp_path / "ni.toml"
        study_file.write_text(
            TOY.split("[[claims]]")[0].replace("[design]", "[x]").split("[x]")[0]
            + "[budgets.pop]\ndefault = 10\n[budgets.rl]\ndefault = 20\n"
            + TOY.split("[budgets.rl]\ndefault = 20\n")[1].split("[[claims]]")[0]
            + '[[claims]]\nid = 1\nclaim = "memetic is no worse than the GA"\n[[claims.checks]]\n'
            'kind = "noninferiority"\npairs = [["mem", "ga"]]\naxis = "trials_per_robot"\nat = [10]\nmargin = 0.1\n'
        )
        study = load_study(study_file)
        assert study.claims[0].checks[0].margin == 0.1
        specs = experiment_specs(study, "kinematic", 200, 0, Config())
        rng = np.random.default_rng(0)
        loaded = {n: Loaded(s, np.clip(0.8 + rng.normal(0, 0.02, (200, s.steps)), 0, 1)) for n, s in specs.items()}
        (claim,) = evaluate_claims(study, loaded)
        (row,) = claim["checks"]
        assert row["kind"] == "noninferiority" and row["verdict"] == "holds" and abs(row["diff"]) < 0.01
        write_claims(tmp_path, [claim], "kinematic", 200, specs, 0.0, study=study)
        assert read_claims_json(tmp_path / "claims.json")["claims"][0]["checks"][0]["kind"] == "noninferiority"
        assert "mem >= ga - 0.1 at 10 trials per robot" in (tmp_path / "CLAIMS.md").read_text()
        json.loads((tmp_path / "claims.json").read_text())
    finally:
        checks.KINDS.pop("noninferiority", None)


def test_one_run_per_experiment_decides_no_claim(tmp_path):
    """`reproduce --runs 1`: every row not resolved, with its reason, and no claim decided."""
    import json

    from memetic_mj.cli import main

    out = tmp_path / "one"
    study = tmp_path / "fixed.toml"
    study.write_text(TOY.replace("[design]\nspending", "[x]\nspending").split("[x]")[0] + TOY.split("cap_core_hours = 1\n")[1])
    args = ["reproduce", "--study", str(study), "--backend", "kinematic", "--runs", "1", "--out", str(out), "--no-progress"]
    assert main(args) == 0
    claims = json.loads((out / "claims.json").read_text())["claims"]
    assert {c["verdict"] for c in claims} <= {"not resolved", "not evaluated"} and "not resolved" in {
        c["verdict"] for c in claims
    }
    rows = [r for c in claims for r in c["checks"] if r["evaluated"]]
    assert rows and all(r["verdict"] == "not resolved" and "fewer than 2 runs" in r["why"] for r in rows)


def test_the_projection_charges_a_part_every_session_that_trained_it(tmp_path):
    import dataclasses
    import json

    from memetic_mj.experiments.sequential import Ledger, projected_core_s

    entries = [  # memetic's look-1 part: killed after 60 s, finished in a second session in 40 s
        {"experiment": "mem", "look": 1, "runs": [0, 10], "trials": 100, "cpu_s": 60.0, "status": "running"},
        {"experiment": "mem", "look": 1, "runs": [0, 10], "trials": 100, "cpu_s": 40.0, "status": "complete"},
        {"experiment": "rl", "look": 1, "runs": [0, 10], "trials": 100, "cpu_s": 10.0, "status": "complete"},
    ]
    (tmp_path / "compute.json").write_text(json.dumps({"entries": entries}))
    ledger = Ledger(tmp_path)
    assert ledger.spent_core_s() == 110.0
    spec = experiment_specs(load_study(CONFIRM), "kinematic", 10, 0, Config())["memetic"]
    part = dataclasses.replace(spec, runs=20, trials=50)
    assert projected_core_s(ledger, {"mem": part}) == pytest.approx(20 * 50 * 100.0 / 1000)  # 0.1 s a run-trial
    assert projected_core_s(ledger, {"ga": part}) == pytest.approx(20 * 50 * 0.1)  # never measured: the dearest


@pytest.mark.parametrize(
    ("extra", "content", "needle"),
    [
        ([], "not json", "not a compute ledger"),
        ([], '{"entries": 5}', "not a compute ledger"),
        (["--budget", "pop=5"], None, "budgets and experiments are its study file's"),
        (["--only", "rl"], None, "budgets and experiments are its study file's"),
    ],
)
def test_a_design_refuses_bad_input_in_one_line_and_keeps_what_is_saved(tmp_path, capsys, extra, content, needle):
    from memetic_mj.cli import main

    study = tmp_path / "toy.toml"
    study.write_text(TOY)
    out = tmp_path / "out"
    out.mkdir()
    if content is not None:
        (out / "compute.json").write_text(content)
    code = main(["reproduce", "--study", str(study), "--backend", "kinematic", "--out", str(out), "--no-progress", *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0] and err[0].startswith("memetic-mj: error:")
    if content is not None:
        assert (out / "compute.json").read_text() == content  # nothing saved was changed
    assert sorted(p.name for p in out.iterdir()) == (["compute.json"] if content is not None else [])


def test_a_threshold_row_reads_its_curve_where_every_run_reaches(toy):
    """A later look's shorter parts pad their runs with NaN beyond their budget: the threshold
    row's curve (first window reaching it, last window's mean) stays on the windows every run has."""
    import dataclasses

    from memetic_mj.analysis.checks import Context, threshold_row
    from memetic_mj.analysis.loaded import Loaded

    spec = experiment_specs(toy, "kinematic", 4, 0, Config())["rl"]
    success = np.full((4, spec.steps), 0.95)
    success[2:, 10:] = np.nan  # runs 2-3 trained to 10 trials
    e = Loaded(spec, success)
    check = dataclasses.replace(toy.claims[0].checks[0], kind="threshold", series="rl", threshold=0.9, pairs=(), window=5)
    row = threshold_row(e, np.full(4, 0.95) + [0.01, -0.01, 0.0, 0.0], check, "x", "RL", Context(0.8))
    assert row["final_window_mean"] == 0.95 and row["first_window_reaching_threshold"] == 5


def test_a_part_refused_before_it_starts_books_nothing(toy, tmp_path):
    """A look's part whose folder holds another experiment is refused before its ledger entry
    opens: the ledger keeps only compute that was spent."""
    import json

    from memetic_mj.config import ConfigError
    from memetic_mj.experiments.context import ExecConfig, RunContext
    from memetic_mj.experiments.sequential import look_dir, train_look

    out = tmp_path / "out"
    squatter = look_dir(out, "rl", 1)
    assert main_train(squatter) == 0  # another experiment in rl's look-1 folder
    with pytest.raises(ConfigError, match="holds another experiment"):
        train_look(toy, "kinematic", out, 1, RunContext(ex=ExecConfig(), progress=False))
    ledger = out / "compute.json"
    assert not ledger.exists() or all(e["experiment"] != "rl" for e in json.loads(ledger.read_text())["entries"])


def main_train(folder):
    from memetic_mj.cli import main

    return main(["train", "sarsa", "--runs", "1", "--trials", "3", "--no-progress", "--out", str(folder)])


def test_a_design_stopped_by_its_cap_says_what_the_next_look_would_cost(tmp_path):
    """At the cap the design records the look it did not start: its experiments and its
    projected core-seconds, above what the cap had left; the report says so."""
    import json

    from memetic_mj.experiments.context import ExecConfig, RunContext
    from memetic_mj.experiments.sequential import run_design, write_design_report

    f = tmp_path / "tight.toml"
    f.write_text(TOY.replace("cap_core_hours = 1\n", "cap_core_hours = 0.00001\n"))
    study = load_study(f)
    out = tmp_path / "out"
    state = run_design(study, "kinematic", out, RunContext(ex=ExecConfig(), progress=False))
    assert state["status"] == "cap" and state["look"] == 1
    nxt = state["not_started"]
    assert nxt["look"] == 2 and nxt["experiments"] and nxt["projected_core_s"] > nxt["cap_left_core_s"]
    assert json.loads((out / "looks.json").read_text())["not_started"] == nxt
    write_design_report(study, "kinematic", out, state)
    assert json.loads((out / "claims.json").read_text())["sequential"]["not_started"] == nxt
    text = (out / "CLAIMS.md").read_text()
    assert f"(look 2, for {', '.join(nxt['experiments'])}, was projected at {nxt['projected_core_s']:.0f} core-seconds" in text
