"""`MotionLibrary`: every clip's frames as contiguous tensors on one device, batched queries."""

from __future__ import annotations

import dataclasses
import fnmatch
import hashlib
from collections.abc import Sequence
from dataclasses import dataclass, fields

import torch
from torch import Tensor

from pgmt import rotations as rot
from pgmt.motion.config import MotionConfig
from pgmt.motion.formats import MotionFormatError
from pgmt.motion.process import ProcessedClip


def future_offsets(num_future: int, device: torch.device | str = "cpu") -> Tensor:
    """The future reference frames' offsets ``2**k - 1`` (frames), ``k < num_future``: ``[K]``."""
    return 2 ** torch.arange(num_future, device=device) - 1


@dataclass
class MotionFrame:
    """Reference state at query points; leading dims ``[..]`` = ``[N]`` or ``[N, K]``."""

    root_pos_w: Tensor  # [.., 3] m, pelvis origin (= body_pos_w[.., 0])
    root_quat_w: Tensor  # [.., 4] w x y z
    joint_pos: Tensor  # [.., 29] rad
    joint_vel: Tensor  # [.., 29] rad/s
    body_pos_w: Tensor  # [.., B, 3] m
    body_quat_w: Tensor  # [.., B, 4] w x y z
    body_lin_vel_w: Tensor  # [.., B, 3] m/s
    body_ang_vel_w: Tensor  # [.., B, 3] rad/s
    contacts: Tensor  # [.., 2] bool (left, right foot)
    at_end: Tensor  # [..] bool: the query reached or passed the clip's last frame

    def reshape(self, *shape: int) -> MotionFrame:
        """The same frame with new leading dims (trailing per-field dims kept)."""
        lead = self.at_end.dim()
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.reshape(*shape, *v.shape[lead:])
        return MotionFrame(**out)


class MotionLibrary:
    """All clips concatenated frame-wise (per-clip offsets) as float32 tensors on ``device``.

    Frames are indexed at the library's ``fps`` (the control rate); float frame indices
    interpolate between neighbours (positions/velocities linear, rotations slerp, contacts from
    the nearer frame). Queries past a clip's last frame hold it and set ``at_end``.
    """

    def __init__(self, clips: Sequence[ProcessedClip], device: str | torch.device = "cpu"):
        if not clips:
            raise ValueError("MotionLibrary needs at least one clip; check the dataset spec")
        fps = {float(c.fps) for c in clips}
        if len(fps) != 1:
            raise ValueError(
                f"clips have different frame rates {sorted(fps)}; process all at one fps"
            )
        names = {c.body_names for c in clips}
        if len(names) != 1:
            raise ValueError(
                "clips have different body lists; re-process them with one robot model"
            )
        self.device = torch.device(device)
        self.fps = fps.pop()
        self.dt = 1.0 / self.fps
        self.clip_names: tuple[str, ...] = tuple(c.name for c in clips)
        self.tags: tuple[str, ...] = tuple(c.tag for c in clips)
        self.body_names: tuple[str, ...] = clips[0].body_names
        self.joint_names: tuple[str, ...] = clips[0].joint_names
        self.clips_meta = [
            dict(name=c.name, tags=c.tags, source_format=c.source_format, warnings=c.warnings)
            for c in clips
        ]
        self.set_id = _motion_set_id(clips)

        def cat(attr: str, dtype=torch.float32) -> Tensor:
            return torch.cat([torch.as_tensor(getattr(c, attr)) for c in clips]).to(
                device=self.device, dtype=dtype
            )

        self.num_frames = torch.tensor([c.num_frames for c in clips], device=self.device)  # [C]
        self.offsets = torch.cumsum(self.num_frames, 0) - self.num_frames  # [C]
        self.joint_pos = cat("joint_pos")  # [F, 29]
        self.joint_vel = cat("joint_vel")  # [F, 29]
        self.body_pos_w = cat("body_pos_w")  # [F, B, 3]
        self.body_quat_w = cat("body_quat_w")  # [F, B, 4]
        self.body_lin_vel_w = cat("body_lin_vel_w")  # [F, B, 3]
        self.body_ang_vel_w = cat("body_ang_vel_w")  # [F, B, 3]
        self.contacts = cat("contacts", torch.bool)  # [F, 2]
        self.duration_s = (self.num_frames - 1).to(torch.float32) * self.dt  # [C]
        tag_names = sorted(set(self.tags))
        self.tag_names: tuple[str, ...] = tuple(tag_names)
        self.tag_ids = torch.tensor([tag_names.index(t) for t in self.tags], device=self.device)

    @classmethod
    def from_config(
        cls,
        cfg: MotionConfig | None = None,
        device: str | torch.device = "cpu",
        progress: bool = False,
    ) -> MotionLibrary:
        """Load (from cache, or process) every clip of ``cfg.dataset`` and build a library."""
        return cls(load_dataset(cfg or MotionConfig(), progress=progress), device)

    @property
    def num_clips(self) -> int:
        return len(self.clip_names)

    @property
    def num_bodies(self) -> int:
        return len(self.body_names)

    def query(self, clip_ids: Tensor, frames: Tensor) -> MotionFrame:
        """Reference state of clips ``clip_ids [N]`` at frame indices ``frames [N]``.

        Integer frames gather stored frames (no interpolation cost); float frames interpolate.
        """
        clip_ids = clip_ids.to(self.device).long()
        last = self.num_frames[clip_ids] - 1  # [N]
        f = frames.to(self.device)
        at_end = f >= last
        if not f.is_floating_point():
            g = self.offsets[clip_ids] + torch.minimum(f.long().clamp_min(0), last)  # [N]
            return self._frame(
                self.body_pos_w[g], self.body_quat_w[g], self.joint_pos[g], self.joint_vel[g],
                self.body_lin_vel_w[g], self.body_ang_vel_w[g], self.contacts[g], at_end,
            )  # fmt: skip
        f = torch.minimum(f.clamp_min(0.0), last.to(f.dtype))
        i0 = f.floor().long()
        a = (f - i0.to(f.dtype)).to(torch.float32)  # [N]
        i1 = torch.minimum(i0 + 1, last)
        g0 = self.offsets[clip_ids] + i0
        g1 = self.offsets[clip_ids] + i1

        def lerp(x: Tensor) -> Tensor:
            w = a.reshape(a.shape + (1,) * (x.dim() - 1))
            return torch.lerp(x[g0], x[g1], w)

        bq0, bq1 = self.body_quat_w[g0], self.body_quat_w[g1]  # [N, B, 4]
        body_quat = rot.quat_slerp(bq0, bq1, a[:, None].expand(bq0.shape[:-1]))
        contacts = torch.where((a < 0.5)[:, None], self.contacts[g0], self.contacts[g1])
        return self._frame(
            lerp(self.body_pos_w), body_quat, lerp(self.joint_pos), lerp(self.joint_vel),
            lerp(self.body_lin_vel_w), lerp(self.body_ang_vel_w), contacts, at_end,
        )  # fmt: skip

    @staticmethod
    def _frame(body_pos, body_quat, joint_pos, joint_vel, lin_vel, ang_vel, contacts, at_end):
        return MotionFrame(
            root_pos_w=body_pos[:, 0],
            root_quat_w=body_quat[:, 0],
            joint_pos=joint_pos,
            joint_vel=joint_vel,
            body_pos_w=body_pos,
            body_quat_w=body_quat,
            body_lin_vel_w=lin_vel,
            body_ang_vel_w=ang_vel,
            contacts=contacts,
            at_end=at_end,
        )

    def future_offsets(self, num_future: int) -> Tensor:
        """Frame offsets ``2**k - 1`` for ``k < num_future``; shape ``[K]``."""
        return future_offsets(num_future, self.device)

    def query_future(self, clip_ids: Tensor, frames: Tensor, num_future: int) -> MotionFrame:
        """Reference at ``frames + 2**k - 1`` for ``k < num_future``: every field ``[N, K, ...]``."""
        if num_future < 1:
            raise ValueError(f"num_future={num_future}; ask for at least one future frame")
        n = clip_ids.shape[0]
        offs = self.future_offsets(num_future)  # [K]
        f = frames.to(self.device)
        fut = f[:, None] + offs.to(f.dtype)  # [N, K]
        ids = clip_ids.to(self.device)[:, None].expand(n, num_future)
        return self.query(ids.reshape(-1), fut.reshape(-1)).reshape(n, num_future)


