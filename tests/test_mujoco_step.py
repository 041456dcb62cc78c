"""The MuJoCo backend's control step: its compiled observation and divergence checks against the
NumPy definitions, its reset against the Batch's, and the engine's Python run beside the physics
(``Engine(beside=True)``) against the same Python run first."""

import functools
import threading

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from memetic_mj.engine import trials
from memetic_mj.engine.random_client import RandomTableStream
from memetic_mj.engine.trials import Engine
from memetic_mj.learners import with_fleet
from memetic_mj.rig.geometry import stack_geometries
from memetic_mj.rig.mujoco_backend import MujocoBackend
from memetic_mj.rig.physics import wheel_commands, write_start
from memetic_mj.rig.task import classify, observe, sample_start, start_pose, state_index
from tests.conftest import train


def _scattered(cfg, n, rng):
    """A backend whose ``n`` rigs stand anywhere: every heading, hitch angles all round the
    circle (the wrap at +-pi included), the trailer rear near and far from the goal."""
    mj = MujocoBackend(cfg.task, threads=1)
    mj.allocate(n)
    ids = np.arange(n)
    g, h = sample_start(rng, (n,), cfg.task)
    mj.reset(ids, start_pose(g, h, mj.geom, cfg.task))
    qpos, qvel = mj.qpos(), mj.qvel()
    lay = mj.layout
    yaw = rng.uniform(-np.pi, np.pi, n)
    yaw[:4] = [np.pi, -np.pi, np.nextafter(np.pi, 0), 0.0]
    qpos[:, lay.root_qpos : lay.root_qpos + 2] = rng.uniform(-9, 9, (n, 2))
    qpos[:4, lay.root_qpos : lay.root_qpos + 2] = [[1.6, 0.0], [1.85, 0.0], [-3.0, 0.0], [0.0, 1e-17]]
    qpos[:, lay.root_qpos + 3], qpos[:, lay.root_qpos + 6] = np.cos(yaw / 2), np.sin(yaw / 2)
    qpos[:, lay.hitch_qpos] = rng.uniform(-np.pi, np.pi, n)
    qpos[4:8, lay.hitch_qpos] = [np.pi, -np.pi, np.nextafter(np.pi, 0), 1e-300]
    mj.set_state(ids, qpos, qvel)
    return mj, ids


def test_the_compiled_observation_is_numpys_to_the_last_bits(cfg, rng):
    """The compiled angles are NumPy's to 1e-12 rad: bit for bit where NumPy's arctan2 is the C
    library's, a few last bits apart where NumPy dispatches its own SIMD math (AVX-512 hosts);
    the outcomes and bins, which every result reads, are identical."""
    mj, ids = _scattered(cfg, 400, rng)
    for _ in range(3):
        want = observe(*mj.observe(ids))
        got = mj.observe_task(ids)
        for w, x in zip(want, got, strict=True):
            np.testing.assert_allclose(x, w, rtol=0, atol=1e-12)
        out, states = mj.observe_states(ids[::-1])
        assert_array_equal(out, classify(*want, cfg.task)[::-1])
        assert_array_equal(states, state_index(want[0], want[1], cfg.task.n_bins)[::-1])
        assert len(set(out)) >= 3 and len(set(states)) > 30  # the rigs cover outcomes and bins
        mj.step(ids, np.full(len(ids), 0.3))


