"""Unitree G1 (29 DoF) facts: names, groups, default pose, motor constants, model loading.

Single source of truth for the robot. ``assets/g1/g1.xml`` carries the same actuator numbers
(tests check it). Kinematics and inertias in the MJCF are the published ones of Unitree's
``g1_29dof_rev_1_0`` description. The numpy arrays are module constants shared by every caller:
copy before modifying (``KP.copy()``, ``torch.tensor(KP)``).

Motor constants: rotor inertias and gear ratios of Unitree's actuators as published in
mujocolab/mjlab ``src/mjlab/asset_zoo/robots/unitree_g1/g1_constants.py``; the joint armature is
the rotor inertia reflected through the two-stage planetary gearbox, and the PD gains follow
kp = armature * w^2, kd = 2 * zeta * armature * w with w = 2 pi 10 Hz, zeta = 2.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

# ------------------------------------------------------------------------------------------
# Names
# ------------------------------------------------------------------------------------------

#: The 29 actuated joints, in the order of the LAFAN1-G1 CSV / mjlab / MuJoCo qpos.
JOINT_NAMES: tuple[str, ...] = (
    "left_hip_pitch_joint",
    "left_hip_roll_joint",
    "left_hip_yaw_joint",
    "left_knee_joint",
    "left_ankle_pitch_joint",
    "left_ankle_roll_joint",
    "right_hip_pitch_joint",
    "right_hip_roll_joint",
    "right_hip_yaw_joint",
    "right_knee_joint",
    "right_ankle_pitch_joint",
    "right_ankle_roll_joint",
    "waist_yaw_joint",
    "waist_roll_joint",
    "waist_pitch_joint",
    "left_shoulder_pitch_joint",
    "left_shoulder_roll_joint",
    "left_shoulder_yaw_joint",
    "left_elbow_joint",
    "left_wrist_roll_joint",
    "left_wrist_pitch_joint",
    "left_wrist_yaw_joint",
    "right_shoulder_pitch_joint",
    "right_shoulder_roll_joint",
    "right_shoulder_yaw_joint",
    "right_elbow_joint",
    "right_wrist_roll_joint",
    "right_wrist_pitch_joint",
    "right_wrist_yaw_joint",
)

#: The 30 robot bodies in MuJoCo depth-first order (world excluded), official link names.
BODY_NAMES: tuple[str, ...] = (
    "pelvis",
    "left_hip_pitch_link",
    "left_hip_roll_link",
    "left_hip_yaw_link",
    "left_knee_link",
    "left_ankle_pitch_link",
    "left_ankle_roll_link",
    "right_hip_pitch_link",
    "right_hip_roll_link",
    "right_hip_yaw_link",
    "right_knee_link",
    "right_ankle_pitch_link",
    "right_ankle_roll_link",
    "waist_yaw_link",
    "waist_roll_link",
    "torso_link",
    "left_shoulder_pitch_link",
    "left_shoulder_roll_link",
    "left_shoulder_yaw_link",
    "left_elbow_link",
    "left_wrist_roll_link",
    "left_wrist_pitch_link",
    "left_wrist_yaw_link",
    "right_shoulder_pitch_link",
    "right_shoulder_roll_link",
    "right_shoulder_yaw_link",
    "right_elbow_link",
    "right_wrist_roll_link",
    "right_wrist_pitch_link",
    "right_wrist_yaw_link",
)

NUM_JOINTS: int = len(JOINT_NAMES)
NUM_BODIES: int = len(BODY_NAMES)

#: Actuator names in the MJCF (joint name without ``_joint``), same order as ``JOINT_NAMES``.
ACTUATOR_NAMES: tuple[str, ...] = tuple(n.removesuffix("_joint") for n in JOINT_NAMES)

ANCHOR_BODY_NAME: str = "pelvis"
TORSO_BODY_NAME: str = "torso_link"
FEET_BODY_NAMES: tuple[str, str] = ("left_ankle_roll_link", "right_ankle_roll_link")
HAND_BODY_NAMES: tuple[str, str] = ("left_wrist_yaw_link", "right_wrist_yaw_link")
#: Hands then feet.
END_EFFECTOR_BODY_NAMES: tuple[str, ...] = HAND_BODY_NAMES + FEET_BODY_NAMES

#: Sites (MJCF): IMUs at the official IMU positions, foot sites at the sole centre.
IMU_PELVIS_SITE: str = "imu_pelvis"
IMU_TORSO_SITE: str = "imu_torso"
FOOT_SITE_NAMES: tuple[str, str] = ("left_foot", "right_foot")

#: Sensor names in the MJCF: per IMU a gyro (rad/s, site frame), velocimeter (m/s, site frame),
#: accelerometer (m/s^2, site frame) and framequat (w x y z, site in world); per foot a touch
#: sensor (1: N, summed normal force of the contacts inside the sole box) and a contact sensor
#: (4: number of contacts, then the net contact force in world axes that the foot exerts on
#: what it touches, i.e. minus the ground reaction force on the foot).
SENSOR_NAMES: tuple[str, ...] = (
    "imu_pelvis_gyro",
    "imu_pelvis_linvel",
    "imu_pelvis_acc",
    "imu_pelvis_quat",
    "imu_torso_gyro",
    "imu_torso_linvel",
    "imu_torso_acc",
    "imu_torso_quat",
    "left_foot_touch",
    "right_foot_touch",
    "left_foot_contact",
    "right_foot_contact",
)

# ------------------------------------------------------------------------------------------
# Groups (index tuples into JOINT_NAMES / BODY_NAMES)
# ------------------------------------------------------------------------------------------


def _indices(names: tuple[str, ...], keep) -> tuple[int, ...]:
    return tuple(i for i, n in enumerate(names) if keep(n))


def _is_leg(name: str) -> bool:
    return any(k in name for k in ("hip", "knee", "ankle"))


#: Legs (hips, knees, ankles): 12 joints.
LOWER_BODY_JOINT_IDS: tuple[int, ...] = _indices(JOINT_NAMES, _is_leg)
#: Waist and arms: 17 joints.
UPPER_BODY_JOINT_IDS: tuple[int, ...] = _indices(JOINT_NAMES, lambda n: not _is_leg(n))
#: Pelvis and legs: 13 bodies (the pelvis counts as lower body).
LOWER_BODY_BODY_IDS: tuple[int, ...] = _indices(BODY_NAMES, lambda n: n == "pelvis" or _is_leg(n))
#: Waist, torso and arms: 17 bodies.
UPPER_BODY_BODY_IDS: tuple[int, ...] = _indices(
    BODY_NAMES, lambda n: not (n == "pelvis" or _is_leg(n))
)

# ------------------------------------------------------------------------------------------
# Motors
# ------------------------------------------------------------------------------------------


def reflected_inertia(
    rotor_inertias: tuple[float, float, float], gears: tuple[float, ...]
) -> float:
    """Rotor inertia seen at the output of a two-stage planetary gearbox (kg m^2).

    ``rotor_inertias`` are the inertias of the parts turning with the motor, the first stage
    and the second stage; ``gears`` the stage ratios ``(1, g1, g2)``. Each inertia scales with
    the square of the ratio between its speed and the output speed.
    """
    if len(rotor_inertias) != 3 or len(gears) != 3:
        raise ValueError(
            f"need 3 rotor inertias and 3 gear ratios, got {rotor_inertias!r}, {gears!r}"
        )
    i0, i1, i2 = rotor_inertias
    _, g1, g2 = gears
    return i0 * (g1 * g2) ** 2 + i1 * g2**2 + i2


# Unitree motor data (rotor inertias kg m^2, stage ratios), via mjlab g1_constants.py.
ARMATURE_5020: float = reflected_inertia(
    (0.139e-4, 0.017e-4, 0.169e-4), (1, 1 + 46 / 18, 1 + 56 / 16)
)
ARMATURE_7520_14: float = reflected_inertia((0.489e-4, 0.098e-4, 0.533e-4), (1, 4.5, 1 + 48 / 22))
ARMATURE_7520_22: float = reflected_inertia((0.489e-4, 0.109e-4, 0.738e-4), (1, 4.5, 5))
ARMATURE_4010: float = reflected_inertia((0.068e-4, 0.0, 0.0), (1, 5, 5))

EFFORT_5020: float = 25.0
EFFORT_7520_14: float = 88.0
EFFORT_7520_22: float = 139.0
EFFORT_4010: float = 5.0

NATURAL_FREQ_RAD_S: float = 2.0 * math.pi * 10.0
DAMPING_RATIO: float = 2.0

#: Which motor drives which joint (Unitree / mjlab): (armature kg m^2, effort limit N m).
#: Ankles and waist roll/pitch are 4-bar linkages driven by two 5020 motors (x2 both).
_MOTOR_5020 = (ARMATURE_5020, EFFORT_5020)
_MOTOR_5020_X2 = (2.0 * ARMATURE_5020, 2.0 * EFFORT_5020)
_MOTOR_7520_14 = (ARMATURE_7520_14, EFFORT_7520_14)
_MOTOR_7520_22 = (ARMATURE_7520_22, EFFORT_7520_22)
_MOTOR_4010 = (ARMATURE_4010, EFFORT_4010)


def _motor_of(joint: str) -> tuple[float, float]:
    if any(k in joint for k in ("hip_pitch", "hip_yaw", "waist_yaw")):
        return _MOTOR_7520_14
    if any(k in joint for k in ("hip_roll", "knee")):
        return _MOTOR_7520_22
    if any(k in joint for k in ("ankle", "waist_roll", "waist_pitch")):
        return _MOTOR_5020_X2
    if any(k in joint for k in ("wrist_pitch", "wrist_yaw")):
        return _MOTOR_4010
    if any(k in joint for k in ("shoulder", "elbow", "wrist_roll")):
        return _MOTOR_5020
    raise ValueError(f"no motor known for joint {joint!r}")


#: Joint armature (kg m^2), [29].
ARMATURE: np.ndarray = np.array([_motor_of(n)[0] for n in JOINT_NAMES], dtype=np.float64)
#: Actuator torque limit (N m), [29].
EFFORT_LIMIT: np.ndarray = np.array([_motor_of(n)[1] for n in JOINT_NAMES], dtype=np.float64)
#: Position-servo stiffness (N m / rad), [29].
KP: np.ndarray = ARMATURE * NATURAL_FREQ_RAD_S**2
#: Position-servo damping (N m s / rad), [29].
KD: np.ndarray = 2.0 * DAMPING_RATIO * ARMATURE * NATURAL_FREQ_RAD_S
#: Joint target = DEFAULT_JOINT_POS + ACTION_SCALE * action (rad per unit action), [29].
ACTION_SCALE: np.ndarray = 0.25 * EFFORT_LIMIT / KP

# ------------------------------------------------------------------------------------------
# Default pose
# ------------------------------------------------------------------------------------------

_DEFAULT_POSE_NONZERO: dict[str, float] = {
    # Knees-bent standing pose (mjlab's KNEES_BENT keyframe for the G1).
    "left_hip_pitch_joint": -0.312,
    "right_hip_pitch_joint": -0.312,
    "left_knee_joint": 0.669,
    "right_knee_joint": 0.669,
    "left_ankle_pitch_joint": -0.363,
    "right_ankle_pitch_joint": -0.363,
    "left_shoulder_pitch_joint": 0.2,
    "right_shoulder_pitch_joint": 0.2,
    "left_shoulder_roll_joint": 0.2,
    "right_shoulder_roll_joint": -0.2,
    "left_elbow_joint": 0.6,
    "right_elbow_joint": 0.6,
}

#: Standing pose with slightly bent knees (rad), [29].
DEFAULT_JOINT_POS: np.ndarray = np.array(
    [_DEFAULT_POSE_NONZERO.get(n, 0.0) for n in JOINT_NAMES], dtype=np.float64
)

CONTROL_DECIMATION: int = 4
"""physics steps of the MJCF's 0.005-s timestep per control step: the policy acts at 50 Hz"""

