"""A motion clip shown kinematically on the robot, with its foot-contact labels.

Each frame poses the G1 exactly as the clip says (root pose and 29 joints, no physics) and
turns a sole green where the clip labels that foot in contact, so a new dataset can be checked
by eye before training on it. On a terrain tile the clip is placed as a stage-2 episode places
its reference (`pgmt.envs.placement.place`: its root path centred on the tile, a flat start
among jittered candidates) and drawn raised by the ground height of that start (where the env
starts the robot); a sole whose label the env drops (its ground lies more than
``PlacementConfig.contact_reach_m`` below the reference's sole, moved in xy only as the env
moves it) turns orange instead.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from pgmt import robot
from pgmt.render.draw import Decor
from pgmt.render.renderer import FollowCamera, OffscreenRenderer
from pgmt.render.scene import render_model, tile_region_half_m
from pgmt.render.video import VideoWriter


def frame_range(clip, start_s: float = 0.0, duration_s: float | None = None) -> range:
    """The clip's frames from ``start_s`` for ``duration_s`` (to its end when None)."""
    first = round(start_s * clip.fps)
    if not 0 <= first < clip.num_frames:
        raise ValueError(f"start {start_s:g} s: clip {clip.name} lasts {clip.duration_s:.2f} s")
    if duration_s is not None and not duration_s > 0:
        raise ValueError(f"duration {duration_s:g} s: use a duration > 0")
    count = clip.num_frames - first if duration_s is None else round(duration_s * clip.fps) + 1
    return range(first, min(first + count, clip.num_frames))


def place_on_tile(clip, terrain, tile: tuple[int, int], frames: range, seed: int = 0) -> np.ndarray:
    """Shift ``[3]`` (m, world) that puts ``frames`` of ``clip`` on ``tile`` = (level, col) of
    ``terrain`` the way the env places an episode: xy as its reference, z the ground height
    under the starting feet (where the env starts the robot)."""
    import torch

    from pgmt.envs.ground import GroundGrid
    from pgmt.envs.placement import PlacementConfig, foot_patch, place

    cfg = PlacementConfig()
    picks = np.unique(np.linspace(frames.start, frames.stop - 1, cfg.window_samples).round())
    feet = [clip.body_names.index(n) for n in robot.FEET_BODY_NAMES]
    root = torch.as_tensor(clip.body_pos_w[picks.astype(int), 0, :2], dtype=torch.float32)
    feet_xy = torch.as_tensor(clip.body_pos_w[picks.astype(int)][:, feet, :2], dtype=torch.float32)
    u = torch.as_tensor(np.random.default_rng(seed).random((1, 2 * cfg.candidates)),
                        dtype=torch.float32)  # fmt: skip
    centre = torch.as_tensor(terrain.tile_center_w(*tile), dtype=torch.float32)[None]
    ground = GroundGrid.from_terrain(terrain, "cpu")
    placed = place(ground, centre, root[None], feet_xy[None], u, cfg,
                   foot_patch(cfg.foot_half_extent_m, "cpu"))  # fmt: skip
    shift_xy = placed.spawn_xy_w[0].numpy().astype(float) - clip.body_pos_w[frames.start, 0, :2]
    return np.array([*shift_xy, float(placed.ground_z[0])])


def clip_decors(
    clip,
    frames: range,
    terrain=None,
    shift_w: np.ndarray | None = None,
    title: str | None = None,
) -> Iterator[Decor]:
    """The `Decor` of each frame of ``frames``: the clip's pose moved by ``shift_w [3]`` (m)
    and its contact labels (on ``terrain``: those the env keeps, and those it drops)."""
    from pgmt.envs.placement import PlacementConfig

    shift = np.zeros(3) if shift_w is None else np.asarray(shift_w, dtype=float)
    feet = [clip.body_names.index(n) for n in robot.FEET_BODY_NAMES]
    sole_depth = None
    if terrain is not None:
        model = robot.load_g1_model()
        sole_depth = np.array([-robot.sole_points(model, model.body(n).id)[:, 2].min()
                               for n in robot.FEET_BODY_NAMES])  # fmt: skip
    reach = PlacementConfig().contact_reach_m
    title = title or clip.name
    for t in frames:
        qpos = np.concatenate((clip.body_pos_w[t, 0] + shift, clip.body_quat_w[t, 0],
                               clip.joint_pos[t])).astype(float)  # fmt: skip
        label = np.asarray(clip.contacts[t], dtype=bool)
        kept, dropped = label, None
        if terrain is not None:
            foot = clip.body_pos_w[t, feet] + (shift[0], shift[1], 0.0)  # [2, 3] the env's
            above = foot[:, 2] - sole_depth - terrain.height_at(foot[:, :2])
            kept, dropped = label & (above <= reach), label & (above > reach)
        marks = "  ".join(
            f"{side} {'contact' if on else '-'}" for side, on in zip("LR", label, strict=True)
        )
        text = f"{title}\nframe {t}/{clip.num_frames - 1}  t {t / clip.fps:5.2f} s\n{marks}"
        yield Decor(qpos=qpos, contacts=kept, dropped_contacts=dropped, text=text)


def clip_scene(
    clip,
    frames: range,
    terrain=None,
    tile: tuple[int, int] | None = None,
    width: int = 640,
    height: int = 480,
    seed: int = 0,
):
    """``(model, shift_w)``: the render model for ``frames`` of ``clip`` (the floor, or the
    ground about ``tile`` = (level, col) of ``terrain``) and the clip's placement shift
    (`place_on_tile`; None on the floor), as `clip_decors` takes it."""
    if terrain is None:
        return render_model(None, width, height), None
    if tile is None:
        raise ValueError("a clip on a terrain needs tile=(level, col)")
    shift = place_on_tile(clip, terrain, tile, frames, seed)
    region = (terrain.tile_center_w(*tile), tile_region_half_m(terrain))
    return render_model(terrain, width, height, region=region), shift


def render_clip(
    clip,
    out_path: str | Path,
    terrain=None,
    tile: tuple[int, int] | None = None,
    start_s: float = 0.0,
    duration_s: float | None = None,
    fps: float | None = None,
    width: int = 640,
    height: int = 480,
    camera: FollowCamera | None = None,
    seed: int = 0,
) -> tuple[Path, int]:
    """Write ``clip`` (a `pgmt.motion.ProcessedClip`) to ``out_path`` (``.mp4`` / ``.gif``),
    on the floor or on ``tile`` = (level, col) of ``terrain``; ``fps`` None: the clip's rate
    (else every k-th frame, played at ``clip.fps / k``). Returns the path and frame count."""
    frames = frame_range(clip, start_s, duration_s)
    stride = 1 if fps is None else max(1, round(clip.fps / fps))
    model, shift = clip_scene(clip, frames, terrain, tile, width, height, seed)
    with OffscreenRenderer(model, width, height, camera) as renderer, \
            VideoWriter(out_path, clip.fps / stride) as writer:  # fmt: skip
        for decor in clip_decors(clip, frames[::stride], terrain, shift):
            writer.append(renderer.render(decor))
    return Path(out_path), writer.num_frames
