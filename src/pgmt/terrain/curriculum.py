"""Per-env terrain curriculum: family, level and tile of each env, on the device.

Each env keeps a family (drawn by the configured proportions) and a level; it lives on a tile
of that family in the tile row of its level. ``update`` promotes envs that completed their
episode and demotes envs that failed tracking. The behaviour-terrain compatibility rule maps a
motion tag to the highest allowed level per family (a family left out is never used for that
tag); ``make_compatible`` moves envs whose (family, level) the rule excludes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from pgmt import categorical
from pgmt.selection import is_mask, put, rows, take
from pgmt.terrain.config import FAMILIES, CurriculumConfig
from pgmt.terrain.generator import Terrain


class TerrainCurriculum:
    """Terrain family/level/tile per env (``family [N]``, ``level [N]``, ``col [N]`` long)."""

    def __init__(
        self,
        terrain: Terrain,
        cfg: CurriculumConfig,
        num_envs: int,
        device: torch.device | str = "cpu",
        seed: int = 0,
    ) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs={num_envs} must be at least 1")
        self.cfg = cfg
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.num_levels = terrain.num_levels
        self.max_level = terrain.num_levels - 1
        if not 0 <= cfg.init_max_level <= self.max_level:
            raise ValueError(
                f"init_max_level={cfg.init_max_level} is outside [0, {self.max_level}]"
            )
        # Families present in the terrain and their columns, padded: cols[f, k], ncols[f].
        cols = [terrain.family_columns(f) for f in FAMILIES]
        self._ncols = torch.tensor([len(c) for c in cols], device=self.device)  # [F]
        width = max(1, max(len(c) for c in cols))
        padded = np.zeros((len(FAMILIES), width), dtype=np.int64)
        for f, c in enumerate(cols):
            padded[f, : len(c)] = c
        self._cols = torch.as_tensor(padded, device=self.device)  # [F, maxcols]
        props = cfg.proportions if cfg.proportions is not None else terrain.cfg.proportions
        unknown = set(props) - set(FAMILIES)
        if unknown:
            raise ValueError(f"unknown families {sorted(unknown)} in proportions; use {FAMILIES}")
        w = torch.tensor([max(0.0, float(props.get(f, 0.0))) for f in FAMILIES], device=self.device)
        w = w * (self._ncols > 0)
        if w.sum() <= 0:
            raise ValueError(f"proportions={props} give no family that the terrain has")
        self.family_weights = w / w.sum()  # [F]
        centers = terrain.tile_center_w(
            np.arange(terrain.num_levels)[:, None], np.arange(terrain.num_cols)[None, :]
        )
        self._tile_center_w = torch.as_tensor(
            centers, dtype=torch.float32, device=self.device
        )  # [L, C, 2]
        # its draws (levels, families, columns, spawn offsets); a compiled or graph-captured
        # caller draws its uniforms from it outside the compiled code and passes them as u=
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(int(seed))
        self.family = torch.zeros(num_envs, dtype=torch.long, device=self.device)  # [N]
        self.level = torch.zeros(num_envs, dtype=torch.long, device=self.device)  # [N]
        self.col = torch.zeros(num_envs, dtype=torch.long, device=self.device)  # [N]
        all_ids = torch.arange(num_envs, device=self.device)
        self.family[:] = self._draw_family(num_envs, self.family_weights.expand(num_envs, -1))
        self.level[:] = torch.randint(
            0, cfg.init_max_level + 1, (num_envs,), generator=self.generator, device=self.device
        )
        self._pick_columns(all_ids)

    # --- sampling helpers -------------------------------------------------------------------
    def _uniforms(self, u: Tensor | None, shape: tuple[int, ...]) -> Tensor:
        """``u`` (the caller's uniforms, checked for ``shape``), else fresh ones drawn from the
        curriculum's generator."""
        if u is None:
            return torch.rand(shape, generator=self.generator, device=self.device)
        if tuple(u.shape) != shape:
            raise ValueError(f"u has shape {tuple(u.shape)}, expected {list(shape)}")
        return u

    def _draw_family(self, m: int, weights: Tensor, u: Tensor | None = None) -> Tensor:
        return categorical.draw(weights, self._uniforms(u, (m,)))

    def _pick_columns(self, sel: Tensor, u: Tensor | None = None) -> None:
        f = take(self.family, sel)
        u = self._uniforms(u, (rows(sel),))
        k = (u * self._ncols[f]).long().clamp(max=self._ncols[f] - 1)
        put(self.col, sel, self._cols[f, k])

    # --- curriculum -----------------------------------------------------------------------------
    def update(
        self, env_ids: Tensor, completed: Tensor, failed: Tensor, u: Tensor | None = None
    ) -> None:
        """After the episodes of ``env_ids`` end: +promote if ``completed``, -demote if ``failed``.

        ``env_ids``: long ``[M]`` or a bool mask ``[N]`` (`pgmt.selection`), ``completed`` and
        ``failed`` one bool per selected row. Envs completing at the top level go to a random
        level when ``reroll_at_max``. Each updated env moves to a (random) column of its family.
        ``u [·, 2]``: the uniforms of the level reroll and of the column (default: drawn here).
        """
        sel = _selection(env_ids, self.device)
        completed = completed.to(self.device, torch.bool).view(-1)
        failed = failed.to(self.device, torch.bool).view(-1)
        if not (len(completed) == len(failed) == rows(sel)):
            raise ValueError("completed and failed need one entry per selected env")
        u = self._uniforms(u, (rows(sel), 2))
        lv = take(self.level, sel)
        at_max = lv >= self.max_level
        new = (
            lv
            + self.cfg.promote_on_complete * completed.long()
            - self.cfg.demote_on_failure * failed.long()
        )
        if self.cfg.reroll_at_max:
            reroll = (u[:, 0] * self.num_levels).long().clamp_max(self.num_levels - 1)
            new = torch.where(completed & at_max, reroll, new)
        put(self.level, sel, new.clamp(0, self.max_level))
        self._pick_columns(sel, u[:, 1])

    def tile_centre_w(self, env_ids: Tensor) -> Tensor:
        """World xy ``[·, 2]`` of the centre of each selected env's tile."""
        sel = _selection(env_ids, self.device)
        return self._tile_center_w[take(self.level, sel), take(self.col, sel)]

    # --- behaviour-terrain compatibility ---------------------------------------------------------
    def max_level_table(self, tags: Sequence[str]) -> Tensor:
        """Highest allowed level ``[T, F]`` long per tag and family (-1 = family not allowed)."""
        table_rows = []
        for tag in tags:
            rule = self.cfg.compat.get(tag)
            if rule is None:
                table_rows.append([self.max_level] * len(FAMILIES))
                continue
            unknown = set(rule) - set(FAMILIES)
            if unknown:
                raise ValueError(f"compat[{tag!r}] names unknown families {sorted(unknown)}")
            table_rows.append(
                [min(int(rule[f]), self.max_level) if f in rule else -1 for f in FAMILIES]
            )
        table = torch.tensor(table_rows, dtype=torch.long, device=self.device).view(
            len(tags), len(FAMILIES)
        )
        empty = ((self.family_weights[None] * (table >= 0)).sum(1) <= 0).cpu()
        if bool(empty.any()):
            bad = [t for t, e in zip(tags, empty.tolist(), strict=True) if e]
            raise ValueError(
                f"curriculum.compat allows tags {bad} only on families absent from the terrain "
                "(zero weight): allow at least one family the terrain has"
            )
        return table

    def compatible(self, env_ids: Tensor, max_level: Tensor) -> Tensor:
        """Bool ``[·]``: is each selected env's (family, level) allowed by its row
        ``max_level [·, F]``?"""
        sel = _selection(env_ids, self.device)
        allowed = max_level.gather(1, take(self.family, sel)[:, None]).view(-1)
        return take(self.level, sel) <= allowed

    def make_compatible(self, env_ids: Tensor, max_level: Tensor, u: Tensor | None = None) -> None:
        """Move excluded envs: redraw the family among allowed ones (by proportion) if needed,
        then cap the level at the allowed maximum. ``max_level [·, F]``: rows of
        ``max_level_table`` for each selected env's motion. A row allowing nothing raises
        ValueError for indices (a mask is never read back: `max_level_table` checked its rows).
        ``u [·, 2]``: the uniforms of the family redraw and of the column (default: drawn
        here)."""
        sel = _selection(env_ids, self.device)
        max_level = max_level.to(self.device, torch.long)
        ok_family = max_level >= 0  # [·, F]
        weights = self.family_weights[None] * ok_family  # [·, F]
        host_checks = not is_mask(sel)
        if host_checks and bool((weights.sum(1) <= 0).any()):
            raise ValueError("a motion's compat rule allows no family present in the terrain")
        fam = take(self.family, sel)
        bad_family = ~ok_family.gather(1, fam[:, None]).view(-1)
        u = self._uniforms(u, (rows(sel), 2))
        if not host_checks or bool(bad_family.any()):
            redraw = self._draw_family(rows(sel), weights, u[:, 0])
            put(self.family, sel, torch.where(bad_family, redraw, fam))
        fam = take(self.family, sel)
        cap = max_level.gather(1, fam[:, None]).view(-1)
        put(self.level, sel, torch.minimum(take(self.level, sel), cap))
        self._pick_columns(sel, u[:, 1])

    # --- reporting and checkpoints -------------------------------------------------------------
    def stats(self) -> dict[str, float]:
        """``terrain_level_mean``, ``terrain_level_mean/<family>``, ``terrain_frac_at_max``."""
        lv = self.level.float()
        out = {
            "terrain_level_mean": float(lv.mean()),
            "terrain_frac_at_max": float((self.level == self.max_level).float().mean()),
        }
        for f, name in enumerate(FAMILIES):
            mask = self.family == f
            if bool(mask.any()):
                out[f"terrain_level_mean/{name}"] = float(lv[mask].mean())
        return out

    def state_dict(self) -> dict[str, Tensor]:
        """Per-env state and the generator state (CPU tensors)."""
        return {
            "family": self.family.cpu(),
            "level": self.level.cpu(),
            "col": self.col.cpu(),
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict[str, Tensor]) -> None:
        """Restore ``state_dict()``; the env count must match."""
        if state["level"].shape != (self.num_envs,):
            raise ValueError(
                f"checkpoint has {tuple(state['level'].shape)} envs, this curriculum {self.num_envs}"
            )
        self.family.copy_(state["family"].to(self.device))
        self.level.copy_(state["level"].to(self.device))
        self.col.copy_(state["col"].to(self.device))
        self.generator.set_state(state["generator"].cpu())


def _selection(env_ids: Tensor, device: torch.device) -> Tensor:
    """A bool mask as given, indices as long on ``device``."""
    return env_ids if is_mask(env_ids) else env_ids.to(device, torch.long)
