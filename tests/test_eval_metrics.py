"""Metrics on hand-built trajectories."""

import math

import numpy as np
import pytest
import torch

from pgmt import rotations as rot
from pgmt.eval.metrics import (
    EpisodeMetricsAccumulator,
    body_ori_error_rad,
    body_pos_error_m,
    breakdowns,
    contact_f1,
    foot_contact_from_force,
    joint_sq_error_mean,
    summarize,
)


def _contacts(rows):
    return torch.tensor(rows, dtype=torch.bool)


def test_accumulator_hand_built_three_episodes():
    # horizon 4 steps; env 0 runs all 4, env 1 terminates after step 2, env 2 is active on
    # step 0, inactive on step 1 and (auto-reset) active again on steps 2-3: only 1 step counts.
    acc = EpisodeMetricsAccumulator(3, horizon_steps=4)
    active = [[1, 1, 1], [1, 1, 0], [1, 0, 1], [1, 0, 1]]
    pos = [[0.1, 0.2, 0.5], [0.3, 0.4, 9.0], [0.1, 9.0, 9.0], [0.3, 9.0, 9.0]]
    ori = [[0.1, 0.0, 1.0], [0.1, 0.2, 9.0], [0.1, 9.0, 9.0], [0.1, 9.0, 9.0]]
    jsq = [[0.01, 0.04, 0.09], [0.03, 0.16, 9.0], [0.01, 9.0, 9.0], [0.03, 9.0, 9.0]]
    pred = [
        [[1, 0], [1, 1], [0, 0]],
        [[1, 0], [0, 1], [1, 1]],
        [[0, 1], [1, 1], [1, 1]],
        [[0, 0], [1, 1], [1, 1]],
    ]
    ref = [
        [[1, 0], [0, 1], [1, 0]],
        [[0, 0], [0, 1], [1, 1]],
        [[0, 1], [1, 1], [1, 1]],
        [[1, 0], [1, 1], [1, 1]],
    ]
    for t in range(4):
        acc.update(
            torch.tensor(active[t], dtype=torch.bool),
            torch.tensor(pos[t]),
            torch.tensor(ori[t]),
            torch.tensor(jsq[t]),
            _contacts(pred[t]),
            _contacts(ref[t]),
        )
    out = acc.finish(torch.tensor([False, True, True]))
    np.testing.assert_array_equal(out.length_steps, [4, 2, 1])
    np.testing.assert_array_equal(out.completed, [True, False, False])
    np.testing.assert_allclose(out.body_pos_err_m, [0.2, 0.3, 0.5])
    np.testing.assert_allclose(out.body_ori_err_deg, np.degrees([0.1, 0.1, 1.0]))
    np.testing.assert_allclose(out.joint_rmse_rad, np.sqrt([0.02, 0.1, 0.09]))
    # env 0 steps: (pred,ref) (1,1)(0,0) | (1,0)(0,0) | (0,0)(1,1) | (0,1)(0,0)
    np.testing.assert_array_equal(out.contact_tp, [2, 2, 0])
    np.testing.assert_array_equal(out.contact_fp, [1, 1, 0])
    np.testing.assert_array_equal(out.contact_fn, [1, 0, 1])


def test_steps_capped_at_horizon_and_nan_of_inactive_envs_ignored():
    acc = EpisodeMetricsAccumulator(2, horizon_steps=2)
    c = torch.zeros(2, 2, dtype=torch.bool)
    on = torch.ones(2, dtype=torch.bool)
    acc.update(on, torch.tensor([1.0, 2.0]), torch.zeros(2), torch.zeros(2), c, c)
    acc.update(
        torch.tensor([True, False]),
        torch.tensor([3.0, float("nan")]),
        torch.zeros(2),
        torch.zeros(2),
        c,
        c,
    )
    acc.update(
        on, torch.tensor([100.0, 100.0]), torch.zeros(2), torch.zeros(2), c, c
    )  # past horizon
    out = acc.finish(torch.tensor([False, True]))
    np.testing.assert_array_equal(out.length_steps, [2, 1])
    np.testing.assert_allclose(out.body_pos_err_m, [2.0, 2.0])
    np.testing.assert_array_equal(out.completed, [True, False])


def test_not_completed_when_short_even_without_termination():
    acc = EpisodeMetricsAccumulator(1, horizon_steps=3)
    z = torch.zeros(1)
    c = torch.zeros(1, 2, dtype=torch.bool)
    acc.update(torch.ones(1, dtype=torch.bool), z, z, z, c, c)
    out = acc.finish(torch.zeros(1, dtype=torch.bool))
    assert not out.completed[0]


