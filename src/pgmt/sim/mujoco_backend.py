"""``mujoco`` backend: C MuJoCo on the CPU, worlds spread over a thread pool.

Built on `mujoco.batch.Batch` (MuJoCo >= 4): one persistent ``MjData`` per world, stepped on
``nthread`` native threads with the GIL released; per-world model fields (friction, masses,
COMs, gains) are the batch's expanded fields, so no per-world ``MjModel`` copies are needed.
State fields are float64 numpy views; torch tensors are made from them on read.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch
from mujoco import batch as mj_batch
from torch import Tensor

from pgmt.sim.base import BATCHED_MODEL_FIELDS, BatchedSim

_ARENA_FULL = [int(mujoco.mjtWarning.mjWARN_CONTACTFULL), int(mujoco.mjtWarning.mjWARN_CNSTRFULL)]
"""the warnings of a step whose contacts or constraints did not fit the arena (it drops them)"""
_RAW_FIELDS = ("qpos", "qvel", "xpos", "xquat", "cvel", "subtree_com", "sensordata")


class MujocoSim(BatchedSim):
    """`BatchedSim` on C MuJoCo (CPU only)."""

    backend = "mujoco"

    def __init__(
        self,
        model: mujoco.MjModel,
        num_worlds: int,
        device: str | torch.device,
        decimation: int,
        nthread: int = 0,
    ):
        if torch.device(device).type != "cpu":
            raise ValueError(f"the mujoco backend runs on the CPU only, got device={device!r}")
        if not isinstance(nthread, int) or nthread < 0:
            raise ValueError(f"nthread must be an int >= 0 (0: all cores), got {nthread!r}")
        super().__init__(model, num_worlds, device, decimation)
        self._batch = mj_batch.Batch(model, nsim=num_worlds, nthread=nthread, persistent=True)
        self.nthread = self._batch.nthread
        self._qpos = self._batch.bind("qpos")  # [N, nq] float64, live state
        self._qvel = self._batch.bind("qvel")  # [N, nv]
        self._ctrl = self._batch.bind("ctrl")  # [N, nu]
        self._xfrc = torch.from_numpy(self._batch.bind("xfrc_applied"))  # [N, nbody, 6] live
        self._outputs = {name: self._batch.bind(name) for name in _RAW_FIELDS[2:]}
        # live [N, ...] float64 views, expanded up front (a lazy expand would be a host call
        # inside the env's compiled episode start)
        self._fields = {
            name: torch.from_numpy(self._batch.expand(name)) for name in BATCHED_MODEL_FIELDS
        }
        self._batch.reset(None)  # model defaults + mj_forward, so read-outs are defined
        # warning counters [N, mjNWARNING, (lastinfo, number)], live; a world's reset zeroes them
        self._warnings = self._batch.warning

    def _reset(self, env_ids: Tensor, qpos: Tensor, qvel: Tensor, ctrl: Tensor) -> None:
        ids = env_ids.numpy()
        self._batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._qpos[ids] = qpos.numpy()
        self._qvel[ids] = qvel.numpy()
        self._ctrl[ids] = ctrl.numpy()
        # positions and velocities current; the reset left acceleration-stage sensors at zero
        self._batch.forward(ids, stage=mujoco.mjtStage.mjSTAGE_VEL)

    def _step(self, ctrl: Tensor) -> None:
        self._ctrl[...] = ctrl.numpy()
        # positions and velocities recomputed at the new state (free in a persistent batch)
        self._batch.step(None, nstep=self.decimation, stage=mujoco.mjtStage.mjSTAGE_VEL)

    def _set_qvel(self, env_ids: Tensor, qvel: Tensor) -> None:
        ids = env_ids.numpy()
        self._qvel[ids] = qvel.numpy()
        self._batch.forward(ids, stage=mujoco.mjtStage.mjSTAGE_VEL)

    def _raw(self, name: str) -> Tensor:
        if name == "qpos":
            return torch.from_numpy(self._qpos)
        if name == "qvel":
            return torch.from_numpy(self._qvel)
        # outputs are read-only arrays refreshed by the batch; a copy makes them torch-safe
        return torch.from_numpy(np.array(self._outputs[name]))

    def _applied_wrench(self) -> Tensor:
        return self._xfrc

    def _overflowed(self) -> Tensor:
        full = self._warnings[:, _ARENA_FULL, 1]  # [N, 2] counts
        return torch.from_numpy((full > 0).any(-1))

    def _model_field(self, name: str) -> Tensor:
        return self._fields[name]
