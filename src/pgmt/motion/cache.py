"""Processed-clip npz files (mjlab/BeyondMimic keys plus pgmt's) and the processing cache.

A processed file holds the mjlab/BeyondMimic keys ``fps`` (shape ``[1]``), ``joint_pos``,
``joint_vel`` ``[T, 29]``, ``body_pos_w``, ``body_quat_w`` (w x y z), ``body_lin_vel_w``,
``body_ang_vel_w`` ``[T, B, ...]`` (every G1 body, `pgmt.robot.BODY_NAMES` order, float32), and
pgmt's ``body_names``, ``joint_names``, ``contacts [T, 2]`` (bool, left/right foot), ``tags``,
``source_hash``, ``model_hash``, ``process_version``, ``source_format``, ``source_path``,
``fps_in``, ``warnings``. Cache entries are named ``<stem>-<key>.npz`` where the key hashes the
source content, the import options, the robot model and `PROCESS_VERSION`.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

from pgmt.motion.config import MotionConfig
from pgmt.motion.formats import (
    MotionFormatError,
    detect_format,
    file_hash,
    read_clip,
    source_options,
)
from pgmt.motion.process import PROCESS_VERSION, ProcessedClip, RobotInfo, g1_info, process_clip

BEYONDMIMIC_KEYS = (
    "fps", "joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w",
)  # fmt: skip


def save_processed(path: str | Path, clip: ProcessedClip) -> Path:
    """Write ``clip`` as a processed npz (atomically: a temporary file renamed into place)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = dict(
        fps=np.array([int(clip.fps)] if float(clip.fps).is_integer() else [clip.fps]),
        joint_pos=clip.joint_pos,
        joint_vel=clip.joint_vel,
        body_pos_w=clip.body_pos_w,
        body_quat_w=clip.body_quat_w,
        body_lin_vel_w=clip.body_lin_vel_w,
        body_ang_vel_w=clip.body_ang_vel_w,
        body_names=np.array(clip.body_names),
        joint_names=np.array(clip.joint_names),
        contacts=clip.contacts.astype(bool),
        tags=np.array(clip.tags if clip.tags else ("general",)),
        source_hash=np.array(clip.source_hash),
        model_hash=np.array(clip.model_hash),
        process_version=np.array(PROCESS_VERSION),
        source_format=np.array(clip.source_format),
        source_path=np.array(clip.source_path),
        fps_in=np.array(clip.fps_in),
        warnings=np.array(clip.warnings if clip.warnings else [], dtype=str),
        name=np.array(clip.name),
    )
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp.npz")
    os.close(fd)
    try:
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def load_processed(path: str | Path) -> ProcessedClip:
    """Read a pgmt processed npz (one written by `save_processed`)."""
    path = Path(path)
    with np.load(path, allow_pickle=False) as d:
        missing = [
            k for k in (*BEYONDMIMIC_KEYS, "body_names", "joint_names", "contacts") if k not in d
        ]
        if missing:
            raise MotionFormatError(
                f"{path}: not a pgmt processed clip (missing {missing}); import it with "
                "`python -m pgmt.motion import` or `load_clip`"
            )
        s = lambda k, default="": str(d[k]) if k in d.files else default  # noqa: E731
        return ProcessedClip(
            name=s("name", path.stem),
            fps=float(np.asarray(d["fps"]).reshape(-1)[0]),
            joint_pos=d["joint_pos"],
            joint_vel=d["joint_vel"],
            body_pos_w=d["body_pos_w"],
            body_quat_w=d["body_quat_w"],
            body_lin_vel_w=d["body_lin_vel_w"],
            body_ang_vel_w=d["body_ang_vel_w"],
            contacts=d["contacts"].astype(bool),
            body_names=tuple(str(n) for n in d["body_names"]),
            joint_names=tuple(str(n) for n in d["joint_names"]),
            tags=tuple(str(t) for t in d["tags"]) if "tags" in d.files else ("general",),
            source_hash=s("source_hash"),
            model_hash=s("model_hash"),
            source_format=s("source_format"),
            source_path=s("source_path"),
            fps_in=float(d["fps_in"]) if "fps_in" in d.files else 0.0,
            warnings=[str(w) for w in d["warnings"]] if "warnings" in d.files else [],
        )


def cache_key(source_hash: str, cfg: MotionConfig, info: RobotInfo) -> str:
    """Hex key of a processed clip: source content, output options, model and code version."""
    c, v = cfg.contacts, cfg.validation
    opts = f"{cfg.fps}|{cfg.tag}|{c}|{v}|{PROCESS_VERSION}"
    return hashlib.sha256(f"{source_hash}|{info.model_hash}|{opts}".encode()).hexdigest()[:20]


def load_clip(
    path: str | Path, cfg: MotionConfig | None = None, info: RobotInfo | None = None
) -> ProcessedClip:
    """The processed form of one motion file, from the cache when its key matches.

    The cache key covers the file content, ``cfg.max_frames``/``fps``/contacts/validation
    options, the robot model (`model_hash`) and `PROCESS_VERSION`; a hit skips all processing.
    Warnings of the original processing are kept in ``clip.warnings`` (not re-emitted).
    """
    cfg = cfg or MotionConfig()
    info = info or g1_info()
    fmt = detect_format(path)
    key = cache_key(file_hash(path, source_options(fmt, cfg.max_frames, None)), cfg, info)
    cache_file = cfg.resolved_cache_dir() / f"{Path(path).stem}-{key}.npz"
    if cache_file.is_file():
        try:
            return load_processed(cache_file)
        except (MotionFormatError, OSError, ValueError, KeyError):
            pass  # unreadable cache entry: rebuild it
    raw = read_clip(path, max_frames=cfg.max_frames)
    clip = process_clip(raw, cfg, info)
    save_processed(cache_file, clip)
    return clip
