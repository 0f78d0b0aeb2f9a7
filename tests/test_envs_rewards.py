"""Each reward term on hand-built states: perfect tracking gives the maximum, a known error gives
the value worked out by hand; the manager's grouping and skipping."""

from __future__ import annotations

import math

import pytest
import torch

from envs_helpers import perfect_state, with_robot
from pgmt import rotations as R
from pgmt.envs import rewards as rw
from pgmt.envs.config import RewardConfig, RewardTermConfig

TRACKING = [
    "upper_link_pos", "upper_link_ori", "upper_link_lin_vel", "upper_link_ang_vel",
    "upper_joint_pos", "upper_joint_vel", "lower_ta_link_pos", "lower_ta_link_ori",
    "lower_link_lin_vel", "lower_link_ang_vel", "lower_ta_joint_pos", "lower_joint_vel",
    "root_ori", "corrected_root_vel", "floating_anchor_pos",
]  # fmt: skip
PENALTIES = [
    "pelvis_vertical_acc", "ee_acc_mismatch", "action_rate", "joint_limit",
    "undesired_contact", "head_torso_impact", "slip", "stumble", "contact_switching",
    "contact_force", "recovery_upward_vel",
]  # fmt: skip


@pytest.mark.parametrize("name", TRACKING)
def test_perfect_tracking_is_one(name):
    s = perfect_state()
    torch.testing.assert_close(rw.REWARD_TERMS[name](s), torch.ones(3), atol=1e-5, rtol=0)


@pytest.mark.parametrize("name", PENALTIES)
def test_perfect_tracking_costs_nothing(name):
    s = perfect_state()
    torch.testing.assert_close(rw.REWARD_TERMS[name](s), torch.zeros(3), atol=1e-6, rtol=0)


def test_contact_terms_at_perfect_state():
    s = perfect_state()
    assert torch.equal(rw.ref_contact_match(s), torch.ones(3))
    assert torch.equal(rw.touchdown_quality(s), torch.zeros(3))  # no touchdown happened


def test_every_table_term_has_a_function_and_config():
    cfg = RewardConfig()
    assert set(cfg.terms) == set(rw.REWARD_TERMS)
    assert len(cfg.terms) == 28
    expected = {  # the paper's table
        "upper_link_pos": (1.0, "upper"), "upper_link_ori": (1.0, "upper"),
        "upper_link_lin_vel": (0.5, "upper"), "upper_link_ang_vel": (0.5, "upper"),
        "upper_joint_pos": (1.0, "upper"), "upper_joint_vel": (0.5, "upper"),
        "lower_ta_link_pos": (0.5, "lower"), "lower_ta_link_ori": (2.0, "lower"),
        "lower_link_lin_vel": (0.5, "lower"), "lower_link_ang_vel": (0.5, "lower"),
        "lower_ta_joint_pos": (0.5, "lower"), "lower_joint_vel": (0.5, "lower"),
        "root_ori": (0.5, "aux"), "corrected_root_vel": (2.0, "aux"),
        "floating_anchor_pos": (1.0, "aux"), "recovery_upward_vel": (12.5, "aux"),
        "pelvis_vertical_acc": (-1e-3, "aux"), "ee_acc_mismatch": (-1e-3, "aux"),
        "action_rate": (-0.05, "aux"), "joint_limit": (-15.0, "aux"),
        "undesired_contact": (-0.1, "aux"), "head_torso_impact": (-1e-5, "aux"),
        "touchdown_quality": (10.0, "terrain"), "ref_contact_match": (1.5, "terrain"),
        "slip": (-1.0, "terrain"), "stumble": (-20.0, "terrain"),
        "contact_switching": (-30.0, "terrain"), "contact_force": (-1e-6, "terrain"),
    }  # fmt: skip
    assert {k: (v.weight, v.group) for k, v in cfg.terms.items()} == expected
    for fn in rw.REWARD_TERMS.values():
        assert fn.__doc__ and len(fn.__doc__) > 30