def test_accumulator_input_checks():
    acc = EpisodeMetricsAccumulator(2, horizon_steps=3)
    z = torch.zeros(2)
    c = torch.zeros(2, 2, dtype=torch.bool)
    with pytest.raises(ValueError, match="body_pos_err_m"):
        acc.update(torch.ones(2, dtype=torch.bool), torch.zeros(3), z, z, c, c)
    with pytest.raises(TypeError):
        acc.update(torch.ones(2), z, z, z, c, c)
    with pytest.raises(ValueError, match="no active step"):
        acc.finish(torch.zeros(2, dtype=torch.bool))


def _pose(n_bodies=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    pos = torch.randn(1, n_bodies, 3, generator=g, dtype=torch.float64)
    quat = rot.quat_normalize(torch.randn(1, n_bodies, 4, generator=g, dtype=torch.float64))
    return pos, quat


def test_body_errors_ignore_global_shift_and_heading():
    pos, quat = _pose()
    yaw = rot.quat_from_yaw(torch.tensor([0.7], dtype=torch.float64))[:, None].expand_as(quat)
    pos2 = rot.quat_apply(yaw, pos) + torch.tensor([3.0, -2.0, 0.5], dtype=torch.float64)
    quat2 = rot.quat_mul(yaw, quat)
    assert body_pos_error_m(pos, quat, pos2, quat2).item() == pytest.approx(0.0, abs=1e-12)
    assert body_ori_error_rad(quat, quat2).item() == pytest.approx(0.0, abs=1e-6)


def test_body_errors_known_offsets():
    pos, quat = _pose()
    pos2 = pos.clone()
    # move body 2 by 0.3 m in the anchor's heading frame -> mean over 3 bodies = 0.1 m
    heading = rot.quat_yaw_only(quat[:, 0])
    pos2[:, 2] += rot.quat_apply(heading, torch.tensor([[0.0, 0.3, 0.0]], dtype=torch.float64))
    assert body_pos_error_m(pos, quat, pos2, quat).item() == pytest.approx(0.1, abs=1e-12)
    # rotate body 1 by 0.6 rad about its own x axis -> mean angle over 3 bodies = 0.2 rad
    quat2 = quat.clone()
    dq = rot.quat_from_axis_angle(
        torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64), torch.tensor(0.6, dtype=torch.float64)
    )
    quat2[:, 1] = rot.quat_mul(quat[:, 1], dq)
    # acos near 1 in rotations.quat_angle_between costs ~1e-8 rad on identical bodies
    assert body_ori_error_rad(quat, quat2).item() == pytest.approx(0.2, abs=1e-7)


def test_body_errors_count_the_anchor_tilt():
    # root-centric = the anchor's heading (yaw-only) frame: tilting the whole robot by 0.3 rad of
    # roll about the anchor is an error of every body (a full anchor frame would hide it)
    pos, quat = _pose()
    heading = rot.quat_from_yaw(torch.tensor([0.7], dtype=torch.float64))
    quat[:, 0] = heading
    f64 = dict(dtype=torch.float64)
    roll_h = rot.quat_from_axis_angle(torch.tensor([1.0, 0, 0], **f64), torch.tensor(0.3, **f64))
    # 0.3 rad about the anchor's heading x axis, expressed in world
    roll_w = rot.quat_mul(rot.quat_mul(heading, roll_h[None]), rot.quat_conj(heading))
    roll_w = roll_w[:, None].expand_as(quat)
    pos2 = pos[:, :1] + rot.quat_apply(roll_w, pos - pos[:, :1])
    quat2 = rot.quat_mul(roll_w, quat)
    assert body_ori_error_rad(quat2, quat).item() == pytest.approx(0.3, abs=1e-7)
    # by hand: a body at r (heading frame) moves by 2 sin(0.15) * (its distance from the x axis)
    r = rot.quat_apply_inverse(heading[:, None].expand_as(quat), pos - pos[:, :1])[0]
    want = (2 * math.sin(0.15) * torch.linalg.vector_norm(r[:, 1:], dim=-1)).mean().item()
    assert want > 0.05
    assert body_pos_error_m(pos2, quat2, pos, quat).item() == pytest.approx(want, abs=1e-9)


