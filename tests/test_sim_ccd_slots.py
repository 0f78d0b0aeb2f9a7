"""``sim.nccdmax``: the convex-collision slots mujoco-warp is given, and what they change.

On the stage-2 terrain (height fields: every contact on them goes through GJK/EPA), with the
robots falling at levels 0-9 (zero actions): too few slots raise mujoco-warp's CCD overflow
flag, and a count that never overflows leaves the physics bit-identical to mujoco-warp's
default of ``nconmax`` slots (so the smaller default costs nothing but its scratch memory).
"""

from __future__ import annotations

import dataclasses

import mujoco_warp as mjw
import numpy as np
import pytest
import torch

from pgmt.build import build_env, load_motions
from pgmt.hardware import resolve_hardware, with_num_envs
from pgmt.runconfig import RunConfig
from pgmt.sim import SimConfig, make_sim

NUM_ENVS = 8
STEPS = 40


def _rollout(nccdmax: int | None) -> tuple[np.ndarray, int, int]:
    """``(qpos after the rollout, steps with a CCD overflow, naccdmax)``."""
    cfg = RunConfig(device="cpu", backend="mjwarp", num_envs=NUM_ENVS)
    cfg = dataclasses.replace(
        cfg, sim=dataclasses.replace(cfg.sim, nccdmax=nccdmax),
        curriculum=dataclasses.replace(cfg.curriculum, init_max_level=9),
    )  # fmt: skip
    cfg = with_num_envs(resolve_hardware(cfg), NUM_ENVS)
    env = build_env(cfg, "inject", load_motions(cfg), 0)
    data = env.sim._d
    td = env.reset()
    overflowed = 0
    for _ in range(STEPS):
        td["action"] = torch.zeros(NUM_ENVS, 29)
        _, td = env.step_and_maybe_reset(td)
        flags = data.overflow.numpy()
        overflowed += bool((flags & int(mjw.OverflowType.CCD)).any())
        data.overflow.zero_()
    return env.sim.qpos.numpy().copy(), overflowed, int(data.naccdmax)


@pytest.fixture(scope="module")
def default_slots():
    """mujoco-warp's own default (``nccdmax=None``: ``nconmax`` slots per world)."""
    return _rollout(None)


def test_the_default_slots_leave_the_physics_unchanged(default_slots):
    qpos_default, overflowed, naccdmax = default_slots
    assert naccdmax == NUM_ENVS * SimConfig().nconmax  # mujoco-warp's own default
    assert overflowed == 0
    slots = SimConfig().nccdmax
    assert slots is not None and slots < SimConfig().nconmax  # the default saves scratch
    qpos, overflowed, naccdmax = _rollout(slots)
    assert naccdmax == NUM_ENVS * slots
    assert overflowed == 0
    np.testing.assert_array_equal(qpos, qpos_default)


def test_too_few_slots_overflow(default_slots):
    qpos, overflowed, naccdmax = _rollout(1)
    assert naccdmax == NUM_ENVS
    assert overflowed > 0
    assert not np.array_equal(qpos, default_slots[0])  # collisions were dropped


@pytest.mark.parametrize("bad", [0, 49, 2.5])
def test_bad_slot_counts_are_named(bad):
    from pgmt.sim import build_scene

    with pytest.raises(ValueError, match=r"nccdmax must be None or an int in \[1, nconmax=48\]"):
        make_sim("mjwarp", build_scene(None), num_worlds=2, nccdmax=bad)
