"""MuJoCo rig helpers shared by the batched backend and the dm-control task.

One definition, two drivers: placing rigs at start poses (settled on the ground, already rolling
at the backing speed), turning a bicycle-equivalent steering angle into per-wheel commands
(Ackermann steering angles for the two front knuckles, an electronic differential for the two
driven rear wheels), and reading the planar pose back from the compiled model's sites and bodies.
All functions are vectorized over rows of qpos / qvel / ctrl.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from memetic_mj.config import ConfigError, TaskConfig
from memetic_mj.rig.geometry import Geometry, geometry_from_model
from memetic_mj.rig.task import Pose

SPIN_JOINTS = (
    "rear_left_spin",
    "rear_right_spin",
    "front_left_spin",
    "front_right_spin",
    "trailer_left_spin",
    "trailer_right_spin",
)
ACTUATORS = ("steer_left", "steer_right", "drive_left", "drive_right")


@dataclass(frozen=True)
class RigLayout:
    """Addresses of the rig's joints, actuators, sites and bodies in a compiled model."""

    root_qpos: int
    root_qvel: int
    hitch_qpos: int
    hitch_qvel: int
    spin_qvel: tuple[int, ...]
    ctrl: tuple[int, ...]  # steer_left, steer_right, drive_left, drive_right
    trailer_rear_site: int
    rear_axle_site: int
    truck_body: int
    trailer_body: int
    nsub: int  # physics steps per control step
    settled_z: float  # truck root height at rest on the ground

    @classmethod
    def from_model(cls, model, task: TaskConfig) -> RigLayout:
        import mujoco

        def jid(name: str) -> int:
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if i < 0:
                raise ConfigError(f"model lacks required joint '{name}'")
            return i

        def aid(name: str) -> int:
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            if i < 0:
                raise ConfigError(f"model lacks required actuator '{name}'")
            return i

        root, hitch = jid("truck_root"), jid("hitch")
        if model.jnt_type[root] != mujoco.mjtJoint.mjJNT_FREE:
            raise ConfigError("model joint 'truck_root' must be a free joint")
        ratio = task.control_period_s / model.opt.timestep
        nsub = int(round(ratio))
        if nsub < 1 or abs(ratio - nsub) > 1e-6:
            raise ConfigError(
                f"task.control_period_s ({task.control_period_s}) must be a whole multiple of the model "
                f"timestep ({model.opt.timestep})"
            )
        return cls(
            root_qpos=int(model.jnt_qposadr[root]),
            root_qvel=int(model.jnt_dofadr[root]),
            hitch_qpos=int(model.jnt_qposadr[hitch]),
            hitch_qvel=int(model.jnt_dofadr[hitch]),
            spin_qvel=tuple(int(model.jnt_dofadr[jid(n)]) for n in SPIN_JOINTS),
            ctrl=tuple(aid(n) for n in ACTUATORS),
            trailer_rear_site=int(model.site("trailer_rear").id),
            rear_axle_site=int(model.site("rear_axle").id),
            truck_body=int(model.body("truck").id),
            trailer_body=int(model.body("trailer").id),
            nsub=nsub,
            settled_z=settled_height(model),
        )


def settled_height(model) -> float:
    """Root height of the rig after settling at rest on flat ground for 1 s."""
    import mujoco

    data = mujoco.MjData(model)
    for _ in range(int(round(1.0 / model.opt.timestep))):
        mujoco.mj_step(model, data)
    z = float(data.qpos[2])
    if not np.isfinite(z) or not 0 < z < 1.0:
        raise ConfigError(f"model does not come to rest on the ground (root height {z})")
    return z


def prepare_model(task: TaskConfig):
    """Compile the task's model in the task's regime (:mod:`memetic_mj.rig.regime`), with the
    goal marker sized to the goal radius."""
    from memetic_mj.rig.regime import compile_model

    model = compile_model(task.model_file, task.regime)
    gid = model.geom("goal").id
    model.geom_size[gid, 0] = task.goal_radius_m
    return model


def build_models(task: TaskConfig, base: Geometry) -> list:
    """One model per build of the task's fleet (:func:`memetic_mj.rig.regime.compile_builds`:
    the model's rig ``base`` with each build's wheelbase, hitch offset and trailer length), in
    the task's regime, goal markers sized to the goal radius."""
    from memetic_mj.rig.geometry import build_geometries
    from memetic_mj.rig.regime import compile_builds

    models = compile_builds(task.model_file, task.regime, base, build_geometries(task, base))
    for m in models:
        m.geom_size[m.geom("goal").id, 0] = task.goal_radius_m
    return models


@functools.lru_cache(maxsize=4)
def _cached(task: TaskConfig):
    model = prepare_model(task)
    return model, RigLayout.from_model(model, task), geometry_from_model(model, task.model_file)


