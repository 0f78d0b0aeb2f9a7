"""Both `pgmt.sim` backends on the real G1, checked against C MuJoCo computed independently.

One module-scoped sim per backend (mjwarp runs on the warp CPU device and compiles its kernels
once per process), shared by every test here; each test starts with `_fresh`, which restores
the default model parameters and state.

The default G1 gains (kp = armature * (2 pi 10 Hz)^2) cannot hold the default pose open-loop:
the two ankles give 2 x 28.5 N m/rad of pitch stiffness while the robot as an inverted pendulum
needs about m g h = 33 kg * 9.81 * 0.67 m = 217 N m/rad, so it tips over in about 1.5 s. Tests
that need a standing robot therefore raise all gains 8x with `set_actuator_gains`.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytest
import torch

from pgmt import robot
from pgmt.sim import BatchedSim, build_scene, default_state, make_sim
from physics_parity import assert_parity, judge

pytestmark = pytest.mark.slow

N = 4
DECIMATION = 4
STIFF = 8.0  # gain factor that lets the G1 stand (see the module docstring)

# mujoco vs mjwarp (float32) from the same state under the same actions. Measured on this
# machine (stiff stance, targets = default + 0.1 rad noise, seed 3): max |qpos difference| is
# 3e-7 after 1 control step, 2e-5 after 15, 1.4e-4 after 25, 7e-4 after 60; a world whose
# contacts flip at float32 precision jumps beyond 1e-2 in one step (tests/physics_parity.py).
PARITY_STEPS = 25
PARITY_QPOS_TOL = 1e-3
PARITY_CALM = 1e-4  # agreement one step before a flip


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return build_scene()


@pytest.fixture(scope="module", params=["mujoco", "mjwarp"])
def sim(request, model) -> BatchedSim:
    return make_sim(request.param, model, N, device="cpu", decimation=DECIMATION)


def _ids(*ids: int) -> torch.Tensor:
    return torch.tensor(ids, dtype=torch.long)


ALL = _ids(*range(N))


def _fresh(sim: BatchedSim, gain: float = STIFF) -> None:
    """Default masses, COMs, friction; gains x ``gain``; all worlds standing at rest."""
    sim.set_friction(ALL, torch.ones(N))
    sim.set_body_mass(ALL, sim.default_body_mass.repeat(N, 1))
    sim.set_body_com(ALL, sim.default_body_com_b.repeat(N, 1, 1))
    sim.set_actuator_gains(
        ALL, gain * sim.default_kp.repeat(N, 1), gain * sim.default_kd.repeat(N, 1)
    )
    sim.reset(ALL, *default_state(N))


def _default_targets() -> torch.Tensor:
    return torch.tensor(list(robot.DEFAULT_JOINT_POS), dtype=torch.float32).repeat(N, 1)


def _c_model(model: mujoco.MjModel, gain: float = STIFF) -> mujoco.MjModel:
    """A host copy of ``model`` with every actuator gain scaled like `_fresh` does."""
    m = copy.copy(model)  # mj_copyModel
    m.actuator_gainprm[:, 0] *= gain
    m.actuator_biasprm[:, 1:3] *= gain
    return m


def _act_ids(model: mujoco.MjModel) -> np.ndarray:
    joint_of_act = [model.joint(int(model.actuator_trnid[a, 0])).name for a in range(model.nu)]
    return np.array([joint_of_act.index(name) for name in robot.JOINT_NAMES])


def _c_rollout(m: mujoco.MjModel, qpos, qvel, targets: np.ndarray) -> np.ndarray:
    """Plain C MuJoCo: ``targets [T, 29]`` held for DECIMATION steps each -> qpos ``[T, 36]``."""
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    d.qvel[:] = qvel
    act = _act_ids(m)
    out = []
    for t in targets:
        d.ctrl[act] = t
        for _ in range(DECIMATION):
            mujoco.mj_step(m, d)
        out.append(d.qpos.copy())
    return np.array(out)


def _roll(sim: BatchedSim, targets: torch.Tensor) -> torch.Tensor:
    """``targets [T, N, 29]`` -> qpos ``[T, N, 36]``."""
    out = []
    for t in targets:
        sim.step(t)
        out.append(sim.qpos)
    return torch.stack(out)


def _reference_readouts(model: mujoco.MjModel, qpos: np.ndarray, qvel: np.ndarray):
    """C MuJoCo read-outs at one state: body pose, body-origin velocity (mj_objectVelocity of the
    body frame, mjOBJ_XBODY)."""
    d = mujoco.MjData(model)
    d.qpos[:] = qpos
    d.qvel[:] = qvel
    mujoco.mj_forward(model, d)
    ids = [model.body(n).id for n in robot.BODY_NAMES]
    vel = np.zeros((len(ids), 6))
    for k, b in enumerate(ids):
        mujoco.mj_objectVelocity(model, d, mujoco.mjtObj.mjOBJ_XBODY, b, vel[k], 0)
    return d, d.xpos[ids], d.xquat[ids], vel[:, 3:], vel[:, :3]


def _body_force_reference(model: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """Net ground force on every `robot.BODY_NAMES` body from d.contact (mj_contactForce summed
    per body), world frame, ``[B, 3]``."""
    body_ids = [model.body(n).id for n in robot.BODY_NAMES]
    out = np.zeros((len(body_ids), 3))
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(model, d, i, f6)
        frame = c.frame.reshape(3, 3)  # rows: normal, tangent1, tangent2
        f_on_geom2 = frame.T @ f6[:3]  # positive normal force pushes geom2 along the normal
        for k, b in enumerate(body_ids):
            if model.geom_bodyid[c.geom2] == b:
                out[k] += f_on_geom2
            elif model.geom_bodyid[c.geom1] == b:
                out[k] -= f_on_geom2
    return out


def _foot_force_reference(model: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """The (left, right) foot rows of `_body_force_reference`, ``[2, 3]``."""
    feet = [robot.BODY_NAMES.index(n) for n in robot.FEET_BODY_NAMES]
    return _body_force_reference(model, d)[feet]


# --------------------------------------------------------------------------------- standing
def test_default_pose_stands_5s(sim):
    """Stiff PD on the default pose holds the G1 up for 5 s; the feet carry its weight."""
    _fresh(sim)
    targets = _default_targets()
    heights, uprights = [], []
    for _ in range(int(round(5.0 / sim.control_dt))):
        sim.step(targets)
        quat = sim.body_quat_w[:, 0]  # pelvis
        # z component of the pelvis z axis in the world frame
        uprights.append(1 - 2 * (quat[:, 1] ** 2 + quat[:, 2] ** 2))
        heights.append(sim.qpos[:, 2])
    heights, uprights = torch.stack(heights), torch.stack(uprights)
    assert heights.min() > 0.65, f"pelvis dropped to {heights.min():.3f} m"
    assert uprights.min() > 0.95, "pelvis tilted"
    final = heights[-1]
    assert torch.allclose(final, torch.full_like(final, robot.DEFAULT_ROOT_HEIGHT), atol=0.03)
    weight = float(sim.model.body_subtreemass[sim.layout.body_ids[0]]) * 9.81
    fz = sim.foot_contact_force_w[..., 2].sum(dim=1)  # [N]
    assert torch.allclose(fz, torch.full_like(fz, weight), rtol=0.03), (fz, weight)
    # both feet bear load, pushing up
    assert (sim.foot_contact_force_w[..., 2] > 0.2 * weight).all()


def test_random_actions_no_nan(sim):
    """2 s of large random targets at the default gains: everything stays finite."""
    _fresh(sim, gain=1.0)
    gen = torch.Generator().manual_seed(0)
    scale = torch.tensor(robot.ACTION_SCALE.tolist(), dtype=torch.float32)
    for _ in range(int(round(2.0 / sim.control_dt))):
        noise = torch.randn(N, robot.NUM_JOINTS, generator=gen) * 4.0 * scale
        sim.step(_default_targets() + noise)
    for value in (
        sim.qpos,
        sim.qvel,
        sim.body_pos_w,
        sim.body_quat_w,
        sim.body_lin_vel_w,
        sim.body_ang_vel_w,
        sim.foot_contact_force_w,
    ):
        assert torch.isfinite(value).all()


# --------------------------------------------------------------------------------- read-outs
def test_readouts_match_c_mujoco_after_step(sim, model):
    """After steps, poses/velocities/sensors equal C MuJoCo's mj_forward at the sim's state."""
    _fresh(sim)
    gen = torch.Generator().manual_seed(1)
    for _ in range(10):
        sim.step(_default_targets() + 0.2 * torch.randn(N, robot.NUM_JOINTS, generator=gen))
    tol = 1e-6 if sim.backend == "mujoco" else 1e-4
    qpos, qvel = sim.qpos.double().numpy(), sim.qvel.double().numpy()
    assert sim.qpos.shape == (N, 36) and sim.qvel.shape == (N, 35)
    assert sim.body_pos_w.shape == (N, robot.NUM_BODIES, 3)
    for w in range(N):
        d, pos, quat, lin, ang = _reference_readouts(model, qpos[w], qvel[w])
        np.testing.assert_allclose(sim.body_pos_w[w].numpy(), pos, atol=tol)
        np.testing.assert_allclose(sim.body_quat_w[w].numpy(), quat, atol=tol)
        np.testing.assert_allclose(sim.body_lin_vel_w[w].numpy(), lin, atol=10 * tol)
        np.testing.assert_allclose(sim.body_ang_vel_w[w].numpy(), ang, atol=10 * tol)
        for name in ("imu_pelvis_gyro", "imu_torso_quat", "imu_pelvis_linvel"):
            np.testing.assert_allclose(
                sim.sensor(name)[w].numpy(), d.sensor(name).data, atol=10 * tol
            )


def _c_after_step(m: mujoco.MjModel, qpos, qvel, targets) -> mujoco.MjData:
    """C MuJoCo after one control step from (qpos, qvel): its contacts and constraint forces are
    those of the last substep, as the sim's acceleration-stage read-outs."""
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = qpos, qvel
    d.ctrl[_act_ids(m)] = targets
    for _ in range(DECIMATION):
        mujoco.mj_step(m, d)
    return d


