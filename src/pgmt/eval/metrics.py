"""Tracking metrics of evaluation episodes: per-step errors, per-episode records, aggregates.

Definitions (one evaluation episode = one env from its reset until it terminates or reaches the
horizon of ``horizon_steps`` control steps):

- **active steps** of an episode: the control steps for which the runner passed
  ``active=True`` to :meth:`EpisodeMetricsAccumulator.update`, from the first step after the
  reset up to and including the step on which it terminated (or the last horizon step). Once an
  env is passed ``active=False`` it stays out for the rest of the batch (auto-reset states
  after a termination are never counted), and at most ``horizon_steps`` steps are counted.
- **episode length** (steps): the number of active steps.
- **completion**: the episode was not terminated early *and* its length equals
  ``horizon_steps`` (it reached the 30-s horizon). Completion rate = completed / episodes.
- **L9 completion**: completion rate over the episodes whose terrain level is 9.
- **body position error** (m): per step, the mean over bodies of the Euclidean distance between
  the robot's and the reference's root-centric body positions (:func:`body_pos_error_m`);
  averaged over *all active steps of all episodes* (step-weighted pooled mean; an episode
  contributes as many steps as it lasted).
- **body orientation error** (deg): the same for the geodesic angle between root-centric body
  orientations (:func:`body_ori_error_rad`), reported in degrees.
- **joint RMSE** (rad): ``sqrt`` of the mean squared joint-position error over all joints and
  all active steps of all episodes (pooled; per episode: over its own steps).
- **contact F1**: with a foot's contact on one step as one binary decision (2 feet per step),
  TP / FP / FN of the robot's foot contacts against the reference contact labels are summed
  over all active steps of all episodes (micro average); ``F1 = 2TP / (2TP + FP + FN)``,
  undefined (``None``) when that denominator is zero.
- every rate carries a Wilson 95 % interval (`pgmt.eval.stats`).

Aggregates are computed from the per-episode columns of a result file
(:func:`summarize`, :func:`breakdowns`), so a table can always be rebuilt from episodes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from pgmt import rotations as rot
from pgmt.envs.terminations import END_REASONS
from pgmt.eval.stats import wilson_interval

L9_LEVEL = 9
"""Terrain level whose completion the paper's "L9" column reports."""


# --------------------------------------------------------------------------------------------
# per-step errors (batched torch; the runner calls these once per control step)
# --------------------------------------------------------------------------------------------
def _root_centric(pos_w: Tensor, quat_w: Tensor, anchor_id: int) -> tuple[Tensor, Tensor]:
    """Body poses ``[N, B, 3], [N, B, 4]`` in the anchor's heading frame (yaw only, origin at
    the anchor body), so global drift and heading offsets do not count as body errors."""
    anchor_pos = pos_w[:, anchor_id : anchor_id + 1]  # [N, 1, 3]
    heading = rot.quat_yaw_only(quat_w[:, anchor_id : anchor_id + 1])  # [N, 1, 4]
    heading = heading.expand_as(quat_w)
    pos_b = rot.quat_apply_inverse(heading, pos_w - anchor_pos)  # [N, B, 3]
    quat_b = rot.quat_mul(rot.quat_conj(heading), quat_w)  # [N, B, 4]
    return pos_b, quat_b


def body_pos_error_m(
    body_pos_w: Tensor,
    body_quat_w: Tensor,
    ref_pos_w: Tensor,
    ref_quat_w: Tensor,
    anchor_id: int = 0,
) -> Tensor:
    """Mean over bodies of ``|p_b - p_b^ref|`` (m) with both poses root-centric; ``[N]``.

    Root-centric: each body's position relative to its own anchor body (``anchor_id``, the
    pelvis = body 0 in `pgmt.robot.BODY_NAMES`), rotated into the anchor's heading frame.
    Inputs: ``[N, B, 3]`` positions and ``[N, B, 4]`` wxyz quaternions, world frame.
    """
    _check_bodies(body_pos_w, body_quat_w, ref_pos_w, ref_quat_w)
    p, _ = _root_centric(body_pos_w, body_quat_w, anchor_id)
    p_ref, _ = _root_centric(ref_pos_w, ref_quat_w, anchor_id)
    return torch.linalg.vector_norm(p - p_ref, dim=-1).mean(-1)


