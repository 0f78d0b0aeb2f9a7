"""Batched physics: one interface (`BatchedSim`), two backends (``mujoco``, ``mjwarp``).

``build_scene(terrain)`` composes the G1 with the ground; ``make_sim(backend, model, ...)``
returns a `BatchedSim` whose tensors live on the sim's device. The scene needs MuJoCo only; the
torch parts load on first use, so the torch-free tools (`pgmt.sim2sim`) can import this package.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco

from pgmt import robot
from pgmt.lazy import lazy_attributes
from pgmt.sim.config import BACKENDS, SimConfig
from pgmt.sim.scene import BODY_FORCE_SENSOR_PREFIX, FOOT_FORCE_SENSOR_NAMES, build_scene

if TYPE_CHECKING:
    import torch

    from pgmt.sim.base import BatchedSim

_TORCH_PARTS = {"BatchedSim": "pgmt.sim.base", "default_state": "pgmt.sim.states"}

__getattr__ = lazy_attributes(__name__, _TORCH_PARTS)

__all__ = [
    "BACKENDS",
    "BODY_FORCE_SENSOR_PREFIX",
    "FOOT_FORCE_SENSOR_NAMES",
    "BatchedSim",
    "SimConfig",
    "build_scene",
    "default_state",
    "make_sim",
    "make_sim_from_config",
]


def make_sim(
    backend: str,
    model: mujoco.MjModel,
    num_worlds: int,
    device: str | torch.device = "cpu",
    decimation: int = robot.CONTROL_DECIMATION,
    **opts,
) -> BatchedSim:
    """Build ``num_worlds`` worlds of ``model`` on ``backend``.

    Args:
        backend: ``"mujoco"`` or ``"mjwarp"``.
        model: a scene from `build_scene`.
        num_worlds: number of worlds N.
        device: torch device of inputs and read-outs (``"cuda"`` only with mjwarp).
        decimation: physics substeps per `BatchedSim.step`.
        **opts: backend options: ``nthread`` (mujoco); ``nconmax``, ``njmax``, ``nccdmax``,
            ``use_cuda_graph`` (mjwarp). Options of the other backend are ignored, so one
            `SimConfig` serves both.
    """
    if backend == "mujoco":
        from pgmt.sim.mujoco_backend import MujocoSim

        keys = {"nthread"}
        cls = MujocoSim
    elif backend == "mjwarp":
        from pgmt.sim.mjwarp_backend import MjwarpSim

        keys = {"nconmax", "njmax", "nccdmax", "use_cuda_graph"}
        cls = MjwarpSim
    else:
        raise ValueError(f"unknown sim backend {backend!r}; valid backends: {list(BACKENDS)}")
    known = {"nthread", "nconmax", "njmax", "nccdmax", "use_cuda_graph"}
    unknown = set(opts) - known
    if unknown:
        raise ValueError(f"unknown make_sim options {sorted(unknown)}; valid: {sorted(known)}")
    kwargs = {k: v for k, v in opts.items() if k in keys}
    return cls(model, num_worlds, device=device, decimation=decimation, **kwargs)


def make_sim_from_config(cfg: SimConfig, model: mujoco.MjModel) -> BatchedSim:
    """`make_sim` with the fields of ``cfg``."""
    return make_sim(cfg.backend, model, **cfg.make_sim_kwargs())