def test_foot_forces_match_contact_forces(sim, model):
    """Acceleration-stage read-outs are zero in reset worlds; after a step, foot forces equal the
    sum of mj_contactForce over each foot's contacts of C MuJoCo's last substep."""
    _fresh(sim)
    for _ in range(25):
        sim.step(_default_targets())
    qpos, qvel = sim.qpos.clone(), sim.qvel.clone()
    sim.reset(_ids(0, 1, 2), qpos[:3], qvel[:3])
    assert torch.all(sim.foot_contact_force_w[:3] == 0.0)
    assert torch.all(sim.sensor("imu_pelvis_acc")[:3] == 0.0)
    assert sim.foot_contact_force_w[3, :, 2].min() > 50.0  # not reset: still loaded
    sim.step(_default_targets())
    ref_model = _c_model(model)
    targets = np.array(robot.DEFAULT_JOINT_POS)
    for w in range(N):
        d = _c_after_step(ref_model, qpos[w].double().numpy(), qvel[w].double().numpy(), targets)
        ref = _foot_force_reference(ref_model, d)
        assert ref[:, 2].min() > 50.0  # both feet loaded: a meaningful comparison
        got = sim.foot_contact_force_w[w].double().numpy()
        np.testing.assert_allclose(got, ref, atol=0.02 * np.abs(ref).max())


