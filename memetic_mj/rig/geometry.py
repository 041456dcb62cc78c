"""Rig geometry, read once from the compiled MJCF's named sites and bodies.

The MJCF (``models/truck_trailer.xml``) is the single source of truth. Both backends use the
:class:`Geometry` this module reads from it, so the kinematic baseline and the physics can never
disagree about wheelbase, hitch offset, trailer length or overhang.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from memetic_mj.config import ConfigError

REQUIRED_SITES = ("rear_axle", "front_axle", "hitch", "trailer_hitch", "trailer_axle", "trailer_rear")
REQUIRED_BODIES = ("truck", "trailer", "front_left_knuckle", "front_right_knuckle")
REQUIRED_GEOMS = ("rear_left_tire", "goal")


@dataclass(frozen=True)
class Geometry:
    """Planar geometry of the rig (m). ``hitch_offset_m`` > 0 puts the hitch behind the rear axle."""

    wheelbase_m: float
    hitch_offset_m: float
    trailer_length_m: float
    rear_overhang_m: float
    track_m: float
    wheel_radius_m: float


def load_model(path: str | Path):
    """Compile an MJCF file, turning any failure into a :class:`ConfigError` naming the file."""
    import mujoco

    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"model file {p} is a folder, not an MJCF file")
    if not p.is_file():
        raise ConfigError(f"model file not found: {p}")
    try:
        return mujoco.MjModel.from_xml_path(str(p))
    except ValueError as exc:
        text = "; ".join(line.strip() for line in str(exc).strip().splitlines() if line.strip()) or "compile error"
        raise ConfigError(f"model file {p} does not compile: {text}") from None


def _require(model, kind: str, names: tuple[str, ...], path: str | Path) -> None:
    import mujoco

    obj = {"site": mujoco.mjtObj.mjOBJ_SITE, "body": mujoco.mjtObj.mjOBJ_BODY, "geom": mujoco.mjtObj.mjOBJ_GEOM}[kind]
    missing = [n for n in names if mujoco.mj_name2id(model, obj, n) < 0]
    if missing:
        raise ConfigError(f"model {path} lacks required {kind}(s): {', '.join(missing)}")


def geometry_from_model(model, path: str | Path = "<model>") -> Geometry:
    """Measure the rig in its reference pose (qpos0) from the named sites."""
    import mujoco

    for kind, names in (("site", REQUIRED_SITES), ("body", REQUIRED_BODIES), ("geom", REQUIRED_GEOMS)):
        _require(model, kind, names, path)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)

    def xy(name: str) -> np.ndarray:
        return data.site(name).xpos[:2].copy()

    truck_mat = data.body("truck").xmat.reshape(3, 3)
    fwd = truck_mat[:2, 0] / np.linalg.norm(truck_mat[:2, 0])
    rear, front, hitch = xy("rear_axle"), xy("front_axle"), xy("hitch")
    t_hitch, t_axle, t_rear = xy("trailer_hitch"), xy("trailer_axle"), xy("trailer_rear")
    if np.linalg.norm(hitch - t_hitch) > 1e-6:
        raise ConfigError(f"model {path}: sites 'hitch' and 'trailer_hitch' do not coincide")
    geom = Geometry(
        wheelbase_m=float(np.dot(front - rear, fwd)),
        hitch_offset_m=float(np.dot(rear - hitch, fwd)),
        trailer_length_m=float(np.linalg.norm(t_hitch - t_axle)),
        rear_overhang_m=float(np.linalg.norm(t_axle - t_rear)),
        track_m=float(np.linalg.norm(data.body("front_left_knuckle").xpos[:2] - data.body("front_right_knuckle").xpos[:2])),
        wheel_radius_m=float(model.geom("rear_left_tire").size[0]),
    )
    if geom.wheelbase_m <= 0 or geom.trailer_length_m <= 0:
        raise ConfigError(f"model {path}: wheelbase and trailer length must be positive, got {geom}")
    return geom


@functools.lru_cache(maxsize=8)
def load_geometry(path: str) -> Geometry:
    """Geometry of the MJCF at ``path`` (cached: the model is read once per process)."""
    return geometry_from_model(load_model(path), path)


def model_fingerprint(path: str | Path) -> str:
    """SHA-256 over the MJCF file and every file it includes (recursively, in document order):
    what identifies the physics of a MuJoCo experiment beyond the geometry."""
    import hashlib
    import re

    h = hashlib.sha256()
    seen: set[Path] = set()

    def add(p: Path) -> None:
        p = p.resolve()
        if p in seen:
            return
        seen.add(p)
        data = p.read_bytes()
        h.update(p.name.encode() + b"\0" + data + b"\0")
        for inc in re.findall(rb'<include\s+file="([^"]+)"', data):
            add(p.parent / inc.decode())

    add(Path(path))
    return h.hexdigest()


def fleet_builds(task) -> np.ndarray:
    """(fleet size, 3) builds of the task's fleet (columns :data:`~memetic_mj.config.BUILD_PARAMS`),
    spread around the geometry read from the task's model."""
    g = load_geometry(str(task.model_file))
    return task.fleet.builds((g.wheelbase_m, g.hitch_offset_m, g.trailer_length_m))


def build_geometries(task, base: Geometry | None = None) -> list[Geometry]:
    """One :class:`Geometry` per build of the task's fleet around ``base`` (default: the task's
    model's); just ``[base]`` for identical robots."""
    g = base or load_geometry(str(task.model_file))
    if task.fleet.identical:
        return [g]
    return [
        dataclasses.replace(g, wheelbase_m=float(w), hitch_offset_m=float(m), trailer_length_m=float(d))
        for w, m, d in task.fleet.builds((g.wheelbase_m, g.hitch_offset_m, g.trailer_length_m))
    ]


def stack_geometries(geoms: list[Geometry], index: np.ndarray) -> Geometry:
    """A :class:`Geometry` whose fields are arrays: ``geoms[index[j]]``'s values at ``j`` (the
    task's vectorized functions broadcast over them)."""
    cols = {f.name: np.array([getattr(g, f.name) for g in geoms]) for f in dataclasses.fields(Geometry)}
    return Geometry(**{k: v[index] for k, v in cols.items()})