def test_divergence_is_each_of_its_three_signs(cfg, rng):
    mj = MujocoBackend(cfg.task, threads=1)
    mj.allocate(6)
    ids = np.arange(6)
    g, h = sample_start(rng, (6,), cfg.task)
    mj.reset(ids, start_pose(g, h, mj.geom, cfg.task))
    assert not mj.step(ids, np.zeros(6)).any()  # settled and stepped: none diverged
    z = mj.layout.root_qpos + 2
    mj._qpos[1, z] += 0.51  # lifted off the ground
    mj._qpos[2, 5] = np.nan  # not finite
    mj._warn0[3] -= 1  # a warning counter above its baseline
    raised = np.zeros(6, bool)
    raised[5] = True  # a simulation error, raised by the step
    assert_array_equal(mj._diverged(ids, raised), [False, True, True, True, False, True])
    assert_array_equal(mj._diverged(ids[[0, 4]], np.zeros(2, bool)), [False, False])
    mj._qpos[1, z] -= 0.02  # 0.49 above: still within the bound
    assert not mj._diverged(ids[1:2], np.zeros(1, bool))[0]


def _twins(cfg, rng, n: int, steps: int = 0):
    """Two backends of ``n`` rigs from the same random starts, each driven ``steps`` steps alike."""
    g, h = sample_start(rng, (n,), cfg.task)
    twins = [MujocoBackend(cfg.task, threads=1) for _ in range(2)]
    ids = np.arange(n)
    for mj in twins:
        mj.allocate(n)
        mj.reset(ids, start_pose(g, h, mj.geom, cfg.task))
        for _ in range(steps):
            mj.step(ids, np.full(n, 0.4))
    return twins, ids, g, h