def _lying_states(model: mujoco.MjModel) -> tuple[torch.Tensor, torch.Tensor]:
    """N states of the G1 lying on the floor (on its back, front and two sides), settled for 2 s
    in C MuJoCo with the default gains holding the default pose: ``qpos [N, 36], qvel [N, 35]``."""
    qpos, qvel = default_state(N, root_height=0.3)
    for w, (axis, angle) in enumerate(((5, 0.5), (5, -0.5), (4, 0.5), (4, -0.5))):
        qpos[w, 3] = float(np.cos(0.5 * np.pi * angle))  # +-90 deg about y (5) or x (4)
        qpos[w, axis] = float(np.sin(0.5 * np.pi * angle))
    targets = np.tile(np.array(robot.DEFAULT_JOINT_POS), (100, 1))
    for w in range(N):
        settled = _c_rollout(model, qpos[w].double(), qvel[w].double(), targets)[-1]
        qpos[w] = torch.as_tensor(settled, dtype=torch.float32)
    return qpos, torch.zeros_like(qvel)


def test_body_contact_forces_lying_match_contact_forces(sim, model):
    """Robot lying on the floor: per-body forces equal mj_contactForce summed per body in C MuJoCo
    at the same state, mjwarp equals mujoco, and at rest their sum carries the robot's weight."""
    _fresh(sim, gain=1.0)
    qpos, qvel = _lying_states(model)
    sim.reset(ALL, qpos, qvel)
    sim.step(_default_targets())  # contact forces of the step's last substep
    got = sim.body_contact_force_w.double().numpy()
    assert got.shape == (N, robot.NUM_BODIES, 3)
    assert len(sim.contact_body_names) == 16 and "torso_link" in sim.contact_body_names
    feet = [robot.BODY_NAMES.index(n) for n in robot.FEET_BODY_NAMES]
    targets = np.array(robot.DEFAULT_JOINT_POS)
    for w in range(N):
        d = _c_after_step(model, qpos[w].double().numpy(), qvel[w].double().numpy(), targets)
        ref = _body_force_reference(model, d)
        touching = set(np.flatnonzero(np.linalg.norm(ref, axis=-1) > 5.0).tolist())
        assert len(touching - set(feet)) >= 2, f"world {w}: only {touching} touch the floor"
        np.testing.assert_allclose(got[w], ref, atol=0.02 * np.abs(ref).max(), err_msg=f"{w}")
    if sim.backend == "mjwarp":
        ref_sim = make_sim("mujoco", model, N, decimation=DECIMATION)
        _fresh(ref_sim, gain=1.0)
        ref_sim.reset(ALL, qpos, qvel)
        ref_sim.step(_default_targets())
        c_force = ref_sim.body_contact_force_w
        torch.testing.assert_close(
            sim.body_contact_force_w, c_force, rtol=0, atol=0.02 * float(c_force.abs().max())
        )
    # on its back or front (worlds 0, 1) the robot stays at rest holding the pose it settled in,
    # so the ground carries its weight (a check independent of MuJoCo's sign conventions); on its
    # side (worlds 2, 3) it rocks
    for _ in range(10):
        sim.step(_default_targets())
    force = sim.body_contact_force_w
    assert sim.qvel[:2].abs().max() < 0.05
    weight = float(model.body_subtreemass[model.body("pelvis").id]) * 9.81
    torch.testing.assert_close(
        force[:2].sum(1), torch.tensor([0.0, 0.0, weight]).expand(2, 3), rtol=0, atol=0.01 * weight
    )
    no_geoms = [k for k, n in enumerate(robot.BODY_NAMES) if n not in sim.contact_body_names]
    assert torch.all(force[:, no_geoms] == 0.0)
    torch.testing.assert_close(force[:, feet], sim.foot_contact_force_w, rtol=0, atol=0)


