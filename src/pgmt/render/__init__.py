"""Watching policies and clips: offscreen rendering, drawing on the scene, videos, a live viewer.

Modules (import them directly; this package imports nothing, so that `pgmt.render.gl` can check
``MUJOCO_GL`` before anything loads MuJoCo):

- `pgmt.render.gl`: the OpenGL context (``MUJOCO_GL``: egl, osmesa, glfw), one-line errors.
- `pgmt.render.scene`: the model a video shows (the G1 on the sim's ground, lit, checkered).
- `pgmt.render.draw`: one frame's content (`Decor`) and what it adds to a MuJoCo scene: the
  reference as a translucent ghost robot, foot-contact soles, elevation-map points, glimpses.
- `pgmt.render.renderer`: `OffscreenRenderer`, a camera following the pelvis, text overlay.
- `pgmt.render.video`: MP4 (imageio + imageio-ffmpeg) and GIF (Pillow) writers.
- `pgmt.render.episode`: a policy's episodes in a `TrackingEnv`, drawn frame by frame.
- `pgmt.render.clip`: a motion clip shown kinematically, optionally placed on a terrain tile.
- `pgmt.render.viewer`: the same frames in MuJoCo's passive viewer on a desktop.
- `pgmt.render.tiles`, `pgmt.render.cli`: ``FAMILY:LEVEL`` tiles and the commands' argument
  types (``python -m pgmt.play``, ``python -m pgmt.motion replay``).
"""