def test_a_reset_writes_what_the_batchs_reset_and_the_start_state_give(cfg, rng):
    """The backend writes each rig's default state row and start state itself rather than call
    the Batch's reset and read its defaults back, and the reset rigs' first frames come from its
    second Batch, not from a forward pass of the one that steps them: slots that have driven
    (their solver warm starts set), reset both ways, hold the same state rows, sites and body
    frames, observe the same, and step on the same, bit for bit."""
    n = 8
    backends, ids, g, h = _twins(cfg, rng, n, steps=5)
    pose = start_pose(g[::-1][1::2], h[::-1][1::2], backends[0].geom, cfg.task)  # other starts for the odd rigs
    backends[0].reset(ids[1::2], pose)
    old = backends[1]  # the Batch's reset, its defaults read back, then the start state written
    old.batch.reset(ids[1::2], stage=mujoco.mjtStage.mjSTAGE_NONE)
    qpos, qvel = np.array(old._qpos[ids[1::2]]), np.array(old._qvel[ids[1::2]])
    write_start(qpos, qvel, pose, old.layout, old.geom, cfg.task)
    old._qpos[ids[1::2]], old._qvel[ids[1::2]] = qpos, qvel
    old._ctrl[ids[1::2]] = wheel_commands(np.zeros(n // 2), old.geom, cfg.task)
    old._settle(ids[1::2])
    new = backends[0]
    assert_array_equal(new._site_xpos, old._site_xpos)  # the reset rigs' first frames, and the others'
    assert_array_equal(new._xmat, old._xmat)
    for a, b in zip(new.observe_states(ids), old.observe_states(ids), strict=True):
        assert_array_equal(a, b)
    for _ in range(3):
        assert_array_equal(backends[0].batch.state, old.batch.state)  # every component, the warm start too
        assert_array_equal(backends[0].qpos(), old.qpos())
        assert_array_equal(new._site_xpos, old._site_xpos)
        for mj in backends:
            mj.step(ids, np.linspace(-0.5, 0.5, n))


def _plain_engine(monkeypatch):
    """Every Engine made from now on runs the Python of finished trials before the physics."""
    monkeypatch.setattr(trials.Engine, "__init__", functools.partialmethod(trials.Engine.__init__, beside=False))


def _count_beside(monkeypatch) -> list:
    """Whether each control step of every MuJoCo backend ran Python beside its physics."""
    calls = []
    step = MujocoBackend._step

    def counted(self, ids, ctrl, beside):
        calls.append(beside is not None)
        return step(self, ids, ctrl, beside)

    monkeypatch.setattr(MujocoBackend, "_step", counted)
    return calls


def test_an_actions_wheel_commands_are_its_steers_bit_for_bit(cfg, rng):
    """step_actions looks each build's two commands up; they are wheel_commands of the steer
    of each action, on each rig's geometry (a mixed fleet's included)."""
    from memetic_mj.rig.task import steer_command

    c = with_fleet(cfg, {"trailer_length_m": [1.5, 0.9], "wheelbase_m": [1.0, 1.3]})
    mj = MujocoBackend(c.task, threads=1)
    mj.allocate(40)
    ids = np.sort(rng.choice(40, 25, replace=False))
    mj.set_builds(np.arange(40), rng.integers(0, 2, 40))
    actions = rng.integers(0, 2, 25).astype(np.int8)
    mj.step_actions(ids, actions)
    want = wheel_commands(steer_command(actions, c.task), mj.geometry_of(ids), c.task)
    assert_array_equal(mj._ctrl[ids], want)
    assert len({tuple(r) for r in want}) == 4  # two builds x two actions


def test_python_beside_the_physics_changes_no_state(cfg, monkeypatch):
    """A stream of trials (thousands of resets of slots next to running ones) ends in the same
    simulation states, warnings and counts whether the engine runs its Python beside the
    physics or before it."""
    calls = _count_beside(monkeypatch)

    def run(beside):
        mj = MujocoBackend(cfg.task, threads=2)
        eng = Engine(mj, cfg.task, 16, beside=beside)
        stats = eng.run([RandomTableStream(cfg, 16, np.random.default_rng(3))], max_control_steps=250)
        return mj.qpos(), mj.qvel(), np.asarray(mj.batch.warning).copy(), stats

    a = run(True)
    assert sum(calls) > 20  # the Python ran beside the physics
    run(True)  # another backend: the same helper thread
    assert sum(t.name.startswith("memetic-mj-beside") for t in threading.enumerate()) == 1
    calls.clear()
    b = run(False)
    assert not any(calls)
    for x, y in zip(a[:3], b[:3], strict=True):
        assert_array_equal(x, y)
    assert a[3] == b[3] and a[3].trials > 32


@pytest.mark.parametrize(
    "learner,fleet",
    [("memetic", None), ("ga", {"trailer_length_m": [1.5, 0.9, 2.2]})],
)
def test_python_beside_the_physics_changes_no_result(cfg, monkeypatch, learner, fleet):
    """Learners (a mixed fleet among them: its slots change models at their resets) give the
    same runs with the Python beside the physics as with it first."""
    c = cfg if fleet is None else with_fleet(cfg, fleet)
    calls = _count_beside(monkeypatch)
    beside = train(learner, c, 6, 2, 2, backend="mujoco")
    assert sum(calls) > 10
    _plain_engine(monkeypatch)
    calls.clear()
    first = train(learner, c, 6, 2, 2, backend="mujoco")
    assert calls and not any(calls)
    for k in ("outcome", "length"):
        assert_array_equal(beside[k], first[k])


def test_what_beside_raises_is_raised_after_the_physics_and_its_resets(cfg, rng):
    """An error in the Python beside the physics reaches the caller once the step is done; the
    resets it asked for before it raised are done, and the stepped rigs moved as in a plain step."""
    twins, ids, g, h = _twins(cfg, rng, 6)
    run, fresh = ids[:4], ids[4:]
    pose = start_pose(g[:2], h[:2], stack_geometries(twins[0].builds, np.zeros(2, int)), cfg.task)

    def beside():
        twins[0].reset(fresh, pose)
        raise RuntimeError("a learner failed")

    with pytest.raises(RuntimeError, match="a learner failed"):
        twins[0].step(run, np.full(4, 0.2), beside=beside)
    twins[1].step(run, np.full(4, 0.2))
    twins[1].reset(fresh, pose)
    assert_array_equal(twins[0].qpos(), twins[1].qpos())
    assert_array_equal(twins[0].qvel(), twins[1].qvel())
    assert not twins[0]._deferring and not twins[0]._pending
