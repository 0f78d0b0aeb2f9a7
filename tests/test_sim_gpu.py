"""mjwarp on CUDA: CUDA-graph stepping, parity with C MuJoCo, setters on device tensors."""

from __future__ import annotations

import pytest
import torch

from pgmt import robot
from pgmt.sim import build_scene, default_state, make_sim
from physics_parity import assert_parity, judge

pytestmark = [
    pytest.mark.gpu,
    pytest.mark.slow,
    pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA"),
]

N = 16
TOL, CALM = 1e-3, 1e-4  # as test_sim_backends' PARITY_QPOS_TOL and PARITY_CALM
STIFF = 8.0  # the G1 needs stiffer than default gains to stand open-loop (test_sim_backends)


def _stiff_reset(sim) -> None:
    ids = torch.arange(sim.num_worlds, device=sim.device)
    n = sim.num_worlds
    sim.set_actuator_gains(
        ids, STIFF * sim.default_kp.repeat(n, 1), STIFF * sim.default_kd.repeat(n, 1)
    )
    sim.reset(ids, *default_state(n, sim.device))


def _roll(sim, targets):
    out = []
    for t in targets:
        sim.step(t.to(sim.device))
        out.append(sim.qpos.cpu())
    return torch.stack(out)


@pytest.fixture(scope="module")
def model():
    return build_scene()


def test_cuda_graph_matches_plain_launches_and_c_mujoco(model):
    """Graph replay and eager launches both track C MuJoCo for 15 control steps within the CPU
    parity tolerance (1e-3 rad/m) by the rules of tests/physics_parity.py: at most 2 of the 16
    worlds may leave it, each by a contact flip after agreeing within 1e-4. Measured on the H100
    with mujoco-warp 4.0 (16 worlds): max |qpos error| 1.7e-4 after 15 steps for both; with 4.2
    on an H200, world 14 flips at step 5 (0.085), as it does on the warp CPU device
    (`test_sim_backends`); graph and eager runs are not bitwise equal either (GPU float
    atomics reorder sums)."""
    gen = torch.Generator().manual_seed(0)
    default = torch.tensor(robot.DEFAULT_JOINT_POS.tolist(), dtype=torch.float32)
    targets = default + 0.1 * torch.randn(15, N, 29, generator=gen)
    graph = make_sim("mjwarp", model, N, device="cuda", use_cuda_graph=True)
    assert graph.use_cuda_graph
    eager = make_sim("mjwarp", model, N, device="cuda", use_cuda_graph=False)
    ref = make_sim("mujoco", model, N)
    trajs = []
    for sim in (graph, eager, ref):
        _stiff_reset(sim)
        trajs.append(_roll(sim, targets))
    assert graph.qpos.device.type == "cuda" and graph.qpos.dtype == torch.float32
    for name, traj in (("graph", trajs[0]), ("eager", trajs[1])):
        verdict = judge(traj, trajs[2], TOL, CALM)
        print(f"{name} vs C MuJoCo: {verdict.describe()}")
        assert_parity(traj, trajs[2], TOL, CALM, max_flips=2)
    assert_parity(trajs[0], trajs[1], TOL, CALM, max_flips=2)


def test_cuda_stand_and_mass_randomisation(model):
    sim = make_sim("mjwarp", model, N, device="cuda")
    _stiff_reset(sim)
    torso = robot.BODY_NAMES.index(robot.TORSO_BODY_NAME)
    mass = sim.default_body_mass.clone()
    mass[torso] += 10.0
    sim.set_body_mass(torch.tensor([3], device="cuda"), mass[None])
    targets = torch.tensor(robot.DEFAULT_JOINT_POS.tolist(), device="cuda").repeat(N, 1)
    fz = torch.zeros(N, device="cuda")
    for k in range(100):
        sim.step(targets)
        if k >= 50:
            fz += sim.foot_contact_force_w[..., 2].sum(dim=1) / 50
    height = sim.qpos[:, 2]
    assert (height - robot.DEFAULT_ROOT_HEIGHT).abs().max() < 0.03
    others = torch.cat([fz[:3], fz[4:]])
    assert float(fz[3] - others.mean()) == pytest.approx(98.1, rel=0.03)
    assert float(others.max() - others.min()) < 1.0
