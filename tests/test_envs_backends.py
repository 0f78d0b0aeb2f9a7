"""The env gives the same observations on both simulator backends from the same state."""

from __future__ import annotations

import pytest
import torch

from pgmt.envs import EnvConfig, RandomizationConfig, TrackingEnv
from pgmt.motion.library import MotionLibrary
from pgmt.motion.process import process_clip
from pgmt.motion.testing import synthetic_raw_clip

pytestmark = pytest.mark.slow
N = 2


@pytest.fixture(scope="module")
def envs():
    lib = MotionLibrary([process_clip(synthetic_raw_clip(num_frames=200, speed=0.3))])
    out = {}
    for backend in ("mujoco", "mjwarp"):  # mjwarp on the CPU compiles once for the module
        cfg = EnvConfig(num_envs=N, backend=backend, randomization=RandomizationConfig())
        env = TrackingEnv(cfg, lib)
        env.set_episode_specs(torch.arange(N), torch.zeros(N), torch.tensor([10, 40]),
                              torch.tensor([3, 4]))  # fmt: skip
        out[backend] = (env, env.reset())
    return out


def test_backends_same_observations_from_same_state(envs):
    (a, td_a), (b, td_b) = envs["mujoco"], envs["mjwarp"]
    torch.testing.assert_close(a.sim.qpos, b.sim.qpos, rtol=0, atol=1e-6)
    for key in ("proprio", "history", "reference", "privileged"):
        torch.testing.assert_close(td_a["obs", key], td_b["obs", key], rtol=0, atol=1e-5,
                                   msg=f"obs {key}")  # fmt: skip
    # a few steps of physics: the backends agree to integration tolerance
    for _ in range(5):
        td_a["action"] = torch.zeros(N, 29)
        td_b["action"] = torch.zeros(N, 29)
        out_a, td_a = a.step_and_maybe_reset(td_a)
        out_b, td_b = b.step_and_maybe_reset(td_b)
    torch.testing.assert_close(td_a["obs", "proprio"], td_b["obs", "proprio"], rtol=0, atol=2e-3)
    torch.testing.assert_close(out_a["next", "reward"], out_b["next", "reward"], rtol=0, atol=1e-5)
