"""The G1 stands on a flat floor in DEFAULT_JOINT_POS, held by its position servos (C MuJoCo).

The servo gains alone cannot keep the robot upright: the two ankles give 2 x 28.5 N m/rad of
stiffness against a gravity toppling stiffness of about m g h = 33.3 * 9.81 * 0.67 = 220 N m/rad,
so an open-loop pose target falls over in about 1.5 s (any real G1 needs a balance controller
too). The test therefore adds what a standing controller adds to the targets: the static joint
torques of the pose as a feed-forward offset (tau / kp) and a small balance feedback (centre of
mass over the feet via the ankles, pelvis upright via the hips). The servos then hold the pose.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pgmt import robot

_GRAVITY = 9.81


def _scene() -> tuple[mujoco.MjModel, mujoco.MjData]:
    spec = robot.load_g1_spec()
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0, 0, 0.05],
        contype=1,
        conaffinity=2,
    )
    model = spec.compile()
    return model, mujoco.MjData(model)


def _place_in_default_pose(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Default pose, upright, soles (foot sites) touching z = 0."""
    mujoco.mj_resetData(model, data)
    data.qpos[3] = 1.0
    data.qpos[7:] = robot.DEFAULT_JOINT_POS
    mujoco.mj_kinematics(model, data)
    sole_z = min(data.site(s).xpos[2] for s in robot.FOOT_SITE_NAMES)
    data.qpos[2] -= sole_z
    mujoco.mj_forward(model, data)


