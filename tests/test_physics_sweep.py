"""The physics cost/fidelity sweep of validate --sweep: variants, bounds, rows."""

import mujoco
import numpy as np
import pytest

from memetic_mj.config import MODELS_DIR
from memetic_mj.experiments import physics_sweep
from memetic_mj.experiments.physics_sweep import BOUNDS, SWEEP, passes, variant_xml
from memetic_mj.learners import Config
from memetic_mj.rig.physics import ACTUATORS, SPIN_JOINTS


def test_a_variant_changes_only_what_it_names():
    base = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "truck_trailer.xml"))
    over = {"timestep": 0.01, "spin_armature": 0.25, "steer_kv": 5.0, "drive_kv": 7.0, "drive_forcerange": False, "noslip": 3}
    over |= {"steer_kp": 123.0}
    m = mujoco.MjModel.from_xml_string(variant_xml(MODELS_DIR / "truck_trailer.xml", over))
    assert m.opt.timestep == 0.01 and m.opt.noslip_iterations == 3
    for j in SPIN_JOINTS:
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        assert m.dof_armature[m.jnt_dofadr[jid]] == 0.25
    for a in ACTUATORS:
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
        if a.startswith("drive"):
            assert m.actuator_gainprm[i, 0] == 7.0 and m.actuator_biasprm[i, 2] == -7.0
            assert not m.actuator_forcelimited[i]
        else:  # the steering servos: their stiffness and damping
            assert m.actuator_gainprm[i, 0] == 123.0 and (m.actuator_gainprm[i, 1:] == base.actuator_gainprm[i, 1:]).all()
            assert m.actuator_biasprm[i, 1] == -123.0 and m.actuator_biasprm[i, 2] == -5.0
            assert m.actuator_biasprm[i, 0] == base.actuator_biasprm[i, 0]
    hitch = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "hitch")
    assert m.dof_damping[m.jnt_dofadr[hitch]] == base.dof_damping[base.jnt_dofadr[hitch]]
    assert m.nbody == base.nbody and np.allclose(m.body_pos, base.body_pos)  # geometry as it was


def test_a_variant_sets_one_wheel_group_and_the_steering_armature():
    """A wheel group's own spin armature (front, rear, trailer) overrides the wheels' common one
    for that group only; the steering joints' armature is the model's unless named."""
    base = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "truck_trailer.xml"))
    over = dict(SWEEP[physics_sweep.CHOSEN]) | {"spin_armature": 0.45, "front_spin_armature": 0.1}
    m = mujoco.MjModel.from_xml_string(variant_xml(MODELS_DIR / "truck_trailer.xml", over))

    def armature(model, joint):
        return model.dof_armature[model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)]]

    assert sorted(SPIN_JOINTS) == sorted(f"{g}_{s}_spin" for g in ("front", "rear", "trailer") for s in ("left", "right"))
    for j in SPIN_JOINTS:
        assert armature(m, j) == (0.1 if j.startswith("front_") else 0.45), j
    steer = ("front_left_steer", "front_right_steer")
    assert [armature(m, j) for j in steer] == [armature(base, j) for j in steer]
    m = mujoco.MjModel.from_xml_string(variant_xml(MODELS_DIR / "truck_trailer.xml", over | {"steer_armature": 0.03}))
    assert [armature(m, j) for j in steer] == [0.03, 0.03]
    assert armature(m, "trailer_left_spin") == 0.45 and armature(m, "rear_right_spin") == 0.45


def test_a_variant_sets_the_constraint_solver_it_names():
    base = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "truck_trailer.xml"))
    over = dict(SWEEP[physics_sweep.CHOSEN])
    plain = mujoco.MjModel.from_xml_string(variant_xml(MODELS_DIR / "truck_trailer.xml", over))
    for key in ("iterations", "ls_iterations", "tolerance", "ls_tolerance", "solver", "jacobian"):
        assert getattr(plain.opt, key) == getattr(base.opt, key), key  # left as the model has it
    over |= {"iterations": 7, "ls_iterations": 4, "tolerance": 1e-5, "ls_tolerance": 0.02}
    over |= {"solver": mujoco.mjtSolver.mjSOL_CG, "jacobian": mujoco.mjtJacobian.mjJAC_SPARSE}
    over |= {"cone": mujoco.mjtCone.mjCONE_ELLIPTIC}
    m = mujoco.MjModel.from_xml_string(variant_xml(MODELS_DIR / "truck_trailer.xml", over))
    assert (m.opt.iterations, m.opt.ls_iterations, m.opt.tolerance, m.opt.ls_tolerance) == (7, 4, 1e-5, 0.02)
    assert m.opt.solver == mujoco.mjtSolver.mjSOL_CG and m.opt.jacobian == mujoco.mjtJacobian.mjJAC_SPARSE
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC


