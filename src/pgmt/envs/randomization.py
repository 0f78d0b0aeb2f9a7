"""Counter-based random draws: every number is a hash of (episode seed, step, purpose, index).

An episode's draws therefore depend on nothing else — not on which other envs reset, not on
the policy's actions, not on the env slot — so an evaluation episode replays exactly under
another policy given the same episode seed. The mixer is `pgmt.hashing.hash32`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from pgmt.envs.config import RandomizationConfig
from pgmt.hashing import M32 as _M32
from pgmt.hashing import hash32, hash32_, hash32_int, uniform
from pgmt.memo import device_constant

PURPOSE = {
    "episode": 1,  # every per-episode draw (see draw_episode for the split)
    "push_vel": 5,
    "obs_noise": 7,
    "episode_seed": 11,
    "recovery": 12,
    "placement": 13,
}


_INDEX_HASH: dict[tuple[int, str], Tensor] = {}


def _index_hash(num: int, device: torch.device) -> Tensor:
    """hash(index) ``[num]``, once per (num, device) (`pgmt.memo.device_constant`)."""
    return device_constant(_INDEX_HASH, (num, str(device)), lambda: hash32(
        torch.arange(num, dtype=torch.long, device=device) + 0x27D4EB2F))  # fmt: skip


def counter_hash(seed: Tensor, step: Tensor | int, purpose: int, num: int) -> Tensor:
    """``[N, num]`` int64 hashes of (seed [N], step [N] or int, purpose, index 0..num-1).

    key = hash(seed ⊕ hash(step·φ + purpose·c)); value = hash(key ⊕ hash(index)).
    """
    if seed.dtype != torch.long:
        raise TypeError(f"episode seeds must be int64, got {seed.dtype}")
    mix = (purpose * 0x85EBCA77 + 0x165667B1) & _M32
    if isinstance(step, int):
        sh = hash32_int(step * 0x9E3779B1 + mix)  # a Python int: no device op at all
    else:
        sh = hash32(step * 0x9E3779B1 + mix)
    key = hash32((seed ^ (seed >> 32)) ^ sh)  # [N]
    # both operands are hashes in [0, 2³²): so is their xor, a fresh tensor hashed in place
    return hash32_(key.unsqueeze(-1) ^ _index_hash(num, seed.device))


def counter_uniform(seed: Tensor, step: Tensor | int, purpose: int, num: int) -> Tensor:
    """``[N, num]`` float32 uniforms in [0, 1) (24-bit resolution), see ``counter_hash``."""
    return uniform(counter_hash(seed, step, purpose, num))


def uniform_range(u: Tensor, low: float, high: float) -> Tensor:
    """Map uniforms in [0, 1) to [low, high)."""
    return low + (high - low) * u


def symmetric(u: Tensor, half_range: float) -> Tensor:
    """Map uniforms in [0, 1) to [−half_range, half_range)."""
    return (2.0 * u - 1.0) * half_range


_CONSTANTS: dict[tuple, Tensor] = {}


def _constant(values: tuple[float, ...], device: torch.device) -> Tensor:
    """``torch.tensor(values)`` (float32) on ``device``, once per (values, device)
    (`pgmt.memo.device_constant`); callers must not write to it."""
    return device_constant(_CONSTANTS, (values, str(device)),
                           lambda: torch.tensor(values, dtype=torch.float32, device=device))  # fmt: skip


@dataclass
class EpisodeDraws:
    """The per-episode randomisation of ``M`` starting episodes."""

    friction: Tensor  # [M]
    mass_scale: Tensor  # [M, B]
    com_offset_b: Tensor  # [M, C, 3] offsets of the ``com_bodies``
    action_delay: Tensor  # [M] long, control steps
    encoder_bias: Tensor  # [M, J] rad
    push_interval: Tensor  # [M] long, control steps (≥ 1)
    init_joint_pos: Tensor  # [M, J] rad
    init_root: Tensor  # [M, 9]: dx, dy (m), dyaw (rad), lin vel (3, m/s), ang vel (3, rad/s)


def draw_episode(
    seed: Tensor,
    cfg: RandomizationConfig,
    num_bodies: int,
    num_com_bodies: int,
    num_joints: int,
    control_dt: float,
) -> EpisodeDraws:
    """Per-episode draws from episode seeds ``[M]`` (step 0); nominal values when disabled.

    One hash call yields all uniforms, split in this fixed order: friction 1, mass B, com 3C,
    delay 1, encoder bias J, push interval 1, initial joints J, initial root 9.
    """
    m, dev = seed.shape[0], seed.device
    if not cfg.enabled:
        return EpisodeDraws(
            friction=torch.ones(m, device=dev),
            mass_scale=torch.ones(m, num_bodies, device=dev),
            com_offset_b=torch.zeros(m, num_com_bodies, 3, device=dev),
            action_delay=torch.zeros(m, dtype=torch.long, device=dev),
            encoder_bias=torch.zeros(m, num_joints, device=dev),
            push_interval=torch.full((m,), 1 << 30, dtype=torch.long, device=dev),
            init_joint_pos=torch.zeros(m, num_joints, device=dev),
            init_root=torch.zeros(m, 9, device=dev),
        )
    sizes = [1, num_bodies, 3 * num_com_bodies, 1, num_joints, 1, num_joints, 9]
    u = counter_uniform(seed, 0, PURPOSE["episode"], sum(sizes))
    fr, mass, com, delay, bias, push, init_q, init_root = torch.split(u, sizes, dim=-1)
    d_lo, d_hi = cfg.action_delay_steps
    p_lo, p_hi = cfg.push_interval_s
    init_scale = _constant(
        (cfg.init_root_pos_xy,) * 2 + (cfg.init_root_yaw,) + (cfg.init_root_vel,) * 6, dev
    )
    return EpisodeDraws(
        friction=uniform_range(fr[:, 0], *cfg.friction),
        mass_scale=uniform_range(mass, *cfg.mass_scale),
        com_offset_b=symmetric(com, cfg.com_offset).reshape(m, -1, 3),
        action_delay=(d_lo + (delay[:, 0] * (d_hi - d_lo + 1)).floor()).long(),
        encoder_bias=symmetric(bias, cfg.encoder_bias),
        push_interval=(uniform_range(push[:, 0], p_lo, p_hi) / control_dt)
        .round()
        .long()
        .clamp_min(1),
        init_joint_pos=symmetric(init_q, cfg.init_joint_pos),
        init_root=symmetric(init_root, 1.0) * init_scale,
    )


def push_scale(cfg: RandomizationConfig, device: torch.device) -> Tensor:
    """``[3]`` largest push velocity change per axis (m/s), for `push_velocity`."""
    return torch.tensor((cfg.push_vel_xy, cfg.push_vel_xy, cfg.push_vel_z), device=device)


def push_velocity(seed: Tensor, step: Tensor, scale: Tensor) -> Tensor:
    """``[N, 3]`` root velocity change (m/s) of a push at episode step ``step [N]``, uniform in
    ``[-scale, scale)`` per axis (``scale [3]``: `push_scale`, built once: a host-to-device
    copy inside a step would synchronise)."""
    u = counter_uniform(seed, step, PURPOSE["push_vel"], 3)
    return symmetric(u, 1.0) * scale


def observation_noise(seed: Tensor, step: Tensor, scales: Tensor) -> Tensor:
    """``[N, D]`` uniform noise in [−scale, scale) per element, ``scales [D]``."""
    u = counter_uniform(seed, step, PURPOSE["obs_noise"], scales.shape[0])
    return symmetric(u, 1.0) * scales


def training_episode_seed(base_seed: int, env_ids: Tensor, episode_index: Tensor) -> Tensor:
    """Episode seeds ``[M]`` int64 of training episodes: a hash of (base seed, env, episode count).

    Distinct per (env, episode) for one base seed, in [0, 2³²)."""
    h = counter_hash(
        (env_ids << 20) ^ (base_seed & _M32), episode_index, PURPOSE["episode_seed"], 1
    )
    return h[:, 0]