def test_unknown_sensor_lists_names(sim):
    with pytest.raises(ValueError, match="imu_pelvis_gyro"):
        sim.sensor("no_such_sensor")


# --------------------------------------------------------------------------------- resets
def test_partial_reset_touches_only_reset_worlds(sim):
    """Reset of worlds {1, 3} leaves worlds {0, 2} bit-for-bit on their own trajectory."""
    gen = torch.Generator().manual_seed(2)
    targets = _default_targets() + 0.1 * torch.randn(20, N, robot.NUM_JOINTS, generator=gen)

    _fresh(sim)
    _roll(sim, targets[:10])
    before = {k: getattr(sim, k).clone() for k in ("qpos", "qvel", "body_pos_w")}
    fz_before = sim.foot_contact_force_w.clone()
    new_qpos, new_qvel = default_state(2, root_height=robot.DEFAULT_ROOT_HEIGHT + 0.05)
    new_qvel[:, 0] = 0.3
    sim.reset(_ids(1, 3), new_qpos, new_qvel)
    keep = _ids(0, 2)
    for k, v in before.items():
        assert torch.equal(getattr(sim, k)[keep], v[keep]), k
    assert torch.equal(sim.foot_contact_force_w[keep], fz_before[keep])
    assert torch.equal(sim.qpos[_ids(1, 3)], new_qpos)
    assert torch.equal(sim.qvel[_ids(1, 3)], new_qvel)
    with_reset = _roll(sim, targets[10:])

    _fresh(sim)
    _roll(sim, targets[:10])
    without_reset = _roll(sim, targets[10:])
    torch.testing.assert_close(with_reset[:, keep], without_reset[:, keep], rtol=0, atol=1e-6)
    assert (with_reset[:, 1] - without_reset[:, 1]).abs().max() > 1e-2


