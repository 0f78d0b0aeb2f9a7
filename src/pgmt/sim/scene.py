"""Scene composition: the G1 spec plus ground (a floor plane or a terrain), compiled.

The scene also adds one contact sensor per foot and one per other robot body that has collision
geoms (net contact force on that body, world frame), so that both backends compute contact
forces the same way, inside the physics step.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import mujoco

from pgmt import robot

FLOOR_GEOM_NAME = "pgmt_floor"
"""Name of the floor plane geom `build_scene` adds when no terrain is given."""

FOOT_FORCE_SENSOR_NAMES: tuple[str, str] = ("pgmt_left_foot_force", "pgmt_right_foot_force")
"""Contact sensors (left, right) `build_scene` adds: net force on the foot body, world frame."""

BODY_FORCE_SENSOR_PREFIX = "pgmt_contact_"
"""Contact sensors `build_scene` adds on every non-foot robot body with collision geoms are named
this prefix plus the body name (net force on that body, world frame)."""

GROUND_CONTYPE = 1
GROUND_CONAFFINITY = 2
FLOOR_FRICTION = (1.0, 0.005, 0.0001)  # sliding, torsional, rolling

# mjtConDataField bit of "force" and the mjtConReduce value of "netforce" (contact sensor intprm)
_CONTACT_DATA_FORCE = 1 << int(mujoco.mjtConDataField.mjCONDATA_FORCE)
_CONTACT_REDUCE_NETFORCE = 3


@runtime_checkable
class SpecTerrain(Protocol):
    """Anything that adds its collision geometry to a scene spec (e.g. `pgmt.terrain.Terrain`)."""

    def add_to_spec(self, spec: mujoco.MjSpec) -> None: ...


def add_floor(spec: mujoco.MjSpec) -> mujoco.MjsGeom:
    """Add an infinite floor plane at z = 0 with the ground collision bits and friction 1.0."""
    return spec.worldbody.add_geom(
        name=FLOOR_GEOM_NAME,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 0.05],
        contype=GROUND_CONTYPE,
        conaffinity=GROUND_CONAFFINITY,
        friction=list(FLOOR_FRICTION),
        rgba=[0.5, 0.55, 0.6, 1.0],
    )


def add_foot_force_sensors(spec: mujoco.MjSpec) -> None:
    """Add a net-force contact sensor on each foot body of `robot.FEET_BODY_NAMES`.

    With ``reduce="netforce"`` MuJoCo reports one synthetic contact in the global frame; its
    force is the one the foot exerts on the ground (a standing robot reads -z), which
    `BatchedSim.foot_contact_force_w` negates.
    """
    if len(robot.FEET_BODY_NAMES) != 2:
        raise ValueError(f"expected two foot bodies (left, right), got {robot.FEET_BODY_NAMES}")
    for sensor_name, body_name in zip(FOOT_FORCE_SENSOR_NAMES, robot.FEET_BODY_NAMES, strict=True):
        spec.add_sensor(
            name=sensor_name,
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            objname=body_name,
            intprm=[_CONTACT_DATA_FORCE, _CONTACT_REDUCE_NETFORCE, 1],
        )


def collision_body_names(spec: mujoco.MjSpec) -> tuple[str, ...]:
    """Robot bodies (`robot.BODY_NAMES` order) with at least one geom that can collide
    (``contype`` or ``conaffinity`` non-zero); every other body never carries a contact force."""
    out = []
    for name in robot.BODY_NAMES:
        body = spec.body(name)
        if body is None:
            raise ValueError(f"body {name!r} of robot.BODY_NAMES is not in the spec")
        if any(g.contype or g.conaffinity for g in body.geoms):
            out.append(name)
    return tuple(out)


def add_body_force_sensors(spec: mujoco.MjSpec) -> tuple[str, ...]:
    """Add a net-force contact sensor (``BODY_FORCE_SENSOR_PREFIX + body``) on every robot body
    with collision geoms except the feet (those have `FOOT_FORCE_SENSOR_NAMES`).

    Same sensor as the foot ones (``reduce="netforce"``, force the body exerts on what it
    touches, world frame). The robot's geoms do not collide with each other (``contype=2
    conaffinity=1``), so every contact is with the ground. Returns the bodies given a sensor.
    """
    names = tuple(n for n in collision_body_names(spec) if n not in robot.FEET_BODY_NAMES)
    for body_name in names:
        spec.add_sensor(
            name=BODY_FORCE_SENSOR_PREFIX + body_name,
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            objname=body_name,
            intprm=[_CONTACT_DATA_FORCE, _CONTACT_REDUCE_NETFORCE, 1],
        )
    return names


def build_scene(terrain: SpecTerrain | None = None) -> mujoco.MjModel:
    """Compile the G1 plus ground into one `MjModel`.

    Args:
        terrain: ``None`` for a flat floor plane (``contype=1 conaffinity=2``, friction 1.0), or
            any object with ``add_to_spec(spec)`` that adds its own ground geometry.

    Returns:
        The compiled host model (physics dt = the MJCF's timestep).
    """
    spec = robot.load_g1_spec()
    if terrain is None:
        add_floor(spec)
    elif isinstance(terrain, SpecTerrain):
        terrain.add_to_spec(spec)
    else:
        raise TypeError(
            f"terrain must be None or have an add_to_spec(spec) method, got {type(terrain).__name__}"
        )
    add_foot_force_sensors(spec)
    add_body_force_sensors(spec)
    return spec.compile()