def test_the_first_variant_is_the_first_wave_rig_and_every_variant_compiles():
    base = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "truck_trailer.xml"))
    for name, over in SWEEP.items():
        m = mujoco.MjModel.from_xml_string(variant_xml(MODELS_DIR / "truck_trailer.xml", over))
        assert abs(0.1 / m.opt.timestep - round(0.1 / m.opt.timestep)) < 1e-6, name
    first = next(iter(SWEEP.values()))
    assert first == {"timestep": 0.005, "spin_armature": 0.001, "steer_kv": 8.0, "drive_kv": 30.0, "drive_forcerange": True}
    assert base.opt.timestep in {over["timestep"] for over in SWEEP.values()}


def test_passing_needs_every_bound():
    row = dict(BOUNDS)
    assert passes(row)
    for k in BOUNDS:
        assert not passes(row | {k: BOUNDS[k] * 1.01 if BOUNDS[k] else 1}), k


def test_rows_carry_cost_speedup_and_verdict(monkeypatch):
    metrics = iter(
        [
            {"horizon_hitch_rms_deg": 0.9, "horizon_goal_rms_deg": 0.5, "horizon_rear_err_rel": 0.01},
            {"horizon_hitch_rms_deg": 4.0, "horizon_goal_rms_deg": 0.5, "horizon_rear_err_rel": 0.01},
        ]
    )

    def fake_fidelity(cfg):
        return next(metrics) | {"success_rate_diff_pp_mean": 1.0, "success_rate_diff_pp_max": 2.0, "diverged_trials_mujoco": 0}

    costs = iter([200.0, 100.0])
    monkeypatch.setattr(physics_sweep, "cost_us_per_step", lambda task: next(costs))
    two = dict(list(SWEEP.items())[:1] + [("10 ms", SWEEP["10 ms"])])
    rows = physics_sweep.run_sweep(Config(), fake_fidelity, variants=two, progress=lambda m: None)
    assert [r["variant"] for r in rows] == list(two)
    assert [r["speedup"] for r in rows] == [1.0, 2.0]
    assert [r["passes"] for r in rows] == [True, False]
    assert [r["substeps"] for r in rows] == [20, 10]


@pytest.mark.parametrize("name", ["10 ms", "5 ms (first wave)"])
def test_cost_is_measured_per_rig_and_control_step(name, tmp_path):
    import dataclasses

    path = tmp_path / "truck_trailer.xml"
    path.write_text(variant_xml(MODELS_DIR / "truck_trailer.xml", SWEEP[name]))
    task = dataclasses.replace(Config().task, model_path=str(path))
    c = physics_sweep.cost_us_per_step(task, rigs=20, control_steps=20, repeats=1)
    assert 1 < c < 100000


@pytest.mark.parametrize(
    "name, models",
    [
        (physics_sweep.CHOSEN, ("truck_trailer.xml", "truck_trailer_on_axle.xml")),
        (physics_sweep.RIG_12P5, ("rig_12p5ms/truck_trailer.xml",)),
    ],
)
def test_the_rig_has_the_chosen_settings(name, models):
    """The rigs are the sweep's rows they are named by: the committed rig (and its on-axle twin),
    the 12.5 ms rig the regimes, fleets_rig and transfer studies ran on."""
    over = SWEEP[name]
    for model in models:
        m = mujoco.MjModel.from_xml_path(str(MODELS_DIR / model))
        assert m.opt.timestep == over["timestep"] and m.opt.noslip_iterations == over.get("noslip", 0)
        for j in SPIN_JOINTS:
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            want = over.get(f"{j.split('_')[0]}_spin_armature", over["spin_armature"])
            assert m.dof_armature[m.jnt_dofadr[jid]] == want, (model, j)
        for a in ACTUATORS:
            i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
            if a.startswith("steer"):
                kp = over.get("steer_kp", 400.0)
                assert m.actuator_gainprm[i, 0] == kp and m.actuator_biasprm[i, 1] == -kp
                assert m.actuator_biasprm[i, 2] == -over["steer_kv"]
            else:
                assert m.actuator_gainprm[i, 0] == over["drive_kv"]
                assert bool(m.actuator_forcelimited[i]) == over["drive_forcerange"]


@pytest.mark.parametrize("name", list(SWEEP))
def test_a_variant_is_the_same_model_whichever_rig_it_starts_from(name):
    """Every setting a sweep row names is set outright, so a row is one model whether it is built
    from the committed rig or from the 12.5 ms rig it replaced: the sweep's rows measured before
    the default changed stay comparable with those measured after."""
    ms = [
        mujoco.MjModel.from_xml_string(variant_xml(MODELS_DIR / f, SWEEP[name]))
        for f in ("truck_trailer.xml", "rig_12p5ms/truck_trailer.xml")
    ]
    arrays = [k for k in dir(ms[0]) if not k.startswith("_") and isinstance(getattr(ms[0], k), np.ndarray)]
    assert len(arrays) > 100
    for k in arrays:
        assert np.array_equal(getattr(ms[0], k), getattr(ms[1], k), equal_nan=True), k
    for k in ("timestep", "noslip_iterations", "cone", "impratio", "iterations", "tolerance", "integrator"):
        assert getattr(ms[0].opt, k) == getattr(ms[1].opt, k), k
