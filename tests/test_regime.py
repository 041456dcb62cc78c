"""Physics regimes: each setting changes the compiled model as intended (read back from MjModel)
and the rig's motion with it; the nominal regime is the model file as it is; bad values are one
line and exit 2; a regime is part of an experiment's identity; every entry point takes it."""

import dataclasses
import json

import mujoco
import numpy as np
import pytest

from memetic_mj.cli import main
from memetic_mj.config import ConfigError, Regime, TaskConfig
from memetic_mj.learners import Config, config_from_dict, with_regime
from memetic_mj.rig.physics import model_layout_geometry, physics_values
from memetic_mj.rig.regime import PAYLOAD_BOX_M, compile_model

TINY = ["--runs", "2", "--trials", "3", "--no-progress"]


def model_of(**settings):
    task = TaskConfig().in_regime(Regime(**settings))
    return task, model_layout_geometry(task)[0]


@pytest.fixture(scope="module")
def nominal():
    return model_layout_geometry(TaskConfig().validate())[0]


def colliding(model):
    return np.flatnonzero((model.geom_contype != 0) | (model.geom_conaffinity != 0))


def test_friction_sets_the_sliding_coefficient_of_every_contact_geom(nominal):
    _, m = model_of(friction=0.35)
    hit = colliding(m)
    assert len(hit) == 7  # six tyres and the floor
    np.testing.assert_array_equal(m.geom_friction[hit, 0], 0.35)
    np.testing.assert_array_equal(m.geom_friction[hit, 1:], nominal.geom_friction[hit, 1:])  # torsion, rolling kept
    other = np.setdiff1d(np.arange(m.ngeom), hit)
    np.testing.assert_array_equal(m.geom_friction[other], nominal.geom_friction[other])
    np.testing.assert_array_equal(m.geom_solref, nominal.geom_solref)
    assert m.nbody == nominal.nbody and m.na == nominal.na


def test_tyre_timeconst_sets_the_contact_time_constant_only(nominal):
    _, m = model_of(tyre_timeconst_s=0.08)
    hit = colliding(m)
    np.testing.assert_array_equal(m.geom_solref[hit, 0], 0.08)
    np.testing.assert_array_equal(m.geom_solref[hit, 1], nominal.geom_solref[hit, 1])  # damping ratio kept
    np.testing.assert_array_equal(m.geom_friction, nominal.geom_friction)


def test_payload_is_a_box_of_that_mass_and_inertia_on_the_trailer(nominal):
    _, m = model_of(payload_kg=40.0)
    body = m.body("payload")
    assert m.nbody == nominal.nbody + 1
    assert body.mass[0] == pytest.approx(40.0)
    ax, ay, az = PAYLOAD_BOX_M
    np.testing.assert_allclose(body.inertia, [40 / 12 * (ay**2 + az**2), 40 / 12 * (ax**2 + az**2), 40 / 12 * (ax**2 + ay**2)])
    trailer = m.body("trailer").id
    assert m.body_parentid[body.id] == trailer
    assert m.body_subtreemass[trailer] == pytest.approx(nominal.body_subtreemass[trailer] + 40.0)
    bed = nominal.geom("trailer_bed")
    np.testing.assert_allclose(m.body_pos[body.id], [bed.pos[0], bed.pos[1], bed.pos[2] + bed.size[2] + az / 2])
    g = m.geom("payload_box")
    assert m.geom_contype[g.id] == 0 and m.geom_conaffinity[g.id] == 0  # it never touches anything


def test_steer_rate_makes_the_steering_setpoint_slew(nominal):
    task, m = model_of(steer_rate_radps=1.5)
    for name in ("steer_left", "steer_right"):
        a = m.actuator(name)
        assert m.actuator_dyntype[a.id] == mujoco.mjtDyn.mjDYN_PID
        assert m.actuator_dynprm[a.id, 1] == pytest.approx(1.5)
        n = nominal.actuator(name)
        np.testing.assert_array_equal(m.actuator_biasprm[a.id, :3], nominal.actuator_biasprm[n.id, :3])  # same kp, kv
        np.testing.assert_array_equal(m.actuator_ctrlrange[a.id], nominal.actuator_ctrlrange[n.id])
    assert m.nu == nominal.nu and m.na == 2
    angles = {}
    for label, model in (("limited", m), ("nominal", nominal)):
        d = mujoco.MjData(model)
        d.ctrl[:2] = 0.6
        steps = int(round(0.2 / model.opt.timestep))
        for _ in range(steps):
            mujoco.mj_step(model, d)
        angles[label] = d.qpos[model.joint("front_left_steer").qposadr[0]]
    assert angles["limited"] == pytest.approx(1.5 * 0.2, abs=0.03)  # moved at the rate limit
    assert angles["nominal"] == pytest.approx(0.6, abs=0.02)  # the unlimited servo is there already