def test_upper_link_pos_known_error_and_root_centric_invariance():
    s = perfect_state()
    pos = s.body_pos_w.clone()
    pos[:, 2, 0] += 0.1  # hand 10 cm off; torso exact -> mean sq err = 0.01 / 2
    r = rw.upper_link_pos(with_robot(s, body_pos_w=pos))
    torch.testing.assert_close(r, torch.full((3,), math.exp(-0.005 / 0.09)))
    # the lower body was not touched
    torch.testing.assert_close(rw.lower_ta_link_pos(with_robot(s, body_pos_w=pos)), torch.ones(3))

    # moving and turning the whole robot about z changes no body term, only root_ori
    yaw = torch.tensor([0.3, -1.0, 2.0])
    qz = R.quat_from_yaw(yaw)[:, None].expand(-1, 5, -1)
    shift = torch.tensor([1.0, -2.0, 0.0])
    moved = with_robot(
        s,
        body_pos_w=R.quat_apply(qz, s.body_pos_w) + shift,
        body_quat_w=R.quat_mul(qz, s.body_quat_w),
        body_lin_vel_w=R.quat_apply(qz, s.body_lin_vel_w),
        body_ang_vel_w=R.quat_apply(qz, s.body_ang_vel_w),
    )
    for name in ["upper_link_pos", "upper_link_ori", "upper_link_lin_vel", "lower_ta_link_ori",
                 "lower_link_ang_vel"]:  # fmt: skip
        torch.testing.assert_close(rw.REWARD_TERMS[name](moved), torch.ones(3), atol=1e-5, rtol=0)
    torch.testing.assert_close(rw.root_ori(moved), torch.exp(-(yaw.abs() ** 2) / 0.16))


def test_orientation_and_velocity_known_errors():
    s = perfect_state()
    q = s.body_quat_w.clone()
    dq = R.quat_from_axis_angle(torch.tensor([1.0, 0.0, 0.0]), torch.tensor(0.2))
    q[:, 1] = R.quat_mul(q[:, 1], dq.expand(3, 4))
    torch.testing.assert_close(
        rw.upper_link_ori(with_robot(s, body_quat_w=q)), torch.full((3,), math.exp(-0.02 / 0.16))
    )
    v = s.body_lin_vel_w.clone()
    v[:, 3] += torch.tensor([0.0, 0.6, 0.8])  # |dv| = 1 on one of two lower links
    torch.testing.assert_close(
        rw.lower_link_lin_vel(with_robot(s, body_lin_vel_w=v)), torch.full((3,), math.exp(-0.5))
    )
    w = s.body_ang_vel_w.clone()
    w[:, 2, 2] += 2.0
    torch.testing.assert_close(
        rw.upper_link_ang_vel(with_robot(s, body_ang_vel_w=w)),
        torch.full((3,), math.exp(-2.0 / 3.14**2)),
    )


def test_joint_terms_and_relaxation():
    s = perfect_state()
    q = s.joint_pos.clone()
    q[:, 0] += 0.3  # lower joint
    q[:, 3] -= 0.2  # upper joint
    qd = s.joint_vel.clone()
    qd[:, 2] += 1.0
    t = with_robot(s, joint_pos=q, joint_vel=qd)
    torch.testing.assert_close(rw.upper_joint_pos(t), torch.full((3,), math.exp(-0.02 / 0.25)))
    torch.testing.assert_close(rw.lower_ta_joint_pos(t), torch.full((3,), math.exp(-0.045 / 0.25)))
    torch.testing.assert_close(rw.upper_joint_vel(t), torch.full((3,), math.exp(-0.5 / 25)))
    # relaxation shift 0.1 rad on joint 0 -> error 0.2; 0.5 rad -> fully forgiven
    shift = torch.tensor([[0.1, 0.1], [0.5, 0.0], [0.0, 0.0]])
    t2 = with_robot(t, relax_shift={"joint_pos": shift})
    expect = torch.tensor([math.exp(-0.02 / 0.25), 1.0, math.exp(-0.045 / 0.25)])
    torch.testing.assert_close(rw.lower_ta_joint_pos(t2), expect)