def test_joint_and_contact_helpers():
    q = torch.tensor([[0.0, 0.0, 0.0, 0.0]])
    r = torch.tensor([[0.1, -0.2, 0.0, 0.4]])
    assert joint_sq_error_mean(q, r).item() == pytest.approx((0.01 + 0.04 + 0.16) / 4)
    f = torch.tensor([[[0.0, 0.0, 6.0], [3.0, 0.0, 0.0]]])
    assert foot_contact_from_force(f, 5.0).tolist() == [[True, False]]
    # the full force norm counts (a purely horizontal 6 N is contact), and strictly above: 5 N
    # at threshold 5 is not
    g = torch.tensor([[[6.0, 0.0, 0.0], [0.0, 3.0, 4.0]]])
    assert foot_contact_from_force(g, 5.0).tolist() == [[True, False]]
    assert contact_f1(3, 1, 2) == pytest.approx(6 / 9)
    assert contact_f1(0, 0, 0) is None


def _columns():
    return {
        "family": ["flat", "flat", "stairs", "stairs"],
        "level": [0, 9, 9, 9],
        "motion_group": ["loco", "loco", "dyn", "loco"],
        "completed": [True, False, True, True],
        "length_steps": [10, 5, 10, 10],
        "body_pos_err_m": [0.1, 0.4, 0.2, 0.3],
        "body_ori_err_deg": [10.0, 40.0, 20.0, 30.0],
        "joint_rmse_rad": [0.1, 0.2, 0.3, 0.4],
        "contact_tp": [5, 1, 0, 2],
        "contact_fp": [1, 0, 0, 1],
        "contact_fn": [0, 2, 0, 1],
    }


def test_summarize_pooled_over_steps():
    s = summarize(_columns())
    assert s["episodes"] == 4 and s["completed"] == 3 and s["steps"] == 35
    assert s["completion"] == 0.75
    assert s["body_pos_err_m"] == pytest.approx((1.0 + 2.0 + 2.0 + 3.0) / 35)
    assert s["body_ori_err_deg"] == pytest.approx((100 + 200 + 200 + 300) / 35)
    assert s["joint_rmse_rad"] == pytest.approx(math.sqrt((0.1 + 0.2 + 0.9 + 1.6) / 35))
    assert s["contact_f1"] == pytest.approx(2 * 8 / (2 * 8 + 2 + 3))
    # Wilson 95% for 3 of 4 by hand: (p + z²/2n ± z·sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n)
    z, n, p = 1.959963984540054, 4, 0.75
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert s["completion_ci95"] == pytest.approx([centre - half, centre + half], abs=1e-9)
    assert s["completion_ci95"] == pytest.approx([0.3006, 0.9544], abs=1e-4)
    empty = summarize(_columns(), np.zeros(4, bool))
    assert (
        empty["episodes"] == 0 and empty["completion"] is None and empty["body_pos_err_m"] is None
    )


def test_breakdowns_groups():
    b = breakdowns(_columns())
    assert b["l9"]["episodes"] == 3 and b["l9"]["completion"] == pytest.approx(2 / 3)
    assert list(b["by_family"]) == ["flat", "stairs"]
    assert b["by_level"]["0"]["completion"] == 1.0
    assert b["by_motion_group"]["loco"]["episodes"] == 3
    assert b["by_family_level"]["stairs/9"]["completed"] == 2
    assert b["by_level_motion_group"]["9/loco"]["completion"] == 0.5
    assert "flat/9" in b["by_family_level"] and "stairs/0" not in b["by_family_level"]


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_accumulator_cuda_matches_cpu():
    n, t = 64, 30
    outs = []
    for device in ("cpu", "cuda"):
        acc = EpisodeMetricsAccumulator(n, horizon_steps=t, device=device)
        gen = torch.Generator().manual_seed(1)
        for step in range(t):  # every env active on its first step (a finish needs one)
            active = (torch.rand(n, generator=gen) > 0.02) | (step == 0)
            err = torch.rand(3, n, generator=gen)
            cp = torch.rand(n, 2, generator=gen) > 0.5
            cr = torch.rand(n, 2, generator=gen) > 0.5
            acc.update(*(x.to(device) for x in (active, err[0], err[1], err[2], cp, cr)))
        outs.append(acc.finish(torch.zeros(n, dtype=torch.bool, device=device)))
    for f in ("length_steps", "completed", "contact_tp", "contact_fp", "contact_fn"):
        np.testing.assert_array_equal(getattr(outs[0], f), getattr(outs[1], f))
    for f in ("body_pos_err_m", "body_ori_err_deg", "joint_rmse_rad"):
        np.testing.assert_allclose(getattr(outs[0], f), getattr(outs[1], f), rtol=1e-6)