#: Pelvis height (m, world z) of the robot standing in DEFAULT_JOINT_POS on flat ground (z = 0):
#: measured with C MuJoCo after 5 s of the position servos holding the pose (gravity feed-forward
#: plus a small ankle/hip balance feedback), see tests/test_robot_standing.py; it equals the
#: kinematic height of the pose with the soles on the ground (0.7565 m) to within 1 mm.
DEFAULT_ROOT_HEIGHT: float = 0.757

# ------------------------------------------------------------------------------------------
# Model loading
# ------------------------------------------------------------------------------------------

_MJCF_RELATIVE = Path("g1") / "g1.xml"


def g1_mjcf_path() -> Path:
    """Path of ``g1.xml``: inside an installed wheel (``pgmt/assets``) or the repo's ``assets/``."""
    import pgmt

    package_dir = Path(pgmt.__file__).resolve().parent
    candidates = (
        package_dir / "assets" / _MJCF_RELATIVE,  # wheel: force-included as pgmt/assets
        package_dir.parents[1] / "assets" / _MJCF_RELATIVE,  # editable install: <repo>/assets
    )
    for path in candidates:
        if path.is_file():
            return path
    raise FileNotFoundError(
        "G1 model g1.xml not found; looked at "
        + ", ".join(str(p) for p in candidates)
        + ". Install pgmt from the repository (pip install -e .) or from a wheel built with "
        "the assets folder."
    )