def test_root_terms_known_errors():
    s = perfect_state()
    pos = s.body_pos_w.clone()
    pos[:, 0, 2] += 0.15  # pelvis 15 cm high (and the whole robot with it)
    pos[:, 1:, 2] += 0.15
    t = with_robot(s, body_pos_w=pos)
    torch.testing.assert_close(
        rw.floating_anchor_pos(t), torch.full((3,), math.exp(-0.0225 / 0.09))
    )
    # the same pelvis on a 0.15 m step is perfect
    ground = torch.full((3, 5), 0.15)
    torch.testing.assert_close(rw.floating_anchor_pos(with_robot(t, ground_height=ground)),
                               torch.ones(3))  # fmt: skip
    v = s.body_lin_vel_w.clone()
    v[:, 0, 0] += 0.3
    torch.testing.assert_close(
        rw.corrected_root_vel(with_robot(s, body_lin_vel_w=v)),
        torch.full((3,), math.exp(-0.09 / 0.25)),
    )


def test_recovery_upward_velocity():
    s = perfect_state()
    pos = s.body_pos_w.clone()
    pos[:, 0, 2] = 0.3  # fallen: 0.5 m below the reference pelvis
    v = torch.zeros(3, 5, 3)
    v[:, 0, 2] = torch.tensor([0.4, 2.0, -1.0])
    rec = torch.tensor([True, True, True])
    t = with_robot(s, body_pos_w=pos, body_lin_vel_w=v, recovering=rec)
    torch.testing.assert_close(rw.recovery_upward_vel(t), torch.tensor([0.4, 1.0, 0.0]))
    off = with_robot(t, recovering=torch.tensor([False, True, False]))
    torch.testing.assert_close(rw.recovery_upward_vel(off), torch.tensor([0.0, 1.0, 0.0]))
    # rising while recovering but not below the reference by more than the 0.1 m margin: nothing
    near = pos.clone()
    near[:, 0, 2] = s.ref_anchor_pos_w[:, 2] - torch.tensor([0.0, 0.05, 0.2])
    up = with_robot(t, body_pos_w=near)
    torch.testing.assert_close(rw.recovery_upward_vel(up), torch.tensor([0.0, 0.0, 0.0]))
    v2 = v.clone()
    v2[:, 0, 2] = 0.4
    torch.testing.assert_close(
        rw.recovery_upward_vel(with_robot(up, body_lin_vel_w=v2)), torch.tensor([0.0, 0.0, 0.4])
    )


