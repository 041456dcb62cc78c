"""The task and the simulators of the rig: shared task definitions (:mod:`.task`), geometry read
from the MJCF (:mod:`.geometry`), the kinematic model (:mod:`.kinematic`), the batched MuJoCo
backend (:mod:`.mujoco_backend`, :mod:`.physics`) and the dm-control environment (:mod:`.dmc`).

Backend contract (what :mod:`memetic_mj.engine` drives): ``allocate(n)`` sizes a fleet of ``n``
rig slots; ``reset(ids, pose)`` puts only rigs ``ids`` at the start ``pose``, leaving every
other rig untouched; ``observe(ids)`` returns (trailer rear xy, truck yaw, trailer yaw);
``step(ids, steer_rad)`` advances rigs ``ids`` one control period and returns a diverged flag
each. Observers (``add_observer``) see resets and steps through public callbacks.
"""

from __future__ import annotations

from memetic_mj.config import ConfigError, TaskConfig
from memetic_mj.rig.geometry import load_geometry

BACKENDS = ("kinematic", "mujoco")
DEFAULT_BACKEND = "kinematic"


def check_kinematic_regime(task: TaskConfig) -> None:
    """The kinematic model has no tyres, masses or servos: a regime setting other than the speed
    is refused on it, naming the settings."""
    extra = task.regime.physics_settings()
    if extra:
        names = ", ".join(f"regime.{k}" for k in extra)
        raise ConfigError(
            f"{names}: no meaning on the kinematic backend (it rolls without slip, has no mass and steers at once); "
            "use --backend mujoco, or only regime.speed_mps"
        )


def make_backend(name: str, task: TaskConfig, threads: int | None = None):
    """A backend by name; its geometry is read from the task's model file. The kinematic backend
    refuses a regime's physics settings (:func:`check_kinematic_regime`)."""
    geom = load_geometry(str(task.model_file))
    if name == "kinematic":
        check_kinematic_regime(task)
        from memetic_mj.rig.kinematic import KinematicBackend

        return KinematicBackend(task, geom)
    if name == "mujoco":
        from memetic_mj.rig.mujoco_backend import MujocoBackend

        return MujocoBackend(task, geom, threads=threads)
    raise ConfigError(f"unknown backend '{name}' (choose from: {', '.join(BACKENDS)})")