def body_ori_error_rad(body_quat_w: Tensor, ref_quat_w: Tensor, anchor_id: int = 0) -> Tensor:
    """Mean over bodies of the geodesic angle (rad) between root-centric body orientations; ``[N]``.

    Root-centric as in :func:`body_pos_error_m` (orientation relative to the anchor's heading),
    so the anchor's own roll/pitch error counts but a pure heading offset does not.
    """
    if body_quat_w.shape != ref_quat_w.shape or body_quat_w.shape[-1] != 4:
        raise ValueError(
            f"quaternions must be [N, B, 4] and match: {tuple(body_quat_w.shape)} "
            f"vs {tuple(ref_quat_w.shape)}"
        )
    zeros = torch.zeros_like(body_quat_w[..., :3])
    _, q = _root_centric(zeros, body_quat_w, anchor_id)
    _, q_ref = _root_centric(zeros, ref_quat_w, anchor_id)
    return rot.quat_angle_between(q, q_ref).mean(-1)


def joint_sq_error_mean(joint_pos: Tensor, ref_joint_pos: Tensor) -> Tensor:
    """Mean over joints of ``(q - q_ref)^2`` (rad^2); ``[N, J]`` -> ``[N]``."""
    if joint_pos.shape != ref_joint_pos.shape:
        raise ValueError(f"joint_pos {tuple(joint_pos.shape)} != ref {tuple(ref_joint_pos.shape)}")
    return (joint_pos - ref_joint_pos).square().mean(-1)


def foot_contact_from_force(foot_contact_force_w: Tensor, threshold_n: float) -> Tensor:
    """Robot foot contact ``[N, 2]`` bool: contact-force norm above ``threshold_n`` (N)."""
    if foot_contact_force_w.shape[-2:] != (2, 3):
        raise ValueError(
            f"foot_contact_force_w must be [N, 2, 3], got {tuple(foot_contact_force_w.shape)}"
        )
    return torch.linalg.vector_norm(foot_contact_force_w, dim=-1) > threshold_n


def _check_bodies(*arrays: Tensor) -> None:
    pos, quat, rpos, rquat = arrays
    if pos.shape != rpos.shape or quat.shape != rquat.shape or pos.shape[:-1] != quat.shape[:-1]:
        raise ValueError(
            f"body poses must be [N, B, 3] / [N, B, 4] with matching robot and reference shapes, got "
            f"{tuple(pos.shape)}, {tuple(quat.shape)}, {tuple(rpos.shape)}, {tuple(rquat.shape)}"
        )


# --------------------------------------------------------------------------------------------
# per-episode accumulation
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EpisodeMetrics:
    """Per-episode outcomes of one batch, CPU numpy arrays of length ``N`` (one row per env)."""

    length_steps: np.ndarray  # [N] int64, active steps
    terminated_early: np.ndarray  # [N] bool
    completed: np.ndarray  # [N] bool, not terminated early and length == horizon_steps
    body_pos_err_m: np.ndarray  # [N] float64, mean over the episode's active steps
    body_ori_err_deg: np.ndarray  # [N] float64, mean over the episode's active steps
    joint_rmse_rad: np.ndarray  # [N] float64, RMSE over the episode's active steps and joints
    contact_tp: np.ndarray  # [N] int64
    contact_fp: np.ndarray  # [N] int64
    contact_fn: np.ndarray  # [N] int64
    nonflat_share: np.ndarray  # [N] float64, active steps with a foot in contact on non-flat ground
    ref_nonflat_share: np.ndarray  # [N] float64, the placed reference's window (NaN: unknown)
    recovery_s: np.ndarray  # [N] float64, from the first push (`pgmt.eval.recovery`; NaN: none)
    ended_by: np.ndarray  # [N, R] bool, what ended an early termination (`END_REASONS`)
    sim_overflow: np.ndarray  # [N] bool, the physics lost contacts or constraint rows


