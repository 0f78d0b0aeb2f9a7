"""Pieces the sim-to-sim commands share that load no MuJoCo: argument types, and the check of
``MUJOCO_GL`` that must come before MuJoCo is imported."""

from __future__ import annotations

import argparse
import sys

from pgmt.render.gl import mujoco_gl_problem


def gl_refused() -> bool:
    """Whether ``MUJOCO_GL`` holds a value MuJoCo fails on at import (then said in one line on
    stderr); call it before anything imports MuJoCo."""
    problem = mujoco_gl_problem()
    if problem:
        print(f"error: {problem}", file=sys.stderr)
    return problem is not None


def body_arg(text: str) -> str:
    """A name of `pgmt.robot.BODY_NAMES`."""
    from pgmt import robot

    if text not in robot.BODY_NAMES:
        raise argparse.ArgumentTypeError(
            f"{text!r}: use a body of pgmt.robot.BODY_NAMES (pelvis, torso_link, "
            "left_wrist_yaw_link, ...)"
        )
    return text


def push_arg(text: str):
    """``BODY:IMPULSE@TIME[:DIRECTION]`` (`pgmt.sim2sim.pushes.Push.parse`)."""
    from pgmt.pushes import Push

    try:
        return Push.parse(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
