"""`OffscreenRenderer`: `Decor` frames as RGB images, a camera that follows the pelvis."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from pgmt import robot
from pgmt.render.draw import Decor, Decorator, scene_capacity
from pgmt.render.gl import open_context


@dataclass(frozen=True)
class FollowCamera:
    """A camera looking at the pelvis from a fixed direction (world frame)."""

    distance_m: float = 3.2
    """From the pelvis to the camera (m)."""
    azimuth_deg: float = 140.0
    """Direction the camera looks along, about world z (deg; 90 looks along +y, at the robot's
    left side when it faces +x)."""
    elevation_deg: float = -18.0
    """Pitch of the view (deg, negative looks down)."""

    def __post_init__(self) -> None:
        if not self.distance_m > 0:
            raise ValueError(f"FollowCamera.distance_m={self.distance_m}: use a distance > 0 m")


class OffscreenRenderer:
    """Draws `Decor` frames of ``model`` (a `pgmt.render.scene.render_model`) into
    ``[height, width, 3]`` uint8 images. Opening it makes a GL context (`pgmt.render.gl`);
    close it (or use ``with``) to free that context."""

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int = 640,
        height: int = 480,
        camera: FollowCamera | None = None,
    ) -> None:
        self._gl = self._con = None  # close() is safe whatever fails below
        buf_w, buf_h = model.vis.global_.offwidth, model.vis.global_.offheight
        if not (0 < width <= buf_w and 0 < height <= buf_h):
            raise ValueError(
                f"frame size {width}x{height} does not fit the model's offscreen buffer "
                f"{buf_w}x{buf_h}: build the model with render_model(..., width, height)"
            )
        self.model = model
        self.width, self.height = int(width), int(height)
        self.camera = camera or FollowCamera()
        font = (
            mujoco.mjtFontScale.mjFONTSCALE_150
            if height >= 360
            else mujoco.mjtFontScale.mjFONTSCALE_100
        )
        self._gl, self._con, self.backend = open_context(model, self.width, self.height, font.value)
        self.scene = mujoco.MjvScene(model, maxgeom=scene_capacity(model))
        self.data = mujoco.MjData(model)
        self.decorator = Decorator(model)
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._pelvis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.ANCHOR_BODY_NAME)
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._pixels = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def render(self, decor: Decor) -> np.ndarray:
        """The frame ``[height, width, 3]`` (uint8 RGB, row 0 at the top) of ``decor``."""
        if self._con is None:
            raise RuntimeError("render() after close(): open a new OffscreenRenderer")
        self.data.qpos[:] = decor.qpos
        mujoco.mj_kinematics(self.model, self.data)
        cam = self._cam
        cam.lookat[:] = self.data.xpos[self._pelvis]
        cam.distance = self.camera.distance_m
        cam.azimuth = self.camera.azimuth_deg
        cam.elevation = self.camera.elevation_deg
        self._gl.make_current()
        dec = self.decorator
        mujoco.mjv_updateScene(self.model, self.data, dec.option, dec.perturb, cam,
                               mujoco.mjtCatBit.mjCAT_ALL.value, self.scene)  # fmt: skip
        dec.add(self.scene, decor, self.data)
        mujoco.mjr_render(self._rect, self.scene, self._con)
        if decor.text:
            mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT,
                               self._rect, decor.text, None, self._con)  # fmt: skip
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self._con)
        return np.flipud(self._pixels).copy()  # GL's rows run bottom-up

    def close(self) -> None:
        """Free the GL context (idempotent)."""
        if self._con is not None:
            self._gl.make_current()
            self._con.free()
            self._con = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self) -> OffscreenRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: the GL library may be gone already
            pass