def test_set_qvel_pushes(sim):
    _fresh(sim)
    qvel = sim.qvel[_ids(2)].clone()
    qvel[:, 1] = 0.5  # 0.5 m/s sideways push of the root
    sim.set_qvel(_ids(2), qvel)
    assert torch.equal(sim.qvel[2], qvel[0])
    assert sim.body_lin_vel_w[2, 0, 1] == pytest.approx(0.5, abs=1e-5)
    assert sim.body_lin_vel_w[[0, 1, 3], 0].abs().max() < 1e-6
    sim.step(_default_targets())
    assert sim.qpos[2, 1] > 0.005 and sim.qpos[[0, 1, 3], 1].abs().max() < 1e-4


def test_set_body_force_is_held_until_set_again_and_cleared_by_a_reset(sim, model):
    """500 N sideways on world 2's pelvis, held for two control steps: its state equals C
    MuJoCo's with that ``xfrc_applied`` (the others' without); a reset of world 2 clears it."""
    _fresh(sim)
    qpos0, qvel0 = sim.qpos.clone(), sim.qvel.clone()
    force = torch.zeros(N, robot.NUM_BODIES, 3)
    force[2, 0, 1] = 500.0
    sim.set_body_force(force)
    for _ in range(2):
        sim.step(_default_targets())
    ref_model = _c_model(model)
    pelvis = mujoco.mj_name2id(ref_model, mujoco.mjtObj.mjOBJ_BODY, robot.BODY_NAMES[0])
    tol = 1e-6 if sim.backend == "mujoco" else 2e-3
    for w in (1, 2):
        d = mujoco.MjData(ref_model)
        d.qpos[:], d.qvel[:] = qpos0[w].double().numpy(), qvel0[w].double().numpy()
        d.ctrl[_act_ids(ref_model)] = np.array(robot.DEFAULT_JOINT_POS)
        d.xfrc_applied[pelvis, 1] = 500.0 if w == 2 else 0.0
        for _ in range(2 * DECIMATION):
            mujoco.mj_step(ref_model, d)
        np.testing.assert_allclose(sim.qvel[w].double().numpy(), d.qvel, atol=tol)
    assert float(sim.qvel[2, 1]) > 0.3  # it moved (the unforced ones stand)
    sim.reset(_ids(2), qpos0[2:3], qvel0[2:3])  # the force is still set; the reset clears it
    sim.step(_default_targets())
    d = mujoco.MjData(ref_model)
    d.qpos[:], d.qvel[:] = qpos0[2].double().numpy(), qvel0[2].double().numpy()
    d.ctrl[_act_ids(ref_model)] = np.array(robot.DEFAULT_JOINT_POS)
    for _ in range(DECIMATION):
        mujoco.mj_step(ref_model, d)
    np.testing.assert_allclose(sim.qvel[2].double().numpy(), d.qvel, atol=tol)
    sim.set_body_force(torch.zeros(N, robot.NUM_BODIES, 3))
    with pytest.raises(ValueError, match="force_w"):
        sim.set_body_force(torch.zeros(N, robot.NUM_BODIES))


# --------------------------------------------------------------------------------- parity
def test_mujoco_mjwarp_parity(sim, model):
    """mjwarp (float32) tracks C MuJoCo from the same state under the same actions.

    Both run the G1 with gains x8 from the default stance, 25 control steps (100 physics steps)
    of random targets (default + 0.1 rad noise); every world stays within PARITY_QPOS_TOL =
    1e-3 (measured: 1.4e-4), except at most one that leaves it by a contact flip
    (tests/physics_parity.py).
    """
    if sim.backend != "mjwarp":
        pytest.skip("runs once, on the mjwarp fixture")
    gen = torch.Generator().manual_seed(3)
    targets = _default_targets() + 0.1 * torch.randn(PARITY_STEPS, N, 29, generator=gen)
    _fresh(sim)
    warp_traj = _roll(sim, targets)
    ref = make_sim("mujoco", model, N, decimation=DECIMATION)
    _fresh(ref)
    c_traj = _roll(ref, targets)
    assert_parity(warp_traj, c_traj, PARITY_QPOS_TOL, PARITY_CALM, max_flips=1)
    assert (c_traj[-1] - c_traj[0]).abs().max() > 1e-2  # the robot did move


