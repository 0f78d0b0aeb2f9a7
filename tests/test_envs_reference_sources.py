"""Reference sources: a stream holding a clip's frames reads as the clip does, a stream that
cannot see far enough holds its newest frame (as a clip past its end), and the env runs the
same episode from either source."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from pgmt import robot
from pgmt.envs import EnvConfig, RandomizationConfig, TrackingEnv
from pgmt.envs.reference import ClipSource, ReferenceSample, StreamSource, check_source
from pgmt.motion.library import MotionLibrary
from pgmt.motion.process import process_clip
from pgmt.motion.testing import synthetic_raw_clip

K = 5  # future frames at 0, 1, 3, 7, 15


@pytest.fixture(scope="module")
def clip():
    return process_clip(synthetic_raw_clip(num_frames=200, name="walk", speed=0.4, yaw_rate=0.5,
                                           joint_amp=0.15))  # fmt: skip


def _first(clip, frames: int):
    """The clip cut after ``frames`` frames (its processed values unchanged)."""
    cut = {f.name: getattr(clip, f.name)[:frames] for f in dataclasses.fields(clip)
           if f.name in ("joint_pos", "joint_vel", "body_pos_w", "body_quat_w",
                         "body_lin_vel_w", "body_ang_vel_w", "contacts")}  # fmt: skip
    return dataclasses.replace(clip, **cut)


def _stream_of(clip, frames: int, capacity: int = 256) -> StreamSource:
    lib = MotionLibrary([clip])
    s = StreamSource(K, robot.NUM_BODIES, robot.NUM_JOINTS, capacity=capacity)
    ids = torch.arange(frames)
    s.append(ClipSource(lib, K, 1.0).read_frame(torch.zeros_like(ids), ids))
    return s


def _assert_same(a: ReferenceSample, b: ReferenceSample, skip=("at_end",)) -> None:
    for f in dataclasses.fields(ReferenceSample):
        if f.name not in skip:
            torch.testing.assert_close(getattr(a, f.name), getattr(b, f.name), msg=f.name)


def test_stream_reads_as_the_clip_it_holds(clip):
    """Frames 0-119 received: reads up to frame 104 see all their future (= the full clip);
    later ones hold frame 119 past it (= the clip cut after frame 119, held past its end)."""
    stream = _stream_of(clip, 120)
    assert not stream.sees_future and stream.newest == 119
    frames = torch.tensor([0, 37, 104, 105, 118, 119, 150])
    zeros = torch.zeros_like(frames)
    full = ClipSource(MotionLibrary([clip]), K, 1.0).read(zeros, frames)
    cut = ClipSource(MotionLibrary([_first(clip, 120)]), K, 1.0).read(zeros, frames)
    got = stream.read(zeros, frames)
    _assert_same(got, cut)
    seen = frames <= 104
    for name in ("fut_joint_pos", "fut_root_lin_vel_h", "body_pos_w"):
        torch.testing.assert_close(getattr(got, name)[seen], getattr(full, name)[seen])
    # past frame 104 the held future differs from the clip's own
    assert not torch.allclose(got.fut_joint_pos[3], full.fut_joint_pos[3])
    # a frame not received yet reads as the newest one, and every future frame holds it
    assert torch.equal(got.joint_pos[-1], got.joint_pos[-2])
    assert (got.fut_joint_pos[-1] == got.joint_pos[-1]).all()
    assert stream.lookahead(frames).tolist() == [119, 82, 15, 14, 1, 0, 0]
    torch.testing.assert_close(stream.read_frame(zeros, frames).body_pos_w, got.body_pos_w)


def test_stream_end_and_ring(clip):
    stream = _stream_of(clip, 40, capacity=32)  # frames 8-39 kept
    f = torch.tensor([0, 20, 39])
    assert not stream.read(torch.zeros_like(f), f).at_end.any()  # open: more may come
    ref = ClipSource(MotionLibrary([clip]), K, 1.0)
    got = stream.read(torch.zeros_like(f), f)
    # frame 0 was overwritten: the oldest kept frame stands in; the others are exact
    torch.testing.assert_close(got.joint_pos, ref.read_frame(torch.zeros(3, dtype=torch.long),
                                                             torch.tensor([8, 20, 39])).joint_pos)
    stream.close()
    assert stream.read(torch.zeros_like(f), f).at_end.tolist() == [False, False, True]
    with pytest.raises(RuntimeError, match="closed"):
        stream.append(ref.read_frame(torch.zeros(1, dtype=torch.long), torch.tensor([40])))
    stream.clear()
    with pytest.raises(RuntimeError, match="no frame yet"):
        stream.read(torch.zeros(1, dtype=torch.long), torch.zeros(1, dtype=torch.long))
    with pytest.raises(ValueError, match="farthest future offset, 15"):
        StreamSource(K, robot.NUM_BODIES, robot.NUM_JOINTS, capacity=15)


def _env(lib, reference=None) -> TrackingEnv:
    cfg = EnvConfig(num_envs=1, adaptive_sampling=False,
                    randomization=RandomizationConfig(enabled=False))  # fmt: skip
    env = TrackingEnv(cfg, lib, reference=reference)
    env.set_episode_specs(torch.tensor([0]), torch.tensor([0]), torch.tensor([0]),
                          torch.tensor([5]))  # fmt: skip
    return env


def _rollout(env, steps: int, each_step=None) -> list:
    td = env.reset()
    out = [td["obs"].clone()]
    for t in range(steps):
        if each_step is not None:
            each_step(t)
        td["action"] = torch.full((1, robot.NUM_JOINTS), 0.05)
        _, td = env.step_and_maybe_reset(td)
        out.append(td["obs"].clone())
    return out


def test_env_runs_the_same_episode_from_a_stream(clip):
    """The env's own clip reads against a stream that received the whole clip: one episode,
    the same observations at every step."""
    lib = MotionLibrary([clip])
    a = _rollout(_env(lib), 40)
    b = _rollout(_env(lib, _stream_of(clip, 200)), 40)
    for oa, ob_ in zip(a, b, strict=True):
        for key in oa.keys():
            torch.testing.assert_close(oa[key], ob_[key], msg=key)


def test_env_on_a_stream_without_lookahead(clip):
    """Frames arrive one a step (no look-ahead): every future reference frame the policy sees
    is the newest frame held, and the run goes on."""
    lib = MotionLibrary([clip])
    stream = _stream_of(clip, 1)
    src = ClipSource(lib, K, 1.0)
    env = _env(lib, stream)

    def feed(t):  # frame t + 1 arrives before step t + 1 is read
        stream.append(src.read_frame(torch.zeros(1, dtype=torch.long), torch.tensor([t + 1])))

    obs = _rollout(env, 20, feed)
    assert stream.newest == 20 and int(env.step_count[0]) == 20
    for o in obs:
        fut = o["reference"][0]  # [K, 61]
        assert torch.equal(fut, fut[:1].expand_as(fut))
    assert not torch.equal(obs[3]["reference"][0, 0], obs[10]["reference"][0, 0])


def test_check_source_names_the_mismatch(clip):
    lib = MotionLibrary([clip])
    with pytest.raises(ValueError, match="reads 3 future frames; the env observes 5"):
        check_source(StreamSource(3, robot.NUM_BODIES, robot.NUM_JOINTS), 5, 1.0)
    with pytest.raises(ValueError, match="advances 1 frames a control step"):
        check_source(StreamSource(5, robot.NUM_BODIES, robot.NUM_JOINTS), 5, 2.0)
    with pytest.raises(TypeError, match="is no ReferenceSource"):
        TrackingEnv(EnvConfig(num_envs=1), lib, reference=object())
