"""`BatchedSim.overflowed`: the worlds whose contacts or constraint rows did not fit the
backend's buffers, so that their physics left some out (issue 23's card evaluation printed
mujoco-warp's "nefc overflow" once, with no count of the episodes it touched)."""

from __future__ import annotations

import mujoco
import pytest
import torch

from pgmt import robot
from pgmt.envs import EnvConfig, RandomizationConfig, TrackingEnv
from pgmt.motion.library import MotionLibrary
from pgmt.motion.process import process_clip
from pgmt.motion.testing import synthetic_raw_clip
from pgmt.sim import build_scene, default_state, make_sim
from pgmt.sim.scene import add_body_force_sensors, add_floor, add_foot_force_sensors

pytestmark = pytest.mark.slow

# C MuJoCo (measured): the G1 pushed 0.35 m into the floor has 22 contacts and 88 constraint
# rows; an arena of 40 kB holds none of them, a robot 0.5 m in the air needs no contact rows.
SMALL_ARENA_BYTES = 40_000
SMALL_NJMAX = 40


def _small_buffers(backend: str):
    if backend == "mjwarp":
        return make_sim("mjwarp", build_scene(), 2, decimation=2, njmax=SMALL_NJMAX)
    spec = robot.load_g1_spec()  # build_scene's steps, with a small arena
    add_floor(spec)
    add_foot_force_sensors(spec)
    add_body_force_sensors(spec)
    spec.memory = SMALL_ARENA_BYTES
    return make_sim("mujoco", spec.compile(), 2, decimation=2, nthread=1)


@pytest.mark.parametrize("backend", ["mujoco", "mjwarp"])
def test_a_world_that_lost_contacts_is_flagged_until_its_reset(backend):
    sim = _small_buffers(backend)
    qpos, qvel = default_state(2)
    qpos[0, 2] += 0.5  # in the air: no contact
    sunk = qpos[1].clone()
    sunk[2] -= 0.35  # 0.85 m under world 0: every link touches the floor
    qpos[1] = sunk
    full = build_scene()  # C MuJoCo with the default arena: what world 1 asks for
    c = mujoco.MjData(full)
    c.qpos[:] = sunk.double().numpy()
    mujoco.mj_forward(full, c)
    assert c.nefc > SMALL_NJMAX and c.ncon > 10

    sim.reset(torch.arange(2), qpos, qvel)
    targets = torch.tensor(robot.DEFAULT_JOINT_POS, dtype=torch.float32).repeat(2, 1)
    sim.step(targets)
    assert sim.overflowed.tolist() == [False, True]
    sim.step(targets)
    assert sim.overflowed.tolist() == [False, True]  # kept until the world's reset
    sim.reset(torch.tensor([1]), qpos[:1], qvel[:1])  # world 1 now in the air too
    assert sim.overflowed.tolist() == [False, False]
    sim.step(targets)
    assert sim.overflowed.tolist() == [False, False]


@pytest.mark.parametrize("sync_free", [False, True], ids=["indices", "masks"])
def test_the_env_counts_finished_episodes_whose_physics_lost_contacts(sync_free):
    """Every world stands on its feet with room for 4 constraint rows, so every world loses
    some; world 2's episode ends (a NaN action) and is counted once. The count must be read
    before the reset clears the world's flag, which a read after it would miss."""
    clip = synthetic_raw_clip(num_frames=300, name="walk", speed=0.4, yaw_rate=0.3, joint_amp=0.1)
    cfg = EnvConfig(num_envs=4, randomization=RandomizationConfig(enabled=False),
                    adaptive_sampling=False)  # fmt: skip
    sim = make_sim("mjwarp", build_scene(), 4, decimation=cfg.decimation, njmax=4)
    env = TrackingEnv(cfg, MotionLibrary([process_clip(clip)]), sim=sim)
    env.sync_free = sync_free
    td = env.reset()
    for _ in range(3):  # the feet settle on the floor
        td["action"] = torch.zeros(4, 29)
        _, td = env.step_and_maybe_reset(td)
    assert sim.overflowed.all()
    env.episode_stats()
    action = torch.zeros(4, 29)
    action[2, 0] = float("nan")
    td["action"] = action
    out, td = env.step_and_maybe_reset(td)
    assert out["next", "done"].squeeze(-1).tolist() == [False, False, True, False]
    assert env.sim_overflowed.all()  # as of the step's physics
    assert sim.overflowed.tolist() == [True, True, False, True]  # world 2 was reset since
    assert env.episode_stats()["env/sim_overflow_episodes"] == 1.0
    assert env.episode_stats()["env/sim_overflow_episodes"] == 0.0  # counted once


def test_mjwarp_counts_a_failed_penetration_search_but_not_a_solver_cap():
    """mujoco-warp's EPA drops the pair's contact when its horizon buffer is full (it printed
    "EPA horizon = 24 isn't large enough" in the stage-2 run at 15,360 envs); the solver's
    iteration caps leave every contact in place. The bits are set as mujoco-warp sets them."""
    import mujoco_warp as mjw

    sim = make_sim("mjwarp", build_scene(), 3, decimation=1)
    qpos, qvel = default_state(3)
    sim.reset(torch.arange(3), qpos, qvel)
    sim._overflow[0] = int(mjw.OverflowType.EPA_HORIZON)
    sim._overflow[1] = int(mjw.OverflowType.ITERATIONS | mjw.OverflowType.LS_ITERATIONS)
    assert sim.overflowed.tolist() == [True, False, False]