def _stiff_rollouts(model, targets, warp_gain: float = 1.0):
    """16 worlds (mjwarp on the CPU, C MuJoCo) under ``targets [T, 16, 29]`` from the stiff
    stance; ``warp_gain`` scales the mjwarp gains on top (a fault to detect)."""
    n = targets.shape[1]
    out = []
    for backend, gain in (("mjwarp", STIFF * warp_gain), ("mujoco", STIFF)):
        s = make_sim(backend, model, n, device="cpu", decimation=DECIMATION)
        ids = torch.arange(n)
        s.set_actuator_gains(ids, gain * s.default_kp.repeat(n, 1), gain * s.default_kd.repeat(n, 1))
        s.reset(ids, *default_state(n))
        out.append(_roll(s, targets))
    return out


def test_parity_rules_keep_a_contact_flip_and_catch_a_gain_fault(model):
    """The GPU parity case (16 worlds, seed 0, 15 steps) on the warp CPU device: with mujoco
    4.2 one world's foot contacts flip at float32 precision (its error jumps from 3e-5 to 9e-2
    in one step); the rules accept that and nothing else. mjwarp gains off by 2% move every
    world from the first steps: drifts, caught."""
    gen = torch.Generator().manual_seed(0)
    targets = _default_targets()[:1] + 0.1 * torch.randn(15, 16, 29, generator=gen)
    warp, c = _stiff_rollouts(model, targets)
    verdict = judge(warp, c, PARITY_QPOS_TOL, PARITY_CALM)
    assert not verdict.drifts and len(verdict.flips) <= 2, verdict.describe()
    assert verdict.worst_kept < 3e-4, verdict.describe()
    faulty, c = _stiff_rollouts(model, targets, warp_gain=1.02)
    bad = judge(faulty, c, PARITY_QPOS_TOL, PARITY_CALM)
    assert len(bad.drifts) + len(bad.flips) > 2, bad.describe()


# --------------------------------------------------------------------------------- randomisation
def _check_against_c(sim, model, edit, world: int, steps: int = 15):
    """World ``world`` follows C MuJoCo on a model edited by ``edit``; the others follow the
    unedited model. Returns (sim trajectory [T, N, 36], edited C trajectory, default C one)."""
    gen = torch.Generator().manual_seed(4)
    targets = _default_targets()[0] + 0.1 * torch.randn(steps, 29, generator=gen)
    traj = _roll(sim, targets[:, None].expand(steps, N, 29).contiguous())
    qpos, qvel = default_state(1)
    m_default = _c_model(model)
    m_edit = _c_model(model)
    edit(m_edit)
    c_default = _c_rollout(m_default, qpos[0].double(), qvel[0].double(), targets.double().numpy())
    c_edit = _c_rollout(m_edit, qpos[0].double(), qvel[0].double(), targets.double().numpy())
    # mujoco: the sim's gains and read-outs pass through float32 (~1e-7 differences)
    tol = 1e-6 if sim.backend == "mujoco" else PARITY_QPOS_TOL
    for w in range(N):
        ref = c_edit if w == world else c_default
        np.testing.assert_allclose(traj[:, w].double().numpy(), ref, atol=tol, err_msg=f"world {w}")
    assert np.abs(c_edit - c_default).max() > 10 * tol  # the edit changes the physics
    return traj


def test_set_body_mass(sim, model):
    """A 10 kg heavier torso in world 1: its own dynamics, and its feet carry the extra weight."""
    _fresh(sim)
    torso = robot.BODY_NAMES.index(robot.TORSO_BODY_NAME)
    mass = sim.default_body_mass.clone()
    mass[torso] += 10.0
    sim.set_body_mass(_ids(1), mass[None])

    def edit(m):
        # the documented semantics: mass and subtree masses change, inertia stays
        b = model.body(robot.TORSO_BODY_NAME).id
        m.body_mass[b] += 10.0
        while True:
            m.body_subtreemass[b] += 10.0
            if b == 0:
                break
            b = m.body_parentid[b]

    _check_against_c(sim, model, edit, world=1)
    sim.reset(ALL, *default_state(N))
    fz = torch.zeros(N)
    for k in range(100):  # settle 1 s, then average the vertical foot force over 1 s
        sim.step(_default_targets())
        if k >= 50:
            fz += sim.foot_contact_force_w[..., 2].sum(dim=1) / 50
    assert float(fz[1] - fz[0]) == pytest.approx(10.0 * 9.81, rel=0.03)


