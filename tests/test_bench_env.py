"""`pgmt.bench.env`'s timing leaves the env step free of host syncs."""

import pytest
import torch

from pgmt.bench import env as bench_env
from pgmt.hostsync import no_cuda_sync


def _timed_steps_without_syncs(device, backend, monkeypatch):
    """Run `time_env_and_raw` and check that no env step inside it synchronises: neither the
    bench's own `_sync` nor (on CUDA) any synchronising call. Returns its result."""
    motions = bench_env.bench_motions("synthetic", device)
    env, raw = bench_env.build_env_and_raw("pretrain", 8, backend, device, motions)
    syncs = []
    real_sync = bench_env._sync
    monkeypatch.setattr(bench_env, "_sync", lambda d: (syncs.append(d), real_sync(d))[1])
    step = env.step_and_maybe_reset
    steps = []

    def checked_step(td):
        before = len(syncs)
        with no_cuda_sync(env.device):
            out = step(td)
        assert len(syncs) == before, "the bench synchronised inside an env step"
        steps.append(1)
        return out

    env.step_and_maybe_reset = checked_step
    result = bench_env.time_env_and_raw(env, raw, steps=3, repeats=2, warmup=1, gain_scale=8.0)
    assert len(steps) == 1 + 2 * 3  # the warm-up block and two timed blocks went through it
    return result


def test_the_env_blocks_time_physics_without_syncing(monkeypatch):
    t = _timed_steps_without_syncs("cpu", "mujoco", monkeypatch)
    assert 0 < t["env_physics_s"] < t["env_s"]


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_the_env_blocks_time_physics_without_syncing_on_cuda(monkeypatch):
    t = _timed_steps_without_syncs("cuda", "mjwarp", monkeypatch)
    # CUDA events time the physics: within the block's synchronised wall time
    assert 0 < t["env_physics_s"] < t["env_s"]
