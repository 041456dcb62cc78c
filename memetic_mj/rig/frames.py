"""Offscreen frames of the rig: a ``mujoco.Renderer`` over recorded states, one or two cameras,
the trailer's path and a text overlay. ``render`` (MP4s) and the Gymnasium environment's
``rgb_array`` mode both draw with :class:`FrameMaker`."""

from __future__ import annotations

import os

import numpy as np

from memetic_mj.config import ConfigError
from memetic_mj.gl import GL_HELP


def check_frame_size(model, width: int, height: int) -> None:
    """A frame must fit the model's offscreen buffer (``<visual><global offwidth offheight>``)."""
    ow, oh = int(model.vis.global_.offwidth), int(model.vis.global_.offheight)
    if width > ow or height > oh:
        raise ConfigError(
            f"--size {width}x{height} is larger than the model's offscreen buffer {ow}x{oh} "
            "(raise offwidth/offheight in <visual><global> of the model, e.g. models/common/visual.xml)"
        )


def make_renderer(model, width: int, height: int):
    import mujoco

    check_frame_size(model, width, height)
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except ValueError as exc:
        raise ConfigError(" ".join(str(exc).split())) from None
    except Exception as exc:  # no usable GL: missing libraries, bad MUJOCO_GL, no device
        gl = os.environ.get("MUJOCO_GL", "")
        raise ConfigError(f"no OpenGL for offscreen rendering (MUJOCO_GL={gl!r}: {type(exc).__name__}); {GL_HELP}") from None


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def overlay(frame: np.ndarray, lines: list[str], big: str | None = None) -> np.ndarray:
    """Text box in the top-left corner (and a large outcome banner) drawn onto a frame."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img, "RGBA")
    size = max(10, frame.shape[0] // 32)
    font = _font(size)
    box_h = (size + 4) * len(lines) + 8
    box_w = min(frame.shape[1] - 4, int(size * 0.62 * max(len(s) for s in lines)) + 16)
    draw.rectangle([4, 4, 4 + box_w, 4 + box_h], fill=(0, 0, 0, 150))
    for k, s in enumerate(lines):
        draw.text((10, 8 + k * (size + 4)), s, fill=(255, 255, 255, 255), font=font)
    if big:
        bsize = max(14, frame.shape[0] // 10)
        bfont = _font(bsize)
        x0 = frame.shape[1] // 2 - int(bsize * 0.3 * len(big))
        y0 = frame.shape[0] // 2 - bsize // 2
        draw.rectangle([x0 - 10, y0 - 6, x0 + int(bsize * 0.62 * len(big)) + 10, y0 + bsize + 10], fill=(0, 0, 0, 170))
        color = (90, 230, 90, 255) if big == "SUCCESS" else (255, 90, 70, 255)
        draw.text((x0, y0), big, fill=color, font=bfont)
    return np.asarray(img)


class FrameMaker:
    """Replays recorded qpos into an MjData and renders one or two cameras per frame."""

    def __init__(self, model, width: int, height: int, camera: str):
        import mujoco

        self.model = model
        self.data = mujoco.MjData(model)
        self.cams = ["follow", "top_down"] if camera == "both" else [camera]
        self.renderer = make_renderer(model, width, height)

    def frame(self, qpos: np.ndarray, path_xy: np.ndarray) -> np.ndarray:
        import mujoco

        self.data.qpos[:] = qpos
        mujoco.mj_forward(self.model, self.data)
        views = []
        for cam in self.cams:
            self.renderer.update_scene(self.data, camera=cam)
            scn = self.renderer.scene
            # software GL: shadows and reflections cost most of a frame and add little here
            scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
            for p in path_xy[:: max(1, len(path_xy) // 120)]:
                if scn.ngeom >= scn.maxgeom:
                    break
                mujoco.mjv_initGeom(
                    scn.geoms[scn.ngeom],
                    mujoco.mjtGeom.mjGEOM_BOX,
                    np.array([0.04, 0.04, 0.005]),
                    np.array([p[0], p[1], 0.03]),
                    np.eye(3).ravel(),
                    np.array([0.1, 0.6, 1.0, 0.9], dtype=np.float32),
                )
                scn.ngeom += 1
            views.append(self.renderer.render())
        return np.concatenate(views, axis=1)

    def close(self):
        self.renderer.close()
