"""An episode of the loop drawn frame by frame (`pgmt.render`): the robot, the reference as a
ghost, foot contacts, and for stage-2 policies the elevation map they were fed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pgmt.render.draw import Decor
from pgmt.sim2sim.loop import ANCHOR, Controller
from pgmt.sim2sim.reference import ReferenceStep


class EpisodeVideo:
    """``frame(controller, reference, step)`` per control step into ``path`` (.mp4 / .gif)."""

    def __init__(self, path, control_dt_s: float, size: tuple[int, int] = (640, 480),
                 terrain=None, tile=None, title: str = "",
                 contact_threshold_n: float = 5.0) -> None:  # fmt: skip
        from pgmt.render.renderer import OffscreenRenderer
        from pgmt.render.scene import render_model, tile_region_half_m
        from pgmt.render.video import VideoWriter

        region = None
        if terrain is not None:
            region = (terrain.tile_center_w(*tile), tile_region_half_m(terrain))
        self.path = Path(path)
        width, height = size
        model = render_model(terrain, width, height, region=region)
        self.renderer = OffscreenRenderer(model, width, height)
        self.writer = VideoWriter(self.path, 1.0 / control_dt_s)
        self.control_dt_s, self.title = control_dt_s, title
        self.contact_threshold_n = contact_threshold_n

    def frame(self, ctl: Controller, ref: ReferenceStep, step: int) -> None:
        w = ctl.world
        qpos = np.concatenate((w.data.qpos[:7], w.data.qpos[w.qpos_adr]))
        ghost = np.concatenate((ref.body_pos_w[ANCHOR] + (*ctl.ref_offset_xy, ctl.ground_z),
                                ref.body_quat_w[ANCHOR], ref.joint_pos))  # fmt: skip
        contacts = np.linalg.norm(w.foot_force_w, axis=-1) > self.contact_threshold_n
        points = None
        if ctl.last_elevation is not None:
            xy, pelvis_z = ctl.map_points_xy_w()
            points = np.concatenate((xy, (pelvis_z + ctl.last_elevation)[..., None]), -1)
            points = points.reshape(-1, 3)
        text = f"{self.title}\nt {step * self.control_dt_s:5.2f} s  (sim-to-sim)"
        decor = Decor(qpos=qpos, ghost_qpos=ghost, contacts=contacts,
                      ghost_contacts=ref.contacts, map_points_w=points, text=text)  # fmt: skip
        self.writer.append(self.renderer.render(decor))

    def close(self) -> None:
        self.writer.close()
        self.renderer.close()
