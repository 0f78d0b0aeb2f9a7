"""What one frame shows (`Decor`) and how it is added to a MuJoCo scene (`Decorator`).

Everything beyond the robot itself is added as extra scene geoms, so the offscreen renderer and
the interactive viewer (its ``user_scn``) draw the same things: the reference as a translucent
ghost robot (MuJoCo's own geoms of a second pose, recoloured), a coloured plate under each sole
that is in contact, the elevation-map sample points and the terrain encoder's token centres.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from pgmt import robot

GHOST_RGBA = (0.25, 0.55, 1.0, 0.35)
"""The reference robot: translucent blue over whatever lies behind it."""
CONTACT_RGBA = (0.1, 0.85, 0.2, 1.0)
"""A sole in contact (the robot's measured contact; a clip's label in a replay)."""
GHOST_CONTACT_RGBA = (0.1, 0.85, 0.2, 0.55)
"""A reference sole the clip marks in contact (the label the env tracks)."""
DROPPED_CONTACT_RGBA = (1.0, 0.55, 0.0, 1.0)
"""A sole the clip marks in contact but the terrain under it is out of reach (label dropped)."""
MAP_POINT_RGBA = (0.0, 0.8, 0.9, 1.0)
MAP_MISSING_RGBA = (0.9, 0.1, 0.1, 1.0)
GLIMPSE_RGBA = (0.95, 0.1, 0.85, 1.0)
MAP_POINT_HALF_SIDE_M = 0.012
"""Half side of the cube drawn per map sample (cubes: a sphere's facets x 441 slow GL down)."""
GLIMPSE_RADIUS_M = 0.045
"""Radius of the sphere drawn at a terrain-token centre (m)."""
_PLATE_SCALE = np.array([1.08, 1.15, 1.4])  # the plate a little larger than the foot's box
_EYE = np.eye(3).reshape(-1)


@dataclass
class Decor:
    """One frame's content, numpy, world frame (m)."""

    qpos: np.ndarray
    """``[36]`` the robot (free joint position, quaternion w x y z, 29 joints)."""
    ghost_qpos: np.ndarray | None = None
    """``[36]`` the reference pose, drawn as a translucent robot."""
    contacts: np.ndarray | None = None
    """``[2]`` bool (left, right): the robot's soles drawn in contact."""
    ghost_contacts: np.ndarray | None = None
    """``[2]`` bool: the ghost's soles drawn in contact."""
    dropped_contacts: np.ndarray | None = None
    """``[2]`` bool: soles the clip labels in contact whose ground is out of reach."""
    map_points_w: np.ndarray | None = None
    """``[P, 3]`` elevation-map samples as the policy sees them (anchor z + map value)."""
    map_valid: np.ndarray | None = None
    """``[P]`` bool: False where the map's cell is missing (drawn red)."""
    glimpses_w: np.ndarray | None = None
    """``[G, 3]`` terrain-encoder token centres on the ground."""
    text: str = ""
    """Overlay lines (top left)."""


def foot_plate_geoms(model: mujoco.MjModel) -> tuple[int, int]:
    """Geom ids (left, right) of the largest visual box of each foot body: the sole's shape."""
    out = []
    for name in robot.FEET_BODY_NAMES:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        boxes = [
            g for g in range(model.ngeom)
            if model.geom_bodyid[g] == body and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
            and model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0
        ]  # fmt: skip
        if not boxes:
            raise ValueError(f"foot body {name!r} has no visual box geom to draw its sole with")
        out.append(max(boxes, key=lambda g: float(np.prod(model.geom_size[g]))))
    return out[0], out[1]


def scene_capacity(model: mujoco.MjModel, map_points: int = 21 * 21, glimpses: int = 16) -> int:
    """Scene geoms a frame may need: the model twice (robot and ghost), plates and markers."""
    return 2 * model.ngeom + 8 + map_points + glimpses


class Decorator:
    """Adds a `Decor`'s ghost, sole plates and markers to a scene of ``model``."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.ghost = mujoco.MjData(model)
        self.option = mujoco.MjvOption()
        self.perturb = mujoco.MjvPerturb()
        self.plates = foot_plate_geoms(model)

    def add(self, scene: mujoco.MjvScene, decor: Decor, data: mujoco.MjData) -> None:
        """Add ``decor``'s extras to ``scene``; ``data`` holds the robot's pose (kinematics done).
        Geoms beyond the scene's capacity are left out."""
        if decor.ghost_qpos is not None:
            self.ghost.qpos[:] = decor.ghost_qpos
            mujoco.mj_kinematics(self.model, self.ghost)
            start = scene.ngeom
            mujoco.mjv_addGeoms(self.model, self.ghost, self.option, self.perturb,
                                mujoco.mjtCatBit.mjCAT_DYNAMIC.value, scene)  # fmt: skip
            for i in range(start, scene.ngeom):
                scene.geoms[i].rgba[:] = GHOST_RGBA
            self._plates(scene, self.ghost, decor.ghost_contacts, GHOST_CONTACT_RGBA)
        self._plates(scene, data, decor.contacts, CONTACT_RGBA)
        self._plates(scene, data, decor.dropped_contacts, DROPPED_CONTACT_RGBA)
        if decor.map_points_w is not None:
            valid = decor.map_valid
            for p, point in enumerate(np.asarray(decor.map_points_w, dtype=np.float64)):
                ok = valid is None or bool(valid[p])
                rgba = MAP_POINT_RGBA if ok else MAP_MISSING_RGBA
                _add(scene, mujoco.mjtGeom.mjGEOM_BOX, np.full(3, MAP_POINT_HALF_SIDE_M), point,
                     _EYE, rgba)  # fmt: skip
        if decor.glimpses_w is not None:
            for point in np.asarray(decor.glimpses_w, dtype=np.float64):
                _sphere(scene, point, GLIMPSE_RADIUS_M, GLIMPSE_RGBA)

    def _plates(self, scene, data, contacts, rgba) -> None:
        if contacts is None:
            return
        for geom, on in zip(self.plates, np.asarray(contacts, dtype=bool), strict=True):
            if on:
                size = self.model.geom_size[geom] * _PLATE_SCALE
                _add(scene, mujoco.mjtGeom.mjGEOM_BOX, size, data.geom_xpos[geom],
                     data.geom_xmat[geom], rgba)  # fmt: skip


def _sphere(scene: mujoco.MjvScene, pos: np.ndarray, radius: float, rgba) -> None:
    _add(scene, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0.0, 0.0]), pos, _EYE, rgba)


def _add(scene: mujoco.MjvScene, kind, size, pos, mat, rgba) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], int(kind), np.asarray(size, np.float64),
                        np.asarray(pos, np.float64), np.asarray(mat, np.float64).reshape(9),
                        np.asarray(rgba, np.float32))  # fmt: skip
    scene.ngeom += 1
