"""The frames of a video in MuJoCo's passive viewer instead (a desktop with a display).

The viewer draws the render model in its own window and thread; each `Decor`'s ghost, sole
plates and markers go into the viewer's ``user_scn``, its text into the viewer's overlay. The
camera tracks the pelvis (drag to turn it, as in any MuJoCo viewer).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable

import mujoco

from pgmt import robot
from pgmt.render.draw import Decor, Decorator
from pgmt.render.gl import RenderUnavailable, viewer_problem
from pgmt.render.renderer import FollowCamera


def _open(model: mujoco.MjModel, data: mujoco.MjData, key_callback=None):
    problem = viewer_problem()
    if problem:
        raise RenderUnavailable(problem)
    import glfw

    # the viewer's thread would die on a failed glfw.init and leave launch_passive waiting
    if not glfw.init():
        raise RenderUnavailable(
            "--viewer: GLFW cannot open the display (is DISPLAY right?); write a video instead "
            "(drop --viewer; headless machines render with MUJOCO_GL=egl)"
        )
    import mujoco.viewer

    try:
        return mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False,
                                            key_callback=key_callback)  # fmt: skip
    except RuntimeError as err:  # macOS: the passive viewer needs the mjpython launcher
        if sys.platform == "darwin":
            raise RenderUnavailable(
                "--viewer on macOS needs MuJoCo's launcher: run the command with mjpython "
                "instead of python (e.g. mjpython -m pgmt.play ... --viewer)"
            ) from None
        raise RenderUnavailable(f"--viewer: {' '.join(str(err).split())}") from None


def show_frames(
    model: mujoco.MjModel,
    frames: Iterable[Decor],
    fps: float,
    camera: FollowCamera | None = None,
    hold: bool = True,
    key_callback=None,
) -> None:
    """Show ``frames`` of ``model`` (a `pgmt.render.scene.render_model`) at ``fps`` in real
    time; with ``hold`` the last frame stays until the window is closed. Closing the window
    early stops (the frames' source is not read further). ``key_callback(keycode)`` gets the
    window's key presses."""
    data = mujoco.MjData(model)
    decorator = Decorator(model)
    camera = camera or FollowCamera()
    handle = _open(model, data, key_callback)
    with handle.lock():
        cam = handle.cam
        cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        cam.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY,
                                            robot.ANCHOR_BODY_NAME)  # fmt: skip
        cam.distance, cam.azimuth = camera.distance_m, camera.azimuth_deg
        cam.elevation = camera.elevation_deg
    start = time.perf_counter()
    try:
        for i, decor in enumerate(frames):
            if not handle.is_running():
                return
            with handle.lock():
                data.qpos[:] = decor.qpos
                mujoco.mj_kinematics(model, data)
                mujoco.mj_comPos(model, data)  # the tracking camera looks at the subtree CoM
                handle.user_scn.ngeom = 0
                decorator.add(handle.user_scn, decor, data)
            handle.set_texts((None, None, decor.text, None))
            handle.sync()
            delay = start + (i + 1) / fps - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        while hold and handle.is_running():
            time.sleep(0.05)
    finally:
        handle.close()


def view_episode(
    env,
    policy,
    steps: int,
    title: str = "env 0",
    fps: float | None = None,
    camera: FollowCamera | None = None,
    contact_force_threshold_n: float = 5.0,
    key_callback=None,
) -> None:
    """Show env 0's episode (as `pgmt.render.episode.render_episodes` would write it) in the
    viewer in real time, its outcome held until the window is closed (``key_callback``: see
    `show_frames`)."""
    from pgmt.render.episode import EpisodePlayer, ground_region, render_stride
    from pgmt.render.scene import render_model

    stride, fps = render_stride(env.dt, fps)
    player = EpisodePlayer(env, policy, [0], [title], contact_force_threshold_n)
    frames = player.frames(steps, stride)
    first = next(frames)  # the reset: where the episode starts decides the ground kept
    model = render_model(env.terrain, region=ground_region(env.terrain, player.start_xy_w(0))[1])

    def decors():
        yield first[0]
        for decor in frames:
            if 0 in decor:
                yield decor[0]
        yield player.final_decors()[0]

    show_frames(model, decors(), fps, camera, key_callback=key_callback)
