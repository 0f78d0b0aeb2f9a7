"""Scene composition, `make_sim` dispatch and configuration of `pgmt.sim` (mujoco backend)."""

from __future__ import annotations

import mujoco
import pytest
import torch

from pgmt import robot
from pgmt.sim import (
    FOOT_FORCE_SENSOR_NAMES,
    SimConfig,
    build_scene,
    default_state,
    make_sim,
    make_sim_from_config,
)
from pgmt.sim.scene import (
    BODY_FORCE_SENSOR_PREFIX,
    FLOOR_GEOM_NAME,
    add_floor,
    add_foot_force_sensors,
)


class BoxTerrain:
    """A stand-in terrain: one static 0.1 m high box under the robot, ground collision bits."""

    def add_to_spec(self, spec: mujoco.MjSpec) -> None:
        spec.worldbody.add_geom(
            name="test_box",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[2.0, 2.0, 0.05],
            pos=[0.0, 0.0, 0.05],
            contype=1,
            conaffinity=2,
        )


def test_flat_scene_has_floor_and_foot_sensors():
    model = build_scene()
    floor = model.geom(FLOOR_GEOM_NAME)
    assert floor.type[0] == mujoco.mjtGeom.mjGEOM_PLANE
    assert (floor.contype[0], floor.conaffinity[0]) == (1, 2)
    assert floor.friction[0] == 1.0
    for name in FOOT_FORCE_SENSOR_NAMES:
        assert model.sensor(name).dim[0] == 3
    assert model.opt.timestep == pytest.approx(0.005)
    assert (model.nq, model.nv, model.nu) == (36, 35, 29)
    # one body force sensor per non-foot robot body with a collision geom, none on the others
    collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    for name in robot.BODY_NAMES:
        has_geom = bool(collides[model.geom_bodyid == model.body(name).id].any())
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, BODY_FORCE_SENSOR_PREFIX + name)
        assert (sid >= 0) == (has_geom and name not in robot.FEET_BODY_NAMES), name


def test_terrain_seam_replaces_floor():
    model = build_scene(BoxTerrain())
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM_NAME) == -1
    sim = make_sim("mujoco", model, 1)
    qpos, qvel = default_state(1, root_height=robot.DEFAULT_ROOT_HEIGHT + 0.1)
    sim.reset(torch.tensor([0]), qpos, qvel)
    gain = 8.0  # stiff enough to stand (see test_sim_backends)
    sim.set_actuator_gains(
        torch.tensor([0]), gain * sim.default_kp[None], gain * sim.default_kd[None]
    )
    for _ in range(50):
        sim.step(qpos[:, 7:])
    # standing on the box top (z = 0.1), not fallen through to z = 0
    assert float(sim.qpos[0, 2]) == pytest.approx(robot.DEFAULT_ROOT_HEIGHT + 0.1, abs=0.03)


def test_bad_terrain_type():
    with pytest.raises(TypeError, match="add_to_spec"):
        build_scene(terrain="stairs")


def test_make_sim_errors():
    model = build_scene()
    with pytest.raises(ValueError, match=r"unknown sim backend 'physx'.*'mujoco', 'mjwarp'"):
        make_sim("physx", model, 2)
    with pytest.raises(ValueError, match="nthreads"):
        make_sim("mujoco", model, 2, nthreads=2)
    with pytest.raises(ValueError, match="CPU only"):
        make_sim("mujoco", model, 2, device="cuda")
    with pytest.raises(ValueError, match="num_worlds"):
        make_sim("mujoco", model, 0)
    with pytest.raises(ValueError, match="build_scene"):
        make_sim("mujoco", robot.load_g1_model(), 2)  # no foot force sensors
    spec = robot.load_g1_spec()
    add_floor(spec)
    add_foot_force_sensors(spec)
    with pytest.raises(ValueError, match="pgmt_contact_pelvis"):
        make_sim("mujoco", spec.compile(), 2)  # no body force sensors


def test_config_builds_sim():
    cfg = SimConfig(backend="mujoco", num_worlds=3, decimation=2, nthread=1)
    sim = make_sim_from_config(cfg, build_scene())
    assert (sim.backend, sim.num_worlds, sim.decimation, sim.nthread) == ("mujoco", 3, 2, 1)
    assert sim.physics_dt == pytest.approx(0.005)
    assert sim.control_dt == pytest.approx(0.010)
    assert sim.default_kp.shape == (29,) and sim.default_body_com_b.shape == (robot.NUM_BODIES, 3)
    torch.testing.assert_close(
        sim.default_kp, torch.tensor(robot.KP.tolist(), dtype=torch.float32), rtol=1e-6, atol=0
    )
    torch.testing.assert_close(
        sim.default_kd, torch.tensor(robot.KD.tolist(), dtype=torch.float32), rtol=1e-6, atol=0
    )
