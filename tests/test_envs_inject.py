"""Stage ``inject``: terrain, elevation maps, 4 reward groups, relaxation and level delays."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from pgmt import rotations as R
from pgmt.envs import EnvConfig, PositionCorrectionConfig, RandomizationConfig, TrackingEnv
from pgmt.envs import relaxation as rx
from pgmt.motion.library import MotionLibrary
from pgmt.motion.process import process_clip
from pgmt.motion.testing import synthetic_raw_clip
from pgmt.terrain import TerrainConfig, generate_terrain


@pytest.fixture(scope="module")
def world():
    terrain = generate_terrain(
        TerrainConfig(tile_size_m=4.0, num_levels=3, num_cols=5, border_m=1.0), seed=0
    )
    lib = MotionLibrary([process_clip(synthetic_raw_clip(num_frames=300, speed=0.4))])
    return terrain, lib


def make(world, n=5, **kw):
    terrain, lib = world
    kw.setdefault("randomization", RandomizationConfig(enabled=False))
    return TrackingEnv(EnvConfig(num_envs=n, stage="inject", **kw), lib, terrain=terrain)


def test_inject_specs_and_groups(world):
    env = make(world, n=3)
    assert env.reward_groups == ("upper", "lower", "terrain", "aux")
    td = env.reset()
    assert td["obs", "elevation"].shape == (3, 21, 21)
    assert env.reward_spec.shape == (3, 4)
    check_env_specs(env)


def test_episode_spec_tile_relaxation_and_delay(world):
    terrain, _ = world
    env = make(world, n=5)
    levels = torch.tensor([0, 2, 2, 1, 2])
    cols = torch.tensor([0, 2, 0, 3, 4])  # flat L0, stairs L2, flat L2, boxes L1, rough L2
    env.set_episode_specs(torch.arange(5), torch.zeros(5), torch.zeros(5), torch.arange(5),
                          terrain_levels=levels, terrain_cols=cols)  # fmt: skip
    env.reset()
    fam = torch.as_tensor(terrain.tile_family)[levels, cols]
    assert torch.equal(env.family, fam) and torch.equal(env.level, levels)
    centre = torch.as_tensor(
        terrain.tile_center_w(levels.numpy(), cols.numpy()), dtype=torch.float32
    )
    # the reference's path over the episode's window is centred on the spec's tile (within
    # the placement's jitter), and the robot starts where the placed reference starts
    lib = env.motions
    frames = min(env._window_frames, int(lib.num_frames[0]) - 1)
    path = lib.body_pos_w[: frames + 1, 0, :2] + env.ref_offset_w[:, None, :2]  # [5, F, 2]
    mid = (path.amin(1) + path.amax(1)) / 2
    assert float((mid - centre).abs().max()) <= env.cfg.placement.jitter_m + 1e-4
    torch.testing.assert_close(env.sim.qpos[:, :2], path[:, 0], atol=1e-5, rtol=0)
    lv, col = terrain.tile_at(env.sim.qpos[:, :2].numpy())
    assert lv.tolist() == levels.tolist() and col.tolist() == cols.tolist()
    # with both feet on flat ground, at the reference height above it
    ref = env.reference.read(env.clip_id, env.start_frame)
    feet = ref.body_pos_w[:, env.layout.feet, :2] + env.ref_offset_w[:, None, :2]
    ground = torch.as_tensor(terrain.height_at(feet.numpy()), dtype=torch.float32)  # [5, 2]
    tol = env.cfg.placement.flat_tol_m
    assert float((ground[:, 0] - ground[:, 1]).abs().max()) <= tol
    torch.testing.assert_close(env.sim.qpos[:, 2], ref.body_pos_w[:, 0, 2] + ground.mean(-1),
                               atol=tol, rtol=0)  # fmt: skip
    # relaxation: only stairs/boxes (and slopes) relax, growing with the level
    rc = env.cfg.relaxation
    shift = env.relax_shift["link_ori"][:, 0]
    expect = torch.tensor([0.0, min(rc.tau_max["link_ori"], 2 * rc.tau_per_level["link_ori"]), 0.0,
                           rc.tau_per_level["link_ori"], 0.0])  # fmt: skip
    torch.testing.assert_close(shift, expect)
    tc = env.cfg.terminations
    assert env.term_delay.tolist() == [
        min(tc.delay_max_steps, int(tc.delay_base_steps + tc.delay_per_level_steps * lv))
        for lv in levels.tolist()
    ]


def test_position_correction_feeds_reference_obs(world):
    for lam in (0.0, 2.0):
        env = make(world, n=2, position_correction=PositionCorrectionConfig(lambda_pos=lam))
        env.set_episode_specs(torch.arange(2), torch.zeros(2), torch.tensor([30, 30]),
                              torch.arange(2))  # fmt: skip
        env.reset()
        # displace robot 1 by 0.3 m sideways and observe again
        qpos, qvel = env.sim.qpos.clone(), env.sim.qvel.clone()
        qpos[1, 1] += 0.3
        env.sim.reset(torch.arange(2), qpos, qvel)
        state = env._read_state()
        ref = env._ref
        yaw = R.yaw_from_quat(ref.fut_root_quat_w)
        nominal = rx.rotate_xy(ref.fut_root_lin_vel_w[..., :2], -yaw)  # [N, K, 2]
        obs = env._observe(state, None, push_history=False)["obs", "reference"][..., 58:60]
        if lam == 0.0:
            torch.testing.assert_close(obs, nominal)  # pure velocity tracking
        else:
            torch.testing.assert_close(obs[0], nominal[0], atol=1e-3, rtol=0)  # on the reference
            # robot 1 is 0.3 m to the reference's left: the command steers it right (−y)
            assert (obs[1, :, 1] < nominal[1, :, 1] - 0.05).all()
        torch.testing.assert_close(state.corrected_vel_xy_w,
                                   rx.rotate_xy(obs[:, 0], yaw[:, 0]))  # fmt: skip


def test_inject_steps_with_curriculum(world):
    env = make(world, n=4, randomization=RandomizationConfig())
    td = env.reset()
    for _ in range(30):
        td["action"] = torch.zeros(4, 29)
        out, td = env.step_and_maybe_reset(td)
        assert torch.isfinite(out["next", "reward"]).all()
        assert torch.isfinite(td["obs", "elevation"]).all()
    stats = env.episode_stats()
    assert "episode/return/terrain" in stats
    sd = env.state_dict()
    assert "curriculum" in sd


@pytest.mark.parametrize("sync_free", [False, True], ids=["indices", "masks"])
def test_the_curriculum_promotes_on_the_horizon_only(world, sync_free):
    """A clip that ends before the horizon is neutral for the terrain level; reaching the
    horizon promotes; a failure demotes. (Truncation at a clip's end used to promote, and the
    short built-in clips saturated the levels within ~50 iterations.)"""
    from pgmt.envs.config import TerminationConfig

    terrain, lib = world
    clip_frames = int(lib.num_frames[0])  # 300 frames = 6 s at 50 Hz
    for horizon_s, expected in ((2.0, 1), (10.0, 0)):  # horizon before / after the clip's end
        cfg = EnvConfig(num_envs=2, stage="inject", randomization=RandomizationConfig(enabled=False),
                        terminations=TerminationConfig(horizon_s=horizon_s, anchor_height=9.0,
                                                       anchor_ori=9.0, ee_height=9.0))  # fmt: skip
        env = TrackingEnv(cfg, lib, terrain=terrain)
        env.sync_free = sync_free
        td = env.reset()
        env.start_frame.zero_()  # both episodes read the clip from its first frame (tracking
        env.curriculum.level.zero_()  # failures are off, so only the timing matters here)
        before = env.curriculum.level.clone()
        ended = torch.zeros(2, dtype=torch.bool)
        for _ in range(clip_frames + 10):
            td["action"] = torch.zeros(2, 29)
            out, td = env.step_and_maybe_reset(td)
            ended |= out["next", "done"].squeeze(-1)
            if bool(ended.all()):
                break
        assert bool(ended.all())
        moved = (env.curriculum.level - before).tolist()
        assert moved == [expected, expected], (horizon_s, moved)


def test_reference_contacts_come_from_the_ground_under_the_placed_feet(world):
    """The clip's flat-ground label holds on flat or higher ground (a planted foot stays
    planted on a box), and is dropped where the terrain lies more than contact_reach_m below
    the reference's sole (over a pit nothing is touched)."""
    from pgmt.envs.ground import GroundGrid

    env = make(world, n=4)
    env.reset()
    clip_label = env.reference.read(env.clip_id, env.start_frame).contacts.bool()
    assert bool(clip_label.any())
    for level, expect in ((0.0, clip_label), (0.2, clip_label),
                          (-0.2, torch.zeros_like(clip_label))):  # fmt: skip
        env.ground = GroundGrid(torch.full((4, 4), level), torch.tensor([-50.0, -50.0]), 40.0, "cpu")
        env._read_state()
        assert torch.equal(env._ref_contacts.bool(), expect), level


