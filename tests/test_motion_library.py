"""MotionLibrary queries (exact frames, interpolation, clip ends, future frames) and the sampler."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from pgmt import rotations as rot
from pgmt.motion.config import MotionConfig, SamplerConfig
from pgmt.motion.library import MotionLibrary
from pgmt.motion.process import process_clip
from pgmt.motion.sampler import AdaptiveSampler
from pgmt.motion.testing import synthetic_raw_clip


@pytest.fixture(scope="module")
def clips():
    a = process_clip(synthetic_raw_clip(num_frames=30, name="a"), MotionConfig())
    b = process_clip(
        synthetic_raw_clip(num_frames=45, name="b", yaw_rate=-2.0, speed=1.0), MotionConfig()
    )
    return [a, b]


@pytest.fixture(scope="module")
def lib(clips):
    return MotionLibrary(clips, device="cpu")


def test_layout(lib, clips):
    assert lib.num_clips == 2 and lib.fps == 50 and lib.dt == pytest.approx(0.02)
    assert lib.num_frames.tolist() == [30, 45] and lib.offsets.tolist() == [0, 30]
    assert lib.body_pos_w.shape == (75, len(clips[0].body_names), 3)
    assert lib.tags == (clips[0].tag, clips[1].tag)


def test_integer_query_returns_stored_frames(lib, clips):
    ids = torch.tensor([0, 1, 1, 0])
    frames = torch.tensor([0, 0, 44, 29])
    m = lib.query(ids, frames)
    for n, (c, f) in enumerate(zip(ids.tolist(), frames.tolist(), strict=True)):
        np.testing.assert_array_equal(m.joint_pos[n].numpy(), clips[c].joint_pos[f])
        np.testing.assert_array_equal(m.body_pos_w[n].numpy(), clips[c].body_pos_w[f])
        np.testing.assert_array_equal(m.root_pos_w[n].numpy(), clips[c].body_pos_w[f, 0])
        np.testing.assert_array_equal(m.contacts[n].numpy(), clips[c].contacts[f])
    assert m.at_end.tolist() == [False, False, True, True]
    assert m.body_quat_w.shape == (4, len(clips[0].body_names), 4)


def test_float_query_interpolates(lib, clips):
    c = clips[1]
    m = lib.query(torch.tensor([1]), torch.tensor([10.25]))
    ref = 0.75 * c.joint_pos[10] + 0.25 * c.joint_pos[11]
    np.testing.assert_allclose(m.joint_pos[0].numpy(), ref, atol=1e-6)
    # rotations: slerp, checked in float64 against the closed-form yaw (-2 rad/s, t = 10.25/50)
    yaw = -2.0 * 10.25 / 50
    q_ref = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
    assert abs(abs(float(m.root_quat_w[0].double() @ torch.tensor(q_ref))) - 1) < 1e-6
    q64 = rot.quat_slerp(torch.tensor(c.body_quat_w[10], dtype=torch.float64),
                         torch.tensor(c.body_quat_w[11], dtype=torch.float64),
                         torch.full((c.body_quat_w.shape[1],), 0.25, dtype=torch.float64))  # fmt: skip
    np.testing.assert_allclose(m.body_quat_w[0].numpy(), q64.numpy(), atol=1e-6)


def test_past_the_end_holds_last_frame(lib, clips):
    m = lib.query(torch.tensor([0, 0]), torch.tensor([29.5, 100.0]))
    for n in range(2):
        np.testing.assert_array_equal(m.body_pos_w[n].numpy(), clips[0].body_pos_w[-1])
    assert m.at_end.all()
    m = lib.query(torch.tensor([0]), torch.tensor([-3.0]))  # before the start: first frame
    np.testing.assert_array_equal(m.joint_pos[0].numpy(), clips[0].joint_pos[0])


def test_query_future(lib):
    ids = torch.tensor([0, 1, 1])
    frames = torch.tensor([3.0, 20.5, 40.0])
    K = 4
    fut = lib.query_future(ids, frames, num_future=K)
    assert fut.joint_pos.shape == (3, K, 29) and fut.body_quat_w.shape[:2] == (3, K)
    assert fut.at_end.shape == (3, K)
    for k, off in enumerate([0, 1, 3, 7]):
        single = lib.query(ids, frames + off)
        torch.testing.assert_close(fut.joint_pos[:, k], single.joint_pos)
        torch.testing.assert_close(fut.body_quat_w[:, k], single.body_quat_w)
        assert torch.equal(fut.at_end[:, k], single.at_end)
    assert fut.at_end[2].tolist() == [False, False, False, True]  # 40 + 7 > 44


def test_library_rejects_mixed_rates(clips):
    other = process_clip(synthetic_raw_clip(num_frames=30), MotionConfig(fps=30))
    with pytest.raises(ValueError, match="different frame rates"):
        MotionLibrary([clips[0], other])
    with pytest.raises(ValueError, match="at least one clip"):
        MotionLibrary([])


# --- adaptive sampler --------------------------------------------------------------------------


def _sampler(floor=0.2, kernel_bins=0):
    cfg = SamplerConfig(
        bin_length_s=1.0, uniform_floor=floor, ema_alpha=0.5, kernel_bins=kernel_bins
    )
    return AdaptiveSampler(torch.tensor([100, 250]), fps=50, cfg=cfg)


def test_sampler_bins_and_uniform_start():
    s = _sampler()
    assert s.num_bins == 2 + 5
    assert s.bin_len.tolist() == [50, 50, 50, 50, 50, 50, 50]
    p = s.probabilities()
    torch.testing.assert_close(p, torch.full((7,), 1 / 7))
    assert s.entropy() == pytest.approx(math.log(7))
    s2 = AdaptiveSampler(torch.tensor([75]), fps=50, cfg=SamplerConfig(bin_length_s=1.0))
    torch.testing.assert_close(s2.probabilities(), torch.tensor([50 / 75, 25 / 75]))  # per frame


def test_sampler_samples_inside_clips_and_is_seeded():
    s = _sampler()
    g = torch.Generator().manual_seed(3)
    ids, frames = s.sample(4000, g)
    assert ids.dtype == torch.long and frames.dtype == torch.long
    assert (frames >= 0).all() and (frames < s.num_frames[ids]).all()
    frac_clip1 = (ids == 1).float().mean().item()
    assert abs(frac_clip1 - 250 / 350) < 0.03
    ids2, frames2 = s.sample(4000, torch.Generator().manual_seed(3))
    assert torch.equal(ids, ids2) and torch.equal(frames, frames2)


def test_sampler_maps_given_uniforms_to_bins_and_offsets():
    # 7 bins of 50 frames (clip 0: bins 0-1, starts 0 and 50; clip 1: bins 2-6), uniform
    # probabilities: u0 in [k/7, (k+1)/7) picks bin k, u1 the offset floor(50 u1) in the bin
    s = _sampler()
    u = torch.tensor([[0.0, 0.0], [1.5 / 7, 0.5], [2.5 / 7, 0.999], [6.5 / 7, 0.02]])
    ids, frames = s.sample(4, u=u)
    assert ids.tolist() == [0, 0, 1, 1]
    assert frames.tolist() == [0, 50 + 25, 0 + 49, 200 + 1]
    with pytest.raises(ValueError, match=r"expected \[3, 2\]"):
        s.sample(3, u=u)


def test_failures_raise_their_bin_with_a_uniform_floor():
    s = _sampler(floor=0.2)
    # episodes failing at clip 1, frame 120 (its bin 2 = global bin 4); others succeed
    s.record(
        torch.tensor([1, 1, 0, 1]),
        torch.tensor([120, 125, 10, 200]),
        torch.tensor([True, True, False, False]),
    )
    p = s.probabilities()
    assert p[4] == pytest.approx(0.2 / 7 + 0.8)
    others = torch.cat([p[:4], p[5:]])
    torch.testing.assert_close(others, torch.full((6,), 0.2 / 7))  # the floor keeps all bins alive
    assert p.sum().item() == pytest.approx(1.0)
    assert s.entropy() < math.log(7)
    g = torch.Generator().manual_seed(0)
    ids, frames = s.sample(5000, g)
    in_bin = ((ids == 1) & (frames >= 100) & (frames < 150)).float().mean().item()
    assert abs(in_bin - p[4].item()) < 0.03
    # with no new failures the EMA decays but keeps the ratio; more failures elsewhere shift mass
    s.record(torch.tensor([0]), torch.tensor([60]), torch.tensor([True]))
    p2 = s.probabilities()
    assert p2[1] > 0.2 / 7 and p2[4] < p[4]


def test_causal_kernel_spreads_to_earlier_bins_of_the_same_clip():
    cfg = SamplerConfig(
        bin_length_s=1.0, uniform_floor=0.0, ema_alpha=1.0, kernel_bins=2, kernel_decay=0.5
    )
    s = AdaptiveSampler(torch.tensor([100, 250]), fps=50, cfg=cfg)
    s.record(
        torch.tensor([1]), torch.tensor([60]), torch.tensor([True])
    )  # global bin 3 (clip 1, bin 1)
    p = s.probabilities()
    # weights: bin 3 -> 1, bin 2 (clip 1 bin 0) -> 0.5, bin 1 belongs to clip 0 -> 0
    torch.testing.assert_close(p, torch.tensor([0, 0, 0.5, 1.0, 0, 0, 0]) / 1.5)


def test_sampler_state_round_trip():
    s = _sampler()
    s.record(torch.tensor([1, 0]), torch.tensor([120, 3]), torch.tensor([True, True]))
    t = _sampler()
    t.load_state_dict(s.state_dict())
    torch.testing.assert_close(t.probabilities(), s.probabilities())
    g1, g2 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    assert all(torch.equal(a, b) for a, b in zip(s.sample(10, g1), t.sample(10, g2), strict=True))
    other = AdaptiveSampler(torch.tensor([100, 200]), fps=50)
    with pytest.raises(ValueError, match="another motion set"):
        other.load_state_dict(s.state_dict())


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_library_and_sampler_on_cuda_match_cpu(clips, lib):
    gpu = MotionLibrary(clips, device="cuda")
    ids = torch.tensor([0, 1, 1, 0])
    frames = torch.tensor([3.25, 20.5, 44.0, 100.0])
    a = lib.query_future(ids, frames, num_future=3)
    b = gpu.query_future(ids.cuda(), frames.cuda(), num_future=3)
    for name in ("body_pos_w", "body_quat_w", "joint_vel", "contacts", "at_end"):
        got = getattr(b, name)
        assert got.device.type == "cuda"
        torch.testing.assert_close(got.cpu(), getattr(a, name), atol=1e-5, rtol=1e-5)
    s = AdaptiveSampler(gpu.num_frames, gpu.fps, device="cuda")
    g = torch.Generator(device="cuda").manual_seed(0)
    cid, fr = s.sample(64, g)
    assert cid.device.type == "cuda" and (fr < gpu.num_frames[cid]).all()
    s.record(cid, fr, torch.ones(64, dtype=torch.bool, device="cuda"))
    assert s.entropy() <= s.max_entropy()


def test_set_id_follows_content_not_just_names(clips):
    from dataclasses import replace

    same = MotionLibrary(clips).set_id
    assert MotionLibrary(list(clips)).set_id == same
    assert MotionLibrary([replace(clips[0], source_hash="other"), clips[1]]).set_id != same
    assert MotionLibrary(clips[::-1]).set_id != same  # clip ids index the set in order
