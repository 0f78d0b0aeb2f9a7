"""The model a video shows: the G1 on the same ground as the simulation, made readable.

`render_model` compiles the G1 with the floor plane or a terrain's geoms (the same
``add_to_spec`` the simulator's scene uses, so the ground drawn is the ground simulated) and
adds what only the eye needs: a checkered ground material (motion against the ground shows even
with a camera that follows the robot), a light from above at a slant (risers and treads shade
differently), a sky colour and an offscreen buffer of the video's size. Its ``qpos`` layout is
the simulator's (the robot's free joint and 29 joints: ground geoms are static).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from pgmt import robot

GROUND_MATERIAL = "pgmt_render_ground"
CHECKER_RGB = ((0.46, 0.48, 0.52), (0.34, 0.36, 0.40))
"""The two ground colours (grey-blue: far from the colours `pgmt.render.draw` marks with)."""


def _add_visuals(spec: mujoco.MjSpec, width: int, height: int) -> None:
    spec.visual.global_.offwidth = max(int(width), 64)
    spec.visual.global_.offheight = max(int(height), 64)
    spec.visual.quality.numslices = 16  # capsules and spheres: half MuJoCo's default facets
    spec.visual.quality.numstacks = 8
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    spec.visual.headlight.specular = [0.1, 0.1, 0.1]
    spec.add_texture(
        name="pgmt_render_sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        width=64,
        height=64,
        rgb1=[0.62, 0.74, 0.86],
        rgb2=[0.18, 0.22, 0.30],
    )
    spec.add_texture(
        name=GROUND_MATERIAL,
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        width=256,
        height=256,
        rgb1=list(CHECKER_RGB[0]),
        rgb2=list(CHECKER_RGB[1]),
    )
    textures = [""] * int(mujoco.mjtTextureRole.mjNTEXROLE)
    textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = GROUND_MATERIAL
    # texuniform: one checker square per 0.5 m on every geom (a square per 1 m of texrepeat 1)
    spec.add_material(name=GROUND_MATERIAL, textures=textures, texrepeat=[2, 2], texuniform=True)
    spec.worldbody.add_light(
        name="pgmt_render_sun",
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        pos=[0.0, 0.0, 10.0],
        dir=[0.3, 0.5, -1.0],
        diffuse=[0.5, 0.5, 0.5],
        specular=[0.1, 0.1, 0.1],
        castshadow=False,  # shadows over a 100-m terrain blur; software GL pays for them
    )


def tile_region_half_m(terrain) -> float:
    """Half side (m) of the ground a video of one tile keeps (`render_model`'s ``region``):
    the tile and 2 m around it (an episode's path is centred on its tile)."""
    return 0.5 * terrain.tile_size_m + 2.0


def _xy_half_extent(spec: mujoco.MjSpec, geom: mujoco.MjsGeom) -> np.ndarray | None:
    """Half sides (m) of a ground geom's xy footprint about its ``pos``; None: unbounded."""
    if geom.type == mujoco.mjtGeom.mjGEOM_BOX:
        return np.abs(np.asarray(geom.size[:2], dtype=float))
    if geom.type == mujoco.mjtGeom.mjGEOM_HFIELD:
        size = next(h.size for h in spec.hfields if h.name == geom.hfieldname)
        return np.full(2, max(size[0], size[1]))  # square fields may be turned by 90 deg
    return None


def _keep_region(spec: mujoco.MjSpec, centre_xy: np.ndarray, half_m: float) -> None:
    """Delete the ground geoms (and their heightfields) that lie wholly outside the square of
    half side ``half_m`` about ``centre_xy``: far tiles only cost drawing time."""
    used: set[str] = set()
    for geom in list(spec.worldbody.geoms):
        half = _xy_half_extent(spec, geom)
        if half is not None and np.any(np.abs(geom.pos[:2] - centre_xy) > half + half_m):
            spec.delete(geom)
        elif geom.type == mujoco.mjtGeom.mjGEOM_HFIELD:
            used.add(geom.hfieldname)
    for field in list(spec.hfields):
        if field.name not in used:
            spec.delete(field)


def render_model(
    terrain=None,
    width: int = 640,
    height: int = 480,
    region: tuple[Sequence[float], float] | None = None,
) -> mujoco.MjModel:
    """The G1 on the floor plane (``terrain=None``) or on ``terrain`` (anything with
    ``add_to_spec(spec)``, e.g. a `pgmt.terrain.Terrain`), for frames up to ``width x height``.

    ``region = (centre_xy_w, half_side_m)`` keeps only the ground within that square (a few
    tiles about an episode's: software GL spends most of a frame on the far terrain)."""
    from pgmt.sim.scene import add_floor

    spec = robot.load_g1_spec()
    if terrain is None:
        # an infinite plane is drawn as a grid of size[2]-wide squares: the sim's 0.05 m
        # costs software GL ~1/20 s a frame; the spacing changes nothing else
        add_floor(spec).size = [0.0, 0.0, 1.0]
    else:
        terrain.add_to_spec(spec)
        if region is not None:
            _keep_region(spec, np.asarray(region[0], dtype=float)[:2], float(region[1]))
    _add_visuals(spec, width, height)
    for geom in spec.worldbody.geoms:  # the ground: checkered, in the material's colours
        geom.material = GROUND_MATERIAL
        geom.rgba = [1.0, 1.0, 1.0, 1.0]
    model = spec.compile()
    if model.nq != 36:
        raise ValueError(f"render model has nq={model.nq}, not the simulator's 36: ground moved?")
    return model