def test_speed_is_the_tasks_backing_speed_on_both_backends():
    from memetic_mj.rig import make_backend
    from memetic_mj.rig.task import start_pose

    task = TaskConfig().in_regime(Regime(speed_mps=1.2))
    assert task.speed_mps == 1.2 and task.regime.speed_mps == 1.2
    for name in ("kinematic", "mujoco"):
        be = make_backend(name, task, threads=1)
        be.allocate(1)
        be.reset(np.array([0]), start_pose(np.zeros(1), np.zeros(1), be.geom, task))
        a = np.array(be.observe(np.array([0]))[0])
        for _ in range(10):
            be.step(np.array([0]), np.zeros(1))
        b = np.array(be.observe(np.array([0]))[0])
        assert np.linalg.norm(b - a) == pytest.approx(1.2 * 10 * task.control_period_s, rel=0.03), name


def test_regimes_change_how_the_rig_moves():
    """The same start and the same commands end elsewhere on ice, with a payload, with a slow
    steering servo and on soft tyres (25 control steps at 0.5 m/s)."""
    from memetic_mj.rig.mujoco_backend import MujocoBackend
    from memetic_mj.rig.task import start_pose

    def run(task):
        be = MujocoBackend(task, threads=1)
        be.allocate(1)
        be.reset(np.array([0]), start_pose(np.zeros(1), np.radians([20.0]), be.geom, task))
        for k in range(25):
            be.step(np.array([0]), np.full(1, task.steer_rad * (1 if k % 10 < 5 else -1)))
        return be.observe(np.array([0]))[0][0]

    base = run(TaskConfig().validate())
    assert np.array_equal(run(TaskConfig().validate()), base)  # deterministic: any difference is the regime's
    cases = (
        ({"friction": 0.05}, 0.05),
        ({"payload_kg": 200.0}, 0.002),
        ({"steer_rate_radps": 0.5}, 0.01),
        ({"tyre_timeconst_s": 0.2}, 0.05),
    )
    for settings, by in cases:
        moved = run(TaskConfig().in_regime(Regime(**settings)))
        assert np.linalg.norm(moved - base) > by, settings


def test_the_nominal_regime_is_the_file_as_it_is(nominal):
    direct = mujoco.MjModel.from_xml_path(str(TaskConfig().model_file))
    m = compile_model(TaskConfig().model_file, Regime())
    for field in ("geom_friction", "geom_solref", "body_mass", "actuator_dyntype", "actuator_gainprm", "actuator_biasprm"):
        np.testing.assert_array_equal(getattr(m, field), getattr(direct, field))
    m2 = compile_model(TaskConfig().model_file, Regime(speed_mps=0.9))  # the speed is no model change
    np.testing.assert_array_equal(m2.geom_friction, direct.geom_friction)
    assert "regime" not in Config().validate().to_dict() and "regime" not in physics_values(TaskConfig().validate())


def test_physics_values_read_back_what_the_model_holds():
    task = TaskConfig().in_regime("friction=0.4,payload_kg=25,steer_rate_radps=2,tyre_timeconst_s=0.05")
    r = physics_values(task)["regime"]
    assert r["model_holds"] == {"friction": [0.4], "tyre_timeconst_s": [0.05], "payload_kg": 25.0, "steer_rate_radps": [2.0]}
    assert r["friction"] == 0.4 and physics_values(task)["steer_kp"] == [100.0]


# -- settings, their checks, their sources -----------------------------------------------------