class EpisodeMetricsAccumulator:
    """Sums per-step errors of ``num_envs`` evaluation episodes running in lock-step.

    Call :meth:`update` once per control step with batched tensors on any device (no host
    synchronisation happens until :meth:`finish`), then :meth:`finish` once.
    """

    def __init__(self, num_envs: int, horizon_steps: int, device: torch.device | str = "cpu"):
        if num_envs <= 0 or horizon_steps <= 0:
            raise ValueError(f"num_envs={num_envs} and horizon_steps={horizon_steps} must be > 0")
        self.num_envs = num_envs
        self.horizon_steps = horizon_steps
        self.device = torch.device(device)
        f64 = dict(dtype=torch.float64, device=self.device)
        i64 = dict(dtype=torch.int64, device=self.device)
        self._alive = torch.ones(num_envs, dtype=torch.bool, device=self.device)  # [N]
        self._steps = torch.zeros(num_envs, **i64)
        self._pos_sum = torch.zeros(num_envs, **f64)  # m * steps
        self._ori_sum = torch.zeros(num_envs, **f64)  # rad * steps
        self._jsq_sum = torch.zeros(num_envs, **f64)  # rad^2 * steps
        self._tp = torch.zeros(num_envs, **i64)
        self._fp = torch.zeros(num_envs, **i64)
        self._fn = torch.zeros(num_envs, **i64)
        self._nonflat = torch.zeros(num_envs, **i64)
        self._finished = False

    def update(
        self,
        active: Tensor,
        body_pos_err_m: Tensor,
        body_ori_err_rad: Tensor,
        joint_sq_err_mean: Tensor,
        contact_pred: Tensor,
        contact_ref: Tensor,
        on_nonflat: Tensor | None = None,
    ) -> None:
        """Add one control step.

        ``active [N]`` bool marks envs whose episode is running on this step (an env passed
        ``False`` once, or that already has ``horizon_steps`` steps, stays excluded); errors are
        ``[N]`` (m, rad, rad^2 mean over joints; any value, even NaN, on excluded envs);
        ``contact_pred, contact_ref [N, 2]`` bool (left, right foot); ``on_nonflat [N]`` bool:
        a foot in contact stands on non-flat ground (None: never).
        """
        if self._finished:
            raise RuntimeError("update() after finish(); make a new accumulator per batch")
        n = self.num_envs
        for name, t, shape in (
            ("active", active, (n,)),
            ("body_pos_err_m", body_pos_err_m, (n,)),
            ("body_ori_err_rad", body_ori_err_rad, (n,)),
            ("joint_sq_err_mean", joint_sq_err_mean, (n,)),
            ("contact_pred", contact_pred, (n, 2)),
            ("contact_ref", contact_ref, (n, 2)),
        ):
            if tuple(t.shape) != shape:
                raise ValueError(f"{name} has shape {tuple(t.shape)}, expected {shape}")
        if (
            active.dtype != torch.bool
            or contact_pred.dtype != torch.bool
            or contact_ref.dtype != torch.bool
        ):
            raise TypeError("active, contact_pred and contact_ref must be bool tensors")
        self._alive &= active.to(self.device) & (self._steps < self.horizon_steps)
        a = self._alive
        zero = torch.zeros((), dtype=torch.float64, device=self.device)
        self._steps += a.to(torch.int64)
        # where, not a product: values of inactive envs (auto-reset states, NaN) never leak in
        self._pos_sum += torch.where(a, body_pos_err_m.to(self.device, torch.float64), zero)
        self._ori_sum += torch.where(a, body_ori_err_rad.to(self.device, torch.float64), zero)
        self._jsq_sum += torch.where(a, joint_sq_err_mean.to(self.device, torch.float64), zero)
        pred = contact_pred.to(self.device) & a[:, None]
        ref = contact_ref.to(self.device) & a[:, None]
        self._tp += (pred & ref).sum(-1)
        self._fp += (pred & ~ref).sum(-1)
        self._fn += (~pred & ref).sum(-1)
        if on_nonflat is not None:
            self._nonflat += (on_nonflat.to(self.device) & a).to(torch.int64)

    def finish(
        self,
        terminated_early: Tensor,
        ref_nonflat_share: Tensor | None = None,
        recovery_s: np.ndarray | None = None,
        ended_by: Tensor | None = None,
        sim_overflow: Tensor | None = None,
    ) -> EpisodeMetrics:
        """Per-episode records; ``terminated_early [N]`` bool (a termination, not the horizon);
        ``ref_nonflat_share [N]``: the placed reference's share of its window on non-flat
        ground (None: NaN); ``recovery_s [N]``: the time back from a push (None: NaN);
        ``ended_by [N, R]`` bool: what ended each early termination (`END_REASONS`; None:
        unknown, all False); ``sim_overflow [N]`` bool: the episode's physics lost contacts or
        constraint rows (`BatchedSim.overflowed`; None: unknown, all False).

        Raises ``ValueError`` if an env had no active step (its episode was never run).
        """
        if (
            tuple(terminated_early.shape) != (self.num_envs,)
            or terminated_early.dtype != torch.bool
        ):
            raise ValueError(f"terminated_early must be a [{self.num_envs}] bool tensor")
        self._finished = True
        steps = self._steps.cpu().numpy()
        if np.any(steps == 0):
            bad = np.flatnonzero(steps == 0)[:5].tolist()
            raise ValueError(f"envs {bad} had no active step; every episode needs >= 1 step")
        term = terminated_early.cpu().numpy().astype(bool)
        return EpisodeMetrics(
            length_steps=steps.astype(np.int64),
            terminated_early=term,
            completed=(~term) & (steps == self.horizon_steps),
            body_pos_err_m=self._pos_sum.cpu().numpy() / steps,
            body_ori_err_deg=np.degrees(self._ori_sum.cpu().numpy() / steps),
            joint_rmse_rad=np.sqrt(self._jsq_sum.cpu().numpy() / steps),
            contact_tp=self._tp.cpu().numpy(),
            contact_fp=self._fp.cpu().numpy(),
            contact_fn=self._fn.cpu().numpy(),
            nonflat_share=self._nonflat.cpu().numpy() / steps,
            ref_nonflat_share=np.full(self.num_envs, np.nan) if ref_nonflat_share is None
            else ref_nonflat_share.detach().cpu().numpy().astype(np.float64),
            recovery_s=np.full(self.num_envs, np.nan) if recovery_s is None
            else np.asarray(recovery_s, dtype=np.float64),
            ended_by=np.zeros((self.num_envs, len(END_REASONS)), dtype=bool) if ended_by is None
            else ended_by.cpu().numpy().astype(bool),
            sim_overflow=np.zeros(self.num_envs, dtype=bool) if sim_overflow is None
            else sim_overflow.cpu().numpy().astype(bool),
        )  # fmt: skip


