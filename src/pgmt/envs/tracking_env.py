"""``TrackingEnv``: the PGMT motion-tracking task as a batched TorchRL ``EnvBase``.

One env = ``N`` worlds of a ``pgmt.sim.BatchedSim``; every per-env quantity is a tensor on the
simulator's device. Resets happen inside ``_step`` (TorchRL native auto-reset, the instance
flag ``_torchrl_native_autoreset = True``): ``("next", obs)`` of a finished env holds the first
observation of its new episode, which ``step_and_maybe_reset`` moves to the root and replaces
by NaN in the ``next`` copy; the last observation of an episode is therefore not returned (the
trainer bootstraps truncations from V(s_t)). ``done``/``terminated``/``truncated`` keep their
meaning: a tracking failure terminates, the horizon and the clip's end truncate. Rewards are
``[N, G]``, one column per ``env.reward_groups``.

Episode = (clip id, start frame, terrain tile, episode seed). Every random draw of an episode
(randomisation, pushes, noise, delay, recovery start) is a counter hash of (episode seed, step,
purpose), see ``pgmt.envs.randomization``; evaluation passes specs via ``set_episode_specs``.

Step order: action → delay ring → PD targets → physics → pushes → read-outs → rewards →
terminations/truncations → bookkeeping → resets of finished envs → observations.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from pgmt import robot
from pgmt import rotations as R
from pgmt.envs import observations as ob
from pgmt.envs import placement as pl
from pgmt.envs import randomization as rnd
from pgmt.envs import relaxation as rx
from pgmt.envs import terminations as tm
from pgmt.envs.actuation import ActuationMixin
from pgmt.envs.autoreset import FastAutoresetMixin
from pgmt.envs.config import EnvConfig
from pgmt.envs.episode_stats import EpisodeStatsMixin
from pgmt.envs.episodes import EpisodeStartMixin, PendingSpecs
from pgmt.envs.ground import GroundGrid
from pgmt.envs.layout import g1_layout
from pgmt.envs.recovery import RecoveryPool, RecoverySchedule
from pgmt.envs.reference import ClipSource, ReferenceSource, check_source
from pgmt.envs.rewards import RewardManager
from pgmt.envs.segments import Readouts, SegmentedStepMixin
from pgmt.envs.state import TrackingState
from pgmt.selection import is_mask
from pgmt.sim.base import concrete_device
from pgmt.terrain.config import FAMILIES


class TrackingEnv(
    ActuationMixin, EpisodeStartMixin, FastAutoresetMixin, SegmentedStepMixin,
    EpisodeStatsMixin, EnvBase,
):
    """Batched G1 motion tracking over ``pgmt.sim`` (either backend), stage 1 or 2.

    Args:
        cfg: the env config (stage, N, backend, device, rewards, ...).
        motions: a ``pgmt.motion.MotionLibrary`` on ``cfg.device``.
        sim: an existing ``BatchedSim`` of ``cfg.num_envs`` worlds (built from the scene if None).
        terrain: a ``pgmt.terrain.Terrain`` (stage ``inject``; None = flat ground).
        sampler: an ``AdaptiveSampler`` (None: built when ``cfg.adaptive_sampling``; uniform
            sampling otherwise).
        curriculum, elevation: ``TerrainCurriculum`` / ``ElevationMap`` (stage ``inject``).
        recovery_pool: a ``RecoveryPool`` (None: loaded from ``cfg.recovery.pool_path`` if set).
        reference: where every reference read comes from (`pgmt.envs.reference`; None: the
            clips of ``motions``). ``motions`` still holds the episodes' clip bookkeeping.
    """

    _torchrl_native_autoreset = True
    batch_locked = True

    def __init__(
        self,
        cfg: EnvConfig,
        motions,
        sim=None,
        terrain=None,
        sampler=None,
        curriculum=None,
        elevation=None,
        recovery_pool: RecoveryPool | None = None,
        reference: ReferenceSource | None = None,
    ) -> None:
        device = concrete_device(cfg.device)
        n = cfg.num_envs
        super().__init__(device=device, batch_size=torch.Size([n]))
        self.__dict__["_torchrl_native_autoreset"] = True
        self.cfg = cfg
        self.motions = motions
        self.stage = cfg.stage
        self.inject = cfg.stage == "inject"
        if sim is None:
            from pgmt.sim import build_scene, make_sim

            sim = make_sim(cfg.backend, build_scene(terrain), n, device=device,
                           decimation=cfg.decimation)  # fmt: skip
        if sim.num_worlds != n or sim.device != device:
            raise ValueError(
                f"sim has {sim.num_worlds} worlds on {sim.device}; the env config asks for "
                f"{n} on {device}: build the sim with the same num_worlds and device"
            )
        self.sim = sim
        self.dt = float(sim.control_dt)
        self.frame_ratio = self.dt * float(motions.fps)  # motion frames per control step
        self.reference = (reference if reference is not None
                          else ClipSource(motions, cfg.num_future, self.frame_ratio))
        if reference is not None:
            check_source(reference, cfg.num_future, self.frame_ratio)
        self.integer_frames = self.reference.integer
        # stage 1 tracks pure velocity; position correction is a stage-2 feature
        self._pos_corr = (
            cfg.position_correction if self.inject else rx.PositionCorrectionConfig(lambda_pos=0.0)
        )
        self.layout = g1_layout(sim.model, device)
        self.reward_groups = cfg.reward_groups
        self.rewards = None  # built below, once it is known whether recovery starts exist
        self.num_future = cfg.num_future
        self.horizon_steps = int(round(cfg.terminations.horizon_s / self.dt))
        self.grace_steps = int(round(cfg.terminations.recovery_grace_s / self.dt))
        if cfg.terminations.end_of_clip not in ("truncate", "hold"):
            raise ValueError(
                f"TerminationConfig.end_of_clip={cfg.terminations.end_of_clip!r}; "
                "use 'truncate' or 'hold'"
            )
        f32 = dict(dtype=torch.float32, device=device)
        self._action_scale = torch.tensor(np.array(robot.ACTION_SCALE), **f32)
        self._default_q = self.layout.default_joint_pos
        self._com_ids = torch.as_tensor(
            [list(robot.BODY_NAMES).index(b) for b in cfg.randomization.com_bodies],
            dtype=torch.long, device=device,
        )  # fmt: skip
        self._noise_scale = ob.measured_part_vector(cfg.randomization.obs_noise).to(device)  # [67]

        # terrain (stage 2) -------------------------------------------------------------------
        self.terrain = terrain
        self.ground = GroundGrid.from_terrain(terrain, device) if terrain is not None else None
        if terrain is not None:  # tiles an episode spec may name, as device tables
            levels = np.arange(terrain.num_levels)[:, None]
            cols = np.arange(terrain.num_cols)[None, :]
            self._tile_center_w = torch.as_tensor(
                np.asarray(terrain.tile_center_w(levels, cols)), dtype=torch.float32, device=device
            )  # [L, C, 2]
            self._tile_family = torch.as_tensor(terrain.tile_family, device=device).long()  # [L, C]
        self.curriculum = curriculum
        self.elevation = elevation
        if self.inject and terrain is not None:  # defaults when the caller passes none
            from pgmt.terrain.config import CurriculumConfig, ElevationConfig

            if self.curriculum is None:
                from pgmt.terrain.curriculum import TerrainCurriculum

                self.curriculum = TerrainCurriculum(
                    terrain, CurriculumConfig(), n, device, seed=cfg.seed
                )
            if self.elevation is None:
                from pgmt.terrain.elevation import ElevationMap

                self.elevation = ElevationMap(terrain, ElevationConfig(), n, device, seed=cfg.seed)
        self._map_size = None  # elevation map cells per side (stage 2; flat: the default map)
        if self.inject:
            from pgmt.terrain.config import ElevationConfig

            self._map_size = (self.elevation.cfg.size if self.elevation is not None
                              else ElevationConfig().size)  # fmt: skip
        self._compat_table = None
        if self.curriculum is not None and hasattr(self.curriculum, "max_level_table"):
            self._compat_table = self.curriculum.max_level_table(motions.tag_names)  # [T, F]
        # the episode's window, read for its placement on the tile: root and both feet
        self._window_frames = int(round(self.horizon_steps * self.frame_ratio))
        self._window_xy = None  # [F, 3, 2] root and feet xy of every library frame (terrain)
        if terrain is not None:
            bodies = torch.cat((torch.zeros(1, dtype=torch.long), self.layout.feet.cpu().long()))
            self._window_xy = motions.body_pos_w[:, bodies.to(device), :2].contiguous()
        self._foot_patch = pl.foot_patch(cfg.placement.foot_half_extent_m, device)
        self._sole_depth = torch.tensor(  # [2] m from a foot body's origin down to its sole
            [-float(robot.sole_points(sim.model, int(b))[:, 2].min())
             for b in sim.layout.body_ids[self.layout.feet.cpu().numpy()]],
            **f32,
        )  # fmt: skip
        self.relaxation = (
            rx.Relaxation(
                cfg.relaxation, FAMILIES,
                {"link_pos": self.layout.lower_bodies.numel(),
                 "link_ori": self.layout.lower_bodies.numel(),
                 "joint_pos": self.layout.lower_joints.numel()}, device,
            )
            if self.inject else None
        )  # fmt: skip

        # sampling, recovery -----------------------------------------------------------------
        self._seed = int(cfg.seed)  # base of training episode seeds (``set_seed`` changes it)
        self._gen = torch.Generator(device=device)
        self._gen.manual_seed(cfg.seed)
        if sampler is None and cfg.adaptive_sampling:
            from pgmt.motion.sampler import AdaptiveSampler

            sampler = AdaptiveSampler(motions.num_frames, motions.fps, device=device)
        self.sampler = sampler
        if recovery_pool is None and cfg.recovery.enabled and cfg.recovery.pool_path:
            recovery_pool = RecoveryPool.load(cfg.recovery.pool_path, device)
        self.recovery_pool = recovery_pool if cfg.recovery.enabled else None
        self.recovery = RecoverySchedule(cfg.recovery, device)
        # without a pool no env is ever recovering: the upward-velocity term is identically 0
        skip = () if self.recovery_pool is not None else ("recovery_upward_vel",)
        self.rewards = RewardManager(cfg.rewards, self.reward_groups, self.dt, skip=skip)

        # per-env state ----------------------------------------------------------------------
        lg = dict(dtype=torch.long, device=device)
        j, e, nf = robot.NUM_JOINTS, self.layout.end_effectors.numel(), 2
        self.clip_id = torch.zeros(n, **lg)
        self.start_frame = torch.zeros(n, **lg)
        self.step_count = torch.zeros(n, **lg)
        self.episode_seed = torch.zeros(n, **lg)
        self.episode_index = torch.zeros(n, **lg)
        self.family = torch.zeros(n, **lg)
        self.level = torch.zeros(n, **lg)
        self.recovering = torch.zeros(n, dtype=torch.bool, device=device)
        self.fail_count = torch.zeros(n, **lg)
        self.term_delay = torch.zeros(n, **lg)
        self.ref_offset_w = torch.zeros(n, 3, **f32)  # reference placement: xy shift, z = 0
        self.ref_nonflat_share = torch.zeros(n, **f32)  # of the episode's window (placement)
        d_max = max(int(cfg.randomization.action_delay_steps[1]), 0)
        self.action_ring = torch.zeros(n, d_max + 1, j, **f32)  # newest first
        self.action_delay = torch.zeros(n, **lg)
        self.prev_action = torch.zeros(n, j, **f32)
        self.encoder_bias = torch.zeros(n, j, **f32)
        self.friction = torch.ones(n, **f32)
        self.push_interval = torch.full((n,), 1 << 30, **lg)
        self._push_scale = rnd.push_scale(cfg.randomization, device)  # [3] m/s
        rz = cfg.randomization
        self._pushes = rz.enabled and rz.push_vel_xy + rz.push_vel_z > 0
        self.disturbances = None  # set_disturbances: evaluation's pushes and kicks
        self.prev_anchor_lin_vel = torch.zeros(n, 3, **f32)
        self.prev_ee_vel = torch.zeros(n, e, 3, **f32)
        self.prev_ref_ee_vel = torch.zeros(n, e, 3, **f32)
        self.prev_contact = torch.zeros(n, nf, dtype=torch.bool, device=device)
        self.phase_time = torch.zeros(n, nf, **f32)
        self.relax_shift: dict[str, Tensor] = {}  # name -> [N, E], rewritten at episode starts
        if self.relaxation is not None:
            zero = torch.zeros(n, **lg)
            self.relax_shift = {k: torch.zeros_like(v)
                                for k, v in self.relaxation.shifts(zero, zero).items()}  # fmt: skip
        self._action_clip = float(cfg.action_clip)
        self._action_bad = torch.zeros(n, dtype=torch.bool, device=device)  # this step's action
        self._obs_bad = torch.zeros(n, dtype=torch.bool, device=device)  # the last observation
        self._nonfinite = torch.zeros(n, dtype=torch.bool, device=device)  # ended non-finite
        self.sim_overflowed = torch.zeros(n, dtype=torch.bool, device=device)
        """``[N]`` the env's physics lost contacts or constraint rows since its episode began
        (`BatchedSim.overflowed`, as of this step's physics, before any reset)"""
        self.ended_by = torch.zeros(n, len(tm.END_REASONS), dtype=torch.bool, device=device)
        """``[N, R]`` what ended each env's episode early this step (`terminations.END_REASONS`:
        the failure tests that held, or non-finite; all False where none ended)"""
        self._measured_bias = torch.zeros(n, ob.MEASURED.stop, **f32)  # encoder bias on joint_pos
        self._episode_block = torch.zeros(n, len(FAMILIES) + 3, **f32)
        self.history = ob.HistoryBuffer(n, cfg.history_len, ob.PROPRIO_DIM, device)
        self.episode_return = torch.zeros(n, len(self.reward_groups), **f32)
        self.pending_specs = PendingSpecs(n, device)
        self._spec_episode = torch.zeros(n, **lg)  # 1: the current episode came from a spec
        self._stats = self._zero_stats()
        self._priv = ob.privileged_layout(robot.NUM_BODIES)
        self._all_ids = torch.arange(n, device=device)
        self._family_ids = torch.arange(len(FAMILIES), device=device)
        self._graphs: dict | None = None  # CUDA graphs of the sync-free step's segments
        self.sync_free = self.device.type != "cpu"
        """Resets and pushes by masks over all envs (no host reads; the default off the CPU)
        instead of by the indices of the envs concerned (cheaper where host reads are free)."""
        self._make_specs()
        self._io = self._io_buffers()
        self._compiled = None  # EnvConfig.compile: the compiled step parts, built on first use

    def __setattr__(self, name: str, value) -> None:
        # EnvBase is an nn.Module, whose __setattr__ costs ~10 µs; rebinding a plain attribute
        # (already in __dict__: never a parameter, buffer or submodule) may skip it
        if name in self.__dict__ and not isinstance(value, (torch.nn.Module, torch.nn.Parameter)):
            self.__dict__[name] = value
        else:
            super().__setattr__(name, value)

    # ---- specs ---------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        n, dev = self.cfg.num_envs, self.device
        shapes = ob.observation_shapes(self.cfg.history_len, self.num_future, self._priv["dim"],
                                       self._map_size)  # fmt: skip
        obs = {key: Unbounded(shape=(n, *shape), device=dev) for key, shape in shapes.items()}
        self.observation_spec = Composite(
            obs=Composite(obs, shape=(n,), device=dev), shape=(n,), device=dev
        )
        self.action_spec = Unbounded(shape=(n, robot.NUM_JOINTS), device=dev)
        self.reward_spec = Unbounded(shape=(n, len(self.reward_groups)), device=dev)
        done = Categorical(2, shape=(n, 1), dtype=torch.bool, device=dev)
        self.done_spec = Composite(
            done=done.clone(), terminated=done.clone(), truncated=done.clone(), shape=(n,),
            device=dev,
        )  # fmt: skip

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self._seed = int(seed)
            self._gen.manual_seed(int(seed))

    def eval_readout(self) -> dict[str, Tensor]:
        """Robot and reference state after the last step, as evaluation metrics compare them.

        World-frame body poses ``[N, B, ·]`` (the reference placed where the episode put it),
        joint positions ``[N, 29]``, foot contact forces ``[N, 2, 3]`` and reference foot
        contacts ``[N, 2]``. Envs reset in that step already show their new episode.
        """
        ref = self._ref
        return {
            "body_pos_w": self.sim.body_pos_w, "body_quat_w": self.sim.body_quat_w,
            "joint_pos": self.sim.qpos[:, 7:],
            "ref_body_pos_w": ref.body_pos_w + self.ref_offset_w.unsqueeze(1),
            "ref_body_quat_w": ref.body_quat_w, "ref_joint_pos": ref.joint_pos,
            "foot_contact_force_w": self.sim.foot_contact_force_w,
            "ref_contacts": self._ref_contacts.bool(),
        }  # fmt: skip

    def episode_info(self) -> dict[str, Tensor]:
        """The current episode of every env: clip, start frame, seed, tile, step, recovering."""
        return {
            "clip_id": self.clip_id.clone(), "start_frame": self.start_frame.clone(),
            "episode_seed": self.episode_seed.clone(), "terrain_family": self.family.clone(),
            "terrain_level": self.level.clone(), "step": self.step_count.clone(),
            "recovering": self.recovering.clone(),
            "ref_nonflat_share": self.ref_nonflat_share.clone(),
        }  # fmt: skip

    # ---- TorchRL hooks ---------------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        n = self.cfg.num_envs
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(n)
        if mask is None:
            mask = torch.ones(n, dtype=torch.bool, device=self.device)
        sel = self._reset_envs(mask)
        out = self._observe(self._read_state(), reset_sel=sel, push_history=False)
        false = torch.zeros(n, 1, dtype=torch.bool, device=self.device)
        out.update({"done": false, "terminated": false.clone(), "truncated": false.clone()})
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action")
        if self.sync_free:
            return self._step_sync_free(action)
        action = self._safe_action(action)
        self.sim.step(self._pre_physics(action))
        if self.cfg.compile:  # rewards and observations compiled, resets (indices) eager
            reward, terminated, truncated, done = self._post_outputs(action)
            if bool(done.any()):
                self._record_finished(done, terminated, truncated)
                self._reset_envs(done)
            out = self._wrap_obs(self._observe_outputs(done))
        else:
            reward, terminated, truncated, done, state = self._post_physics(action)
            sel = None
            if bool(done.any()):
                self._record_finished(done, terminated, truncated)
                sel = self._reset_envs(done)
                state = self._read_state()
            out = self._observe(state, reset_sel=sel)
        for key, value in (("reward", reward), ("done", done.unsqueeze(-1)),
                           ("terminated", terminated.unsqueeze(-1)),
                           ("truncated", truncated.unsqueeze(-1))):  # fmt: skip
            out._set_str(key, value, validated=True, inplace=False)  # shapes of the specs
        return out

    def _post_physics(
        self, action: Tensor, sim: Readouts | None = None
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, TrackingState]:
        """After the physics: rewards ``[N, G]``, terminated/truncated/done ``[N]``, the state
        (``sim``: the read-outs, else ``self.sim``'s)."""
        cfg = self.cfg
        self.step_count += 1
        state = self._read_state(action=action, sim=sim)
        reward, terms = self.rewards.compute(state)
        reward = torch.nan_to_num(reward, nan=0.0, posinf=0.0, neginf=0.0)  # diverged worlds
        if terms:  # each term's unweighted value, summed over the worlds, for its mean per step
            values = torch.nan_to_num(torch.stack(list(terms.values())), 0.0, 0.0, 0.0)
            self._stats["terms"] += values.sum(-1)
        self._stats["term_steps"] += reward.shape[0]
        tests = tm.failure_tests(state, cfg.terminations)  # [N, len(tm.FAILURE_TESTS)]
        failing = tests.any(-1)
        self.fail_count.copy_(tm.update_failure_count(self.fail_count, failing))
        in_grace = self.recovering & (self.step_count <= self.grace_steps)
        terminated = tm.failure_terminated(self.fail_count, self.term_delay) & ~in_grace
        # a world whose action, state or last observation went non-finite ends (and is reset)
        sim = self.sim if sim is None else sim
        nonfinite = self._action_bad | self._obs_bad
        nonfinite = nonfinite | ~(torch.isfinite(sim.qpos).all(-1) & torch.isfinite(sim.qvel).all(-1))
        self._nonfinite.copy_(nonfinite)
        self.sim_overflowed.copy_(sim.overflowed)
        # the tests that ended each tracking failure (several may hold at once)
        ended = tests & (terminated & ~nonfinite).unsqueeze(-1)
        self._stats["ends"][: tests.shape[-1]] += ended.sum(0)
        self.ended_by.copy_(torch.cat((ended, nonfinite.unsqueeze(-1)), dim=-1))
        terminated = terminated | nonfinite
        truncated = tm.time_out(self.step_count, self.horizon_steps)
        if cfg.terminations.end_of_clip == "truncate":
            truncated = truncated | self._at_end
        truncated = truncated & ~terminated
        done = terminated | truncated
        self.episode_return += reward
        if self.sampler is not None:  # once per step, as its failure memory is in steps
            failed = terminated & (self._spec_episode == 0)  # spec episodes don't move it
            self.sampler.record(self.clip_id, self._frames(), failed)
        # carry per-step history into the next step
        self.prev_action.copy_(action)  # the caller may reuse its action buffer
        self._carry(state)
        return reward, terminated, truncated, done, state

    # ---- reading the world -----------------------------------------------------------------
    def _frames(self) -> Tensor:
        """[N] current motion frame (long when the control and motion rates agree)."""
        if self.integer_frames:
            return self.start_frame + self.step_count * int(round(self.frame_ratio))
        return (
            self.start_frame.to(torch.float32)
            + self.step_count.to(torch.float32) * self.frame_ratio
        )

    def _read_state(
        self, action: Tensor | None = None, sim: Readouts | None = None
    ) -> TrackingState:
        """This step's `TrackingState`. With ``action`` (the reward read) it has the bodies'
        contact forces; without (a read for observations only) ``body_contact_force_w`` is None:
        no observation uses it. ``sim``: the read-outs (default: ``self.sim``'s)."""
        sim = self.sim if sim is None else sim
        ref = self.reference.read(self.clip_id, self._frames())
        self._ref = ref
        self._at_end = ref.at_end
        ref_pos = ref.body_pos_w + self.ref_offset_w.unsqueeze(1)
        body_pos = sim.body_pos_w
        qpos, qvel = sim.qpos, sim.qvel
        ground = spread = None
        ref_contacts = ref.contacts
        if self.inject and self.ground is not None:  # the label of the placed reference's feet
            ref_feet = ref_pos[:, self.layout.feet]  # [N, 2, 3]
            sole_above = ref_feet[..., 2] - self._sole_depth - self.ground.height_at(
                ref_feet[..., :2]
            )  # fmt: skip
            ref_contacts = ref_contacts & (sole_above <= self.cfg.placement.contact_reach_m)
        self._ref_contacts = ref_contacts
        foot_force = sim.foot_contact_force_w
        contact = foot_force.norm(dim=-1) > self.cfg.rewards.contact_force_threshold
        if self.ground is not None:
            ground = self.ground.height_at(body_pos[..., :2])
            if self.inject:
                feet = self.layout.feet
                yaw = R.yaw_from_quat(sim.body_quat_w[:, feet])
                spread = self.ground.spread_at(
                    body_pos[:, feet, :2], yaw, self.cfg.rewards.touchdown_probe_half_extent
                )
        if spread is None and self.inject:
            spread = torch.zeros_like(foot_force[..., 0])
        state = TrackingState(
            layout=self.layout, dt=self.dt,
            body_pos_w=body_pos, body_quat_w=sim.body_quat_w,
            body_lin_vel_w=sim.body_lin_vel_w, body_ang_vel_w=sim.body_ang_vel_w,
            joint_pos=qpos[:, 7:], joint_vel=qvel[:, 6:],
            ref_body_pos_w=ref_pos, ref_body_quat_w=ref.body_quat_w,
            ref_body_lin_vel_w=ref.body_lin_vel_w, ref_body_ang_vel_w=ref.body_ang_vel_w,
            ref_joint_pos=ref.joint_pos, ref_joint_vel=ref.joint_vel,
            action=action if action is not None else self.prev_action,
            prev_action=self.prev_action,
            ground_height=ground, foot_force_w=foot_force,
            body_contact_force_w=sim.body_contact_force_w if action is not None else None,
            foot_contact=contact,
            prev_foot_contact=self.prev_contact, prev_phase_time=self.phase_time,
            touchdown_spread=spread, ref_contacts=ref_contacts,
            prev_anchor_lin_vel_w=self.prev_anchor_lin_vel, prev_ee_lin_vel_w=self.prev_ee_vel,
            prev_ref_ee_lin_vel_w=self.prev_ref_ee_vel,
            relax_shift=self.relax_shift, recovering=self.recovering,
            ref_anchor_yaw=ref.root_yaw if self.layout.anchor == 0 else None,
        )  # fmt: skip
        self._correct_velocity(state)
        return state

    def _correct_velocity(self, state: TrackingState) -> None:
        """Planar position error and corrected planar anchor velocities (now and future)."""
        ref = self._ref
        v_h = ref.fut_root_lin_vel_h  # [N, K, 2] planar velocities in their heading frames
        cs = ref.root_inv_heading_cs
        e_xy = rx.rotate_xy_cs(
            state.ref_anchor_pos_w[:, :2] - state.anchor_pos_w[:, :2], cs[:, 0], cs[:, 1]
        )  # [N, 2] planar error in the reference heading frame
        v_corr_h = rx.corrected_velocity(v_h, e_xy.unsqueeze(1), self._pos_corr)  # [N, K, 2]
        self._e_xy = e_xy
        self._v_corr_h = v_corr_h
        state.corrected_vel_xy_w = rx.rotate_xy(v_corr_h[:, 0], ref.root_yaw)

    def _carry(self, state: TrackingState) -> None:
        self.prev_anchor_lin_vel.copy_(state.body_lin_vel_w[:, self.layout.anchor])
        self.prev_ee_vel.copy_(state.ee_lin_vel_w)
        self.prev_ref_ee_vel.copy_(state.ref_ee_lin_vel_w)
        switched = state.foot_contact != self.prev_contact
        self.phase_time.copy_(torch.where(switched, 0.0, self.phase_time + self.dt))
        self.prev_contact.copy_(state.foot_contact)

    # ---- observations ----------------------------------------------------------------------
    def _observe(
        self, state: TrackingState, reset_sel: Tensor | None, push_history: bool = True
    ) -> TensorDict:
        return self._wrap_obs(self._observations(state, reset_sel, push_history))

    def _wrap_obs(self, obs: dict[str, Tensor]) -> TensorDict:
        # the env's own tensors, of the specs' shapes on its device: no validation pass
        size = self.batch_size
        return TensorDict._new_unsafe(
            {"obs": TensorDict._new_unsafe(obs, batch_size=size, device=self.device)},
            batch_size=size, device=self.device,
        )  # fmt: skip

    def _observations(
        self,
        state: TrackingState,
        reset_sel: Tensor | None,
        push_history: bool = True,
        sim: Readouts | None = None,
    ) -> dict[str, Tensor]:
        n = self.cfg.num_envs
        sim = self.sim if sim is None else sim
        rot = R.quat_to_matrix(state.anchor_quat_w)  # [N, 3, 3]
        anchor_ori = ob.anchor_ori_6d_from_matrices(rot, self._ref.root_rot_w)
        proprio = ob.proprio(anchor_ori=anchor_ori, ang_vel=sim.qvel[:, 3:6],
                             joint_pos=state.joint_pos - self._default_q,
                             joint_vel=state.joint_vel, prev_action=self.prev_action)  # fmt: skip
        if self.cfg.randomization.enabled:  # on what the sensors read, not the previous action
            noise = rnd.observation_noise(self.episode_seed, self.step_count, self._noise_scale)
            m = ob.MEASURED
            proprio[:, m] = proprio[:, m] + noise + self._measured_bias  # a fresh tensor
        obs_bad = ~torch.isfinite(proprio).all(-1)
        proprio = torch.nan_to_num(proprio, nan=0.0, posinf=0.0, neginf=0.0)  # history stays clean
        if reset_sel is not None and is_mask(reset_sel):
            self.history.fill(reset_sel, proprio)
        elif reset_sel is not None:
            self.history.fill_ids(reset_sel, proprio)
        history = self.history.buf.clone()  # a snapshot: the buffer is updated in place
        ref = self._ref
        reference = ob.reference_frames(
            ref.fut_joint_pos - self._default_q, ref.fut_joint_vel, self._v_corr_h
        )
        priv = ob.privileged(
            state, rot, anchor_ori, state.foot_contact, self._episode_block, self._e_xy
        )
        obs = {"proprio": proprio, "history": history, "reference": reference, "privileged": priv}
        if self.inject:
            if self.elevation is not None:
                yaw = R.yaw_from_quat(state.anchor_quat_w)
                obs["elevation"] = self.elevation.sample(state.anchor_pos_w, yaw)
            else:
                obs["elevation"] = torch.zeros(n, self._map_size, self._map_size,
                                               device=self.device)  # fmt: skip
        # the policy never sees a non-finite value; the world ends at its next step
        for key in ("reference", "privileged", "elevation"):
            if key in obs:
                x = obs[key]
                obs_bad = obs_bad | ~torch.isfinite(x).reshape(n, -1).all(-1)
                obs[key] = torch.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0)
        self._obs_bad.copy_(obs_bad)
        # history for the next step: this o_t becomes H's newest entry (a reset-only call keeps
        # the other envs' history; the reset envs' slots already all hold o_t)
        if push_history:
            self.history.push(proprio)
        return obs

    # ---- diagnostics and checkpoints -------------------------------------------------------
    def state_dict(self, *args, **kwargs) -> dict:  # type: ignore[override]
        """Curriculum, sampler and recovery schedule state (for checkpoints)."""
        out = {"recovery": self.recovery.state_dict(), "episode_index": self.episode_index.cpu()}
        if self.sampler is not None:
            out["sampler"] = self.sampler.state_dict()
        if self.curriculum is not None:
            out["curriculum"] = self.curriculum.state_dict()
        return out

    def load_state_dict(self, state: dict, *args, **kwargs) -> None:  # type: ignore[override]
        """Restore ``state_dict`` output (of an env with as many envs)."""
        saved_n = int(state["episode_index"].shape[0])
        if saved_n != self.cfg.num_envs:
            raise ValueError(
                f"the checkpoint's env state is for {saved_n} envs, this env has "
                f"{self.cfg.num_envs}: resume with num_envs={saved_n}, or train in a new run "
                "folder (a stage-1 checkpoint starts a stage-2 run of any size)"
            )
        self.recovery.load_state_dict(state["recovery"])
        self.episode_index.copy_(state["episode_index"].to(self.device))
        if "sampler" in state:
            if self.sampler is None:
                raise ValueError("checkpoint has sampler state but this env has no sampler")
            self.sampler.load_state_dict(state["sampler"])
        if "curriculum" in state:
            if self.curriculum is None:
                raise ValueError("checkpoint has curriculum state but this env has no curriculum")
            self.curriculum.load_state_dict(state["curriculum"])