def _static_joint_torque(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Joint torques [29] (N m) holding the default pose, each foot carrying half the weight
    with its centre of pressure under the centre of mass (double support, symmetric)."""
    _place_in_default_pose(model, data)
    weight = model.body_subtreemass[1] * _GRAVITY
    com_w = data.subtree_com[1]
    tau = data.qfrc_bias.copy()  # gravity only (qvel = 0)
    for body, site in zip(robot.FEET_BODY_NAMES, robot.FOOT_SITE_NAMES, strict=True):
        cop_w = np.array([com_w[0], data.site(site).xpos[1], data.site(site).xpos[2]])
        jacp = np.zeros((3, model.nv))
        mujoco.mj_jac(model, data, jacp, None, cop_w, model.body(body).id)
        tau -= jacp.T @ np.array([0.0, 0.0, weight / 2])
    # the floating base needs no force: the assumed contact forces balance gravity
    assert np.abs(tau[:3]).max() < 1e-6 and np.abs(tau[3:6]).max() < 0.1
    return tau[6:]


def _pitch_w(quat_wxyz: np.ndarray) -> float:
    """Forward tilt (rad) of a body's z axis about world y."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat_wxyz)
    mat = mat.reshape(3, 3)
    return float(np.arctan2(mat[0, 2], mat[2, 2]))


def _stand(model: mujoco.MjModel, data: mujoco.MjData, seconds: float) -> dict[str, float]:
    """Hold the default pose for ``seconds``; returns the worst deviations seen."""
    j = robot.JOINT_NAMES.index
    ankle_pitch = [j("left_ankle_pitch_joint"), j("right_ankle_pitch_joint")]
    ankle_roll = [j("left_ankle_roll_joint"), j("right_ankle_roll_joint")]
    hip_pitch = [j("left_hip_pitch_joint"), j("right_hip_pitch_joint")]
    k_com, d_com = 20.0, 3.0  # rad/m, rad s/m
    k_pelvis, d_pelvis = 3.0, 0.3  # rad/rad, rad s/rad
    feed_forward = _static_joint_torque(model, data) / robot.KP
    _place_in_default_pose(model, data)
    pelvis = model.body("pelvis").id
    worst = {"tilt": 0.0, "height_dev": 0.0}
    for _ in range(round(seconds / model.opt.timestep)):
        mujoco.mj_subtreeVel(model, data)
        feet_mid_w = 0.5 * sum(data.site(s).xpos for s in robot.FOOT_SITE_NAMES)
        com_err_w = data.subtree_com[1] - feet_mid_w
        com_vel_w = data.subtree_linvel[1]
        target = robot.DEFAULT_JOINT_POS + feed_forward
        target[ankle_pitch] += k_com * com_err_w[0] + d_com * com_vel_w[0]
        target[ankle_roll] -= k_com * com_err_w[1] + d_com * com_vel_w[1]
        target[hip_pitch] += k_pelvis * _pitch_w(data.xquat[pelvis]) + d_pelvis * data.qvel[4]
        data.ctrl[:] = target
        mujoco.mj_step(model, data)
        up_z = data.xmat[pelvis].reshape(3, 3)[2, 2]
        worst["tilt"] = max(worst["tilt"], float(np.arccos(np.clip(up_z, -1, 1))))
        worst["height_dev"] = max(
            worst["height_dev"], abs(data.qpos[2] - robot.DEFAULT_ROOT_HEIGHT)
        )
    return worst


@pytest.fixture(scope="module")
def stood() -> tuple[mujoco.MjModel, mujoco.MjData, dict[str, float]]:
    model, data = _scene()
    worst = _stand(model, data, seconds=5.0)
    return model, data, worst


def test_servos_hold_default_pose_for_5s(stood):
    model, data, worst = stood
    assert data.time == pytest.approx(5.0)
    assert worst["tilt"] < 0.05  # rad: never close to falling
    assert worst["height_dev"] < 0.01  # m
    assert np.abs(data.qpos[7:] - robot.DEFAULT_JOINT_POS).max() < 0.03  # rad
    assert np.abs(data.qvel).max() < 0.05
    # only the soles touch the floor
    foot_ids = {model.body(n).id for n in robot.FEET_BODY_NAMES}
    touching = {model.geom_bodyid[data.contact.geom[i]].max() for i in range(data.ncon)}
    assert touching == foot_ids


def test_settled_height_is_the_default_root_height(stood):
    _, data, _ = stood
    # DEFAULT_ROOT_HEIGHT is this measured value (rounded to 1 mm) ...
    assert data.qpos[2] == pytest.approx(robot.DEFAULT_ROOT_HEIGHT, abs=1.5e-3)
    # ... and a real G1 in this knees-bent pose stands with its pelvis about 0.76 m high
    # (mjlab g1_constants.py KNEES_BENT_KEYFRAME spawns at z = 0.76 for these joint angles).
    assert 0.74 < robot.DEFAULT_ROOT_HEIGHT < 0.78


def test_default_root_height_equals_pose_kinematics():
    model, data = _scene()
    _place_in_default_pose(model, data)  # soles exactly on z = 0
    assert data.qpos[2] == pytest.approx(robot.DEFAULT_ROOT_HEIGHT, abs=1.5e-3)
    # the lowest point of every sole capsule is at the foot site's height
    for foot in robot.FEET_BODY_NAMES:
        body_id = model.body(foot).id
        lows = [
            data.geom_xpos[g][2] - model.geom_size[g][0]
            for g in range(model.ngeom)
            if model.geom_bodyid[g] == body_id and model.geom_contype[g]
        ]
        assert min(lows) == pytest.approx(0.0, abs=2e-3)


def test_foot_sensors_carry_the_weight(stood):
    model, data, _ = stood
    weight = model.body_subtreemass[1] * _GRAVITY
    touch = [data.sensor(f"{side}_foot_touch").data[0] for side in ("left", "right")]
    assert sum(touch) == pytest.approx(weight, rel=0.02)
    assert touch[0] == pytest.approx(touch[1], rel=0.1)  # symmetric stance
    contact = [data.sensor(f"{side}_foot_contact").data for side in ("left", "right")]
    for c in contact:
        assert c[0] >= 1  # number of contacts
    # net force the feet exert on the floor: straight down, summing to the weight
    net = contact[0][1:] + contact[1][1:]
    assert net[2] == pytest.approx(-weight, rel=0.02)
    assert np.abs(net[:2]).max() < 0.02 * weight
    # the same as the per-contact forces summed by hand (world axes, force on the foot)
    on_feet = np.zeros(3)
    foot_ids = {model.body(n).id for n in robot.FEET_BODY_NAMES}
    for i in range(data.ncon):
        c = data.contact[i]
        f_c = np.zeros(6)
        mujoco.mj_contactForce(model, data, i, f_c)
        f_w = c.frame.reshape(3, 3).T @ f_c[:3]  # force of geom1 on geom2
        on_feet += f_w if model.geom_bodyid[c.geom2] in foot_ids else -f_w
    np.testing.assert_allclose(-net, on_feet, rtol=1e-6, atol=1e-6)


def test_imu_sensors_at_rest(stood):
    _, data, _ = stood
    for imu in ("imu_pelvis", "imu_torso"):
        assert np.abs(data.sensor(f"{imu}_gyro").data).max() < 0.05
        assert np.abs(data.sensor(f"{imu}_linvel").data).max() < 0.02
        # accelerometer at rest reads +g along the (nearly vertical) site z axis
        acc = data.sensor(f"{imu}_acc").data
        assert acc[2] == pytest.approx(_GRAVITY, rel=0.02)
        quat = data.sensor(f"{imu}_quat").data
        assert abs(quat[0]) > 0.99  # upright


def test_open_loop_targets_are_not_enough():
    """Documents the physics of the docstring: without balance feedback the robot falls."""
    model, data = _scene()
    _place_in_default_pose(model, data)
    data.ctrl[:] = robot.DEFAULT_JOINT_POS
    for _ in range(round(3.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert data.qpos[2] < 0.5
