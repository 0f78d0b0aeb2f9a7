"""The control loop: observations from the robot's readings and the exported layout, the
policy's action as joint targets, and evaluation's terminations and metrics.

Each quantity follows the definition the metadata states (and the training env computes):
``proprio`` = (anchor_ori, gyro, q - q_default, dq, previous action), the history of the ten
proprio vectors before the current one, the reference's future frames with their heading-frame
planar velocity (plus stage 2's position correction), and in stage 2 the elevation map.
An episode ends early when a failure test (anchor height, anchor orientation, end-effector
height; terrain-relative, the trained thresholds) holds for more steps than the level's delay,
or when the state stops being finite; metrics are averaged over the steps before that, as
`pgmt.eval.metrics` defines them.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from pgmt import quat_np as Q
from pgmt import robot
from pgmt.pushes import Push, recovery_s
from pgmt.sim2sim.policy import DeploymentSpec, OnnxPolicy
from pgmt.sim2sim.pushes import PushSchedule
from pgmt.sim2sim.reference import ReferenceStep, ReferenceTrack, planar_rotate
from pgmt.sim2sim.world import World

ANCHOR = robot.BODY_NAMES.index(robot.ANCHOR_BODY_NAME)
END_EFFECTORS = np.asarray([robot.BODY_NAMES.index(n) for n in robot.END_EFFECTOR_BODY_NAMES])


class FlatGround:
    """The floor plane at z = 0."""

    def height_at(self, xy_w: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(xy_w)[:-1])


@dataclass
class Terminations:
    """The trained failure thresholds and the level's persistence delay (control steps)."""

    anchor_height_m: float
    anchor_ori: float
    ee_height_m: float
    delay_steps: int

    @classmethod
    def of(cls, config: dict, level: int) -> Terminations:
        t = config["env"]["terminations"]
        delay = min(float(t["delay_max_steps"]),
                    t["delay_base_steps"] + t["delay_per_level_steps"] * level)  # fmt: skip
        return cls(float(t["anchor_height"]), float(t["anchor_ori"]), float(t["ee_height"]),
                   int(np.floor(delay)))  # fmt: skip


def gravity_z_b(quat_w: np.ndarray) -> np.ndarray:
    """z of the unit gravity (0, 0, -1) in the frame ``quat_w``: 2(x² + y²) - 1."""
    return 2.0 * (quat_w[..., 1] ** 2 + quat_w[..., 2] ** 2) - 1.0


