"""One robot in plain MuJoCo, driven and read the way a deployment would: joint targets in,
IMU and joint encoders out.

The robot is pgmt's G1 MJCF or another G1 model (``mjcf``: any file with the 29 joints and 30
bodies of `pgmt.robot` by name, e.g. a mesh model of the robot). Each joint is driven by its
actuator: a position servo (pgmt's MJCF) gets the joint target as its control; a motor gets
the PD torque ``kp (q* - q) - kd dq`` of the exported gains, clipped to the effort limit and
recomputed every physics step. Readings come from the pelvis IMU's gyro and frame-orientation
sensors where the model has them (pgmt's names), else from the free joint (an ideal IMU).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from pgmt import robot
from pgmt.sim.scene import FOOT_FORCE_SENSOR_NAMES, add_floor, add_foot_force_sensors


class ModelError(ValueError):
    """The MJCF is no G1 this loop can drive (a missing joint, body or actuator)."""


@dataclass(frozen=True)
class Readings:
    """What the robot's sensors report after a control step (float64)."""

    imu_quat_w: np.ndarray  # [4] pelvis orientation (w x y z), world frame
    imu_gyro_b: np.ndarray  # [3] rad/s, pelvis frame
    joint_pos: np.ndarray  # [29] rad, `robot.JOINT_NAMES` order
    joint_vel: np.ndarray  # [29] rad/s


def load_spec(mjcf: str | Path | None) -> mujoco.MjSpec:
    """pgmt's G1 spec (``None``) or the one at ``mjcf``."""
    if mjcf is None:
        return robot.load_g1_spec()
    path = Path(mjcf)
    if not path.is_file():
        raise ModelError(f"--mjcf {path}: no such file")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as err:  # MuJoCo's parser reports its own error type
        raise ModelError(f"--mjcf {path}: MuJoCo cannot load it ({err})") from None


def build_model(spec: mujoco.MjSpec, terrain=None, physics_dt_s: float | None = None):
    """The compiled model of ``spec`` on a floor plane (``terrain`` None) or on ``terrain``
    (anything with ``add_to_spec``), with pgmt's foot force sensors; ``physics_dt_s`` replaces
    the MJCF's time step."""
    for name in robot.FEET_BODY_NAMES:
        if spec.body(name) is None:
            raise ModelError(f"the model has no foot body {name!r} (pgmt.robot.FEET_BODY_NAMES)")
    if terrain is None:
        add_floor(spec)
    else:
        terrain.add_to_spec(spec)
    add_foot_force_sensors(spec)
    if physics_dt_s is not None:
        spec.option.timestep = physics_dt_s
    return spec.compile()


def _sensor_adr(model: mujoco.MjModel, name: str) -> int | None:
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
    return None if sid < 0 else int(model.sensor_adr[sid])


