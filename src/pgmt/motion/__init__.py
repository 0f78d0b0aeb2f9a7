"""Reference motions: formats, processing (FK, velocities, contacts), cache, library, sampler.

Typical use::

    from pgmt.motion import MotionConfig, MotionLibrary, AdaptiveSampler
    lib = MotionLibrary.from_config(MotionConfig(dataset="builtin"), device="cuda")
    sampler = AdaptiveSampler(lib.num_frames, lib.fps, device=lib.device)
    clip_ids, frames = sampler.sample(4096, generator)
    ref = lib.query_future(clip_ids, frames, num_future=5)   # fields [N, K, ...]

Processed clips are npz files with the mjlab/BeyondMimic keys plus pgmt's (`pgmt.motion.cache`).
Reading and processing need numpy and MuJoCo only; the torch parts (library, sampler) load on
first use, so the torch-free tools (`pgmt.sim2sim`) can import this package.
"""


from pgmt.lazy import lazy_attributes
from pgmt.motion.cache import load_clip, load_processed, save_processed
from pgmt.motion.config import ContactConfig, MotionConfig, SamplerConfig, ValidationConfig
from pgmt.motion.formats import (
    MotionFormatError,
    MotionWarning,
    RawClip,
    read_clip,
    resolve_dataset,
)
from pgmt.motion.process import ProcessedClip, process_clip

_TORCH_PARTS = {
    "MotionFrame": "pgmt.motion.library",
    "MotionLibrary": "pgmt.motion.library",
    "load_dataset": "pgmt.motion.library",
    "AdaptiveSampler": "pgmt.motion.sampler",
}

__getattr__ = lazy_attributes(__name__, _TORCH_PARTS)


def builtin_clips(cfg: MotionConfig | None = None) -> list[ProcessedClip]:
    """The generated default motion set (see `pgmt.motion.builtin`)."""
    from pgmt.motion.builtin import builtin_clips as _builtin

    return _builtin(cfg)


__all__ = [
    "AdaptiveSampler",
    "ContactConfig",
    "MotionConfig",
    "MotionFormatError",
    "MotionFrame",
    "MotionLibrary",
    "MotionWarning",
    "ProcessedClip",
    "RawClip",
    "SamplerConfig",
    "ValidationConfig",
    "builtin_clips",
    "load_clip",
    "load_dataset",
    "load_processed",
    "process_clip",
    "read_clip",
    "resolve_dataset",
    "save_processed",
]