def load_g1_spec() -> mujoco.MjSpec:
    """A fresh ``MjSpec`` of the G1 (no floor); callers may add a floor or terrain to it."""
    return mujoco.MjSpec.from_file(str(g1_mjcf_path()))


def load_g1_model() -> mujoco.MjModel:
    """The compiled G1 model on its own (no floor)."""
    return mujoco.MjModel.from_xml_path(str(g1_mjcf_path()))


def sole_points(model: mujoco.MjModel, foot_body: int) -> np.ndarray:
    """Lowest points ``[P, 3]`` (foot body frame) of the colliding capsules and spheres of a foot
    body: both capsule ends (or the sphere centre) moved down by the radius along body −z.
    Without such geoms: the body origin only."""
    pts = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != foot_body or model.geom_contype[g] == 0:
            continue
        gtype = model.geom_type[g]
        r = model.geom_size[g, 0]
        pos = model.geom_pos[g]
        if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, model.geom_quat[g])
            axis = mat.reshape(3, 3)[:, 2] * model.geom_size[g, 1]
            ends = [pos + axis, pos - axis]
        elif gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
            ends = [pos]
        else:
            continue
        pts += [e - np.array([0.0, 0.0, r]) for e in ends]
    return np.array(pts) if pts else np.zeros((1, 3))
