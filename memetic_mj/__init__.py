"""memetic-mj: memetic learning, genetic algorithms and eligibility-trace RL on a physics-based
truck-and-trailer backing task (after Hougen et al., "Memetic learning: a novel learning method
for multi-robot systems")."""

import ctypes.util as _cu
import os as _os

__version__ = "0.1.0"


def _default_gl() -> None:
    """Headless rendering by default: MUJOCO_GL=egl, or osmesa where only OSMesa is installed.
    MuJoCo reads the variable when it is first imported, so this runs before any import of it;
    a value the user set is kept."""
    if "MUJOCO_GL" not in _os.environ:
        egl, osmesa = _cu.find_library("EGL"), _cu.find_library("OSMesa")
        _os.environ["MUJOCO_GL"] = "osmesa" if (osmesa and not egl) else "egl"
        if "PYOPENGL_PLATFORM" not in _os.environ:
            _os.environ["PYOPENGL_PLATFORM"] = _os.environ["MUJOCO_GL"]


_default_gl()
