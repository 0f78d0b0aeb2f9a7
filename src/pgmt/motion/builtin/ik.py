"""Leg inverse kinematics on the G1: damped least squares with MuJoCo Jacobians.

The pelvis pose and the non-leg joints are given; the 12 leg joints are solved so that each
ankle-roll link reaches its target position and (weighted) orientation. Frames are solved in
order, each warm-started from the previous solution.
"""

from __future__ import annotations

import mujoco
import numpy as np

from pgmt.motion.builtin.plan import KinematicPlan
from pgmt.motion.process import RobotInfo


class LegIK:
    """Solver for the two 6-joint legs of ``info``'s model."""

    def __init__(self, info: RobotInfo, damping: float = 1e-3, max_iter: int = 30):
        from pgmt.robot import LOWER_BODY_JOINT_IDS

        self.info = info
        self.model = info.model
        self.data = mujoco.MjData(self.model)
        self.damping = damping
        self.max_iter = max_iter
        legs = list(LOWER_BODY_JOINT_IDS)
        if len(legs) != 12:
            raise ValueError(f"expected 12 leg joints, got {len(legs)}")
        self.leg_joint_ids = [
            np.array(legs[:6]),
            np.array(legs[6:]),
        ]  # left, right (JOINT_NAMES order)
        jid = [
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, info.joint_names[i])
            for i in legs
        ]
        dof = self.model.jnt_dofadr[np.array(jid)]
        self.leg_dofs = [dof[:6], dof[6:]]
        self.foot_body = [int(info.body_ids[i]) for i in info.feet_ids]
        self.lo = info.joint_range[:, 0]
        self.hi = info.joint_range[:, 1]

    def solve(self, plan: KinematicPlan, tol_m: float = 2e-4) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles ``[T, 29]`` (legs solved, the rest from the plan) and the remaining
        foot position error ``[T]`` (m, the worse foot)."""
        m, d = self.model, self.data
        T = plan.num_frames
        out = plan.joint_pos.copy()
        resid = np.zeros(T)
        q = plan.joint_pos[0].copy()
        jacp = np.zeros((3, m.nv))
        jacr = np.zeros((3, m.nv))
        err_r = np.zeros(3)
        qpos_adr = self.info.joint_qposadr
        legs = np.concatenate(self.leg_joint_ids)
        upper = np.setdiff1d(np.arange(q.shape[0]), legs)
        for t in range(T):
            q[upper] = plan.joint_pos[t, upper]
            d.qpos[0:3] = plan.pelvis_pos_w[t]
            d.qpos[3:7] = plan.pelvis_quat_w[t]
            for _ in range(self.max_iter):
                d.qpos[qpos_adr] = q
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                worst = 0.0
                for leg in range(2):
                    b = self.foot_body[leg]
                    e_p = plan.foot_pos_w[t, leg] - d.xpos[b]
                    mujoco.mju_subQuat(err_r, plan.foot_quat_w[t, leg], d.xquat[b])
                    e_r = d.xmat[b].reshape(3, 3) @ err_r  # world frame
                    w = plan.foot_rot_weight[t, leg]
                    worst = max(worst, float(np.abs(e_p).max()), float(np.abs(w * e_r).max()) * 0.1)
                    mujoco.mj_jacBody(m, d, jacp, jacr, b)
                    cols = self.leg_dofs[leg]
                    J = np.vstack([jacp[:, cols], w * jacr[:, cols]])  # [6, 6]
                    e = np.concatenate([e_p, w * e_r])
                    dq = J.T @ np.linalg.solve(J @ J.T + self.damping * np.eye(6), e)
                    ids = self.leg_joint_ids[leg]
                    q[ids] = np.clip(q[ids] + dq, self.lo[ids], self.hi[ids])
                if worst < tol_m:
                    break
            d.qpos[qpos_adr] = q
            mujoco.mj_kinematics(m, d)
            resid[t] = max(
                np.linalg.norm(plan.foot_pos_w[t, leg] - d.xpos[self.foot_body[leg]])
                for leg in range(2)
            )
            out[t] = q
        return out, resid