# --------------------------------------------------------------------------------------------
# aggregates over per-episode columns
# --------------------------------------------------------------------------------------------
def _rate_block(k: int, n: int) -> dict:
    if n == 0:
        return {"rate": None, "ci95": None}
    lo, hi = wilson_interval(k, n)
    return {"rate": k / n, "ci95": [lo, hi]}


def contact_f1(tp: int, fp: int, fn: int) -> float | None:
    """``2TP / (2TP + FP + FN)``; ``None`` when no contact was predicted or labelled."""
    denom = 2 * tp + fp + fn
    return None if denom == 0 else 2 * tp / denom


def summarize(episodes: Mapping[str, Sequence], mask: np.ndarray | None = None) -> dict:
    """Aggregate block of the episodes selected by ``mask`` (all when ``None``).

    ``episodes`` holds per-episode columns (``length_steps``, ``completed``,
    ``body_pos_err_m``, ``body_ori_err_deg``, ``joint_rmse_rad``, ``contact_tp/fp/fn``).
    Errors are step-weighted pooled means (see the module docstring); an empty selection gives
    ``episodes = 0`` and ``None`` for every value.
    """
    n_all = len(episodes["completed"])
    m = np.ones(n_all, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    steps = np.asarray(episodes["length_steps"], dtype=np.float64)[m]
    completed = np.asarray(episodes["completed"], dtype=bool)[m]
    n = int(m.sum())
    k = int(completed.sum())
    tp = int(np.asarray(episodes["contact_tp"], dtype=np.int64)[m].sum())
    fp = int(np.asarray(episodes["contact_fp"], dtype=np.int64)[m].sum())
    fn = int(np.asarray(episodes["contact_fn"], dtype=np.int64)[m].sum())
    total = float(steps.sum())

    def pooled(key: str) -> float | None:
        if n == 0:
            return None
        return float((np.asarray(episodes[key], dtype=np.float64)[m] * steps).sum() / total)

    jsq = None
    if n:
        rmse = np.asarray(episodes["joint_rmse_rad"], dtype=np.float64)[m]
        jsq = float((rmse**2 * steps).sum() / total)
    comp = _rate_block(k, n)
    out = {
        "episodes": n,
        "completed": k,
        "completion": comp["rate"],
        "completion_ci95": comp["ci95"],
        "steps": int(total),
        "body_pos_err_m": pooled("body_pos_err_m"),
        "body_ori_err_deg": pooled("body_ori_err_deg"),
        "joint_rmse_rad": None if jsq is None else math.sqrt(jsq),
        "contact_tp": tp,
        "contact_fp": fp,
        "contact_fn": fn,
        "contact_f1": contact_f1(tp, fp, fn),
    }
    if "ended_by" in episodes:
        out["ended_by"] = ended_by_counts(episodes["ended_by"], m)
    if "sim_overflow" in episodes:
        lost = np.asarray(episodes["sim_overflow"], dtype=bool)
        out["sim_overflow_episodes"] = int(lost[m].sum())
    return out


def ended_by_counts(ended_by: Sequence[str], mask: np.ndarray) -> dict[str, int]:
    """Each `END_REASONS` entry's count among the episodes of ``mask [N]`` bool, from their
    ``ended_by`` column ("+"-joined reasons, "" where none ended early); an episode where
    several held counts for each."""
    ends = [e.split("+") for e, on in zip(ended_by, mask, strict=True) if on and e]
    return {r: sum(r in e for e in ends) for r in END_REASONS}


def breakdowns(episodes: Mapping[str, Sequence]) -> dict:
    """All aggregates stored in a result file: ``overall``, ``l9``, ``by_family``,
    ``by_level`` (keys ``"0"``..), ``by_motion_group``, ``by_family_level`` (``"stairs/9"``) and
    ``by_level_motion_group`` (``"9/locomotion"``); only non-empty groups appear."""
    family = np.asarray(episodes["family"], dtype=object)
    level = np.asarray(episodes["level"], dtype=np.int64)
    group = np.asarray(episodes["motion_group"], dtype=object)
    out: dict = {"overall": summarize(episodes), "l9": summarize(episodes, level == L9_LEVEL)}
    out["by_family"] = {f: summarize(episodes, family == f) for f in _ordered(family)}
    out["by_level"] = {
        str(lv): summarize(episodes, level == lv) for lv in sorted(set(level.tolist()))
    }
    out["by_motion_group"] = {g: summarize(episodes, group == g) for g in _ordered(group)}
    out["by_family_level"] = {
        f"{f}/{lv}": summarize(episodes, (family == f) & (level == lv))
        for f in _ordered(family)
        for lv in sorted(set(level[family == f].tolist()))
    }
    out["by_level_motion_group"] = {
        f"{lv}/{g}": summarize(episodes, (level == lv) & (group == g))
        for lv in sorted(set(level.tolist()))
        for g in _ordered(group[level == lv])
    }
    return out


def _ordered(values: np.ndarray) -> list:
    """Distinct values in order of first appearance."""
    return list(dict.fromkeys(values.tolist()))
