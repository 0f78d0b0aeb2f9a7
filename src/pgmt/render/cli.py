"""Argument types shared by the commands that render (``pgmt.play``, ``pgmt.motion replay``)."""

from __future__ import annotations

import argparse
import math


def size_arg(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` in pixels (each at least 16)."""
    width, _, height = text.lower().partition("x")
    try:
        w, h = int(width), int(height)
    except ValueError:
        w = h = 0
    if w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"{text!r}: use WIDTHxHEIGHT, e.g. 640x480")
    return w, h


def tile_arg(text: str) -> tuple[str, int]:
    """``FAMILY:LEVEL`` (`pgmt.render.tiles.parse_tile`)."""
    from pgmt.render.tiles import parse_tile

    try:
        return parse_tile(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def add_view_arguments(p: argparse.ArgumentParser, viewer_help: str) -> None:
    """``--size``, ``--azimuth``, ``--distance`` and ``--viewer`` (``viewer_help``: what the
    viewer shows), the same for every rendering command."""
    p.add_argument("--size", type=size_arg, default=(640, 480), metavar="WxH",
                   help="frame size in pixels (default 640x480)")  # fmt: skip
    p.add_argument("--azimuth", type=float, default=140.0,
                   help="camera direction about world z (deg)")  # fmt: skip
    p.add_argument("--distance", type=positive_arg, default=3.2, help="camera distance (m)")
    p.add_argument("--viewer", action="store_true", help=viewer_help)


def positive_arg(text: str) -> float:
    """A finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: use a number > 0")
    return value
