"""How `TrackingEnv` starts episodes: pending specs, the draws, the tile and the first state.

An episode is (clip, start frame, episode seed, terrain tile). Training draws them (the
sampler or uniform, the curriculum's tile); evaluation fixes the next episode of chosen envs
with `PendingSpecs`. Either way the same per-episode arithmetic runs on a selection
(`pgmt.selection`: indices, or a mask over all envs on the sync-free path).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch
from torch import Tensor

from pgmt import robot
from pgmt import rotations as R
from pgmt.envs import observations as ob
from pgmt.envs import placement as pl
from pgmt.envs import randomization as rnd
from pgmt.envs import terminations as tm
from pgmt.envs.segments import Readouts
from pgmt.selection import is_mask, put, rows, take

NO_SPEC = -1
"""a spec field that is not given: no pending episode (``clip``), the curriculum's tile (``col``)"""


@dataclass
class EpisodeSpec:
    """Episode specs of some envs: long ``[M]`` fields (`NO_SPEC` where not given)."""

    clip: Tensor
    frame: Tensor
    seed: Tensor
    level: Tensor
    col: Tensor

    @property
    def given(self) -> Tensor:
        """[M] bool: the env's episode comes from this spec."""
        return self.clip != NO_SPEC

    @property
    def tiled(self) -> Tensor:
        """[M] bool: the spec also names the terrain tile."""
        return self.given & (self.col != NO_SPEC)


class PendingSpecs:
    """The pending spec of every env's next episode, consumed at that env's next reset."""

    FIELDS = tuple(f.name for f in fields(EpisodeSpec))

    def __init__(self, num_envs: int, device: torch.device) -> None:
        # one [N, 5] table (columns FIELDS): one write and one read per reset, whatever the fields
        self._table = torch.full((num_envs, len(self.FIELDS)), NO_SPEC, dtype=torch.long,
                                 device=device)  # fmt: skip

    def set(self, env_ids: Tensor, spec: EpisodeSpec) -> None:
        self._table[env_ids] = torch.stack([getattr(spec, f) for f in self.FIELDS], dim=-1)

    def pop(self, sel: Tensor) -> EpisodeSpec:
        """The specs of selection ``sel`` (a copy), cleared in the table."""
        pending = take(self._table, sel)
        if is_mask(sel):  # (indices already took a copy)
            pending = pending.clone()
        put(self._table, sel, NO_SPEC)
        return EpisodeSpec(*pending.unbind(-1))


