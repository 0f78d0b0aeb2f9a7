"""A policy's episodes in a `TrackingEnv`, drawn frame by frame (videos or the live viewer).

`EpisodePlayer` steps the env with the policy's mean action, as the matched evaluation does
(`pgmt.eval.runner`), and turns the state of each watched env into a `Decor`: the robot, the
placed reference as a ghost (raised by the ground under its start, as the env raises the
robot), measured (robot) and labelled (reference) foot contacts, for a policy that reads the
elevation map the map it observed (each cell at the anchor's height plus its value, so noise,
delay and missing cells, drawn red at their filled value, show), and the token centres a
terrain encoder writes to ``("latent", "terrain_xy_b")`` (the learned glimpse locations of
``glimpse``). Frame ``k`` shows the state the policy acts on at step ``k``, with what it
observed and chose there.
`render_episodes` writes one video per watched env.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from pgmt import rotations as R
from pgmt.eval.metrics import body_pos_error_m, foot_contact_from_force
from pgmt.render.draw import GLIMPSE_RADIUS_M, Decor
from pgmt.render.renderer import FollowCamera, OffscreenRenderer
from pgmt.render.scene import render_model, tile_region_half_m
from pgmt.render.video import VideoWriter

TERRAIN_XY_B = ("latent", "terrain_xy_b")
OBS_ELEVATION = ("obs", "elevation")


@dataclass
class EpisodeSummary:
    """How one watched episode went (the matched evaluation's definitions)."""

    env_id: int
    steps: int
    """Control steps until the step that ended the episode, or all of them."""
    duration_s: float
    fell: bool
    """Terminated before the last step (a tracking failure)."""
    completed: bool
    """Still in its episode after the last step (neither fell nor was cut by a time-out)."""
    body_pos_err_mean_m: float
    """Mean of `pgmt.eval.metrics.body_pos_error_m` over the states after the start while in
    the episode."""
    paths: tuple[Path, ...] = ()
    """The video files written (`render_episodes`)."""

    def status(self) -> str:
        t = f"{self.duration_s:.2f} s"
        what = "completed " + t if self.completed else ("FELL at " if self.fell else "cut at ") + t
        return f"{what}, mean body pos err {self.body_pos_err_mean_m:.3f} m"


def _rotate_xy(xy: np.ndarray, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack((c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]), -1)


class EpisodePlayer:
    """Runs one episode per env of ``env`` with ``policy`` and yields the `Decor` of each
    watched env (``env_ids``) while its episode lasts.

    The envs' episodes are the ones their next reset starts: fixed by the caller with
    ``env.set_episode_specs`` (else sampled as in training). ``titles[i]`` heads the overlay
    of ``env_ids[i]``; ``contact_force_threshold_n`` decides a robot foot's contact (N).
    """

    def __init__(
        self,
        env,
        policy,
        env_ids: Sequence[int] = (0,),
        titles: Sequence[str] | None = None,
        contact_force_threshold_n: float = 5.0,
    ) -> None:
        n = int(env.batch_size[0])
        self.env_ids = [int(k) for k in env_ids]
        if not self.env_ids or any(not 0 <= k < n for k in self.env_ids):
            raise ValueError(f"env_ids={list(env_ids)}: pick envs in [0, {n})")
        if titles is not None and len(titles) != len(self.env_ids):
            raise ValueError(f"{len(titles)} titles for {len(self.env_ids)} watched envs")
        self.env, self.policy = env, policy
        self.titles = list(titles) if titles is not None else [f"env {k}" for k in self.env_ids]
        self.threshold_n = float(contact_force_threshold_n)
        in_keys = getattr(policy, "in_keys", None)  # a blind policy's env still samples maps
        self._sees_map = in_keys is None or OBS_ELEVATION in list(in_keys)
        self.summaries: dict[int, EpisodeSummary] = {}
        self._err_sum = np.zeros(n)
        self._last: dict[int, Decor] = {}
        self._ghost_dz = np.zeros(n)  # the robot's start above its reference (m), see _decors

    def start_xy_w(self, env_id: int) -> np.ndarray:
        """World xy ``[2]`` of the pelvis of ``env_id`` now (after the reset: its start)."""
        return self.env.sim.qpos[env_id, :2].detach().cpu().numpy().astype(float)

    @torch.no_grad()
    def frames(self, steps: int, stride: int = 1) -> Iterator[dict[int, Decor]]:
        """Reset, then take ``steps`` control steps; at every ``stride``-th state (the start,
        the final state when ``stride`` divides ``steps``) yield ``{env_id: Decor}`` of the
        watched envs still in their episode. Afterwards `summaries` holds every watched
        episode's outcome."""
        if steps < 1 or stride < 1:
            raise ValueError(f"steps={steps}, stride={stride}: both must be >= 1")
        env, n = self.env, int(self.env.batch_size[0])
        dev = env.device
        alive = torch.ones(n, dtype=torch.bool, device=dev)
        ended_at = torch.full((n,), -1, dtype=torch.long, device=dev)  # the step that ended it
        fell = torch.zeros(n, dtype=torch.bool, device=dev)
        self._err_sum[:] = 0.0
        td = env.reset()
        # the env moves a reference in xy only and starts the robot raised by the ground under
        # its feet: the ghost is drawn raised as much, so it stands on the tile with the robot
        ro = env.eval_readout()
        self._ghost_dz = (env.sim.qpos[:, 2] - ro["ref_body_pos_w"][:, 0, 2]).cpu().numpy()
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            for step in range(steps + 1):
                err = self._errors()  # [N] at the state the policy acts on now
                if step > 0:
                    self._err_sum += np.where(alive.cpu().numpy(), err, 0.0)
                td = self.policy(td)  # also on the final state: its glimpses are drawn too
                if step % stride == 0:  # evenly spaced frames: a video plays in real time
                    yield self._decors(td, step, err, alive)
                if step == steps or not bool(alive[self.env_ids].any()):
                    break
                stepped, td = env.step_and_maybe_reset(td)
                nxt = stepped.get("next")
                done = nxt.get("done").reshape(n)
                terminated = nxt.get("terminated").reshape(n)
                ended_at = torch.where(alive & done, step + 1, ended_at)
                fell |= alive & done & terminated
                alive = alive & ~done
        ended, fell_np = ended_at.cpu().numpy(), fell.cpu().numpy()
        for k in self.env_ids:
            cut = ended[k] >= 0
            last = int(ended[k]) if cut else steps
            self.summaries[k] = EpisodeSummary(
                env_id=k, steps=last, duration_s=last * env.dt, fell=bool(fell_np[k]),
                completed=not cut, body_pos_err_mean_m=float(self._err_sum[k] / max(last - cut, 1)),
            )  # fmt: skip

    def final_decors(self) -> dict[int, Decor]:
        """The last frame of each watched env with its outcome in the overlay (after
        `frames` is exhausted)."""
        out = {}
        for i, k in enumerate(self.env_ids):
            text = f"{self.titles[i]}\n{self.summaries[k].status()}"
            out[k] = dataclasses.replace(self._last[k], text=text)
        return out

    def _errors(self) -> np.ndarray:
        ro = self.env.eval_readout()
        err = body_pos_error_m(ro["body_pos_w"], ro["body_quat_w"], ro["ref_body_pos_w"],
                               ro["ref_body_quat_w"])  # fmt: skip
        return err.cpu().numpy().astype(float)

    def _decors(self, td, step: int, err: np.ndarray, alive: torch.Tensor) -> dict[int, Decor]:
        env = self.env
        ro = env.eval_readout()
        ids = torch.as_tensor(self.env_ids, device=env.device)
        take = lambda x: x[ids].detach().cpu().numpy()  # noqa: E731 (the watched rows, numpy)
        qpos = take(env.sim.qpos).astype(float)
        ghost = np.concatenate(
            (take(ro["ref_body_pos_w"][:, 0]), take(ro["ref_body_quat_w"][:, 0]),
             take(ro["ref_joint_pos"])), axis=-1,
        ).astype(float)  # fmt: skip
        ghost[:, 2] += self._ghost_dz[self.env_ids]
        contacts = take(foot_contact_from_force(ro["foot_contact_force_w"], self.threshold_n))
        ref_contacts = take(ro["ref_contacts"])
        anchor = int(env.layout.anchor)
        anchor_pos = take(ro["body_pos_w"][:, anchor]).astype(float)  # [M, 3]
        yaw = take(R.yaw_from_quat(ro["body_quat_w"][:, anchor])).astype(float)  # [M]
        maps = glimpses = valid = None
        if self._sees_map and env.elevation is not None and OBS_ELEVATION in td.keys(True):
            maps, valid = take(td.get(OBS_ELEVATION)), take(env.elevation.valid)  # [M, S, S]
            grid_xy_b = env.elevation.grid_xy_b.cpu().numpy().astype(float)  # [S, S, 2]
        if TERRAIN_XY_B in td.keys(True):
            glimpses = take(td.get(TERRAIN_XY_B)).astype(float)  # [M, G, 2] anchor yaw frame
        out = {}
        alive_np = alive.cpu().numpy()
        for i, k in enumerate(self.env_ids):
            if not alive_np[k]:
                continue
            decor = Decor(qpos=qpos[i], ghost_qpos=ghost[i], contacts=contacts[i],
                          ghost_contacts=ref_contacts[i])  # fmt: skip
            if maps is not None:
                xy = anchor_pos[i, :2] + _rotate_xy(grid_xy_b, yaw[i])  # [S, S, 2]
                z = anchor_pos[i, 2] + maps[i].astype(float)  # heights are relative to the anchor
                decor.map_points_w = np.concatenate((xy, z[..., None]), -1).reshape(-1, 3)
                decor.map_valid = valid[i].reshape(-1)
            if glimpses is not None:
                xy = anchor_pos[i, :2] + _rotate_xy(glimpses[i], yaw[i])  # [G, 2]
                decor.glimpses_w = np.concatenate((xy, self._ground(xy)[:, None]), -1)
            decor.text = (f"{self.titles[i]}\nt {step * env.dt:5.2f} s   "
                          f"body pos err {err[k]:.3f} m")  # fmt: skip
            self._last[k] = decor
            out[k] = decor
        return out

    def _ground(self, xy_w: np.ndarray) -> np.ndarray:
        """Marker heights ``[G]`` (m): the ground under ``xy_w [G, 2]`` plus a marker radius."""
        terrain = self.env.terrain
        ground = terrain.height_at(xy_w) if terrain is not None else np.zeros(len(xy_w))
        return ground + GLIMPSE_RADIUS_M


def render_stride(control_dt: float, fps: float | None) -> tuple[int, float]:
    """``(stride, fps)``: every ``stride``-th control step becomes a frame, played at ``fps``
    (the control rate when ``fps`` is None; else the nearest rate that divides it)."""
    rate = 1.0 / control_dt
    if fps is None:
        return 1, rate
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps={fps}: use a frame rate > 0")
    stride = max(1, round(rate / fps))
    return stride, rate / stride


def render_episodes(
    env,
    policy,
    steps: int,
    out_paths: Sequence[str | Path | Sequence[str | Path]],
    env_ids: Sequence[int] | None = None,
    titles: Sequence[str] | None = None,
    width: int = 640,
    height: int = 480,
    fps: float | None = None,
    camera: FollowCamera | None = None,
    hold_s: float = 1.0,
    contact_force_threshold_n: float = 5.0,
) -> list[EpisodeSummary]:
    """Run ``steps`` control steps of ``policy`` in ``env`` (a `TrackingEnv`; ``policy`` e.g.
    `pgmt.build.load_eval_policy`) and write the episode of ``env_ids[i]`` (default ``0, 1,
    ...``) to ``out_paths[i]``: a ``.mp4`` or ``.gif`` path, or several (the same frames in
    each), its last frame held ``hold_s`` with the outcome. The envs' next episodes must be
    fixed beforehand (``env.set_episode_specs``) where they matter; the env is reset here and
    left after the last step. ``fps`` None: the control rate. Returns the summaries in
    ``env_ids`` order, each with its files."""
    paths = [(Path(p),) if isinstance(p, (str, Path)) else tuple(Path(q) for q in p)
             for p in out_paths]  # fmt: skip
    ids = list(range(len(paths))) if env_ids is None else [int(k) for k in env_ids]
    if len(ids) != len(paths):
        raise ValueError(f"{len(paths)} output paths for {len(ids)} envs to watch")
    stride, video_fps = render_stride(env.dt, fps)
    player = EpisodePlayer(env, policy, ids, titles, contact_force_threshold_n)
    writers = {(k, p): VideoWriter(p, video_fps)
               for k, ps in zip(ids, paths, strict=True) for p in ps}  # fmt: skip
    renderers: dict[int, OffscreenRenderer] = {}
    shared: dict[tuple, OffscreenRenderer] = {}
    try:
        for decors in player.frames(steps, stride):
            for k, decor in decors.items():
                if k not in renderers:
                    renderers[k] = _renderer_for(env, player.start_xy_w(k), width, height,
                                                 camera, shared)  # fmt: skip
                _append(writers, k, renderers[k].render(decor))
        for k, decor in player.final_decors().items():
            frame = renderers[k].render(decor)
            for _ in range(max(1, round(hold_s * video_fps))):
                _append(writers, k, frame)
    finally:
        for w in writers.values():
            w.close()
        for r in shared.values():
            r.close()
    out = []
    for k, ps in zip(ids, paths, strict=True):
        player.summaries[k].paths = ps
        out.append(player.summaries[k])
    return out


def _append(writers: dict, env_id: int, frame: np.ndarray) -> None:
    for (k, _), writer in writers.items():
        if k == env_id:
            writer.append(frame)


def ground_region(terrain, start_xy_w) -> tuple[tuple, tuple | None]:
    """``(key, region)``: the tile an episode starts on and the ground a video of it keeps
    (`pgmt.render.scene.render_model`'s ``region``: that tile and 2 m around it)."""
    if terrain is None:
        return ("floor",), None
    start = np.asarray(start_xy_w, dtype=float)
    level, col = (int(v) for v in terrain.tile_at(start))
    if level < 0:  # on the border: the ground about the start itself
        return ("border", *np.round(start, 1)), (start, tile_region_half_m(terrain))
    return (level, col), (terrain.tile_center_w(level, col), tile_region_half_m(terrain))


def _renderer_for(env, start_xy_w, width, height, camera, shared) -> OffscreenRenderer:
    """One renderer per terrain tile the watched episodes start on (the ground near it)."""
    key, region = ground_region(env.terrain, start_xy_w)
    if key not in shared:
        model = render_model(env.terrain, width, height, region=region)
        shared[key] = OffscreenRenderer(model, width, height, camera)
    return shared[key]