def test_penalty_terms_known_values():
    s = perfect_state()
    v = s.body_lin_vel_w.clone()
    v[:, 0, 2] += 0.1  # pelvis vertical acceleration 5 m/s^2
    v[:, 2] += torch.tensor([0.02, 0.0, 0.0])  # hand acceleration 1 m/s^2 vs reference
    t = with_robot(s, body_lin_vel_w=v)
    torch.testing.assert_close(rw.pelvis_vertical_acc(t), torch.full((3,), 25.0), rtol=1e-4, atol=0)
    torch.testing.assert_close(rw.ee_acc_mismatch(t), torch.full((3,), 1.0), rtol=2e-5, atol=0.0)

    a = torch.zeros(3, 4)
    a[:, 1] = 0.5
    torch.testing.assert_close(rw.action_rate(with_robot(s, action=a)), torch.full((3,), 0.25))

    q = s.joint_pos.clone()
    q[:, 0] = 1.2
    q[:, 1] = -1.5
    torch.testing.assert_close(rw.joint_limit(with_robot(s, joint_pos=q)), torch.full((3,), 0.7))

    # ground forces (N): world 0 torso 0.5 N (below the 1 N threshold) and hand 300 N (allowed);
    # world 1 pelvis (3, 4, 0) -> 5 N and torso 1000 N; world 2 pelvis 100 N up
    f = s.body_contact_force_w.clone()
    f[0, 1] = torch.tensor([0.0, 0.0, 0.5])
    f[0, 2] = torch.tensor([0.0, 0.0, 300.0])
    f[1, 0] = torch.tensor([3.0, 4.0, 0.0])
    f[1, 1] = torch.tensor([0.0, 600.0, 800.0])
    f[2, 0] = torch.tensor([0.0, 0.0, 100.0])
    t = with_robot(s, body_contact_force_w=f)
    torch.testing.assert_close(rw.undesired_contact(t), torch.tensor([0.0, 2.0, 1.0]))
    torch.testing.assert_close(
        rw.undesired_contact(t, threshold=0.1), torch.tensor([1.0, 2.0, 1.0])
    )
    # strictly above the threshold: world 1's pelvis carries exactly 5 N
    torch.testing.assert_close(
        rw.undesired_contact(t, threshold=5.0), torch.tensor([0.0, 1.0, 1.0])
    )
    torch.testing.assert_close(
        rw.head_torso_impact(t), torch.tensor([0.25, 25.0 + 1e6, 1e4]), rtol=1e-6, atol=0
    )
    torch.testing.assert_close(
        rw.head_torso_impact(t, threshold=50.0),
        torch.tensor([0.0, 950.0**2, 50.0**2]),
        rtol=1e-6,
        atol=0,
    )
    # the terms read the body forces only: heights and velocities do not matter
    pos = s.body_pos_w.clone()
    pos[:, :3, 2] = 0.02  # pelvis, torso, hand on the ground without any force
    v = s.body_lin_vel_w.clone()
    v[:, 1, 2] = -1.0
    u = with_robot(s, body_pos_w=pos, body_lin_vel_w=v)
    assert torch.equal(rw.undesired_contact(u), torch.zeros(3))
    assert torch.equal(rw.head_torso_impact(u), torch.zeros(3))
    with pytest.raises(ValueError, match="body_contact_force_w"):
        rw.undesired_contact(with_robot(s, body_contact_force_w=None))


def test_terrain_contact_terms_known_values():
    s = perfect_state()
    # left foot touches down on a 5 cm spread, right foot stays in contact
    t = with_robot(
        s,
        prev_foot_contact=torch.tensor([[False, True]] * 3),
        touchdown_spread=torch.tensor([[0.05, 0.3]] * 3),
        prev_phase_time=torch.tensor([[0.04, 0.5]] * 3),
    )
    torch.testing.assert_close(rw.touchdown_quality(t), torch.full((3,), math.exp(-1.0)))
    torch.testing.assert_close(rw.contact_switching(t), torch.ones(3))  # after only 40 ms
    # a switch after a normal 0.3 s phase costs nothing; both feet chattering count twice
    long_phase = with_robot(t, prev_phase_time=torch.tensor([[0.3, 0.5]] * 3))
    torch.testing.assert_close(rw.contact_switching(long_phase), torch.zeros(3))
    both = with_robot(
        s,
        foot_contact=torch.tensor([[True, False]] * 3),
        prev_foot_contact=torch.tensor([[False, True]] * 3),
        prev_phase_time=torch.tensor([[0.04, 0.09]] * 3),
    )
    torch.testing.assert_close(rw.contact_switching(both), torch.full((3,), 2.0))
    t = with_robot(s, ref_contacts=torch.tensor([[True, False]] * 3))
    torch.testing.assert_close(rw.ref_contact_match(t), torch.full((3,), 0.5))
    v = s.body_lin_vel_w.clone()
    v[:, 3, :2] = torch.tensor([0.3, 0.4])
    torch.testing.assert_close(rw.slip(with_robot(s, body_lin_vel_w=v)), torch.full((3,), 0.25))
    # a foot in the air may move: only the contact foot's planar speed counts
    v[:, 4, :2] = torch.tensor([1.0, 0.0])
    air = with_robot(s, body_lin_vel_w=v, foot_contact=torch.tensor([[True, False]] * 3))
    torch.testing.assert_close(rw.slip(air), torch.full((3,), 0.25))
    both_down = with_robot(air, foot_contact=torch.ones(3, 2, dtype=torch.bool))
    torch.testing.assert_close(rw.slip(both_down), torch.full((3,), 1.25))
    f = s.foot_force_w.clone()
    f[:, 0] = torch.tensor([300.0, 400.0, 100.0])  # 500 N horizontal vs 100 N vertical
    t = with_robot(s, foot_force_w=f)
    torch.testing.assert_close(rw.stumble(t), torch.ones(3))
    excess = math.sqrt(500.0**2 + 100.0**2) - 400.0
    torch.testing.assert_close(rw.contact_force(t), torch.full((3,), excess**2))


