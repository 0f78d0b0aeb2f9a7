"""Plausibility checks of a processed clip (used on the built-in set; usable on any clip)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pgmt.motion.process import ProcessedClip, RobotInfo


@dataclass(frozen=True)
class Plausibility:
    """Worst values of a clip (units in the names)."""

    stance_foot_speed_mps: float
    """Largest horizontal speed of a planted foot (frames next to a change excluded: lift-off
    and touch-down)."""
    stance_foot_sink_m: float
    """Deepest a foot in contact goes below the clip's lowest standing ankle height."""
    joint_limit_excess_rad: float
    """Largest excursion beyond a joint range (0 when within)."""
    root_height_range_m: tuple[float, float]
    """Lowest and highest pelvis height."""


def plausibility(
    clip: ProcessedClip, info: RobotInfo, stance: np.ndarray | None = None
) -> Plausibility:
    """Measure the quantities of `Plausibility` on ``clip``; feet count as planted where
    ``stance [T, 2]`` says so (a generator's plan), else where the clip's contact labels do."""
    feet = list(info.feet_ids)
    c = clip.contacts if stance is None else np.asarray(stance, dtype=bool)  # [T, 2]
    steady = c.copy()
    steady[1:] &= c[:-1]
    steady[:-1] &= c[1:]
    v = np.linalg.norm(clip.body_lin_vel_w[:, feet, :2], axis=-1)  # [T, 2]
    z = clip.body_pos_w[:, feet, 2]
    ground = np.median(z[c]) if c.any() else 0.0
    lo, hi = info.joint_range[:, 0], info.joint_range[:, 1]
    excess = np.maximum(lo - clip.joint_pos, clip.joint_pos - hi).max()
    root_z = clip.body_pos_w[:, 0, 2]
    return Plausibility(
        stance_foot_speed_mps=float(v[steady].max()) if steady.any() else 0.0,
        stance_foot_sink_m=float(max(0.0, ground - z[c].min())) if c.any() else 0.0,
        joint_limit_excess_rad=float(max(0.0, excess)),
        root_height_range_m=(float(root_z.min()), float(root_z.max())),
    )


@dataclass(frozen=True)
class Penetration:
    """Deepest geometric overlaps of a clip's poses (m; 0 when none)."""

    self_depth_m: float
    """Deepest overlap between robot collision geoms of bodies more than two links apart (nearer
    pairs, e.g. pelvis and hip-roll link, overlap by construction of the primitive geoms)."""
    self_pair: tuple[str, str] | None
    """The two bodies of that overlap."""
    self_frame: int
    floor_depth_m: float
    """Deepest overlap of a robot collision geom with the ground plane z = 0."""
    floor_body: str | None
    floor_frame: int


def penetration(clip: ProcessedClip, stride: int = 2) -> Penetration:
    """Self- and floor-penetration of ``clip`` (every ``stride``-th frame) using the G1's
    collision geoms with all pairs enabled (the simulation model itself has no self-collision)."""
    import mujoco

    from pgmt.robot import load_g1_spec

    spec = load_g1_spec()
    spec.worldbody.add_geom(
        name="pen_floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1], contype=1, conaffinity=1
    )
    for g in spec.geoms:
        if g.name != "pen_floor" and (g.contype or g.conaffinity):
            g.contype, g.conaffinity = 1, 1
    model = spec.compile()
    data = mujoco.MjData(model)
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "pen_floor")
    jadr = [
        model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]
        for n in clip.joint_names
    ]
    best_self, best_floor = (0.0, None, -1), (0.0, None, -1)
    parent = model.body_parentid

    def near(b1: int, b2: int) -> bool:  # within two links of each other in the tree
        up1 = {b1, int(parent[b1]), int(parent[parent[b1]])}
        up2 = {b2, int(parent[b2]), int(parent[parent[b2]])}
        return b1 in up2 or b2 in up1 or int(parent[b1]) == int(parent[b2])

    body_name = lambda g: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[g])  # noqa: E731
    for f in range(0, clip.num_frames, stride):
        data.qpos[0:3] = clip.body_pos_w[f, 0]
        data.qpos[3:7] = clip.body_quat_w[f, 0]
        data.qpos[jadr] = clip.joint_pos[f]
        mujoco.mj_fwdPosition(model, data)
        for c in data.contact[: data.ncon]:
            depth = -float(c.dist)
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            if floor in (g1, g2):
                other = g2 if g1 == floor else g1
                if depth > best_floor[0]:
                    best_floor = (depth, body_name(other), f)
            elif depth > best_self[0] and not near(model.geom_bodyid[g1], model.geom_bodyid[g2]):
                best_self = (depth, (body_name(g1), body_name(g2)), f)
    return Penetration(
        self_depth_m=best_self[0], self_pair=best_self[1], self_frame=best_self[2],
        floor_depth_m=best_floor[0], floor_body=best_floor[1], floor_frame=best_floor[2],
    )  # fmt: skip
