"""The G1 MJCF against the official Unitree numbers and against pgmt.robot's arrays.

Reference numbers below are transcribed from Unitree's official 29-DoF rev 1.0 description,
unitreerobotics/unitree_ros ``robots/g1_description/g1_29dof_rev_1_0.xml`` (identical to
mujocolab/mjlab ``src/mjlab/asset_zoo/robots/unitree_g1/xmls/g1.xml``), not read from our file.
Motor data: mujocolab/mjlab ``src/mjlab/asset_zoo/robots/unitree_g1/g1_constants.py``.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

import pgmt
from pgmt import robot
from pgmt.robot import g1 as g1_module

# name: (parent-relative pos, parent-relative quat wxyz, mass kg, COM pos, principal inertia)
# Source: unitree_ros robots/g1_description/g1_29dof_rev_1_0.xml (<body pos quat>, <inertial>).
OFFICIAL_BODIES: dict[str, tuple] = {
    "pelvis": (None, (1, 0, 0, 0), 3.813, (0, 0, -0.07605), (0.010549, 0.0093089, 0.0079184)),
    "left_hip_pitch_link": (
        (0, 0.064452, -0.1027),
        (1, 0, 0, 0),
        1.35,
        (0.002741, 0.047791, -0.02606),
        (0.00181517, 0.00153422, 0.00116212),
    ),
    "left_hip_roll_link": (
        (0, 0.052, -0.030465),
        (0.996179, 0, -0.0873386, 0),
        1.52,
        (0.029812, -0.001045, -0.087934),
        (0.00254986, 0.00241169, 0.00148755),
    ),
    "left_hip_yaw_link": (
        (0.025001, 0, -0.12412),
        (1, 0, 0, 0),
        1.702,
        (-0.057709, -0.010981, -0.15078),
        (0.00776166, 0.00717575, 0.00160139),
    ),
    "left_knee_link": (
        (-0.078273, 0.0021489, -0.17734),
        (0.996179, 0, 0.0873386, 0),
        1.932,
        (0.005457, 0.003964, -0.12074),
        (0.0113804, 0.0112778, 0.00146458),
    ),
    "left_ankle_pitch_link": (
        (0, -9.4445e-05, -0.30001),
        (1, 0, 0, 0),
        0.074,
        (-0.007269, 0, 0.011137),
        (1.89e-05, 1.40805e-05, 6.9195e-06),
    ),
    "left_ankle_roll_link": (
        (0, 0, -0.017558),
        (1, 0, 0, 0),
        0.608,
        (0.026505, 0, -0.016425),
        (0.00167218, 0.0016161, 0.000217621),
    ),
    "right_hip_pitch_link": (
        (0, -0.064452, -0.1027),
        (1, 0, 0, 0),
        1.35,
        (0.002741, -0.047791, -0.02606),
        (0.00181517, 0.00153422, 0.00116212),
    ),
    "right_hip_roll_link": (
        (0, -0.052, -0.030465),
        (0.996179, 0, -0.0873386, 0),
        1.52,
        (0.029812, 0.001045, -0.087934),
        (0.00254986, 0.00241169, 0.00148755),
    ),
    "right_hip_yaw_link": (
        (0.025001, 0, -0.12412),
        (1, 0, 0, 0),
        1.702,
        (-0.057709, 0.010981, -0.15078),
        (0.00776166, 0.00717575, 0.00160139),
    ),
    "right_knee_link": (
        (-0.078273, -0.0021489, -0.17734),
        (0.996179, 0, 0.0873386, 0),
        1.932,
        (0.005457, -0.003964, -0.12074),
        (0.011374, 0.0112843, 0.00146452),
    ),
    "right_ankle_pitch_link": (
        (0, 9.4445e-05, -0.30001),
        (1, 0, 0, 0),
        0.074,
        (-0.007269, 0, 0.011137),
        (1.89e-05, 1.40805e-05, 6.9195e-06),
    ),
    "right_ankle_roll_link": (
        (0, 0, -0.017558),
        (1, 0, 0, 0),
        0.608,
        (0.026505, 0, -0.016425),
        (0.00167218, 0.0016161, 0.000217621),
    ),
    "waist_yaw_link": (
        (0, 0, 0),
        (1, 0, 0, 0),
        0.214,
        (0.003494, 0.000233, 0.018034),
        (0.000163531, 0.000107714, 0.000102205),
    ),
    "waist_roll_link": (
        (-0.0039635, 0, 0.044),
        (1, 0, 0, 0),
        0.086,
        (0, 2.3e-05, 0),
        (8.245e-06, 7.079e-06, 6.339e-06),
    ),
    "torso_link": (
        (0, 0, 0),
        (1, 0, 0, 0),
        7.818,
        (0.00203158, 0.000339683, 0.184568),
        (0.121847, 0.109825, 0.0273735),
    ),
    "left_shoulder_pitch_link": (
        (0.0039563, 0.10022, 0.24778),
        (0.990264, 0.139201, 1.38722e-05, -9.86868e-05),
        0.718,
        (0, 0.035892, -0.011628),
        (0.000465864, 0.000432842, 0.000406394),
    ),
    "left_shoulder_roll_link": (
        (0, 0.038, -0.013831),
        (0.990268, -0.139172, 0, 0),
        0.643,
        (-0.000227, 0.00727, -0.063243),
        (0.000691311, 0.000618011, 0.000388977),
    ),
    "left_shoulder_yaw_link": (
        (0, 0.00624, -0.1032),
        (1, 0, 0, 0),
        0.734,
        (0.010773, -0.002949, -0.072009),
        (0.00106187, 0.00103217, 0.000400661),
    ),
    "left_elbow_link": (
        (0.015783, 0, -0.080518),
        (1, 0, 0, 0),
        0.6,
        (0.064956, 0.004454, -0.010062),
        (0.000443035, 0.000421612, 0.000259353),
    ),
    "left_wrist_roll_link": (
        (0.1, 0.00188791, -0.01),
        (1, 0, 0, 0),
        0.085445,
        (0.0171394, 0.000537591, 4.8864e-07),
        (5.48211e-05, 4.96646e-05, 3.57798e-05),
    ),
    "left_wrist_pitch_link": (
        (0.038, 0, 0),
        (1, 0, 0, 0),
        0.48405,
        (0.0229999, -0.00111685, -0.00111658),
        (0.000430353, 0.000429873, 0.000164648),
    ),
    "left_wrist_yaw_link": (
        (0.046, 0, 0),
        (1, 0, 0, 0),
        0.254576,
        (0.0708244, 0.000191745, 0.00161742),
        (0.000646113, 0.000559993, 0.000147566),
    ),
    "right_shoulder_pitch_link": (
        (0.0039563, -0.10021, 0.24778),
        (0.990264, -0.139201, 1.38722e-05, 9.86868e-05),
        0.718,
        (0, -0.035892, -0.011628),
        (0.000465864, 0.000432842, 0.000406394),
    ),
    "right_shoulder_roll_link": (
        (0, -0.038, -0.013831),
        (0.990268, 0.139172, 0, 0),
        0.643,
        (-0.000227, -0.00727, -0.063243),
        (0.000691311, 0.000618011, 0.000388977),
    ),
    "right_shoulder_yaw_link": (
        (0, -0.00624, -0.1032),
        (1, 0, 0, 0),
        0.734,
        (0.010773, 0.002949, -0.072009),
        (0.00106187, 0.00103217, 0.000400661),
    ),
    "right_elbow_link": (
        (0.015783, 0, -0.080518),
        (1, 0, 0, 0),
        0.6,
        (0.064956, -0.004454, -0.010062),
        (0.000443035, 0.000421612, 0.000259353),
    ),
    "right_wrist_roll_link": (
        (0.1, -0.00188791, -0.01),
        (1, 0, 0, 0),
        0.085445,
        (0.0171394, -0.000537591, 4.8864e-07),
        (5.48211e-05, 4.96646e-05, 3.57798e-05),
    ),
    "right_wrist_pitch_link": (
        (0.038, 0, 0),
        (1, 0, 0, 0),
        0.48405,
        (0.0229999, 0.00111685, -0.00111658),
        (0.000430353, 0.000429873, 0.000164648),
    ),
    "right_wrist_yaw_link": (
        (0.046, 0, 0),
        (1, 0, 0, 0),
        0.254576,
        (0.0708244, -0.000191745, 0.00161742),
        (0.000646113, 0.000559993, 0.000147566),
    ),
}

# Sum of the masses above, added by hand: pelvis 3.813 + 2 legs x 7.186 + waist/torso 8.118
# + 2 arms x 3.519071 = 33.341142 kg.
OFFICIAL_TOTAL_MASS_KG = 33.341142

# joint: (axis, lower, upper, effort limit N m). Source: unitree_ros g1_29dof_rev_1_0.xml
# (<joint axis range actuatorfrcrange>).
_P, _R, _Y = (0, 1, 0), (1, 0, 0), (0, 0, 1)
OFFICIAL_JOINTS: dict[str, tuple] = {
    "left_hip_pitch_joint": (_P, -2.5307, 2.8798, 88),
    "left_hip_roll_joint": (_R, -0.5236, 2.9671, 139),
    "left_hip_yaw_joint": (_Y, -2.7576, 2.7576, 88),
    "left_knee_joint": (_P, -0.087267, 2.8798, 139),
    "left_ankle_pitch_joint": (_P, -0.87267, 0.5236, 50),
    "left_ankle_roll_joint": (_R, -0.2618, 0.2618, 50),
    "right_hip_pitch_joint": (_P, -2.5307, 2.8798, 88),
    "right_hip_roll_joint": (_R, -2.9671, 0.5236, 139),
    "right_hip_yaw_joint": (_Y, -2.7576, 2.7576, 88),
    "right_knee_joint": (_P, -0.087267, 2.8798, 139),
    "right_ankle_pitch_joint": (_P, -0.87267, 0.5236, 50),
    "right_ankle_roll_joint": (_R, -0.2618, 0.2618, 50),
    "waist_yaw_joint": (_Y, -2.618, 2.618, 88),
    "waist_roll_joint": (_R, -0.52, 0.52, 50),
    "waist_pitch_joint": (_P, -0.52, 0.52, 50),
    "left_shoulder_pitch_joint": (_P, -3.0892, 2.6704, 25),
    "left_shoulder_roll_joint": (_R, -1.5882, 2.2515, 25),
    "left_shoulder_yaw_joint": (_Y, -2.618, 2.618, 25),
    "left_elbow_joint": (_P, -1.0472, 2.0944, 25),
    "left_wrist_roll_joint": (_R, -1.97222, 1.97222, 25),
    "left_wrist_pitch_joint": (_P, -1.61443, 1.61443, 5),
    "left_wrist_yaw_joint": (_Y, -1.61443, 1.61443, 5),
    "right_shoulder_pitch_joint": (_P, -3.0892, 2.6704, 25),
    "right_shoulder_roll_joint": (_R, -2.2515, 1.5882, 25),
    "right_shoulder_yaw_joint": (_Y, -2.618, 2.618, 25),
    "right_elbow_joint": (_P, -1.0472, 2.0944, 25),
    "right_wrist_roll_joint": (_R, -1.97222, 1.97222, 25),
    "right_wrist_pitch_joint": (_P, -1.61443, 1.61443, 5),
    "right_wrist_yaw_joint": (_Y, -1.61443, 1.61443, 5),
}

# Official IMU sites (unitree_ros: imu_in_pelvis on pelvis, imu_in_torso on torso_link).
OFFICIAL_IMU = {
    "imu_pelvis": ("pelvis", (0.04525, 0, -0.08339)),
    "imu_torso": ("torso_link", (-0.03959, -0.00224, 0.14792)),
}

# Order of /work/shared/motions/README.md (LAFAN1-G1 CSV columns 7..35).
MOTIONS_README_ORDER = (
    "left_hip_pitch left_hip_roll left_hip_yaw left_knee left_ankle_pitch left_ankle_roll "
    "right_hip_pitch right_hip_roll right_hip_yaw right_knee right_ankle_pitch right_ankle_roll "
    "waist_yaw waist_roll waist_pitch "
    "left_shoulder_pitch left_shoulder_roll left_shoulder_yaw left_elbow left_wrist_roll "
    "left_wrist_pitch left_wrist_yaw right_shoulder_pitch right_shoulder_roll right_shoulder_yaw "
    "right_elbow right_wrist_roll right_wrist_pitch right_wrist_yaw"
).split()


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return robot.load_g1_model()


def _normalized(q) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q)


# ----------------------------------------------------------------------------------------
# names and layout
# ----------------------------------------------------------------------------------------


def test_joint_names_follow_the_motion_csv_order(model):
    assert robot.NUM_JOINTS == 29
    assert list(robot.JOINT_NAMES) == [n + "_joint" for n in MOTIONS_README_ORDER]
    assert model.njnt == 30 and model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert [model.joint(i + 1).name for i in range(29)] == list(robot.JOINT_NAMES)
    assert all(model.jnt_type[1:] == mujoco.mjtJoint.mjJNT_HINGE)
    # qpos = [root pos 3, root quat 4, joints 29]; qvel = [lin 3, ang 3, joints 29]
    assert (model.nq, model.nv) == (36, 35)
    assert list(model.jnt_qposadr[1:]) == list(range(7, 36))
    assert list(model.jnt_dofadr[1:]) == list(range(6, 35))


def test_body_list_is_the_official_depth_first_order(model):
    assert robot.NUM_BODIES == 30 == model.nbody - 1
    assert list(robot.BODY_NAMES) == list(OFFICIAL_BODIES)  # official file order
    assert [model.body(i + 1).name for i in range(robot.NUM_BODIES)] == list(robot.BODY_NAMES)
    # depth-first: each body's parent comes before it
    assert all(model.body_parentid[i] < i for i in range(1, model.nbody))
    assert model.body(robot.ANCHOR_BODY_NAME).id == 1


def test_groups_partition_joints_and_bodies():
    # legs are the first 12 joints and the pelvis plus the first 12 links (depth-first order)
    assert robot.LOWER_BODY_JOINT_IDS == tuple(range(12))
    assert robot.UPPER_BODY_JOINT_IDS == tuple(range(12, 29))
    assert robot.LOWER_BODY_BODY_IDS == tuple(range(13))
    assert robot.UPPER_BODY_BODY_IDS == tuple(range(13, 30))
    assert robot.JOINT_NAMES[robot.UPPER_BODY_JOINT_IDS[0]] == "waist_yaw_joint"
    assert robot.BODY_NAMES[robot.UPPER_BODY_BODY_IDS[0]] == "waist_yaw_link"
    lower_b = {robot.BODY_NAMES[i] for i in robot.LOWER_BODY_BODY_IDS}
    assert set(robot.FEET_BODY_NAMES) <= lower_b
    assert robot.TORSO_BODY_NAME == "torso_link" and robot.TORSO_BODY_NAME not in lower_b
    assert robot.ANCHOR_BODY_NAME == "pelvis"
    assert robot.END_EFFECTOR_BODY_NAMES == (
        "left_wrist_yaw_link",
        "right_wrist_yaw_link",
        "left_ankle_roll_link",
        "right_ankle_roll_link",
    )


# ----------------------------------------------------------------------------------------
# official kinematics and inertia
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(OFFICIAL_BODIES))
def test_link_frame_and_inertia_match_official(model, name):
    pos, quat, mass, ipos, inertia = OFFICIAL_BODIES[name]
    b = model.body(name)
    if pos is not None:  # the pelvis' world placement is free
        np.testing.assert_allclose(b.pos, pos, atol=1e-9)
        np.testing.assert_allclose(b.quat, _normalized(quat), atol=1e-6)
    assert b.mass[0] == pytest.approx(mass, abs=1e-9)
    np.testing.assert_allclose(b.ipos, ipos, atol=1e-9)
    np.testing.assert_allclose(b.inertia, inertia, rtol=1e-6)


def test_total_mass_matches_official(model):
    assert sum(v[2] for v in OFFICIAL_BODIES.values()) == pytest.approx(OFFICIAL_TOTAL_MASS_KG)
    assert model.body_subtreemass[1] == pytest.approx(OFFICIAL_TOTAL_MASS_KG, abs=1e-9)
    assert model.body_subtreemass[0] == pytest.approx(OFFICIAL_TOTAL_MASS_KG, abs=1e-9)


@pytest.mark.parametrize("name", list(OFFICIAL_JOINTS))
def test_joint_axis_and_range_match_official(model, name):
    axis, lo, hi, _ = OFFICIAL_JOINTS[name]
    j = model.joint(name)
    np.testing.assert_allclose(j.axis, axis)
    np.testing.assert_allclose(j.pos, 0.0)
    assert j.limited[0] == 1
    np.testing.assert_allclose(j.range, (lo, hi), atol=1e-9)


def test_imu_sites_at_official_positions(model):
    for site, (body, pos) in OFFICIAL_IMU.items():
        s = model.site(site)
        assert model.body(s.bodyid[0]).name == body
        np.testing.assert_allclose(s.pos, pos, atol=1e-9)
    for site, body in zip(robot.FOOT_SITE_NAMES, robot.FEET_BODY_NAMES, strict=True):
        assert model.body(model.site(site).bodyid[0]).name == body


# ----------------------------------------------------------------------------------------
# motors and actuators
# ----------------------------------------------------------------------------------------


def test_armature_matches_unitree_motor_values():
    # Rounded values of the reflected inertias given in the task brief / mjlab (kg m^2).
    assert g1_module.ARMATURE_5020 == pytest.approx(0.003610, abs=1e-6)
    assert g1_module.ARMATURE_7520_14 == pytest.approx(0.010178, abs=1e-6)
    assert g1_module.ARMATURE_7520_22 == pytest.approx(0.025102, abs=1e-6)
    assert g1_module.ARMATURE_4010 == pytest.approx(0.00425, abs=1e-8)
    # by hand: 0.139e-4 * (64/18 * 4.5)^2 + 0.017e-4 * 4.5^2 + 0.169e-4
    by_hand = 0.139e-4 * (64 / 18 * 4.5) ** 2 + 0.017e-4 * 4.5**2 + 0.169e-4
    assert g1_module.ARMATURE_5020 == pytest.approx(by_hand, rel=1e-12)
    with pytest.raises(ValueError, match="3 rotor inertias"):
        g1_module.reflected_inertia((1.0, 2.0), (1, 2, 3))


def test_motor_assignment_per_joint():
    a5020 = g1_module.ARMATURE_5020
    expected = {
        "hip_pitch": (g1_module.ARMATURE_7520_14, 88),
        "hip_yaw": (g1_module.ARMATURE_7520_14, 88),
        "waist_yaw": (g1_module.ARMATURE_7520_14, 88),
        "hip_roll": (g1_module.ARMATURE_7520_22, 139),
        "knee": (g1_module.ARMATURE_7520_22, 139),
        "ankle_pitch": (2 * a5020, 50),
        "ankle_roll": (2 * a5020, 50),
        "waist_roll": (2 * a5020, 50),
        "waist_pitch": (2 * a5020, 50),
        "shoulder_pitch": (a5020, 25),
        "shoulder_roll": (a5020, 25),
        "shoulder_yaw": (a5020, 25),
        "elbow": (a5020, 25),
        "wrist_roll": (a5020, 25),
        "wrist_pitch": (g1_module.ARMATURE_4010, 5),
        "wrist_yaw": (g1_module.ARMATURE_4010, 5),
    }
    for i, name in enumerate(robot.JOINT_NAMES):
        key = name.removeprefix("left_").removeprefix("right_").removesuffix("_joint")
        arm, effort = expected[key]
        assert robot.ARMATURE[i] == pytest.approx(arm, rel=1e-12), name
        assert robot.EFFORT_LIMIT[i] == effort == OFFICIAL_JOINTS[name][3], name


def test_gain_arrays_follow_the_formula():
    w = 2 * math.pi * 10.0
    for arr in (
        robot.ARMATURE,
        robot.KP,
        robot.KD,
        robot.EFFORT_LIMIT,
        robot.ACTION_SCALE,
        robot.DEFAULT_JOINT_POS,
    ):
        assert arr.shape == (29,) and arr.dtype == np.float64
    np.testing.assert_allclose(robot.KP, robot.ARMATURE * w * w, rtol=1e-12)
    np.testing.assert_allclose(robot.KD, 2 * 2.0 * robot.ARMATURE * w, rtol=1e-12)
    np.testing.assert_allclose(robot.ACTION_SCALE, 0.25 * robot.EFFORT_LIMIT / robot.KP, rtol=1e-12)
    # knee by hand: 0.025101925 * (20 pi)^2 = 99.0984 N m/rad
    knee = robot.JOINT_NAMES.index("left_knee_joint")
    assert robot.KP[knee] == pytest.approx(99.0984, abs=1e-3)


def test_mjcf_actuators_equal_the_python_arrays(model):
    assert model.nu == 29
    assert [model.actuator(i).name for i in range(29)] == list(robot.ACTUATOR_NAMES)
    for i, name in enumerate(robot.JOINT_NAMES):
        a = model.actuator(i)
        assert a.trntype[0] == mujoco.mjtTrn.mjTRN_JOINT
        assert model.joint(a.trnid[0]).name == name
        # position servo: force = kp * (ctrl - q) - kv * qdot
        assert a.gainprm[0] == pytest.approx(robot.KP[i], rel=1e-9)
        np.testing.assert_allclose(a.biasprm[:3], (0, -robot.KP[i], -robot.KD[i]), rtol=1e-9)
        assert a.forcelimited[0] == 1 and a.ctrllimited[0] == 0
        np.testing.assert_allclose(a.forcerange, (-robot.EFFORT_LIMIT[i], robot.EFFORT_LIMIT[i]))
        dof = model.jnt_dofadr[model.joint(name).id]
        assert model.dof_armature[dof] == pytest.approx(robot.ARMATURE[i], rel=1e-9)
        assert model.dof_damping[dof] == 0.0 and model.dof_frictionloss[dof] == 0.0


# ----------------------------------------------------------------------------------------
# options, collisions, sensors, keyframe
# ----------------------------------------------------------------------------------------


def test_options(model):
    assert model.opt.timestep == 0.005
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
    assert model.nmesh == 0 and model.nhfield == 0


def test_collision_bits_and_no_floor(model):
    colliding = [
        g for g in range(model.ngeom) if model.geom_contype[g] or model.geom_conaffinity[g]
    ]
    assert colliding, "the robot has collision geoms"
    for g in range(model.ngeom):
        assert model.geom_bodyid[g] != 0, "no world geoms (floor) in the robot file"
        if g in colliding:
            assert (model.geom_contype[g], model.geom_conaffinity[g]) == (2, 1)
            assert int(model.geom_type[g]) in (
                mujoco.mjtGeom.mjGEOM_CAPSULE.value,
                mujoco.mjtGeom.mjGEOM_SPHERE.value,
                mujoco.mjtGeom.mjGEOM_BOX.value,
            )
        else:
            assert model.geom_group[g] == 2
    # no self-collision: no pair satisfies (ct1 & ca2) | (ct2 & ca1)
    ct, ca = model.geom_contype[colliding], model.geom_conaffinity[colliding]
    assert not np.any((ct[:, None] & ca[None, :]) | (ct[None, :] & ca[:, None]))
    # 4 sole capsules per foot, all below the ankle-roll frame
    for foot in robot.FEET_BODY_NAMES:
        soles = [g for g in colliding if model.geom_bodyid[g] == model.body(foot).id]
        assert len(soles) == 4
        assert all(int(model.geom_type[g]) == mujoco.mjtGeom.mjGEOM_CAPSULE.value for g in soles)


def test_sensors(model):
    assert [model.sensor(i).name for i in range(model.nsensor)] == list(robot.SENSOR_NAMES)
    dims = {model.sensor(i).name: int(model.sensor_dim[i]) for i in range(model.nsensor)}
    assert dims["imu_pelvis_gyro"] == 3 and dims["imu_torso_quat"] == 4
    assert dims["left_foot_touch"] == 1 and dims["right_foot_contact"] == 4


def test_keyframe_is_the_default_pose(model):
    key = model.key("stand")
    np.testing.assert_allclose(key.qpos[7:], robot.DEFAULT_JOINT_POS)
    np.testing.assert_allclose(key.ctrl, robot.DEFAULT_JOINT_POS)
    np.testing.assert_allclose(key.qpos[:7], (0, 0, robot.DEFAULT_ROOT_HEIGHT, 1, 0, 0, 0))


def test_default_pose_within_joint_ranges(model):
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    assert np.all((robot.DEFAULT_JOINT_POS > lo) & (robot.DEFAULT_JOINT_POS < hi))
    pose = dict(zip(robot.JOINT_NAMES, robot.DEFAULT_JOINT_POS, strict=True))
    assert pose["left_knee_joint"] == 0.669 and pose["right_hip_pitch_joint"] == -0.312
    assert pose["left_shoulder_roll_joint"] == -pose["right_shoulder_roll_joint"] == 0.2


# ----------------------------------------------------------------------------------------
# loading
# ----------------------------------------------------------------------------------------


def test_spec_is_fresh_each_call():
    s1, s2 = robot.load_g1_spec(), robot.load_g1_spec()
    s1.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05])
    assert s1.compile().ngeom == s2.compile().ngeom + 1


def test_mjcf_path_prefers_packaged_assets(tmp_path, monkeypatch):
    pkg = tmp_path / "site" / "pgmt"
    (pkg / "assets" / "g1").mkdir(parents=True)
    (pkg / "assets" / "g1" / "g1.xml").write_text("<mujoco/>")
    monkeypatch.setattr(pgmt, "__file__", str(pkg / "__init__.py"))
    assert robot.g1_mjcf_path() == pkg / "assets" / "g1" / "g1.xml"


def test_mjcf_path_missing_raises_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(pgmt, "__file__", str(tmp_path / "src" / "pgmt" / "__init__.py"))
    with pytest.raises(FileNotFoundError, match="g1.xml not found"):
        robot.g1_mjcf_path()


def test_repo_path_in_editable_install():
    path = robot.g1_mjcf_path()
    assert path.is_file() and path.parts[-3:] == ("assets", "g1", "g1.xml")
    mujoco.MjModel.from_xml_path(str(path))  # loads standalone


# ----------------------------------------------------------------------------------------
# real data: Unitree's LAFAN1 retargeting to the G1 keeps the soles on the ground
# ----------------------------------------------------------------------------------------

_MOTIONS_DIR = Path(__file__).resolve().parents[2] / "shared" / "motions"


@pytest.mark.parametrize("clip", ["walk1_subject1.csv", "dance1_subject2.csv"])
def test_retargeted_clips_keep_soles_on_the_ground(model, clip):
    path = _MOTIONS_DIR / clip
    if not path.is_file():
        pytest.skip(f"development clips not present ({path})")
    frames = np.loadtxt(path, delimiter=",")[::10]  # [T, 36]: pos, quat xyzw, 29 joints
    data = mujoco.MjData(model)
    feet = {model.body(n).id for n in robot.FEET_BODY_NAMES}
    soles = [
        g for g in range(model.ngeom) if model.geom_contype[g] and model.geom_bodyid[g] in feet
    ]
    lowest = []
    for row in frames:
        data.qpos[:3] = row[:3]
        data.qpos[3:7] = row[[6, 3, 4, 5]]  # xyzw -> wxyz
        data.qpos[7:] = row[7:]
        mujoco.mj_kinematics(model, data)
        lowest.append(min(data.geom_xpos[g][2] - model.geom_size[g][0] for g in soles))
    lowest = np.array(lowest)
    # The clips were retargeted to Unitree's own model: with the same link frames the lowest
    # sole point stays within a centimetre of the floor (measured: walk 6 +- 3 mm).
    assert abs(np.median(lowest)) < 0.015
    assert np.percentile(lowest, 95) - np.percentile(lowest, 5) < 0.03