def _root_centric(pos_w: np.ndarray, quat_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bodies in the anchor's heading frame (origin at the anchor)."""
    heading = Q.quat_from_yaw(Q.yaw_from_quat(quat_w[ANCHOR]))
    pos_b = Q.quat_apply_inverse(heading[None], pos_w - pos_w[ANCHOR])
    return pos_b, Q.quat_mul(Q.quat_conj(heading)[None], quat_w)


@dataclass
class EpisodeRecord:
    """Per-step errors of one episode's active steps, summed as `pgmt.eval.metrics` does."""

    horizon_steps: int
    steps: int = 0
    terminated_early: bool = False
    end_cause: str | None = None
    pos_sum: float = 0.0
    ori_sum: float = 0.0
    jsq_sum: float = 0.0
    tp: int = 0
    fp: int = 0
    fn: int = 0
    pos_err_m: list[float] = field(default_factory=list)  # per active step

    def add(self, world: World, ref: ReferenceStep, contact_threshold_n: float) -> None:
        pos, quat = world.body_pos_w, world.body_quat_w
        p, q = _root_centric(pos, quat)
        p_ref, q_ref = _root_centric(ref.body_pos_w, ref.body_quat_w)
        self.pos_err_m.append(float(np.linalg.norm(p - p_ref, axis=-1).mean()))
        self.pos_sum += self.pos_err_m[-1]
        self.ori_sum += float(Q.quat_angle_between(q, q_ref).mean())
        q_j = world.data.qpos[world.qpos_adr]
        self.jsq_sum += float(np.mean((q_j - ref.joint_pos) ** 2))
        pred = np.linalg.norm(world.foot_force_w, axis=-1) > contact_threshold_n
        self.tp += int((pred & ref.contacts).sum())
        self.fp += int((pred & ~ref.contacts).sum())
        self.fn += int((~pred & ref.contacts).sum())
        self.steps += 1

    def summary(self) -> dict:
        n = max(self.steps, 1)
        f1_den = 2 * self.tp + self.fp + self.fn
        return {
            "completed": (not self.terminated_early) and self.steps == self.horizon_steps,
            "terminated_early": self.terminated_early,
            "end_cause": self.end_cause,
            "length_steps": self.steps,
            "horizon_steps": self.horizon_steps,
            "body_pos_err_m": self.pos_sum / n,
            "body_ori_err_deg": float(np.degrees(self.ori_sum / n)),
            "joint_rmse_rad": float(np.sqrt(self.jsq_sum / n)),
            "contact_f1": None if f1_den == 0 else 2 * self.tp / f1_den,
            "contact_tp_fp_fn": [self.tp, self.fp, self.fn],
        }


class Controller:
    """Observations of one robot for the policy, and its actions as joint targets."""

    def __init__(self, policy: OnnxPolicy, world: World, ground) -> None:
        self.policy, self.world, self.ground = policy, world, ground
        self.spec: DeploymentSpec = policy.spec
        self.history: deque[np.ndarray] = deque(maxlen=self.spec.history_len)
        self.prev_action = np.zeros(robot.NUM_JOINTS)
        self.action_bad = self.obs_bad = False
        self.ref_offset_xy = np.zeros(2)  # where the reference is put: its start on the spawn
        self.ground_z = 0.0  # ground height under the spawn point (m)
        self.last_elevation: np.ndarray | None = None
        el = self.spec.elevation
        if el is not None:
            size, res = int(el["shape"][0]), float(el["resolution_m"])
            h = (size - 1) / 2
            c, r = np.meshgrid(np.arange(size), np.arange(size))  # [S, S]: column, row
            self._map_xy_b = np.stack(((c - h) * res, (r - h) * res), axis=-1)  # [S, S, 2]

    def _proprio(self, ref: ReferenceStep) -> np.ndarray:
        s, r = self.spec, self.world.read()
        rel = Q.quat_to_matrix(r.imu_quat_w).T @ Q.quat_to_matrix(ref.body_quat_w[ANCHOR])
        anchor_ori = np.concatenate((rel[:, 0], rel[:, 1]))
        return np.concatenate((anchor_ori, r.imu_gyro_b, r.joint_pos - s.default_joint_pos,
                               r.joint_vel, self.prev_action))  # fmt: skip

    def _reference(self, ref: ReferenceStep) -> np.ndarray:
        s = self.spec
        v = ref.fut_root_vel_h  # [K, 2]
        pc = s.position_correction
        if pc is not None and float(pc["lambda_pos"]) != 0.0:
            anchor_xy = self.world.data.qpos[:2]  # odometry: the pelvis position
            ref_xy = ref.body_pos_w[ANCHOR, :2] + self.ref_offset_xy
            e_xy = planar_rotate(ref_xy - anchor_xy, -ref.root_yaw)
            gate = np.tanh(np.linalg.norm(v, axis=-1, keepdims=True) / float(pc["gate_speed"]))
            bound = float(pc["max_correction"])
            v = v + np.clip(gate * float(pc["lambda_pos"]) * e_xy, -bound, bound)
        zero = np.zeros((v.shape[0], 1))
        return np.concatenate((ref.fut_joint_pos - s.default_joint_pos, ref.fut_joint_vel, v,
                               zero), axis=-1)  # fmt: skip

    def map_points_xy_w(self) -> tuple[np.ndarray, float]:
        """World xy ``[S, S, 2]`` of the elevation map's cells (yaw-aligned, centred on the
        pelvis) and the pelvis height (m)."""
        body = self.world.body_ids[ANCHOR]
        pos, yaw = self.world.data.xpos[body], Q.yaw_from_quat(self.world.data.xquat[body])
        return pos[:2] + planar_rotate(self._map_xy_b, yaw), float(pos[2])

    def _elevation(self) -> np.ndarray:
        """Terrain height minus pelvis height at the map's cells ``[S, S]`` (m)."""
        xy_w, pelvis_z = self.map_points_xy_w()
        return self.ground.height_at(xy_w) - pelvis_z

    def observe(self, ref: ReferenceStep, first: bool) -> dict[str, np.ndarray]:
        """The policy's inputs at this step (``first``: an episode's first step). As in the
        env, a non-finite input is fed as 0 (the history stays clean) and ends the episode at
        the next step (``obs_bad``)."""
        raw = {"proprio": self._proprio(ref), "reference": self._reference(ref)}
        if self.spec.elevation is not None:
            raw["elevation"] = self._elevation()
        self.obs_bad = not all(np.isfinite(v).all() for v in raw.values())
        obs = {k: np.nan_to_num(v, nan=0.0, posinf=0.0, neginf=0.0) for k, v in raw.items()}
        o = obs["proprio"]
        if first:
            self.history.clear()
            self.history.extend([o] * self.spec.history_len)
        obs["history"] = np.stack(self.history)
        self.history.append(o)
        self.last_elevation = obs.get("elevation")
        return obs

    def targets(self, action: np.ndarray) -> np.ndarray:
        """Joint targets ``[29]`` (rad) of a raw action, as the training env applies it."""
        s = self.spec
        self.action_bad = not np.isfinite(action).all()
        a = np.zeros_like(action) if self.action_bad else action
        a = np.clip(a, -s.action_clip, s.action_clip)
        self.prev_action = a
        return s.default_joint_pos + s.action_scale * a


def initial_state(
    world: World,
    ref: ReferenceStep,
    track: ReferenceTrack,
    frame: int,
    spawn_xy: np.ndarray,
    ground_z: float,
) -> tuple[np.ndarray, np.ndarray]:
    """``qpos [36]``, ``qvel [35]`` on the reference's first frame, its pelvis at ``spawn_xy``
    (nominal: no perturbation)."""
    g = track.frame(frame)
    root_quat = ref.body_quat_w[ANCHOR]
    qpos = np.concatenate((
        [spawn_xy[0], spawn_xy[1], ref.body_pos_w[ANCHOR, 2] + ground_z], root_quat,
        np.clip(ref.joint_pos, world.joint_range[:, 0], world.joint_range[:, 1]),
    ))  # fmt: skip
    qvel = np.concatenate((
        track.body_lin_vel_w[g, ANCHOR],
        Q.quat_apply_inverse(root_quat, track.body_ang_vel_w[g, ANCHOR]),
        track.joint_vel[g],
    ))  # fmt: skip
    return qpos, qvel


def run_episode(
    policy: OnnxPolicy,
    world: World,
    track: ReferenceTrack,
    start_frame: int,
    horizon_steps: int,
    terminations: Terminations,
    ground=None,
    spawn_xy: np.ndarray | None = None,
    contact_threshold_n: float = 5.0,
    on_step: Callable[[Controller, ReferenceStep, int], None] | None = None,
    pushes: Sequence[Push] = (),
) -> dict:
    """One episode of ``horizon_steps`` control steps from ``start_frame``; its metrics (with
    ``pushes``: each push's recovery time, `pgmt.sim2sim.pushes`)."""
    ground = ground or FlatGround()
    ctl = Controller(policy, world, ground)
    ref = track.at(start_frame)
    root_xy = ref.body_pos_w[ANCHOR, :2]
    spawn = root_xy if spawn_xy is None else np.asarray(spawn_xy, dtype=np.float64)
    ground_z = float(ground.height_at(spawn))
    world.reset(*initial_state(world, ref, track, start_frame, spawn, ground_z))
    ctl.ref_offset_xy, ctl.ground_z = spawn - root_xy, ground_z
    record = EpisodeRecord(horizon_steps)
    if on_step is not None:
        on_step(ctl, ref, 0)
    obs = ctl.observe(ref, first=True)
    fail_count = 0
    dt = policy.spec.control_dt_s
    schedule = PushSchedule(pushes, world, dt)
    for t in range(1, horizon_steps + 1):
        targets = ctl.targets(policy.act(obs))
        schedule.apply(t)
        world.step(targets)
        ref = track.at(start_frame + t)
        cause = _failure(world, ref, ground, terminations)
        fail_count = fail_count + 1 if cause else 0
        if ctl.action_bad or ctl.obs_bad or not world.finite:
            cause, fail_count = "nonfinite", terminations.delay_steps + 1
        if fail_count > terminations.delay_steps:
            record.terminated_early, record.end_cause = True, cause
            break
        record.add(world, ref, contact_threshold_n)
        obs = ctl.observe(ref, first=False)
        if on_step is not None:
            on_step(ctl, ref, t)
    world.data.xfrc_applied[:] = 0.0
    out = record.summary()
    if pushes:
        out["pushes"] = [{**p.as_dict(), "recovery_s": recovery_s(p, record.pos_err_m, dt)}
                         for p in pushes]  # fmt: skip
    return out


def _failure(world: World, ref: ReferenceStep, ground, cfg: Terminations) -> str | None:
    """The first failure test that holds this step (`pgmt.envs.terminations` order), or None."""
    pos, quat = world.body_pos_w, world.body_quat_w
    height = pos[:, 2] - ground.height_at(pos[:, :2])  # terrain-relative body heights
    if abs(height[ANCHOR] - ref.body_pos_w[ANCHOR, 2]) > cfg.anchor_height_m:
        return "anchor_height"
    if abs(gravity_z_b(quat[ANCHOR]) - gravity_z_b(ref.body_quat_w[ANCHOR])) > cfg.anchor_ori:
        return "anchor_ori"
    if (np.abs(height[END_EFFECTORS] - ref.body_pos_w[END_EFFECTORS, 2]) > cfg.ee_height_m).any():
        return "ee_height"
    return None