def test_stage2_recovery_starts_from_states_fallen_on_the_episodes_own_tile(world, tmp_path):
    """The terrain pool: robots fall on every tile and keep where they lay (fallen, on their
    tile); a stage-2 recovery start takes a state of its own tile as it is, and the reference
    starts where that robot lies; the recovery reward is on."""
    from pgmt.envs.recovery import RecoveryPool, build_recovery_pool

    terrain, lib = world
    pool = build_recovery_pool(num_worlds=32, rounds=1, duration_s=1.5, seed=0, terrain=terrain)
    tiles = terrain.num_levels * terrain.num_cols
    assert pool.tiles is not None and int((pool.tile_count > 0).sum()) >= tiles - 2
    lv, col = terrain.tile_at(pool.qpos[:, :2].numpy())
    assert ((lv * terrain.num_cols + col) == pool.tiles.numpy()).all()
    ground = torch.as_tensor(terrain.height_at(pool.qpos[:, :2].numpy()), dtype=torch.float32)
    assert ((pool.qpos[:, 2] - ground) < 0.45).all()
    loaded = RecoveryPool.load(pool.save(tmp_path / "pool.npz"))
    assert torch.equal(loaded.tiles, pool.tiles) and torch.equal(loaded.qpos, pool.qpos)
    cfg = EnvConfig(num_envs=6, stage="inject", randomization=RandomizationConfig(enabled=False),
                    recovery=dataclasses.replace(EnvConfig().recovery, max_fraction=1.0))  # fmt: skip
    env = TrackingEnv(cfg, lib, terrain=terrain, recovery_pool=loaded)
    assert "recovery_upward_vel" in env.rewards.active_terms
    assert "recovery_upward_vel" not in make(world).rewards.active_terms  # no pool, no term
    env.recovery.survival.fill_(1.0)
    env.reset()
    tile = env.level * terrain.num_cols + env.curriculum.col
    rec = env.recovering
    assert bool(rec.any())
    for i in rec.nonzero().squeeze(-1).tolist():
        rows = (loaded.tiles == tile[i]).nonzero().squeeze(-1)
        assert torch.isclose(loaded.qpos[rows], env.sim.qpos[i].float(), atol=1e-5).all(-1).any()
    ref_root = env.reference.read(env.clip_id, env.start_frame).body_pos_w[:, 0, :2]
    torch.testing.assert_close((ref_root + env.ref_offset_w[:, :2])[rec], env.sim.qpos[rec, :2],
                               atol=1e-5, rtol=0)  # fmt: skip