def model_layout_geometry(task: TaskConfig):
    """(model, layout, geometry) for a task; compiled and settled once per process. Treat the
    model as read-only; use ``copy.copy`` to modify it."""
    return _cached(task)


def write_start(qpos: np.ndarray, qvel: np.ndarray, pose: Pose, layout: RigLayout, geom: Geometry, task: TaskConfig):
    """Place rigs (rows of qpos/qvel, already reset to the model's defaults) at ``pose``.

    The rig sits at its settled height, steering straight, rolling backwards at the task speed
    with the wheel spins, the trailer's and the hitch's rates of straight backing.
    """
    yaw0, yaw1 = np.asarray(pose.truck_yaw, float), np.asarray(pose.trailer_yaw, float)
    r = layout.root_qpos
    qpos[:, r] = pose.rear_axle_xy[:, 0]
    qpos[:, r + 1] = pose.rear_axle_xy[:, 1]
    qpos[:, r + 2] = layout.settled_z
    qpos[:, r + 3] = np.cos(yaw0 / 2)
    qpos[:, r + 4] = 0.0
    qpos[:, r + 5] = 0.0
    qpos[:, r + 6] = np.sin(yaw0 / 2)
    qpos[:, layout.hitch_qpos] = yaw1 - yaw0
    v = -task.speed_mps
    beta = yaw0 - yaw1
    trailer_rate = v * np.sin(beta) / geom.trailer_length_m  # kinematic rate at zero steer
    c = layout.root_qvel
    qvel[:, c] = v * np.cos(yaw0)
    qvel[:, c + 1] = v * np.sin(yaw0)
    qvel[:, c + 2 : c + 6] = 0.0
    qvel[:, layout.hitch_qvel] = -trailer_rate
    spin = v / geom.wheel_radius_m
    for k, adr in enumerate(layout.spin_qvel):
        qvel[:, adr] = spin * (np.cos(beta) if k >= 4 else 1.0)


def wheel_commands(steer_rad: np.ndarray, geom: Geometry, task: TaskConfig) -> np.ndarray:
    """(N, 4) controls: Ackermann knuckle angles (left, right) and rear wheel spin rates.

    With k = tan(steer) / wheelbase the path curvature of the rear axle's centre, a wheel at
    lateral offset y (left +) has steering angle atan(L k / (1 - y k)) and speed v (1 - y k).
    """
    k = np.tan(np.asarray(steer_rad, float)) / geom.wheelbase_m
    half = geom.track_m / 2
    L = geom.wheelbase_m
    v = -task.speed_mps
    out = np.empty((k.shape[0], 4))
    out[:, 0] = np.arctan2(L * k, 1 - half * k)
    out[:, 1] = np.arctan2(L * k, 1 + half * k)
    out[:, 2] = v * (1 - half * k) / geom.wheel_radius_m
    out[:, 3] = v * (1 + half * k) / geom.wheel_radius_m
    return out


def yaw_from_xmat(xmat: np.ndarray) -> np.ndarray:
    """Heading of bodies from rows of flattened rotation matrices (N, 9)."""
    return np.arctan2(xmat[..., 3], xmat[..., 0])


def physics_values(task: TaskConfig) -> dict:
    """The physics a MuJoCo result ran on, read from the compiled model: timestep, substeps per
    decision, wheel armature, the steering servos' kp and kv and the drive servos' kv (each as
    the model holds it), with the model's fingerprint (provenance for claims and validation)."""
    from memetic_mj.rig.geometry import model_fingerprint

    model, layout, _ = model_layout_geometry(task)
    steer, drive = layout.ctrl[:2], layout.ctrl[2:]
    spin = [int(model.dof_jntid[d]) for d in layout.spin_qvel]
    return {
        "model": task.model_path,
        "model_sha256": model_fingerprint(task.model_file),
        "timestep_s": float(model.opt.timestep),
        "substeps": layout.nsub,
        "wheel_armature": sorted({round(float(model.dof_armature[model.jnt_dofadr[j]]), 6) for j in spin}),
        "steer_kp": sorted({round(float(-model.actuator_biasprm[a, 1]), 6) for a in steer}),
        "steer_kv": sorted({round(float(-model.actuator_biasprm[a, 2]), 6) for a in steer}),
        "drive_kv": sorted({round(float(model.actuator_gainprm[a, 0]), 6) for a in drive}),
    } | _regime_record(model, task)


def _regime_record(model, task: TaskConfig) -> dict:
    from memetic_mj.rig.regime import regime_values

    regime = task.regime
    return {} if regime.nominal else {"regime": regime.settings() | {"model_holds": regime_values(model, regime)}}
