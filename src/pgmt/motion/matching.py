"""Motion matching: a reference generated online from planar velocity commands by playing the
locomotion clip frames whose future path best matches the command.

`MatchDatabase` holds, for every frame of the library's locomotion clips that has 0.6 s of
clip after it, a feature vector: the root's planar path and facing 0.2, 0.4 and 0.6 s ahead
(in the frame's own heading frame), both feet's position and velocity and the root velocity
(heading frame), each dimension divided by its standard deviation over the database.
`MotionMatcher` plays one database frame per control step. Every ``search_every`` frames (or
at a clip's end) it looks for the frame nearest to the query (and goes there if that beats
playing on by ``switch_margin``): the command's path and facing
(constant velocity and turn rate) with the pose features of the frame it is playing, so the
next frame continues the pose. On a switch the joint angles and root height carry the jump as
an offset that decays as a critically damped spring (inertialisation), so the pose never
jumps. The root moves by the played frames' own planar steps and turns, turned into the
generator's heading: the reference walks where the clips walk, at their speeds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pgmt import quat_np as rot

PATH_OFFSETS = (10, 20, 30)
"""frames ahead (at 50 Hz: 0.2, 0.4, 0.6 s) whose root path and facing a feature holds"""
GROUPS = {"path": slice(0, 6), "facing": slice(6, 12), "feet": slice(12, 24), "root": slice(24, 27)}
"""feature dimensions by group"""
NUM_FEATURES = 27


def heading_frame(yaw: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v [..., 2 or 3]`` world vectors in the heading frame of ``yaw [...]`` (xy turned)."""
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.array(v, dtype=np.float64, copy=True)
    out[..., 0] = c * v[..., 0] + s * v[..., 1]
    out[..., 1] = -s * v[..., 0] + c * v[..., 1]
    return out


def clip_features(clip, feet_ids: Sequence[int]) -> np.ndarray:
    """Unnormalised features ``[T - 30, 27]`` of a `ProcessedClip`'s frames that have the path
    offsets' frames after them."""
    reach = PATH_OFFSETS[-1]
    t = clip.num_frames - reach
    root = clip.body_pos_w[:, 0].astype(np.float64)
    yaw = rot.yaw_from_quat(clip.body_quat_w[:, 0].astype(np.float64))
    f = np.arange(t)
    out = np.empty((t, NUM_FEATURES))
    for i, o in enumerate(PATH_OFFSETS):
        out[:, 2 * i : 2 * i + 2] = heading_frame(yaw[f], root[f + o, :2] - root[f, :2])
        turn = yaw[f + o] - yaw[f]
        out[:, 6 + 2 * i] = np.cos(turn)
        out[:, 7 + 2 * i] = np.sin(turn)
    feet = list(feet_ids)
    rel = clip.body_pos_w[f][:, feet].astype(np.float64) - root[f, None]  # [t, 2, 3]
    vel = clip.body_lin_vel_w[f][:, feet].astype(np.float64)
    out[:, 12:18] = heading_frame(yaw[f, None], rel).reshape(t, 6)
    out[:, 18:24] = heading_frame(yaw[f, None], vel).reshape(t, 6)
    out[:, 24:27] = heading_frame(yaw[f], clip.body_lin_vel_w[f, 0].astype(np.float64))
    return out


def command_path(vx: float, vy: float, yaw_rate: float, fps: float) -> np.ndarray:
    """The path and facing features ``[12]`` of holding a heading-frame velocity ``(vx, vy)``
    (m/s) and turn rate (rad/s) from now on."""
    dt, pos, heading = 1.0 / fps, np.zeros(2), 0.0
    out = np.empty(12)
    for k in range(1, PATH_OFFSETS[-1] + 1):
        c, s = math.cos(heading), math.sin(heading)
        pos = pos + dt * np.array([c * vx - s * vy, s * vx + c * vy])
        heading += yaw_rate * dt
        if k in PATH_OFFSETS:
            i = PATH_OFFSETS.index(k)
            out[2 * i : 2 * i + 2] = pos
            out[6 + 2 * i : 8 + 2 * i] = (math.cos(heading), math.sin(heading))
    return out