@pytest.mark.parametrize(
    "text,needle",
    [
        ("friction=0", "regime.friction must be in (0, 10]"),
        ("friction=inf", "finite"),
        ("friction=nan", "finite"),
        ("payload_kg=-5", "regime.payload_kg must be in (0, 1000]"),
        ("speed_mps=11", "regime.speed_mps must be in (0, 10]"),
        ("steer_rate_radps=0", "regime.steer_rate_radps"),
        ("grip=1", "unknown regime setting 'regime.grip'"),
        ("friction=lots", "is not a number"),
        ("friction", "is not KEY=VALUE"),
        ("friction=0.4,,payload_kg=3", "is not KEY=VALUE"),
        ("friction=0.4,friction=0.5", "given twice"),
        ("tyre_timeconst_s=0.02", "at least twice the physics timestep"),
    ],
)
def test_bad_regime_values_are_one_line_and_exit_2(text, needle, tmp_path, capsys):
    code = main(["train", "rl", "--backend", "mujoco", *TINY, "--regime", text, "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("command", ["validate", "render", "plan"])
def test_every_command_that_takes_a_regime_checks_it(command, tmp_path, capsys):
    args = {
        "validate": ["validate", "--out", str(tmp_path / "v")],
        "render": ["render", "--policy", "random", "--out", str(tmp_path / "v.mp4")],
        "plan": ["plan"],
    }[command]
    code = main([*args, "--regime", "payload_kg=0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "regime.payload_kg" in err[0], err


def test_the_kinematic_backend_refuses_what_it_cannot_mean(tmp_path, capsys):
    code = main(["train", "rl", *TINY, "--regime", "friction=0.4,payload_kg=3", "--out", str(tmp_path / "k")])
    err = capsys.readouterr().err
    assert code == 2 and "regime.friction, regime.payload_kg: no meaning on the kinematic backend" in err
    from memetic_mj.rig import make_backend

    with pytest.raises(ConfigError, match="regime.steer_rate_radps"):
        make_backend("kinematic", TaskConfig().in_regime(Regime(steer_rate_radps=1.0)))
    assert main(["train", "rl", *TINY, "--regime", "speed_mps=0.8", "--out", str(tmp_path / "s")]) == 0  # it has a speed
    saved = json.loads((tmp_path / "s" / "config.json").read_text())
    assert saved["config"]["regime"] == {"speed_mps": 0.8} and saved["config"]["task"]["speed_mps"] == 0.8


def test_config_file_regime_section_and_the_command_line_join(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[regime]\nfriction = 0.5\npayload_kg = 10\n")
    from memetic_mj.learners import load_config

    cfg = load_config(f)
    assert cfg.task.regime == Regime(friction=0.5, payload_kg=10.0)
    joined = with_regime(cfg, Regime.parse("friction=0.3,speed_mps=0.7"))
    assert joined.task.regime == Regime(friction=0.3, payload_kg=10.0, speed_mps=0.7) and joined.task.speed_mps == 0.7
    f.write_text("[task]\nspeed_mps = 0.6\n[regime]\nspeed_mps = 0.7\n")
    with pytest.raises(ConfigError, match="set the speed in one place"):
        load_config(f)
    f.write_text("[regime]\nfriction = true\n")
    with pytest.raises(ConfigError, match="'regime.friction' must be a number"):
        load_config(f)
    f.write_text("[task]\nregime = 1\n")
    with pytest.raises(ConfigError, match="task.regime"):
        load_config(f)
    f.write_text("regime = 3\n")
    with pytest.raises(ConfigError, match=r"\[regime\] must be a table"):
        load_config(f)


def test_the_python_apis_take_a_regime():
    from memetic_mj.envs.gym_env import TruckTrailerEnv, TruckTrailerVectorEnv
    from memetic_mj.rig import dmc

    env = TruckTrailerEnv(backend="mujoco", regime={"friction": 0.4})
    assert env.task.regime.friction == 0.4
    assert model_layout_geometry(env.task)[0].geom_friction[colliding(model_layout_geometry(env.task)[0]), 0].max() == 0.4
    vec = TruckTrailerVectorEnv(2, backend="mujoco", regime="payload_kg=12")
    assert vec.task.regime.payload_kg == 12.0
    e = dmc.load(regime=Regime(steer_rate_radps=2.0))
    assert e.physics.model.na == 2
    ts = e.reset()
    assert ts.first()
    with pytest.raises(ValueError, match="regime.friction"):
        TruckTrailerEnv(backend="mujoco", regime={"friction": -1})
    with pytest.raises(ValueError, match="no meaning on the kinematic backend"):
        TruckTrailerEnv(backend="kinematic", regime={"friction": 0.4})
    with pytest.raises(ValueError, match="must be a Regime"):
        dmc.load(regime=3)


# -- identity --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    d = tmp_path_factory.mktemp("regime") / "rl"
    assert main(["train", "rl", "--backend", "mujoco", *TINY, "--regime", "friction=0.6", "--out", str(d)]) == 0
    return d


def test_a_folder_of_one_regime_is_refused_for_another(trained, capsys):
    for regime in ("friction=0.7", "nominal", "friction=0.6,payload_kg=1"):
        args = ["--regime", regime] if regime != "nominal" else []
        code = main(["train", "rl", "--backend", "mujoco", *TINY, *args, "--out", str(trained)])
        err = capsys.readouterr().err
        assert code == 2 and "holds another experiment (differs in: config)" in err, (regime, err)
    before = (trained / "runs.npz").read_bytes()
    assert main(["train", "rl", "--backend", "mujoco", *TINY, "--regime", "friction=0.6", "--out", str(trained)]) == 0
    assert (trained / "runs.npz").read_bytes() == before  # the same regime is the same experiment


def test_the_regime_is_recorded_and_read_back(trained):
    from memetic_mj.readers import experiment_config

    meta, cfg = experiment_config(trained / "config.json", "--policy")
    assert meta["config"]["regime"] == {"friction": 0.6}
    assert cfg.task.regime == Regime(friction=0.6)


def test_chunks_of_another_regime_are_not_reused():
    from memetic_mj.experiments.execution import Checkpoints
    from memetic_mj.experiments.spec import ExperimentSpec

    def key(regime):
        cfg = with_regime(Config().validate(), regime)
        return Checkpoints(__import__("pathlib").Path("/nonexistent"), ExperimentSpec("rl", "mujoco", 2, 3, 0, cfg).meta()).key

    assert key(None) != key(Regime(friction=0.6)) != key(Regime(friction=0.7))
    assert key(Regime(friction=0.6)) == key(Regime(friction=0.6))


def test_a_study_experiment_may_set_its_own_regime():
    from memetic_mj.experiments.reproduce import _with

    cfg = _with(Config().validate(), {"regime": {"payload_kg": 30}, "rl": {"increment": 0.5}})
    assert cfg.task.regime == Regime(payload_kg=30.0) and cfg.rl.increment == 0.5
    with pytest.raises(ConfigError, match="unknown regime setting"):
        _with(Config().validate(), {"regime": {"mass": 3}})


def test_the_regime_of_a_nominal_result_is_absent_from_its_records():
    from memetic_mj.experiments.spec import ExperimentSpec

    meta = ExperimentSpec("rl", "kinematic", 2, 3, 0, Config().validate()).meta()
    assert "regime" not in meta["config"] and "regime" not in meta["config"]["task"]
    cfg = config_from_dict(json.loads(json.dumps(meta["config"])))
    assert cfg == Config().validate()
    assert dataclasses.replace(cfg.task, regime=Regime()) == cfg.task


def test_every_list_of_regime_settings_comes_from_their_one_declaration():
    """A regime setting is declared once (its field: range, help, nominal); the ranges, the
    command line's --regime help and transfer's nominal points are read from there, so a setting
    added there appears in each, and the steering rate (unlimited in the model) is the one with
    no nominal point."""
    import dataclasses

    from memetic_mj.config import Regime, TaskConfig, regime_help
    from memetic_mj.experiments.transfer import nominal_values

    names = [f.name for f in dataclasses.fields(Regime)]
    assert list(Regime.RANGES) == names == list(Regime.declared())
    text = regime_help()
    for name, d in Regime.declared().items():
        assert f"{name} ({d['help']})" in text
        lo, hi = d["range"]
        with pytest.raises(ConfigError, match=name):
            Regime(**{name: hi * 2}).validate()
    nominal = nominal_values(TaskConfig())
    assert (
        set(nominal) == {n for n, d in Regime.declared().items() if d["nominal"] is not None} == set(names) - {"steer_rate_radps"}
    )
    assert nominal == {"friction": 1.5, "speed_mps": 0.5, "payload_kg": 0.0, "tyre_timeconst_s": 0.02}
