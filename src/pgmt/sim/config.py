"""Configuration of the batched simulator."""

from __future__ import annotations

from dataclasses import dataclass

from pgmt import robot

BACKENDS: tuple[str, ...] = ("mujoco", "mjwarp")


@dataclass
class SimConfig:
    """How `pgmt.sim.make_sim` builds a `BatchedSim`.

    The physics time step is not a field: it is the MJCF's ``<option timestep>`` (0.005 s for
    the G1), read from the compiled model.
    """

    backend: str = "mujoco"
    """Physics backend: ``"mujoco"`` (C MuJoCo on CPU threads) or ``"mjwarp"`` (mujoco-warp)."""

    num_worlds: int = 64
    """Number of worlds (environments) stepped in lock-step."""

    device: str = "cpu"
    """Torch device of all tensors in and out: ``"cpu"`` or ``"cuda"`` (mjwarp only)."""

    decimation: int = robot.CONTROL_DECIMATION
    """Physics substeps per `BatchedSim.step` call (control dt = decimation x physics dt)."""

    nthread: int = 0
    """mujoco backend: worker threads over worlds (0: one per CPU core)."""

    nconmax: int = 48
    """mjwarp backend: contacts allocated per world (mujoco-warp warns on overflow)."""

    njmax: int = 192
    """mjwarp backend: constraint rows allocated per world (mujoco-warp warns on overflow)."""

    nccdmax: int | None = 16
    """mjwarp backend: convex-collision (GJK/EPA) slots per world, pooled over the worlds, for
    each pair of geom types (None: mujoco-warp's default, ``nconmax``). Its EPA scratch is about
    5 KB a slot (0.23 GiB per 1024 worlds at 48 slots), held by the captured step. An overflow
    drops that collision and mujoco-warp prints a warning; the stage-2 terrain with every robot
    falling needs about 6 (``tests/test_sim_ccd_slots.py``, `benchmarks/RESULTS.md`)."""

    use_cuda_graph: bool = True
    """mjwarp backend on CUDA: replay the decimation substeps as one captured CUDA graph."""

    def make_sim_kwargs(self) -> dict[str, object]:
        """Keyword arguments of `make_sim` for this config (all fields but ``backend``)."""
        return {
            "num_worlds": self.num_worlds,
            "device": self.device,
            "decimation": self.decimation,
            "nthread": self.nthread,
            "nconmax": self.nconmax,
            "njmax": self.njmax,
            "nccdmax": self.nccdmax,
            "use_cuda_graph": self.use_cuda_graph,
        }
