"""Matched evaluation episodes: what episode ``i`` is, identically for every policy.

Every field of episode ``i`` is a pure function of ``(protocol_seed, i)`` and the protocol's
fixed lists (families, levels, clip groups); nothing depends on the policy, on how episodes
are batched, or on ``episodes_per_cell``. Random fields come from a counter-based hash,
``u = hash(seed, i, field) -> [0, 1)`` (splitmix64 finaliser chain, :func:`counter_uniform`),
so the runner can draw further per-episode values (friction, pushes, delays, corruption) the
same way with its own field names.

Layout (interleaved, so a smaller protocol is a prefix of a larger one)::

    C = len(families) * len(levels)            # cells
    cell(i)  = i % C                           # family = cell // len(levels), level = cell % len(levels)
    slot(i)  = i // C                          # index of the episode inside its cell
    group(i) = groups_f[slot(i) % len(groups_f)]   # motion groups cycle inside each cell

With ``E = C * episodes_per_cell`` episodes each cell holds exactly ``episodes_per_cell``, and
the episodes of a run with ``episodes_per_cell = 24`` are the first ``24 C`` episodes of the
default ``192``. ``groups_f`` are the motion groups with at least one clip allowed on family
``f`` (all groups without a compatibility mask), in order of first appearance in
``clip_groups``; when ``len(groups_f)`` divides ``episodes_per_cell`` every group gets the same
number of episodes per cell (192 / 4 groups = 48). The clip is uniform among the allowed clips
of the group; the start frame fraction and the terrain tile choice are uniform in [0, 1).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

_U64 = np.uint64
_GOLDEN = _U64(0x9E3779B97F4A7C15)
_M1 = _U64(0xBF58476D1CE4E5B9)
_M2 = _U64(0x94D049BB133111EB)


def splitmix64(x: np.ndarray) -> np.ndarray:
    """One splitmix64 output per input state: ``mix(x + golden)``; uint64 in, uint64 out."""
    z = np.asarray(x, dtype=_U64) + _GOLDEN
    z = (z ^ (z >> _U64(30))) * _M1
    z = (z ^ (z >> _U64(27))) * _M2
    return z ^ (z >> _U64(31))


def field_id(field: str) -> int:
    """Stable 64-bit id of a field name (FNV-1a over UTF-8; not Python's salted ``hash``)."""
    h = 0xCBF29CE484222325
    for byte in field.encode():
        h = ((h ^ byte) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def counter_hash(seed: int, index: np.ndarray, field: str, counter: int = 0) -> np.ndarray:
    """uint64 hash of ``(seed, index, field, counter)``; ``index`` any int array shape."""
    if seed < 0 or index is None:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    idx = np.asarray(index, dtype=np.int64)
    if np.any(idx < 0):
        raise ValueError("episode indices must be >= 0")
    with np.errstate(over="ignore"):
        h = splitmix64(np.full(idx.shape, seed & 0xFFFFFFFFFFFFFFFF, dtype=_U64))
        h = splitmix64(h ^ idx.astype(_U64))
        h = splitmix64(h ^ _U64(field_id(field)))
        h = splitmix64(h ^ _U64(counter & 0xFFFFFFFFFFFFFFFF))
    return h


def counter_uniform(seed: int, index: np.ndarray, field: str, counter: int = 0) -> np.ndarray:
    """float64 uniform in [0, 1) from :func:`counter_hash` (53 high bits)."""
    h = counter_hash(seed, index, field, counter)
    return (h >> _U64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


def pick(u: np.ndarray, n: np.ndarray | int) -> np.ndarray:
    """Index in ``[0, n)`` from a uniform ``u`` in [0, 1): ``floor(u n)``, int64."""
    n_arr = np.asarray(n, dtype=np.int64)
    if np.any(n_arr <= 0):
        raise ValueError("pick needs n >= 1")
    return np.minimum((np.asarray(u) * n_arr).astype(np.int64), n_arr - 1)


@dataclass(frozen=True)
class EpisodeSpecs:
    """One row per evaluation episode ``i`` (``E`` rows, numpy arrays)."""

    index: np.ndarray  # [E] int64, episode index i
    family_id: np.ndarray  # [E] int64, index into `families`
    level: np.ndarray  # [E] int64, terrain level (a value of `levels`)
    clip_id: np.ndarray  # [E] int64, motion clip index
    motion_group: np.ndarray  # [E] object (str), the clip's group
    start_fraction: np.ndarray  # [E] float64 in [0, 1): start frame = pick(u, num_frames[clip])
    tile_u: np.ndarray  # [E] float64 in [0, 1): tile column, see tile_columns()
    rand_seed: np.ndarray  # [E] int64 >= 0, 63-bit seed for the episode's own generators
    families: tuple[str, ...]
    levels: tuple[int, ...]

    def __len__(self) -> int:
        return int(self.index.shape[0])

    @property
    def family(self) -> np.ndarray:
        """``[E]`` family names."""
        return np.asarray(self.families, dtype=object)[self.family_id]

    def tile_columns(self, family_columns: Mapping[str, Sequence[int]]) -> np.ndarray:
        """``[E]`` terrain tile column of each episode: ``cols[pick(tile_u, len(cols))]`` with
        ``cols = family_columns[family]`` (e.g. ``{f: terrain.family_columns(f)}``); the tile
        row is the episode's level."""
        out = np.empty(len(self), dtype=np.int64)
        for f_id, name in enumerate(self.families):
            cols = np.asarray(family_columns.get(name, ()), dtype=np.int64)
            rows = np.flatnonzero(self.family_id == f_id)
            if rows.size == 0:
                continue
            if cols.size == 0:
                raise ValueError(
                    f"the terrain has no column of family {name!r}; add one to its layout"
                )
            out[rows] = cols[pick(self.tile_u[rows], cols.size)]
        return out

    def start_frames(self, num_frames: np.ndarray, horizon_frames: int = 0) -> np.ndarray:
        """``[E]`` start frames given ``num_frames [num_clips]`` of the motion library, each
        leaving at least ``horizon_frames`` frames after it (0: any frame of the clip)."""
        frames = np.asarray(num_frames, dtype=np.int64)[self.clip_id]
        room = frames - int(horizon_frames)
        if np.any(room < 1):
            short = sorted(set(self.clip_id[room < 1].tolist()))
            raise ValueError(
                f"clips {short[:5]} are shorter than the {horizon_frames}-frame horizon; leave "
                "them out of the protocol (clip_allowed) or hold their last frame"
            )
        return pick(self.start_fraction, room)


def episode_specs(
    protocol_seed: int,
    episodes_per_cell: int,
    families: Sequence[str],
    levels: Sequence[int],
    clip_groups: Sequence[str],
    clip_allowed: np.ndarray | None = None,
) -> EpisodeSpecs:
    """The ``len(families) * len(levels) * episodes_per_cell`` matched episodes.

    ``clip_groups [num_clips]``: motion group of each clip (e.g. the motion tag).
    ``clip_allowed [len(families), num_clips]`` bool (optional): behaviour-terrain compatibility;
    episodes of family ``f`` only use clips allowed on ``f``. See the module docstring for the
    exact layout and the guarantees.
    """
    if episodes_per_cell <= 0:
        raise ValueError(f"episodes_per_cell={episodes_per_cell} must be >= 1")
    families = tuple(str(f) for f in families)
    levels = tuple(int(lv) for lv in levels)
    if (
        not families
        or not levels
        or len(set(families)) != len(families)
        or len(set(levels)) != len(levels)
    ):
        raise ValueError(f"families {families} and levels {levels} must be non-empty and distinct")
    groups = np.asarray([str(g) for g in clip_groups], dtype=object)
    num_clips = len(groups)
    if num_clips == 0:
        raise ValueError("clip_groups is empty: the protocol needs at least one motion clip")
    allowed = (
        np.ones((len(families), num_clips), bool)
        if clip_allowed is None
        else np.asarray(clip_allowed, bool)
    )
    if allowed.shape != (len(families), num_clips):
        raise ValueError(
            f"clip_allowed shape {allowed.shape} != (families, clips) {(len(families), num_clips)}"
        )
    group_order = list(dict.fromkeys(groups.tolist()))

    num_cells = len(families) * len(levels)
    num_episodes = num_cells * episodes_per_cell
    index = np.arange(num_episodes, dtype=np.int64)
    cell = index % num_cells
    slot = index // num_cells
    family_id = cell // len(levels)
    level = np.asarray(levels, dtype=np.int64)[cell % len(levels)]

    u_clip = counter_uniform(protocol_seed, index, "clip")
    clip_id = np.empty(num_episodes, dtype=np.int64)
    motion_group = np.empty(num_episodes, dtype=object)
    for f in range(len(families)):
        fam_groups = [g for g in group_order if np.any(allowed[f] & (groups == g))]
        if not fam_groups:
            raise ValueError(f"no clip is allowed on family {families[f]!r}; fix clip_allowed")
        sel = np.flatnonzero(family_id == f)
        g_idx = slot[sel] % len(fam_groups)
        for gi, g in enumerate(fam_groups):
            rows = sel[g_idx == gi]
            candidates = np.flatnonzero(allowed[f] & (groups == g))
            clip_id[rows] = candidates[pick(u_clip[rows], len(candidates))]
            motion_group[rows] = g

    rand = counter_hash(protocol_seed, index, "rand_seed") >> _U64(1)
    return EpisodeSpecs(
        index=index,
        family_id=family_id.astype(np.int64),
        level=level,
        clip_id=clip_id,
        motion_group=motion_group,
        start_fraction=counter_uniform(protocol_seed, index, "start_frame"),
        tile_u=counter_uniform(protocol_seed, index, "tile"),
        rand_seed=rand.astype(np.int64),
        families=families,
        levels=levels,
    )