def test_set_body_com(sim, model):
    _fresh(sim)
    pelvis = robot.BODY_NAMES.index("pelvis")
    com = sim.default_body_com_b.clone()
    com[pelvis, 0] += 0.05
    sim.set_body_com(_ids(2), com[None])

    def edit(m):
        m.body_ipos[model.body("pelvis").id, 0] += 0.05

    _check_against_c(sim, model, edit, world=2)


def test_set_actuator_gains(sim, model):
    _fresh(sim)
    kp = STIFF * sim.default_kp.clone() * 0.5
    kd = STIFF * sim.default_kd.clone() * 2.0
    sim.set_actuator_gains(_ids(3), kp[None], kd[None])

    def edit(m):
        m.actuator_gainprm[:, 0] *= 0.5
        m.actuator_biasprm[:, 1] *= 0.5
        m.actuator_biasprm[:, 2] *= 2.0

    _check_against_c(sim, model, edit, world=3)


def test_set_friction(sim, model):
    """Near-frictionless ground in world 0 under a sideways push: the feet slide."""
    _fresh(sim)
    sim.set_friction(_ids(0), torch.tensor([0.02]))
    qvel = torch.zeros(N, 35)
    qvel[:, 1] = 0.4
    sim.set_qvel(ALL, qvel)
    foot = robot.BODY_NAMES.index(robot.FEET_BODY_NAMES[0])
    y0 = sim.body_pos_w[:, foot, 1].clone()
    for _ in range(10):
        sim.step(_default_targets())
    slide = (sim.body_pos_w[:, foot, 1] - y0).abs()
    assert slide[0] > 0.04 and slide[0] > 4 * slide[1:].max(), slide  # measured 0.072 vs 0.007
    torch.testing.assert_close(sim.qpos[2], sim.qpos[1], rtol=0, atol=1e-6)


def test_set_friction_matches_c(sim, model):
    _fresh(sim)
    sim.set_friction(_ids(1), torch.tensor([0.3]))

    def edit(m):
        m.geom_friction[:, 0] = 0.3

    # slip at friction 0.3 is sensitive to float32 rounding: 10 steps (measured 15 steps: 1.7e-2)
    _check_against_c(sim, model, edit, world=1, steps=10)


def test_mask_selection_equals_ids(sim):
    """Reset, pushes and every setter given a bool mask [N] and values [N, ...] change exactly
    what the index form changes; the unselected rows' values (NaN here) are ignored."""
    sel = _ids(1, 3)
    mask = torch.zeros(N, dtype=torch.bool)
    mask[sel] = True
    gen = torch.Generator().manual_seed(5)
    qpos, qvel = default_state(N, root_height=robot.DEFAULT_ROOT_HEIGHT + 0.02)
    qvel[:, 6:] = 0.1 * torch.randn(N, 29, generator=gen)
    push = sim.qvel.clone()
    push[:, 0] = 0.4
    friction = 0.3 + torch.rand(N, generator=gen)
    mass = sim.default_body_mass * (0.8 + 0.4 * torch.rand(N, robot.NUM_BODIES, generator=gen))
    com = sim.default_body_com_b + 0.01 * torch.randn(N, robot.NUM_BODIES, 3, generator=gen)
    kp = sim.default_kp * (1.0 + torch.rand(N, 29, generator=gen))
    kd = sim.default_kd * (1.0 + torch.rand(N, 29, generator=gen))

    def nan_elsewhere(x: torch.Tensor) -> torch.Tensor:
        x = x.clone()
        x[~mask] = float("nan")
        return x

    def apply(by_mask: bool) -> dict[str, torch.Tensor]:
        _fresh(sim)
        _roll(sim, _default_targets().expand(3, -1, -1))
        pick = (lambda x: nan_elsewhere(x)) if by_mask else (lambda x: x[sel])
        where = mask if by_mask else sel
        sim.set_friction(where, pick(friction))
        sim.set_body_mass(where, pick(mass))
        sim.set_body_com(where, pick(com))
        sim.set_actuator_gains(where, pick(kp), pick(kd))
        sim.reset(where, pick(qpos), pick(qvel))
        sim.set_qvel(where, pick(push.clone()))
        out = {k: sim._model_field(k).clone() for k in ("geom_friction", "body_mass",
               "body_subtreemass", "body_ipos", "actuator_gainprm", "actuator_biasprm")}  # fmt: skip
        out.update({k: getattr(sim, k).clone() for k in ("qpos", "qvel", "body_lin_vel_w")})
        out["foot_force"] = sim.foot_contact_force_w.clone()
        sim.step(_default_targets())
        out["qpos_after"] = sim.qpos.clone()
        return out

    by_ids, by_mask = apply(False), apply(True)
    for k, v in by_ids.items():
        torch.testing.assert_close(by_mask[k], v, rtol=0, atol=0, msg=k)
    assert by_ids["qvel"][1, 0] == pytest.approx(0.4) and by_ids["qvel"][0, 0] != 0.4
    assert torch.all(by_ids["foot_force"][sel] == 0.0)