class World:
    """One MuJoCo world of ``model`` stepped ``decimation`` physics steps per control step."""

    def __init__(self, model: mujoco.MjModel, decimation: int, kp, kd, effort_limit) -> None:
        self.model, self.data = model, mujoco.MjData(model)
        self.decimation = int(decimation)
        if model.njnt < 1 or model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:
            raise ModelError("the model's first joint must be the pelvis free joint")
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in robot.JOINT_NAMES]
        missing = [n for n, i in zip(robot.JOINT_NAMES, ids, strict=True) if i < 0]
        if missing:
            raise ModelError(f"the model lacks the joints {missing} (pgmt.robot.JOINT_NAMES)")
        self.qpos_adr = model.jnt_qposadr[ids]
        self.dof_adr = model.jnt_dofadr[ids]
        self.joint_range = model.jnt_range[ids].copy()  # [29, 2] rad
        bodies = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in robot.BODY_NAMES]
        missing = [n for n, i in zip(robot.BODY_NAMES, bodies, strict=True) if i < 0]
        if missing:
            raise ModelError(f"the model lacks the bodies {missing} (pgmt.robot.BODY_NAMES)")
        self.body_ids = np.asarray(bodies)
        self.actuator, self.servo, self.gear = self._actuators(ids)
        self.kp, self.kd = np.asarray(kp, float), np.asarray(kd, float)
        self.effort_limit = np.asarray(effort_limit, float)
        self.gyro_adr = _sensor_adr(model, "imu_pelvis_gyro")
        self.quat_adr = _sensor_adr(model, "imu_pelvis_quat")
        self.ideal_imu = self.gyro_adr is None or self.quat_adr is None
        self.foot_adr = [_sensor_adr(model, n) for n in FOOT_FORCE_SENSOR_NAMES]
        self.targets = np.zeros(robot.NUM_JOINTS)

    def _actuators(self, joint_ids: list[int]) -> tuple[np.ndarray, bool, np.ndarray]:
        """Per joint its actuator, whether all are position servos, and their gears."""
        m = self.model
        by_joint = {int(m.actuator_trnid[a, 0]): a for a in range(m.nu)
                    if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT}  # fmt: skip
        missing = [robot.JOINT_NAMES[k] for k, j in enumerate(joint_ids) if j not in by_joint]
        if missing:
            raise ModelError(f"no actuator drives the joints {missing}")
        act = np.asarray([by_joint[j] for j in joint_ids])
        affine = m.actuator_biastype[act] == mujoco.mjtBias.mjBIAS_AFFINE
        servo = affine & np.isclose(m.actuator_biasprm[act, 1], -m.actuator_gainprm[act, 0])
        motor = (m.actuator_biastype[act] == mujoco.mjtBias.mjBIAS_NONE) & (
            m.actuator_gaintype[act] == mujoco.mjtGain.mjGAIN_FIXED
        )
        if not (servo.all() or motor.all()):
            raise ModelError(
                "the joints' actuators must be all position servos or all motors (torque), "
                f"got {int(servo.sum())} servos and {int(motor.sum())} motors of 29"
            )
        gear = m.actuator_gear[act, 0] * (m.actuator_gainprm[act, 0] if motor.all() else 1.0)
        return act, bool(servo.all()), gear

    def reset(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """State ``qpos`` (free joint 7, then joints in `robot.JOINT_NAMES` order) and ``qvel``
        (6, then 29); targets at the joint positions."""
        mujoco.mj_resetData(self.model, self.data)
        d = self.data
        d.qpos[:7], d.qvel[:6] = qpos[:7], qvel[:6]
        d.qpos[self.qpos_adr], d.qvel[self.dof_adr] = qpos[7:], qvel[6:]
        self.targets = np.array(qpos[7:], dtype=np.float64)
        self._apply(self.targets)
        mujoco.mj_forward(self.model, d)

    def _apply(self, targets: np.ndarray) -> None:
        d = self.data
        if self.servo:
            d.ctrl[self.actuator] = targets
            return
        q, dq = d.qpos[self.qpos_adr], d.qvel[self.dof_adr]
        tau = np.clip(self.kp * (targets - q) - self.kd * dq, -self.effort_limit, self.effort_limit)
        d.ctrl[self.actuator] = tau / self.gear

    def step(self, targets: np.ndarray) -> None:
        """Hold joint ``targets [29]`` (rad) for one control step."""
        self.targets = np.asarray(targets, dtype=np.float64)
        m, d = self.model, self.data
        for _ in range(self.decimation):
            self._apply(self.targets)
            mujoco.mj_step(m, d)
        # positions, velocities and their sensors at the new state; contact forces stay those
        # of the last physics step, as the training simulator reports them
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_sensorPos(m, d)
        mujoco.mj_fwdVelocity(m, d)
        mujoco.mj_sensorVel(m, d)

    def read(self) -> Readings:
        d = self.data
        if self.ideal_imu:
            quat, gyro = d.qpos[3:7].copy(), d.qvel[3:6].copy()
        else:
            quat = d.sensordata[self.quat_adr : self.quat_adr + 4].copy()
            gyro = d.sensordata[self.gyro_adr : self.gyro_adr + 3].copy()
        return Readings(quat, gyro, d.qpos[self.qpos_adr].copy(), d.qvel[self.dof_adr].copy())

    @property
    def body_pos_w(self) -> np.ndarray:  # [30, 3] m
        return self.data.xpos[self.body_ids].copy()

    @property
    def body_quat_w(self) -> np.ndarray:  # [30, 4]
        return self.data.xquat[self.body_ids].copy()

    @property
    def foot_force_w(self) -> np.ndarray:
        """``[2, 3]`` net ground force on the (left, right) foot (N, world frame)."""
        d = self.data
        return -np.stack([d.sensordata[a : a + 3] for a in self.foot_adr])

    @property
    def finite(self) -> bool:
        return bool(np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all())
