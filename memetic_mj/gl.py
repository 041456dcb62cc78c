"""Headless OpenGL for MuJoCo's offscreen renderer: the default backend and the advice given
when none works."""

from __future__ import annotations

import ctypes.util
import os

GL_HELP = (
    "install EGL (apt-get install libegl1 libgl1-mesa-dri) and set MUJOCO_GL=egl, or OSMesa "
    "(apt-get install libosmesa6) and set MUJOCO_GL=osmesa"
)


def default_gl() -> None:
    """Headless rendering by default: MUJOCO_GL=egl, or osmesa where only OSMesa is installed.
    MuJoCo reads the variable when it is first imported, so this runs before any import of it;
    a value the user set is kept."""
    if "MUJOCO_GL" not in os.environ:
        egl, osmesa = ctypes.util.find_library("EGL"), ctypes.util.find_library("OSMesa")
        os.environ["MUJOCO_GL"] = "osmesa" if (osmesa and not egl) else "egl"
        if "PYOPENGL_PLATFORM" not in os.environ:
            os.environ["PYOPENGL_PLATFORM"] = os.environ["MUJOCO_GL"]