@dataclass
class MatchDatabase:
    """The searchable frames of a set of locomotion clips and what playing them needs."""

    fps: float
    clip_names: tuple[str, ...]
    features: np.ndarray  # [M, 27] normalised
    scale: np.ndarray  # [27] the standard deviations they were divided by
    frame: np.ndarray  # [M] global frame index of each candidate
    clip_end: np.ndarray  # [M] global index of its clip's last frame
    root_pos_w: np.ndarray  # [F, 3] every frame of the clips (concatenated)
    root_quat_w: np.ndarray  # [F, 4] w x y z
    joint_pos: np.ndarray  # [F, 29]

    @classmethod
    def build(cls, clips: Sequence, feet_ids: Sequence[int]) -> MatchDatabase:
        """From `ProcessedClip` s of one rate, each at least 0.6 s + 2 frames long."""
        usable = [c for c in clips if c.num_frames > PATH_OFFSETS[-1] + 2]
        if not usable:
            raise ValueError("motion matching needs locomotion clips longer than 0.64 s; "
                             "none of the given clips is")  # fmt: skip
        if len({float(c.fps) for c in usable}) != 1:
            raise ValueError("the clips have different frame rates; process them at one")
        feats, frames, ends, start = [], [], [], 0
        for c in usable:
            f = clip_features(c, feet_ids)
            feats.append(f[1:])  # a candidate needs the frame before it (its root step)
            frames.append(start + np.arange(1, len(f)))
            ends.append(np.full(len(f) - 1, start + c.num_frames - 1))
            start += c.num_frames
        features = np.concatenate(feats)
        scale = features.std(0) + 1e-6
        cat = lambda name: np.concatenate(  # noqa: E731
            [np.asarray(getattr(c, name), dtype=np.float64) for c in usable])
        return cls(
            fps=float(usable[0].fps), clip_names=tuple(c.name for c in usable),
            features=(features / scale).astype(np.float32), scale=scale,
            frame=np.concatenate(frames), clip_end=np.concatenate(ends),
            root_pos_w=cat("body_pos_w")[:, 0], root_quat_w=cat("body_quat_w")[:, 0],
            joint_pos=cat("joint_pos"),
        )  # fmt: skip

    @classmethod
    def from_config(cls, cfg, tag: str = "locomotion") -> MatchDatabase:
        """Of the clips of motion config ``cfg`` (tag rules applied) tagged ``tag``."""
        from pgmt.motion.formats import MotionFormatError
        from pgmt.motion.library import load_dataset
        from pgmt.motion.process import g1_info

        clips = [c for c in load_dataset(cfg) if c.tag == tag]
        if not clips:
            raise MotionFormatError(f"no clip of the motion set {cfg.dataset!r} is tagged "
                                    f"{tag!r}: motion matching needs locomotion clips")  # fmt: skip
        return cls.build(clips, g1_info().feet_ids)

    @property
    def num_candidates(self) -> int:
        return int(self.frame.shape[0])

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        np.savez_compressed(path, **{k: np.asarray(v) for k, v in vars(self).items()})
        return path

    @classmethod
    def load(cls, path: str | Path) -> MatchDatabase:
        with np.load(path, allow_pickle=False) as z:
            fields = {k: z[k] for k in z.files}
        fields["fps"] = float(fields["fps"])
        fields["clip_names"] = tuple(str(n) for n in fields["clip_names"])
        return cls(**fields)

    def costs(self, query: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        """Weighted squared distance ``[M]`` of every candidate to an unnormalised ``query``."""
        d = self.features - (query / self.scale).astype(np.float32)
        if weights is not None:
            d = d * weights.astype(np.float32)
        return np.einsum("md,md->m", d, d)

    def nearest(self, query: np.ndarray, weights: np.ndarray | None = None) -> int:
        """The candidate (index into ``frame``) nearest to an unnormalised ``query [27]``."""
        return int(self.costs(query, weights).argmin())


class MotionMatcher:
    """Generates one reference row (root position, root quaternion w x y z, joint angles) per
    control step from commands (``vx, vy`` m/s in the heading frame, ``yaw_rate`` rad/s)."""

    def __init__(self, db: MatchDatabase, search_every: int = 10, halflife_s: float = 0.1,
                 path_weight: float = 3.0, switch_margin: float = 0.1) -> None:  # fmt: skip
        self.db = db
        self.search_every = search_every
        self.dt = 1.0 / db.fps
        self._decay = 4.0 * math.log(2.0) / halflife_s  # critically damped spring rate
        self._weights = np.ones(NUM_FEATURES)
        self._weights[GROUPS["path"]] = path_weight
        self._weights[GROUPS["facing"]] = path_weight
        self._cand_of_frame = {int(g): i for i, g in enumerate(db.frame)}
        self.switch_margin = switch_margin
        """a switch must cost this much less than playing on (squared feature distance)"""
        self.switches = 0
        self.reset()

    def reset(self, candidate: int | None = None) -> None:
        """Start (again) at ``candidate`` (default: the first candidate), at the world origin
        facing +x."""
        g = int(self.db.frame[0 if candidate is None else candidate])
        self.frame = g
        self.since_search = 0
        self.pos_xy = np.zeros(2)
        self.heading = 0.0
        self._offset = np.zeros(30)  # joint angles (29) and root height
        self._offset_vel = np.zeros(30)

    def _pose(self, g: int) -> np.ndarray:
        return np.concatenate((self.db.joint_pos[g], self.db.root_pos_w[g, 2:3]))

    def _query(self, command: tuple[float, float, float]) -> np.ndarray:
        q = np.empty(NUM_FEATURES)
        q[:12] = command_path(*command, fps=self.db.fps)
        cand = self._cand_of_frame.get(self.frame)
        if cand is not None:  # the pose of the frame being played
            q[12:] = self.db.features[cand, 12:].astype(np.float64) * self.db.scale[12:]
        else:  # (the clip's last frames are no candidates: its nearest earlier one stands in)
            q[12:] = self.db.features[self._nearest_candidate(), 12:] * self.db.scale[12:]
        return q

    def _nearest_candidate(self) -> int:
        return int(np.abs(self.db.frame - self.frame).argmin())

    def step(self, command: tuple[float, float, float]) -> tuple[np.ndarray, ...]:
        """The next row: root position ``[3]``, root quaternion ``[4]``, joint angles ``[29]``."""
        db = self.db
        nxt = self.frame + 1
        cand = self._cand_of_frame.get(self.frame)
        at_end = cand is None or nxt > int(db.clip_end[cand]) - 1
        self.since_search += 1
        if at_end or self.since_search >= self.search_every:
            self.since_search = 0
            costs = db.costs(self._query(command), self._weights)
            # somewhere it can play on from until the next search
            room = db.clip_end - PATH_OFFSETS[-1] - db.frame >= self.search_every
            best = int(np.where(room, costs, np.inf).argmin())
            g_best = int(db.frame[best])
            on = self._cand_of_frame.get(nxt)
            better = on is None or costs[best] < costs[on] - self.switch_margin
            if at_end or (better and abs(g_best - nxt) > 2):  # elsewhere: switch, inertialised
                v_now = (self._pose(self.frame) - self._pose(self.frame - 1)) / self.dt
                v_new = (self._pose(g_best) - self._pose(g_best - 1)) / self.dt
                self._offset += self._pose(self.frame) - self._pose(g_best - 1)
                self._offset_vel += v_now - v_new
                nxt = g_best
                self.switches += 1
        prev = nxt - 1
        yaw_prev = float(rot.yaw_from_quat(db.root_quat_w[prev]))
        yaw_next = float(rot.yaw_from_quat(db.root_quat_w[nxt]))
        step_h = heading_frame(np.asarray(yaw_prev),
                                db.root_pos_w[nxt, :2] - db.root_pos_w[prev, :2])  # fmt: skip
        c, s = math.cos(self.heading), math.sin(self.heading)
        self.pos_xy = self.pos_xy + np.array([c * step_h[0] - s * step_h[1],
                                              s * step_h[0] + c * step_h[1]])  # fmt: skip
        self.heading += math.remainder(yaw_next - yaw_prev, 2 * math.pi)
        self.frame = nxt
        # the offsets' spring: x(t) = (x0 + (v0 + λ x0) t) e^{-λ t}, one step
        lam, dt = self._decay, self.dt
        j = self._offset_vel + lam * self._offset
        e = math.exp(-lam * dt)
        self._offset = (self._offset + j * dt) * e
        self._offset_vel = (self._offset_vel - j * lam * dt) * e
        pose = self._pose(nxt) + self._offset
        turn = rot.quat_from_yaw(np.asarray(self.heading - yaw_next))
        quat = rot.quat_normalize(rot.quat_mul(turn, db.root_quat_w[nxt]))
        return np.array([*self.pos_xy, pose[29]]), quat, pose[:29]
