"""``mjwarp`` backend: mujoco-warp on CUDA (or the warp CPU device, for tests).

All worlds live in one `mujoco_warp.Data`; torch reads and writes its arrays in place through
zero-copy `wp.to_torch` views. The randomisable model fields are put on the device with a
leading world dimension (``put_model(batch_sizes=...)``; mujoco-warp indexes such fields by
``worldid % shape[0]``), so per-world values are plain tensor writes. On CUDA the
``decimation`` substeps, and the kinematics refresh after a reset, are captured once as CUDA
graphs and replayed. A reset refreshes kinematics only (mujoco-warp runs every world, and a full
forward pass would cost about one more substep per control step).

The solver's iteration caps are the model's (``<option iterations ls_iterations>``, kept low for
speed): falling robots hit them every step, so those two notices are not printed; buffer and
contact overflows (lost constraints) still are.
"""

from __future__ import annotations

import contextlib

import mujoco
import mujoco_warp as mjw
import numpy as np
import torch
import warp as wp
from torch import Tensor

from pgmt.selection import put
from pgmt.sim.base import BATCHED_MODEL_FIELDS, BatchedSim
from pgmt.sim.config import SimConfig

wp.config.quiet = True  # no banner on init
wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)  # no per-kernel load lines


def _contact_free_template(model: mujoco.MjModel) -> mujoco.MjData:
    """The host state `put_data` copies into every world: the model's reference pose after a
    forward pass with contacts disabled. That pose may intersect the terrain (the robot stands
    at the origin), and mujoco-warp refuses a template holding more contacts than ``nconmax``;
    every world is reset before its first step, whose collision pass finds the real contacts."""
    data = mujoco.MjData(model)
    flags = model.opt.disableflags
    model.opt.disableflags = flags | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    try:
        mujoco.mj_forward(model, data)
    finally:
        model.opt.disableflags = flags
    return data


_LOST_PHYSICS = sum(
    int(getattr(mjw.OverflowType, name))
    for name in ("NEFC", "NJMAX_NNZ", "BROADPHASE", "NARROWPHASE", "CCD", "HFIELD", "EPA_HORIZON")
)
"""the overflows that drop contacts or constraint rows (EPA_HORIZON: the penetration search
gives up and its pair makes no contact); not the solver's iteration caps, and not BADQACC,
which the env sees as a non-finite state"""


