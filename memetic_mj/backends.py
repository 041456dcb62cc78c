"""Backend registry: name -> simulator of N rigs for the trials engine."""

from __future__ import annotations

from memetic_mj.config import ConfigError, TaskConfig
from memetic_mj.geometry import load_geometry

BACKENDS = ("kinematic", "mujoco")
DEFAULT_BACKEND = "kinematic"


def make_backend(name: str, task: TaskConfig, threads: int | None = None):
    """A backend by name; its geometry is read from the task's model file."""
    geom = load_geometry(str(task.model_file))
    if name == "kinematic":
        from memetic_mj.kinematic import KinematicBackend

        return KinematicBackend(task, geom)
    if name == "mujoco":
        from memetic_mj.mujoco_backend import MujocoBackend

        return MujocoBackend(task, geom, threads=threads)
    raise ConfigError(f"unknown backend '{name}' (choose from: {', '.join(BACKENDS)})")