def test_manager_groups_weights_and_skipping():
    s = perfect_state()
    cfg = RewardConfig()
    m1 = rw.RewardManager(cfg, ("upper", "lower", "aux"), dt=0.02)
    r, terms = m1.compute(s)
    assert r.shape == (3, 3)
    assert not any(rw_name in terms for rw_name in ("slip", "touchdown_quality"))
    # perfect tracking: upper = (1+1+.5+.5+1+.5) * dt ; lower = (.5+2+.5+.5+.5+.5) * dt
    torch.testing.assert_close(r[:, 0], torch.full((3,), 4.5 * 0.02))
    torch.testing.assert_close(r[:, 1], torch.full((3,), 4.5 * 0.02))
    torch.testing.assert_close(r[:, 2], torch.full((3,), 3.5 * 0.02))  # ori + vel + anchor
    # zero weight: never computed (a term that would raise is skipped)
    cfg.terms["corrected_root_vel"] = RewardTermConfig(0.0, "aux")
    m2 = rw.RewardManager(cfg, ("upper", "lower", "aux"), dt=0.02)
    s2 = with_robot(s, corrected_vel_xy_w=None)
    assert "corrected_root_vel" not in m2.active_terms
    r2, _ = m2.compute(s2)
    torch.testing.assert_close(r2[:, 2], torch.full((3,), 1.5 * 0.02))
    m4 = rw.RewardManager(RewardConfig(), ("upper", "lower", "terrain", "aux"), dt=0.02)
    r4, _ = m4.compute(s)
    torch.testing.assert_close(r4[:, 2], torch.full((3,), 1.5 * 0.02))  # contact match only
    # a penalty enters with its (negative) weight times dt: action_rate 0.25 at weight -0.05
    a = torch.zeros(3, 4)
    a[:, 1] = 0.5
    r5, terms5 = m1.compute(with_robot(s, action=a))
    torch.testing.assert_close(terms5["action_rate"], torch.full((3,), 0.25))
    torch.testing.assert_close(r5[:, 2], torch.full((3,), (3.5 - 0.05 * 0.25) * 0.02))
    torch.testing.assert_close(r5[:, :2], r[:, :2])
    # a term's params reach its function: upper_link_pos with std 0.1 on a 10 cm hand error
    pos = s.body_pos_w.clone()
    pos[:, 2, 0] += 0.1
    cfg6 = RewardConfig()
    cfg6.terms["upper_link_pos"] = RewardTermConfig(1.0, "upper", {"std": 0.1})
    _, terms6 = rw.RewardManager(cfg6, ("upper",), dt=0.02).compute(with_robot(s, body_pos_w=pos))
    torch.testing.assert_close(terms6["upper_link_pos"], torch.full((3,), math.exp(-0.005 / 0.01)))
    # skip: a named term is never computed even with a non-zero weight
    m7 = rw.RewardManager(RewardConfig(), ("aux",), dt=0.02, skip=("corrected_root_vel",))
    assert "corrected_root_vel" not in m7.active_terms and "root_ori" in m7.active_terms
    r7, _ = m7.compute(s2)
    torch.testing.assert_close(r7[:, 0], torch.full((3,), 1.5 * 0.02))
    with pytest.raises(ValueError, match="unknown reward term"):
        rw.RewardManager(RewardConfig(terms={"nope": RewardTermConfig(1.0, "aux")}), ("aux",), 0.02)