class MjwarpSim(BatchedSim):
    """`BatchedSim` on mujoco-warp."""

    backend = "mjwarp"

    def __init__(
        self,
        model: mujoco.MjModel,
        num_worlds: int,
        device: str | torch.device,
        decimation: int,
        nconmax: int = 48,
        njmax: int = 192,
        nccdmax: int | None = SimConfig.nccdmax,
        use_cuda_graph: bool = True,
    ):
        tdev = torch.device(device)
        if tdev.type == "cuda":
            if not torch.cuda.is_available():
                raise ValueError("device='cuda' requested but torch sees no CUDA device")
            if tdev.index is None:
                tdev = torch.device("cuda", torch.cuda.current_device())
        elif tdev.type != "cpu":
            raise ValueError(f"the mjwarp backend runs on 'cpu' or 'cuda', got device={device!r}")
        for name, value in (("nconmax", nconmax), ("njmax", njmax)):
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        if nccdmax is not None and (not isinstance(nccdmax, int) or not 1 <= nccdmax <= nconmax):
            raise ValueError(f"nccdmax must be None or an int in [1, nconmax={nconmax}], "
                             f"got {nccdmax!r}")  # fmt: skip
        super().__init__(model, num_worlds, tdev, decimation)
        self.nconmax, self.njmax, self.nccdmax = nconmax, njmax, nccdmax
        wp.init()
        self._wp_device = wp.device_from_torch(tdev)
        self.use_cuda_graph = bool(use_cuda_graph) and self._wp_device.is_cuda
        self._graph = None
        self._refresh_graph = None
        if self._wp_device.is_cuda:
            self._stream = torch.cuda.Stream(device=tdev)
            self._wp_stream = wp.stream_from_torch(self._stream)
        with self._scope():
            self._m = mjw.put_model(
                model, batch_sizes={f: num_worlds for f in BATCHED_MODEL_FIELDS}
            )
            capped = mjw.OverflowType.ITERATIONS | mjw.OverflowType.LS_ITERATIONS
            self._m.opt.warn_overflow = int(self._m.opt.warn_overflow) & ~int(capped)
            self._d = mjw.put_data(model, _contact_free_template(model), nworld=num_worlds,
                                   nconmax=nconmax, njmax=njmax, nccdmax=nccdmax)  # fmt: skip
        d = self._d
        view = wp.to_torch
        self._views: dict[str, Tensor] = {
            "qpos": view(d.qpos),  # [N, nq]
            "qvel": view(d.qvel),  # [N, nv]
            "xpos": view(d.xpos),  # [N, nbody, 3]
            "xquat": view(d.xquat),  # [N, nbody, 4] wxyz
            "cvel": view(d.cvel),  # [N, nbody, 6] (ang, lin)
            "subtree_com": view(d.subtree_com),  # [N, nbody, 3]
            "sensordata": view(d.sensordata),  # [N, nsensordata]
        }
        self._ctrl = view(d.ctrl)  # [N, nu]
        self._overflow = view(d.overflow)  # [N] int32 bits of mjw.OverflowType, kept to a reset
        self._xfrc = view(d.xfrc_applied)  # [N, nbody, 6]
        self._state_to_clear = [
            view(a)
            for a in (d.qacc_warmstart, d.act, d.qfrc_applied, d.xfrc_applied, d.time, d.overflow)
            if a.size
        ]
        self._fields = {f: view(getattr(self._m, f)) for f in BATCHED_MODEL_FIELDS}
        acc = np.flatnonzero(model.sensor_needstage == mujoco.mjtStage.mjSTAGE_ACC)
        cols = np.concatenate(
            [model.sensor_adr[i] + np.arange(model.sensor_dim[i]) for i in acc] or [[]]
        )
        self._acc_sensor_cols = torch.as_tensor(cols, dtype=torch.long, device=tdev)
        if self.use_cuda_graph:
            self._capture()

    # ------------------------------------------------------------------ warp calls
    @contextlib.contextmanager
    def _scope(self):
        """Run warp work on the sim's device; on CUDA on the sim's own stream, ordered after
        (and before) torch's current stream by stream waits, without host syncs. (The legacy
        default stream torch uses cannot be captured into a graph.)"""
        if not self._wp_device.is_cuda:
            with wp.ScopedDevice(self._wp_device):
                yield
            return
        current = torch.cuda.current_stream(self.device)
        self._stream.wait_stream(current)
        with wp.ScopedStream(self._wp_stream):
            yield
        current.wait_stream(self._stream)

    def _refresh_kinematics(self) -> None:
        """Positions, velocities and pos/vel sensors at the current state (no dynamics)."""
        mjw.kinematics(self._m, self._d)
        mjw.com_pos(self._m, self._d)
        mjw.com_vel(self._m, self._d)
        mjw.sensor_pos(self._m, self._d)
        mjw.sensor_vel(self._m, self._d)

    def _substeps(self) -> None:
        for _ in range(self.decimation):
            mjw.step(self._m, self._d)
        self._refresh_kinematics()

    def _capture(self) -> None:
        """Compile (one un-captured run), then capture the substeps; the state is restored."""
        saved = {k: v.clone() for k, v in self._views.items() if k in ("qpos", "qvel")}
        saved_clear = [t.clone() for t in self._state_to_clear]
        with self._scope():
            self._substeps()
            with wp.ScopedCapture(device=self._wp_device, stream=self._wp_stream) as capture:
                self._substeps()
            with wp.ScopedCapture(device=self._wp_device, stream=self._wp_stream) as refresh:
                self._refresh_kinematics()
        self._graph = capture.graph
        self._refresh_graph = refresh.graph
        self._views["qpos"].copy_(saved["qpos"])
        self._views["qvel"].copy_(saved["qvel"])
        for t, s in zip(self._state_to_clear, saved_clear, strict=True):
            t.copy_(s)
        with self._scope():
            mjw.forward(self._m, self._d)

    # ------------------------------------------------------------------ hooks
    def _refresh(self) -> None:
        with self._scope():
            if self._refresh_graph is not None:
                wp.capture_launch(self._refresh_graph)
            else:
                self._refresh_kinematics()

    def _reset(self, env_ids: Tensor, qpos: Tensor, qvel: Tensor, ctrl: Tensor) -> None:
        self._views["qpos"][env_ids] = qpos
        self._views["qvel"][env_ids] = qvel
        self._ctrl[env_ids] = ctrl
        for t in self._state_to_clear:
            t[env_ids] = 0
        self._views["sensordata"][env_ids[:, None], self._acc_sensor_cols] = 0
        self._refresh()

    def _reset_masked(self, mask: Tensor, qpos: Tensor, qvel: Tensor, ctrl: Tensor) -> None:
        put(self._views["qpos"], mask, qpos.to(self._views["qpos"].dtype))
        put(self._views["qvel"], mask, qvel.to(self._views["qvel"].dtype))
        put(self._ctrl, mask, ctrl.to(self._ctrl.dtype))
        for t in self._state_to_clear:
            put(t, mask, 0)
        sensordata = self._views["sensordata"]
        acc = sensordata[:, self._acc_sensor_cols]
        sensordata[:, self._acc_sensor_cols] = torch.where(mask[:, None], 0, acc)
        self._refresh()

    def _step(self, ctrl: Tensor) -> None:
        self._ctrl.copy_(ctrl)
        with self._scope():
            if self._graph is not None:
                wp.capture_launch(self._graph)
            else:
                self._substeps()

    def _set_qvel(self, env_ids: Tensor, qvel: Tensor) -> None:
        self._views["qvel"][env_ids] = qvel
        self._refresh()

    def _set_qvel_masked(self, mask: Tensor, qvel: Tensor, refresh: bool) -> None:
        put(self._views["qvel"], mask, qvel.to(self._views["qvel"].dtype))
        if refresh:
            self._refresh()

    def _raw(self, name: str) -> Tensor:
        return self._views[name]

    def _applied_wrench(self) -> Tensor:
        return self._xfrc

    def _overflowed(self) -> Tensor:
        return (self._overflow & _LOST_PHYSICS) != 0

    def _model_field(self, name: str) -> Tensor:
        return self._fields[name]
