"""The sync-free step of `TrackingEnv` (``env.sync_free``): three segments around the physics
and the simulator's reset, over fixed input/output buffers, captured as CUDA graphs on a GPU
(``env.cuda_graphs``), with their tensor work compiled by ``torch.compile`` (``env.compile``).

Order of one step: ``pre`` (action guard, delay ring, PD targets, push draws) -> physics ->
``post`` (read-outs, rewards, terminations, bookkeeping, episode starts) -> simulator reset of
the finished worlds -> ``observe`` (episode finish, observations).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torch import Tensor

from pgmt import robot

_READOUTS = ("qpos", "qvel", "body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w",
             "foot_contact_force_w", "overflowed")  # fmt: skip


class Readouts:
    """The simulator read-outs of one state as plain attributes (the names of `BatchedSim`),
    read eagerly: what the ``torch.compile``-d parts of a step get instead of the sim, so that
    they trace no simulator code. ``contact``: also ``body_contact_force_w`` (else None)."""

    def __init__(self, sim, contact: bool) -> None:
        for name in _READOUTS:
            setattr(self, name, getattr(sim, name))
        self.body_contact_force_w = sim.body_contact_force_w if contact else None


class SegmentedStepMixin:
    """`TrackingEnv`'s compiled parts, segment buffers, segments and their CUDA graphs."""

    def _post_traced(self, action: Tensor, sim: Readouts) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """What the compiled "post" part computes: `_post_physics` without the state."""
        return self._post_physics(action, sim)[:4]

    def _observe_traced(self, reset_mask: Tensor, sim: Readouts) -> dict[str, Tensor]:
        """What the compiled "observe" part computes: state read and observations."""
        return self._observations(self._read_state(sim=sim), reset_mask, sim=sim)

    def _part_functions(self) -> dict:
        """The functions ``env.compile`` compiles, by part name: `_post_physics` and
        `_observations` with their state read, and on the mask path (one shape) the actuator
        delay and push draws, the record of finished episodes, the episode start and finish.
        The simulator's own work and the generator draws stay outside."""
        return {"pre": self._pre_traced, "post": self._post_traced,
                "record": self._record_from_uniforms, "start": self._start_from_uniforms,
                "finish": self._finish_from, "observe": self._observe_traced}  # fmt: skip

    def _compile_parts(self) -> dict:
        """``torch.compile`` (inductor, static shapes) of each of `_part_functions`. Inductor's
        own CUDA graphs stay off: the env captures the compiled kernels in its segment graphs."""
        opts = dict(backend="inductor", dynamic=False, options={"triton.cudagraphs": False})
        return {name: torch.compile(f, **opts) for name, f in self._part_functions().items()}

    def _compiled_part(self, name: str):
        if self._compiled is None:  # compiled lazily: the first call traces and compiles
            self._compiled = self._compile_parts()
        return self._compiled[name]

    def _post_outputs(self, action: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """`_post_physics`'s reward, terminated, truncated, done; compiled with ``cfg.compile``."""
        if not self.cfg.compile:
            return self._post_physics(action)[:4]
        return self._compiled_part("post")(action, Readouts(self.sim, contact=True))

    def _observe_outputs(self, reset_mask: Tensor) -> dict[str, Tensor]:
        """The observations of the current state (envs in ``reset_mask [N]`` just reset: their
        history is filled); compiled with ``cfg.compile``."""
        if not self.cfg.compile:
            return self._observations(self._read_state(), reset_sel=reset_mask)
        return self._compiled_part("observe")(reset_mask, Readouts(self.sim, contact=False))

    def _io_buffers(self) -> dict[str, Tensor]:
        """Fixed tensors the segments read and write (the CUDA graphs' inputs and outputs)."""
        n, dev = self.cfg.num_envs, self.device
        f32, b = dict(dtype=torch.float32, device=dev), dict(dtype=torch.bool, device=dev)
        io = {
            "action": torch.zeros(n, robot.NUM_JOINTS, **f32),
            "targets": torch.zeros(n, robot.NUM_JOINTS, **f32),
            "reward": torch.zeros(n, len(self.reward_groups), **f32),
            "terminated": torch.zeros(n, **b), "truncated": torch.zeros(n, **b),
            "done": torch.zeros(n, **b),
            "reset_qpos": torch.zeros(n, 36, **f32), "reset_qvel": torch.zeros(n, 35, **f32),
        }  # fmt: skip
        for key, spec in self.observation_spec["obs"].items():
            io[f"obs.{key}"] = torch.zeros(spec.shape, dtype=spec.dtype, device=dev)
        return io

    def _segment_pre(self) -> None:
        io = self._io
        if not self.cfg.compile:
            io["action"].copy_(self._safe_action(io["action"]))
            io["targets"].copy_(self._pre_physics(io["action"]))
            return
        action, targets, push, dv = self._compiled_part("pre")(io["action"])
        io["action"].copy_(action)
        if push is not None:
            self._apply_push(push, dv)
        self._disturb()
        io["targets"].copy_(targets)

    def _segment_post(self) -> None:
        io = self._io
        reward, terminated, truncated, done = self._post_outputs(io["action"])
        self._record_finished(done, terminated, truncated)
        qpos, qvel = self._start_episodes(done)
        for key, value in (("reward", reward), ("terminated", terminated),
                           ("truncated", truncated), ("done", done), ("reset_qpos", qpos),
                           ("reset_qvel", qvel)):  # fmt: skip
            io[key].copy_(value)

    def _segment_observe(self) -> None:
        io = self._io
        self._finish_episodes(io["done"])
        obs = self._observe_outputs(io["done"])
        for key, value in obs.items():
            io[f"obs.{key}"].copy_(value)

    def _step_sync_free(self, action: Tensor) -> TensorDict:
        """Masks over all envs, no host read. With ``cfg.cuda_graphs`` on CUDA the segments are
        captured at the first step (run eagerly that once) and replayed after."""
        io = self._io
        io["action"].copy_(action)
        graphs = self._graphs
        capture = graphs is None and self.cfg.cuda_graphs and self.device.type == "cuda"
        if capture:  # the first step runs eagerly on a side stream, as capture requires
            side = torch.cuda.Stream(self.device)
            side.wait_stream(torch.cuda.current_stream(self.device))
            with torch.cuda.stream(side):
                self._run_segments(None)
            torch.cuda.current_stream(self.device).wait_stream(side)
        else:
            self._run_segments(graphs)
        out = TensorDict(
            {
                "obs": TensorDict({k[4:]: v.clone() for k, v in io.items() if k[:4] == "obs."},
                                  batch_size=io["done"].shape, device=self.device),
                "reward": io["reward"].clone(),
                "done": io["done"].unsqueeze(-1).clone(),
                "terminated": io["terminated"].unsqueeze(-1).clone(),
                "truncated": io["truncated"].unsqueeze(-1).clone(),
            },
            batch_size=io["done"].shape, device=self.device,
        )  # fmt: skip
        if capture:
            self._graphs = self._capture_segments()
            # the eager step's freed blocks stay cached for the side stream, which never runs
            # again: give them back once, or they sit in torch's cache for the whole run
            torch.cuda.empty_cache()
        return out

    def _run_segments(self, graphs: dict | None) -> None:
        io = self._io
        run = (lambda name: graphs[name].replay()) if graphs else (
            lambda name: getattr(self, f"_segment_{name}")()
        )  # fmt: skip
        run("pre")
        self.sim.step(io["targets"])
        run("post")
        self.sim.reset(io["done"], io["reset_qpos"], io["reset_qvel"])
        run("observe")

    def _capture_segments(self) -> dict:
        """One CUDA graph per segment, sharing a memory pool; the env's random generators are
        registered so that every replay draws fresh numbers."""
        generators = [self._gen]
        if self.curriculum is not None:
            generators.append(self.curriculum.generator)
        pool = torch.cuda.graph_pool_handle()
        graphs = {}
        torch.cuda.synchronize(self.device)
        for name in ("pre", "post", "observe"):
            graph = torch.cuda.CUDAGraph()
            register = getattr(graph, "register_generator_state", None)
            if register is None:
                raise RuntimeError(
                    "EnvConfig.cuda_graphs needs torch.cuda.CUDAGraph.register_generator_state "
                    f"(torch >= 2.5); this torch is {torch.__version__}: set env.cuda_graphs=false"
                )
            for gen in generators:
                register(gen)
            self.sim.clear_readouts()  # read-outs are recomputed inside the graph
            with torch.cuda.graph(graph, pool=pool):
                getattr(self, f"_segment_{name}")()
            graphs[name] = graph
        self.sim.clear_readouts()
        return graphs
