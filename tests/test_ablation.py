"""The ablation study (``memetic-mj ablate``): which experiments each variant reruns, the curve-
point reading of the claims, and the command end to end at a tiny budget."""

import json
from pathlib import Path

import pytest

from memetic_mj.analysis.study import load_study
from memetic_mj.cli import main
from memetic_mj.config import ConfigError
from memetic_mj.experiments.ablation import VARIANTS, parse_variants, plan
from memetic_mj.learners import Config


def test_each_variant_reruns_exactly_the_experiments_whose_settings_it_changes(tmp_path):
    base, out = tmp_path / "base", tmp_path / "out"
    p = plan(list(VARIANTS), 4, 0, Config(), base, out, {"trials_rl": 40, "trials_pop": 20}, load_study())
    rerun = {n: sorted(e for e, (_, f) in exps.items() if f != base / e) for n, exps in p.items()}
    assert rerun["default"] == [] and rerun["d_point_estimates"] == []
    assert rerun["a_on_entry"] == ["memetic", "rl"]  # the learners that read [rl]
    assert rerun["b_imitate_before_flip"] == rerun["c_imitated_donor"] == ["memetic"]
    assert rerun["e_on_axle"] == ["ga_k1", "ga_k10", "ga_k5", "memetic", "rl"]  # the task changes
    assert p["e_on_axle"]["rl"][0].meta()["geometry"]["hitch_offset_m"] == 0.0
    assert p["default"]["rl"][0].meta()["geometry"]["hitch_offset_m"] == 0.1
    assert p["f_on_entry_before_flip"]["memetic"][0].config.memetic.imitate_before_flip
    assert p["f_on_entry_before_flip"]["memetic"][0].config.rl.mode == "on_entry"


def test_variant_names_are_checked():
    assert parse_variants("e_on_axle,a_on_entry") == ["default", "e_on_axle", "a_on_entry"]
    assert parse_variants(None) == list(VARIANTS)
    with pytest.raises(ConfigError, match="unknown variant"):
        parse_variants("a_on_entry,nope")


def test_ablate_end_to_end(tmp_path):
    base, out = tmp_path / "base", tmp_path / "abl"
    args = ["ablate", "--runs", "2", "--trials-rl", "20", "--trials-pop", "10", "--base", str(base), "--out", str(out)]
    assert main([*args, "--variants", "b_imitate_before_flip,d_point_estimates", "--no-progress"]) == 0
    result = json.loads((out / "ablation.json").read_text())
    assert result["order"] == ["default", "b_imitate_before_flip", "d_point_estimates"]
    assert set(result["variants"]) == set(result["order"])
    assert result["variants"]["b_imitate_before_flip"]["rerun"] == ["memetic"]
    assert Path(result["variants"]["b_imitate_before_flip"]["folders"]["memetic"]) == out / "b_imitate_before_flip" / "memetic"
    assert (out / "b_imitate_before_flip" / "memetic" / "runs.npz").is_file()
    assert not (out / "d_point_estimates").exists()  # evaluation only: nothing trained
    assert (base / "rl" / "runs.npz").is_file()  # the default study was trained into --base
    md = (out / "ABLATION.md").read_text()
    header = next(line for line in md.splitlines() if line.startswith("| claim |"))
    assert header == "| claim | default | b_imitate_before_flip | d_point_estimates |"
    rows = [line for line in md.splitlines() if line.startswith("| 1. ")]
    assert rows and rows[0].endswith(" | ".join(result["variants"][n]["claims"][0]["verdict"] for n in result["order"]) + " |")
    assert [c["id"] for c in result["variants"]["default"]["claims"]] == [1, 2, 3, 4, 5, 6]  # the study's ablation_claims
    assert (out / "ablation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    before = (out / "ablation.json").read_bytes()
    assert main([*args, "--variants", "b_imitate_before_flip,d_point_estimates", "--no-progress"]) == 0
    assert (out / "ablation.json").read_bytes() == before  # reruns load, and regenerate identically
    assert main([*args, "--variants", "x"]) == 2


def test_settings_added_later_keep_old_results_identity():
    """config.json records the kinematic integrator for kinematic experiments only (old RK4
    results are then not mistaken for exact-step ones), and a later option such as
    memetic.imitate_before_flip only when it is set (so results that predate it keep their identity)."""
    import dataclasses

    from memetic_mj.experiments.spec import ExperimentSpec
    from memetic_mj.learners.memetic import MemeticConfig

    kin = ExperimentSpec("memetic", "kinematic", 2, 10, 0, Config()).meta()["config"]
    mj = ExperimentSpec("memetic", "mujoco", 2, 10, 0, Config()).meta()["config"]
    assert kin["task"]["kinematic_integrator"] == "exact" and "kinematic_integrator" not in mj["task"]
    assert "imitate_before_flip" not in kin["memetic"]
    on = dataclasses.replace(Config(), memetic=MemeticConfig(imitate_before_flip=True))
    assert ExperimentSpec("memetic", "kinematic", 2, 10, 0, on).meta()["config"]["memetic"]["imitate_before_flip"] is True


def test_a_conflicting_folder_is_refused_before_anything_is_trained(tmp_path):
    """A --base holding another experiment, or a budget below one GA step, exits 2 and writes nothing."""
    base, out = tmp_path / "base", tmp_path / "abl"
    (base / "memetic").mkdir(parents=True)
    (base / "memetic" / "config.json").write_text('{"learner": "ga", "runs": 99}')
    args = [
        "ablate",
        "--runs",
        "2",
        "--trials-rl",
        "10",
        "--trials-pop",
        "10",
        "--base",
        str(base),
        "--out",
        str(out),
        "--no-progress",
    ]
    assert main(args) == 2
    assert sorted(p.name for p in base.iterdir()) == ["memetic"] and not out.exists()
    other = tmp_path / "other"
    small = ["ablate", "--runs", "2", "--trials-rl", "10", "--trials-pop", "3", "--base", str(other), "--out", str(out)]
    assert main(small) == 2 and not out.exists() and not other.exists()  # GA k=10 needs 10 trials per robot