class EpisodeStartMixin:
    """`TrackingEnv`'s episode starts: `set_episode_specs`, and the reset of finished envs."""

    def set_episode_specs(
        self,
        env_ids: Tensor,
        clip_ids: Tensor,
        start_frames: Tensor,
        episode_seeds: Tensor,
        terrain_levels: Tensor | None = None,
        terrain_cols: Tensor | None = None,
    ) -> None:
        """Fix the *next* episode of envs ``env_ids [M]``: consumed at that env's next reset.

        ``terrain_levels/cols [M]`` pick the tile (stage ``inject`` with a terrain); episodes
        from specs never start from the recovery pool and don't move curricula or samplers.
        """
        dev = self.device
        env_ids = torch.as_tensor(env_ids, dtype=torch.long, device=dev)
        levels = terrain_levels if terrain_levels is not None else torch.full_like(env_ids, 0)
        cols = terrain_cols if terrain_cols is not None else torch.full_like(env_ids, NO_SPEC)
        fields = [torch.as_tensor(v, dtype=torch.long, device=dev).reshape(-1)
                  for v in (clip_ids, start_frames, episode_seeds, levels, cols)]  # fmt: skip
        if any(f.shape != env_ids.shape for f in fields):
            raise ValueError("episode spec fields must all have the shape of env_ids [M]")
        spec = EpisodeSpec(*fields)
        if bool((spec.clip < 0).any() | (spec.clip >= self.motions.num_clips).any()):
            raise ValueError(f"clip ids must lie in [0, {self.motions.num_clips})")
        if bool((spec.seed < 0).any()):
            raise ValueError("episode seeds must be >= 0")
        if terrain_cols is not None:
            if self.terrain is None:
                raise ValueError("terrain_levels/cols given, but this env has no terrain")
            tiled = spec.col != NO_SPEC
            lv, col = spec.level[tiled], spec.col[tiled]
            nl, nc = self.terrain.num_levels, self.terrain.num_cols
            if bool(((lv < 0) | (lv >= nl) | (col < 0) | (col >= nc)).any()):
                raise ValueError(
                    f"terrain tiles must lie in levels [0, {nl}) and columns [0, {nc}) "
                    f"(or column {NO_SPEC}: the curriculum's tile)"
                )
        self.pending_specs.set(env_ids, spec)

    def _reset_envs(self, mask: Tensor) -> Tensor:
        """Start new episodes in the envs where ``mask [N]`` is set; returns the selection.

        With ``sync_free`` the selection is ``mask`` itself: every env's new episode is drawn
        and only the masked ones are kept (no host read); otherwise it is ``mask``'s indices
        ``[M]``. Either way the same per-episode arithmetic runs on the selected rows.
        """
        sel = mask if self.sync_free else mask.nonzero().squeeze(-1)
        if not self.sync_free and sel.numel() == 0:
            return sel
        qpos, qvel = self._start_episodes(sel)
        self.sim.reset(sel, qpos, qvel)
        self._finish_episodes(sel)
        return sel

    def _start_episodes(self, sel: Tensor) -> tuple[Tensor, Tensor]:
        """Draw the new episodes of selection ``sel``: clip, start, tile, randomised dynamics
        (written to the sim); returns their first state ``(qpos, qvel)`` for
        `BatchedSim.reset`. The generator draws happen here; the rest is
        `_start_from_uniforms`, compiled with ``cfg.compile`` on the mask path (static
        shapes)."""
        m = rows(sel)
        u_env = torch.rand(m, 2, generator=self._gen, device=self.device)  # clip, start frame
        u_tile = None
        if self.curriculum is not None:  # family redraw, column
            u_tile = torch.rand(m, 2, generator=self.curriculum.generator, device=self.device)
        if self.cfg.compile and is_mask(sel):
            return self._compiled_part("start")(sel, u_env, u_tile)
        return self._start_from_uniforms(sel, u_env, u_tile)

    def _start_from_uniforms(
        self, sel: Tensor, u_env: Tensor, u_tile: Tensor | None
    ) -> tuple[Tensor, Tensor]:
        """`_start_episodes` given its uniforms ``u_env [·, 2]`` (the env's generator) and
        ``u_tile [·, 2]`` (the curriculum's, with one)."""
        spec = self.pending_specs.pop(sel)
        put(self._spec_episode, sel, spec.given.long())
        episode_index = take(self.episode_index, sel) + 1
        put(self.episode_index, sel, episode_index)
        ids = self._all_ids if is_mask(sel) else sel
        train_seed = rnd.training_episode_seed(self._seed, ids, episode_index)
        seed = torch.where(spec.given, spec.seed, train_seed)
        put(self.episode_seed, sel, seed)
        clip, start = self._draw_clip_and_start(sel, u_env, spec)
        family, level, tile, spawn_xy, ground0 = self._place_on_tile(sel, clip, start, seed,
                                                                     spec, u_tile)  # fmt: skip
        draws = self._draw_dynamics(sel, seed)
        qpos, qvel, rec = self._first_state(sel, clip, start, seed, spec, draws, tile,
                                            spawn_xy, ground0)  # fmt: skip
        put(self._episode_block, sel, ob.episode_block(
            family[:, None] == self._family_ids, level, rec, take(self.friction, sel),
        ))  # fmt: skip
        s = self._stats
        s["starts"] += rows(sel) if not is_mask(sel) else sel.sum()
        s["recovery_starts"] += (rec & sel if is_mask(sel) else rec).sum()
        return qpos, qvel

    def _draw_clip_and_start(
        self, sel: Tensor, u_env: Tensor, spec: EpisodeSpec
    ) -> tuple[Tensor, Tensor]:
        """The episodes' clips and start frames ``[·]`` (the spec's, else drawn)."""
        dev = self.device
        if self.sampler is not None:
            clip, start = self.sampler.sample(rows(sel), u=u_env)
        else:  # uniform over clips, then over the clip's frames
            num_clips = self.motions.num_clips
            clip = (u_env[:, 0] * num_clips).long().clamp_max(num_clips - 1)
            start = (u_env[:, 1] * self.motions.num_frames[clip].to(torch.float32)).long()
        clip = torch.where(spec.given, spec.clip, clip.to(dev).long())
        last = self.motions.num_frames[clip] - 1
        start = torch.minimum(torch.where(spec.given, spec.frame, start.to(dev).long()), last)
        start = start.clamp_min(0)
        put(self.clip_id, sel, clip)
        put(self.start_frame, sel, start)
        put(self.step_count, sel, 0)
        return clip, start

    def _place_on_tile(
        self, sel: Tensor, clip: Tensor, start: Tensor, seed: Tensor, spec: EpisodeSpec,
        u_tile: Tensor | None,
    ) -> tuple[Tensor, ...]:
        """The episodes' terrain tile and where on it the reference goes
        (`pgmt.envs.placement`): family, level, tile (level · columns + column), spawn xy
        ``[·, 2]`` and the ground height there ``[·]``; the tile's termination delay and
        relaxation shifts are written. Without a terrain: tile 0 of flat ground at the origin."""
        m, dev = rows(sel), self.device
        spawn_xy = torch.zeros(m, 2, device=dev)
        ground0 = torch.zeros(m, device=dev)
        family = torch.zeros(m, dtype=torch.long, device=dev)
        level = torch.zeros(m, dtype=torch.long, device=dev)
        tile = torch.zeros(m, dtype=torch.long, device=dev)
        if self.terrain is not None:
            centre = torch.zeros(m, 2, device=dev)
            col = torch.zeros(m, dtype=torch.long, device=dev)
            if self.curriculum is not None:
                if self._compat_table is not None:  # behaviour-terrain rule by motion tag
                    compat = self._compat_table[self.motions.tag_ids[clip]]
                    self.curriculum.make_compatible(sel, compat, u=u_tile)
                centre = self.curriculum.tile_centre_w(sel).to(dev, torch.float32)
                family = take(self.curriculum.family, sel).to(dev).long()
                level = take(self.curriculum.level, sel).to(dev).long()
                col = take(self.curriculum.col, sel).to(dev).long()
            tiled = spec.tiled
            spec_level, spec_col = spec.level.clamp_min(0), spec.col.clamp_min(0)
            centre = torch.where(tiled[:, None], self._tile_center_w[spec_level, spec_col],
                                 centre)  # fmt: skip
            family = torch.where(tiled, self._tile_family[spec_level, spec_col], family)
            level = torch.where(tiled, spec_level, level)
            tile = level * self.terrain.num_cols + torch.where(tiled, spec_col, col)
            pc = self.cfg.placement
            pts = pl.window_points(self.motions, self._window_xy, clip, start,
                                   self._window_frames, pc.window_samples)  # [·, S, 3, 2]
            u_place = rnd.counter_uniform(seed, 0, rnd.PURPOSE["placement"], 2 * pc.candidates)
            placed = pl.place(self.ground, centre, pts[:, :, 0], pts[:, :, 1:], u_place, pc,
                              self._foot_patch)  # fmt: skip
            spawn_xy, ground0 = placed.spawn_xy_w, placed.ground_z
            put(self.ref_nonflat_share, sel, placed.nonflat_share)
        put(self.family, sel, family)
        put(self.level, sel, level)
        terms = self.cfg.terminations
        if self.inject:
            put(self.term_delay, sel, tm.termination_delay(level, terms))
            for name, shift in self.relaxation.shifts(self.family, self.level).items():
                self.relax_shift[name].copy_(shift)
        else:
            put(self.term_delay, sel, terms.delay_base_steps)
        return family, level, tile, spawn_xy, ground0

    def _draw_dynamics(self, sel: Tensor, seed: Tensor) -> rnd.EpisodeDraws:
        """The episodes' randomisation draws; the dynamics ones are written to the sim."""
        rz = self.cfg.randomization
        d = rnd.draw_episode(seed, rz, robot.NUM_BODIES, self._com_ids.numel(), robot.NUM_JOINTS,
                             self.dt)  # fmt: skip
        put(self.action_delay, sel, d.action_delay.clamp(0, self.action_ring.shape[1] - 1))
        put(self.encoder_bias, sel, d.encoder_bias)
        put(self._measured_bias, sel, ob.on_measured_part("joint_pos", d.encoder_bias))
        put(self.push_interval, sel, d.push_interval)
        if rz.enabled:
            put(self.friction, sel, d.friction)
            self.sim.set_friction(sel, d.friction)
            self.sim.set_body_mass(sel, self.sim.default_body_mass * d.mass_scale)
            com = self.sim.default_body_com_b.expand(rows(sel), -1, -1).clone()
            com[:, self._com_ids] += d.com_offset_b
            self.sim.set_body_com(sel, com)
        return d

    def _first_state(
        self, sel: Tensor, clip: Tensor, start: Tensor, seed: Tensor, spec: EpisodeSpec,
        d: rnd.EpisodeDraws, tile: Tensor, spawn_xy: Tensor, ground0: Tensor,
    ) -> tuple[Tensor, Tensor, Tensor]:
        """The episodes' first ``(qpos [·, 36], qvel [·, 35])``: the reference's first frame,
        perturbed, or a fallen state of the recovery pool; and which are recovery starts."""
        m, dev = rows(sel), self.device
        ref = self.reference.read_frame(clip, start)  # the first frame only
        self._start_ref = ref  # the index path's _finish_episodes reads the same frames
        ref_root_w = ref.body_pos_w[:, 0]
        ref_root_quat_w = ref.body_quat_w[:, 0]
        dyaw = R.quat_from_yaw(d.init_root[:, 2])
        qpos = torch.empty(m, 36, device=dev)
        qpos[:, :2] = spawn_xy + d.init_root[:, :2]
        qpos[:, 2] = ref_root_w[:, 2] + ground0
        qpos[:, 3:7] = R.quat_mul(dyaw, ref_root_quat_w)
        lim = self.layout.joint_limits
        qpos[:, 7:] = torch.minimum(torch.maximum(ref.joint_pos + d.init_joint_pos, lim[:, 0]),
                                    lim[:, 1])  # fmt: skip
        qvel = torch.empty(m, 35, device=dev)
        qvel[:, :3] = R.quat_apply(dyaw, ref.body_lin_vel_w[:, 0]) + d.init_root[:, 3:6]
        qvel[:, 3:6] = (
            R.quat_apply_inverse(ref_root_quat_w, ref.body_ang_vel_w[:, 0]) + d.init_root[:, 6:9]
        )
        qvel[:, 6:] = ref.joint_vel
        rec = torch.zeros(m, dtype=torch.bool, device=dev)
        ref_start_xy = spawn_xy  # where the reference's root starts
        pool = self.recovery_pool
        if pool is not None:
            u = rnd.counter_uniform(seed, 0, rnd.PURPOSE["recovery"], 2)
            rec = (u[:, 0] < self.recovery.fraction) & ~spec.given
            if self.sync_free or bool(rec.any()):
                if pool.tiles is None:  # flat pool: placed at the spawn point
                    pq, pv = pool.pick(u[:, 1], spawn_xy, ground0, d.init_root[:, 2])
                else:  # terrain pool: a state of the episode's tile, where it lay
                    pq, pv, found = pool.pick_on_tile(u[:, 1], tile)
                    rec = rec & found
                    ref_start_xy = torch.where(rec[:, None], pq[:, :2], spawn_xy)
                qpos = torch.where(rec[:, None], pq, qpos)
                qvel = torch.where(rec[:, None], pv, qvel)
        put(self.ref_offset_w, sel, torch.nn.functional.pad(ref_start_xy - ref_root_w[:, :2], (0, 1)))
        put(self.recovering, sel, rec)
        return qpos, qvel, rec

    def _finish_episodes(self, sel: Tensor) -> None:
        """Per-episode buffers of selection ``sel`` after the sim reset them (compiled with
        ``cfg.compile`` on the mask path)."""
        if self.cfg.compile and is_mask(sel):
            self._compiled_part("finish")(sel, Readouts(self.sim, contact=False))
        else:
            self._finish_from(sel, self.sim)

    def _finish_from(self, sel: Tensor, sim) -> None:
        """`_finish_episodes` with the sim's read-outs ``sim`` (the sim, or `Readouts`)."""
        if self.sync_free:  # (its segments run as separate CUDA graphs: read again)
            ref = self.reference.read_frame(take(self.clip_id, sel), take(self.start_frame, sel))
        else:  # the frames _start_episodes just read for the same selection
            ref = self._start_ref
        for buf in (self.action_ring, self.prev_action, self.episode_return, self.phase_time):
            put(buf, sel, 0.0)
        put(self.fail_count, sel, 0)
        if self.elevation is not None:
            self.elevation.reset(sel, episode_ids=take(self.episode_seed, sel))
        body_lin_vel_w = take(sim.body_lin_vel_w, sel)
        ee = self.layout.end_effectors
        put(self.prev_anchor_lin_vel, sel, body_lin_vel_w[:, self.layout.anchor])
        put(self.prev_ee_vel, sel, body_lin_vel_w[:, ee])
        put(self.prev_ref_ee_vel, sel, ref.body_lin_vel_w[:, ee])
        # a reset world has no contact forces until it steps: its reference's contacts stand in
        put(self.prev_contact, sel, ref.contacts.bool())