def load_dataset(cfg: MotionConfig, progress: bool = False) -> list[ProcessedClip]:
    """Processed clips of ``cfg.dataset`` (the name ``builtin`` = the generated default set)."""
    from pgmt.motion.cache import load_clip
    from pgmt.motion.formats import resolve_dataset

    if cfg.dataset is None:
        raise MotionFormatError(
            "motion.dataset is not set: motion=lafan1 takes the folder of LAFAN1-G1 CSVs from "
            "$PGMT_LAFAN1_DIR (e.g. export PGMT_LAFAN1_DIR=.../LAFAN1_Retargeting_Dataset/g1), "
            "or pass motion.dataset=PATH"
        )
    clips: list[ProcessedClip] = []
    entries = resolve_dataset(cfg.dataset)
    it = entries
    if progress:
        from tqdm import tqdm

        it = tqdm(entries, desc="motions", unit="file")
    for entry in it:
        if entry == "builtin":
            from pgmt.motion.builtin import builtin_clips

            clips.extend(builtin_clips(cfg))
        else:
            clips.append(load_clip(entry, cfg))
    if cfg.tag_rules and not cfg.tag:
        clips = [apply_tag_rules(c, cfg.tag_rules) for c in clips]
    return clips


def apply_tag_rules(clip: ProcessedClip, rules: dict[str, str]) -> ProcessedClip:
    """``clip`` with the tag of the first rule whose glob matches its name (else unchanged)."""
    for pattern, tag in rules.items():
        if fnmatch.fnmatchcase(clip.name, pattern):
            return dataclasses.replace(clip, tags=(tag,))
    return clip


def _motion_set_id(clips: Sequence[ProcessedClip]) -> str:
    """Short content id of a clip set: names, source hashes and robot-model hashes in order."""
    blob = "\n".join(f"{c.name} {c.source_hash} {c.model_hash}" for c in clips)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]
