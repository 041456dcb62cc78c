"""VALIDATION.md: each number of validation.json against its bound, as tables."""

from memetic_mj.experiments.validation_report import report, write_report


def result(**over):
    r = {
        "n_states": 256,
        "horizon_s": 1.0,
        "n_tables": 12,
        "n_learned_tables": 6,
        "n_start_states": 600,
        "horizon_hitch_rms_deg": 0.867,
        "horizon_goal_rms_deg": 0.308,
        "horizon_rear_err_rel": 0.0144,
        "success_rate_diff_pp_mean": 0.74,
        "success_rate_diff_pp_max": 2.3,
        "diverged_trials_mujoco": 0,
    }
    return r | over


def row(line_start: str, text: str) -> str:
    (line,) = [ln for ln in text.splitlines() if ln.startswith(line_start)]
    return line


def test_each_metric_is_held_to_its_bound():
    text = report(result(horizon_hitch_rms_deg=1.011, diverged_trials_mujoco=1))
    assert row("| hitch angle RMS", text).endswith("| 1.011 | <= 1 | no |")
    assert row("| goal angle RMS", text).endswith("| 0.308 | <= 1 | **yes** |")
    assert row("| trailer-rear error", text).endswith("| 0.0144 | <= 0.02 | **yes** |")
    assert row("| success-rate difference, max", text).endswith("| 2.300 | <= 6 | **yes** |")
    assert row("| diverged", text).endswith("| 1 | <= 0 | no |")
    # a value on its bound keeps it
    assert row("| trailer-rear error", report(result(horizon_rear_err_rel=0.02))).endswith("**yes** |")
    assert "RL learning curves" not in text and "Physics sweep" not in text and "both backends" not in text


def sweep_row(name, cost, speedup, passes):
    return {
        "variant": name,
        "substeps": 8,
        "cost_us_per_step": cost,
        "speedup": speedup,
        "hitch_rms_deg": 0.9,
        "goal_rms_deg": 0.3,
        "rear_err_rel": 0.01,
        "diff_pp_mean": 0.5,
        "diff_pp_max": 2.0,
        "diverged": 0,
        "passes": passes,
    }


def test_sweep_names_the_cheapest_variant_within_every_bound():
    rows = [sweep_row("base", 250.0, 1.0, True), sweep_row("cheap fails", 60.0, 4.17, False), sweep_row("mid", 120.0, 2.08, True)]
    text = report(result(physics_sweep=rows))
    assert "Cheapest variant within every bound: **mid**, 2.08x" in text
    assert row("| cheap fails", text).endswith("| 0 | no |")
    none = report(result(physics_sweep=[sweep_row("a", 1.0, 1.0, False)]))
    assert "No variant keeps every bound." in none


def pos(axis, at, m, k, diff, ci, ok):
    return {"axis": axis, "at": at, "evaluated": True, "mujoco": m, "kinematic": k, "diff": diff, "ci90": ci, "equivalent": ok}


def test_equivalence_rows_and_notes():
    eq = {
        "rl": {
            "runs": 10,
            "equivalent": False,
            "positions": [
                pos("trials_per_robot", 300, 0.89, 0.95, -0.06, [-0.11, -0.02], False),
                pos("trials_per_robot", 50, 0.6, 0.6, 0.0, [-0.01, 0.01], True),
                {"axis": "trials_per_robot", "at": 1000, "evaluated": False},
            ],
        },
        "ga_k5": {"runs": None, "equivalent": None, "why": "not finished: x", "positions": []},
        "ga_k10": {"runs": 10, "equivalent": True, "positions": [pos("generation", 40, 0.9, 0.9, 0.001, [-0.01, 0.012], True)]},
    }
    text = report(result(curve_equivalence=eq, rl_curve_diff_pp=2.5, rl_curve_runs=20, rl_curve_trials=1000), margin_pp=5)
    assert row("| rl | 10 | 300 trials", text).endswith("| -0.060 [-0.110, -0.020] | no |")
    assert row("| ga_k10 | 10 | generation 40 |", text).endswith("**yes** |")
    assert "- rl: equivalent at 1 of 2 positions; outside a budget: 1000 trials per robot." in text
    assert "- ga_k5: not compared (not finished: x)." in text
    assert "mean |difference| **2.50 pp**" in text


def test_write_report(tmp_path):
    path = write_report(tmp_path, result())
    assert path == tmp_path / "VALIDATION.md" and path.read_text() == report(result())


def test_the_report_names_the_rig_it_validated():
    rig = {
        "model": "truck_trailer.xml",
        "model_sha256": "ab" * 32,
        "timestep_s": 0.0125,
        "substeps": 8,
        "wheel_armature": [0.3],
        "steer_kp": [100.0],
        "steer_kv": [1.5],
        "drive_kv": [30.0],
    }
    text = report(result(provenance={"memetic_mj_version": "9.9", "rig": rig}))
    assert "SHA-256 `" + "ab" * 32 + "`" in text and "timestep 0.0125 s (8 substeps per decision)" in text
    assert "steering kp [100.0] kv [1.5], drive kv [30.0]; memetic-mj 9.9" in text
    assert "SHA-256" not in report(result())  # an older validation.json without provenance still reports


def test_validate_records_the_rig_from_the_compiled_model():
    from memetic_mj.config import TaskConfig
    from memetic_mj.rig.physics import physics_values

    pv = physics_values(TaskConfig())
    assert pv["substeps"] == round(0.1 / pv["timestep_s"]) and len(pv["model_sha256"]) == 64
    assert pv["steer_kp"] and pv["steer_kv"] and pv["drive_kv"] and pv["wheel_armature"]


def test_the_report_names_the_physics_regime_it_validated():
    from memetic_mj.config import Regime, TaskConfig
    from memetic_mj.rig.physics import physics_values

    rig = physics_values(TaskConfig().in_regime(Regime(friction=0.3, payload_kg=15.0)))
    text = report(result(provenance={"memetic_mj_version": "9.9", "rig": rig}))
    assert "**Physics regime: friction = 0.3, payload_kg = 15**" in text
    assert "'friction': [0.3]" in text and "'payload_kg': 15.0" in text
    nominal = report(result(provenance={"memetic_mj_version": "9.9", "rig": physics_values(TaskConfig().validate())}))
    assert "Physics regime" not in nominal
