"""The OpenGL context that offscreen rendering draws into, chosen from ``MUJOCO_GL``.

MuJoCo reads ``MUJOCO_GL`` once, when it is imported, and refuses a value it does not know
right there; this module reads it again when a renderer is opened, so the choice holds whatever
imported MuJoCo first: ``egl`` (a GPU, or Mesa's EGL, no display needed), ``osmesa`` (software
Mesa), ``glfw`` (a desktop display), ``cgl`` (macOS). Unset: ``cgl`` on macOS, ``glfw`` where a
display exists, else ``egl``. Every failure becomes `RenderUnavailable`, whose message is one
line naming the value to set. Importing this module does not import MuJoCo.
"""

from __future__ import annotations

import importlib
import os
import platform
import sys
from collections.abc import Mapping
from typing import Any

BACKENDS = ("egl", "osmesa", "glfw", "cgl")
"""GL context providers a renderer can open (MuJoCo's ``mujoco.<name>.GLContext``)."""
_DISABLED = ("disable", "disabled", "off", "false", "0")
_ENABLED = ("enable", "enabled", "on", "true", "1")  # MuJoCo's default provider, GLFW
_GLFW_ALIASES = (*_ENABLED, "glx", "wgl")  # GLFW opens these
FIX = "set MUJOCO_GL=egl (a GPU or Mesa's EGL, no display needed) or MUJOCO_GL=osmesa (software)"


class RenderUnavailable(RuntimeError):
    """No OpenGL context could be made for rendering; the message is one line naming the fix."""


def _setting(environ: Mapping[str, str] | None) -> str:
    env = os.environ if environ is None else environ
    return env.get("MUJOCO_GL", "").strip().lower()


def has_display(environ: Mapping[str, str] | None = None) -> bool:
    """Whether a desktop display is reachable (Linux: ``DISPLAY`` or ``WAYLAND_DISPLAY`` set)."""
    env = os.environ if environ is None else environ
    if platform.system() != "Linux":
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def mujoco_gl_problem(environ: Mapping[str, str] | None = None) -> str | None:
    """Why ``import mujoco`` would fail on this ``MUJOCO_GL`` (it refuses unknown values at
    import), as a one-line message; None when the value is one it accepts."""
    value = _setting(environ)
    accepted = ("", "glfw", *_DISABLED, *_ENABLED)
    accepted += {"Linux": ("glx", "egl", "osmesa"), "Darwin": ("cgl",), "Windows": ("wgl",)}.get(
        platform.system(), ()
    )
    if value in accepted:
        return None
    return f"MUJOCO_GL={value!r} is not a value MuJoCo accepts (it fails on import): {FIX}"


def choose_backend(environ: Mapping[str, str] | None = None) -> str:
    """The context provider a renderer opens for this environment (see the module docstring)."""
    value = _setting(environ)
    if value in _DISABLED:
        raise RenderUnavailable(f"rendering is switched off (MUJOCO_GL={value}): {FIX}")
    if value in BACKENDS:
        return value
    if value in _GLFW_ALIASES:
        return "glfw"
    if value:
        raise RenderUnavailable(f"MUJOCO_GL={value!r} names no OpenGL backend: {FIX}")
    if platform.system() == "Darwin":
        return "cgl"
    return "glfw" if has_display(environ) else "egl"


def _fix(backend: str) -> str:
    """What to do when ``backend`` failed to open."""
    if backend == "egl":
        return ("install Mesa's EGL (e.g. apt install libegl1 libgl1-mesa-dri) or set "
                "MUJOCO_GL=osmesa (software)")  # fmt: skip
    if backend == "osmesa":
        return "install OSMesa (e.g. apt install libosmesa6) or set MUJOCO_GL=egl"
    return FIX


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= 160 else text[:157] + "..."


def open_context(model: Any, width: int, height: int, font_scale: int) -> tuple[Any, Any, str]:
    """``(gl_context, mjr_context, backend)`` ready to draw ``model`` offscreen at up to
    ``width x height`` pixels (MuJoCo's offscreen buffer made current); `RenderUnavailable`
    when no context can be made."""
    import mujoco

    backend = choose_backend()
    where = f"MUJOCO_GL={_setting(None)}" if _setting(None) else f"MUJOCO_GL unset, tried {backend}"
    if backend == "glfw" and not has_display():
        raise RenderUnavailable(
            f"cannot render offscreen ({where}): no display (DISPLAY and WAYLAND_DISPLAY are "
            f"unset); {FIX}"
        )
    gl_context = reason = None
    quiet, sys.unraisablehook = sys.unraisablehook, lambda _: None
    try:  # MuJoCo's OSMesa context fails again in __del__ after a failed __init__: hushed here
        try:
            module = importlib.import_module(f"mujoco.{backend}")
            gl_context = module.GLContext(width, height)
            gl_context.make_current()
            mjr_context = mujoco.MjrContext(model, font_scale)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, mjr_context)
        except Exception as err:  # ImportError, OSError, GL and MuJoCo errors: "no context"
            reason = _one_line(err)
            if gl_context is not None and hasattr(gl_context, "free"):
                gl_context.free()
            gl_context = None
    finally:
        sys.unraisablehook = quiet
    if reason is not None:
        raise RenderUnavailable(f"cannot render offscreen ({where}: {reason}); {_fix(backend)}")
    return gl_context, mjr_context, backend


def check_offscreen() -> str:
    """Open and free a tiny offscreen context: `RenderUnavailable` now rather than after the
    work that precedes the first frame. Returns the backend that opened."""
    import mujoco

    gl_context, mjr_context, backend = open_context(
        mujoco.MjModel.from_xml_string("<mujoco/>"), 16, 16, mujoco.mjtFontScale.mjFONTSCALE_100
    )
    gl_context.make_current()
    mjr_context.free()
    gl_context.free()
    return backend


def viewer_problem(environ: Mapping[str, str] | None = None) -> str | None:
    """Why MuJoCo's interactive viewer cannot open here, as one line; None when it may."""
    if not has_display(environ):
        return (
            "--viewer needs a desktop display (DISPLAY and WAYLAND_DISPLAY are unset): write a "
            "video instead (drop --viewer; headless machines render with MUJOCO_GL=egl)"
        )
    return None