# --------------------------------------------------------------------------------- bad input
def test_bad_inputs_raise(sim):
    _fresh(sim)
    with pytest.raises(ValueError, match=r"shape \(4, 28\)"):
        sim.step(torch.zeros(N, 28))
    with pytest.raises(TypeError, match="float32"):
        sim.step(torch.zeros(N, 29, dtype=torch.float64))
    with pytest.raises(ValueError, match="meta"):
        sim.step(torch.zeros(N, 29, device="meta"))
    with pytest.raises(TypeError, match="torch.Tensor"):
        sim.step(np.zeros((N, 29), dtype=np.float32))
    qpos, qvel = default_state(1)
    with pytest.raises(ValueError, match="out of range"):
        sim.reset(_ids(N), qpos, qvel)
    with pytest.raises(ValueError, match="out of range"):
        sim.reset(_ids(-1), qpos, qvel)
    with pytest.raises(TypeError, match="torch.long"):
        sim.reset(torch.tensor([0], dtype=torch.int32), qpos, qvel)
    with pytest.raises(ValueError, match="duplicates"):
        sim.reset(_ids(0, 0), qpos.repeat(2, 1), qvel.repeat(2, 1))
    with pytest.raises(ValueError, match=r"qvel has shape \(1, 36\)"):
        sim.reset(_ids(0), qpos, torch.zeros(1, 36))
    with pytest.raises(ValueError, match="mass"):
        sim.set_body_mass(_ids(0), torch.zeros(1, robot.NUM_BODIES))
    with pytest.raises(ValueError, match="friction"):
        sim.set_friction(_ids(0), torch.tensor([-1.0]))
    with pytest.raises(ValueError, match=r"world mask must have shape \[4\]"):
        sim.reset(torch.ones(N + 1, dtype=torch.bool), *default_state(N + 1))
    with pytest.raises(ValueError, match=r"qpos has shape \(1, 36\), expected \[4, 36\]"):
        sim.reset(torch.ones(N, dtype=torch.bool), qpos, qvel)  # a mask takes [N] rows
    mask = torch.zeros(N, dtype=torch.bool)
    mask[1] = True
    with pytest.raises(ValueError, match="friction"):  # checked on the CPU by default
        sim.set_friction(mask, torch.tensor([1.0, -1.0, 1.0, 1.0]))


def test_index_check_memo_sees_in_place_changes(sim):
    """An index tensor that passed is not re-read when passed again unchanged, but a change made
    to it in place (its version counter moves) is checked again."""
    _fresh(sim)
    ids = _ids(1, 2)
    sim.set_friction(ids, torch.ones(2))
    sim.set_friction(ids, torch.ones(2))  # the same, unmodified tensor: accepted
    ids[1] = N  # now out of range
    with pytest.raises(ValueError, match="out of range"):
        sim.set_friction(ids, torch.ones(2))
    ids[1] = 1  # now a duplicate
    with pytest.raises(ValueError, match="duplicates"):
        sim.set_friction(ids, torch.ones(2))
