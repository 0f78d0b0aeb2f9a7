"""Adaptive start-state sampling: time bins that fail more often are sampled more often."""

from __future__ import annotations

import math

import torch
from torch import Tensor

from pgmt import categorical
from pgmt.motion.config import SamplerConfig


class AdaptiveSampler:
    """Samples (clip, start frame) with probability rising with recent failures per time bin.

    Each clip is cut into bins of ``bin_length_s``. Per bin an exponential moving average of
    failure counts is kept (`record`); it is spread to the ``kernel_bins`` bins before each bin
    (same clip only) with weights ``kernel_decay**k``. The bin distribution is
    ``p = floor · u + (1 − floor) · w / Σw`` with ``u`` uniform over frames (each bin weighted
    by its length) and ``w`` the smoothed failure EMA (``p = u`` while no failure has been seen).
    The start frame is then uniform inside the bin. Everything stays on ``device``.
    """

    def __init__(
        self,
        num_frames: Tensor,
        fps: float,
        cfg: SamplerConfig | None = None,
        device: str | torch.device | None = None,
    ):
        self.cfg = cfg or SamplerConfig()
        if not 0.0 <= self.cfg.uniform_floor <= 1.0:
            raise ValueError(f"uniform_floor={self.cfg.uniform_floor}; must lie in [0, 1]")
        if not 0.0 < self.cfg.ema_alpha <= 1.0:
            raise ValueError(f"ema_alpha={self.cfg.ema_alpha}; must lie in (0, 1]")
        self.device = torch.device(device) if device is not None else num_frames.device
        self.num_frames = num_frames.to(self.device).long()  # [C]
        if (self.num_frames < 1).any():
            raise ValueError("every clip needs at least one frame")
        self.bin_frames = max(1, round(self.cfg.bin_length_s * fps))
        bins_per_clip = (self.num_frames + self.bin_frames - 1) // self.bin_frames  # [C]
        self.bins_per_clip = bins_per_clip
        self.bin_offsets = torch.cumsum(bins_per_clip, 0) - bins_per_clip  # [C]
        num_bins = int(bins_per_clip.sum())
        self.num_bins = num_bins
        c = torch.arange(len(self.num_frames), device=self.device)
        self.bin_clip = torch.repeat_interleave(c, bins_per_clip)  # [nb] clip of each bin
        self.bin_index = (
            torch.arange(num_bins, device=self.device) - self.bin_offsets[self.bin_clip]
        )
        self.bin_start = self.bin_index * self.bin_frames  # [nb] first frame of each bin
        self.bin_len = torch.minimum(
            self.num_frames[self.bin_clip] - self.bin_start,
            torch.tensor(self.bin_frames, device=self.device),
        )  # [nb] frames in each bin
        self.uniform = self.bin_len.float() / self.bin_len.sum()  # [nb]
        self.failure_ema = torch.zeros(num_bins, device=self.device)  # [nb]

    def _bins_of(self, clip_ids: Tensor, frames: Tensor) -> Tensor:
        clip_ids = clip_ids.to(self.device).long()
        f = frames.to(self.device).long().clamp_min(0)
        f = torch.minimum(f, self.num_frames[clip_ids] - 1)
        return self.bin_offsets[clip_ids] + f // self.bin_frames

    def record(self, clip_ids: Tensor, frames: Tensor, failed: Tensor) -> None:
        """Update the failure EMA with episodes that ended at ``frames [M]`` of ``clip_ids [M]``.

        ``failed [M]`` (bool) marks tracking failures; the EMA moves by ``ema_alpha`` towards
        this call's failure count per bin (bins without failures decay). Call it once per
        control step (also with empty or all-False inputs) so the memory is a fixed time.
        """
        bins = self._bins_of(clip_ids, frames)
        counts = torch.zeros(self.num_bins, device=self.device)
        counts.index_add_(0, bins, failed.to(self.device).float().reshape(-1))
        a = self.cfg.ema_alpha
        self.failure_ema.mul_(1 - a).add_(a * counts)

    def probabilities(self) -> Tensor:
        """Sampling probability of each bin ``[num_bins]`` (sums to 1)."""
        w = self.failure_ema.clone()
        for k in range(1, self.cfg.kernel_bins + 1):
            # failures in bin b raise bin b-k (same clip only)
            src = w.new_zeros(self.num_bins)
            same = self.bin_index[k:] >= k  # bin b (at k:) has a predecessor b-k in its clip
            src[:-k] = torch.where(same, self.failure_ema[k:], 0.0)
            w += (self.cfg.kernel_decay**k) * src
        total = w.sum()
        fail = torch.where(total > 0, w / total.clamp_min(1e-12), self.uniform)
        floor = self.cfg.uniform_floor
        return floor * self.uniform + (1 - floor) * fail

    def sample(
        self, n: int, generator: torch.Generator | None = None, u: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """Draw ``n`` start states: ``(clip_ids [n] long, start_frames [n] long)``.

        ``u [n, 2]``: uniforms in [0, 1) to use (bin, offset in the bin) instead of drawing
        them from ``generator`` (a compiled caller draws them outside its graph)."""
        if u is None:
            u = torch.rand(n, 2, device=self.device, generator=generator)
        elif tuple(u.shape) != (n, 2):
            raise ValueError(f"u has shape {tuple(u.shape)}, expected [{n}, 2]")
        p = self.probabilities()
        bins = categorical.draw(p, u[:, 0])
        offset = (u[:, 1] * self.bin_len[bins]).long().clamp_max(self.bin_len[bins] - 1)
        return self.bin_clip[bins], self.bin_start[bins] + offset

    def entropy(self) -> float:
        """Entropy (nats) of the bin distribution; ``log(num_bins)`` would be a flat one."""
        p = self.probabilities()
        return float(-(p * torch.log(p.clamp_min(1e-30))).sum())

    def max_entropy(self) -> float:
        """Entropy (nats) of a uniform distribution over the bins."""
        return math.log(self.num_bins)

    def state_dict(self) -> dict:
        """Checkpointable state (the failure EMA and the bin layout it belongs to)."""
        return {
            "failure_ema": self.failure_ema.cpu().clone(),
            "num_frames": self.num_frames.cpu().clone(),
            "bin_frames": self.bin_frames,
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore `state_dict` output; the clip lengths and bin size must match."""
        if state["bin_frames"] != self.bin_frames or not torch.equal(
            state["num_frames"].cpu(), self.num_frames.cpu()
        ):
            raise ValueError(
                "sampler state belongs to another motion set or bin length "
                f"({len(state['num_frames'])} clips, bin {state['bin_frames']} frames vs "
                f"{len(self.num_frames)} clips, bin {self.bin_frames}); load the matching dataset"
            )
        self.failure_ema.copy_(state["failure_ema"].to(self.device))
