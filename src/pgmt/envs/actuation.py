"""What reaches `TrackingEnv`'s physics each step: the action made safe, delayed and turned into
PD targets, randomisation's velocity kicks, and evaluation's pushes (`pgmt.envs.disturbances`)."""

from __future__ import annotations

import torch
from torch import Tensor

from pgmt import robot
from pgmt.envs import randomization as rnd


class ActuationMixin:
    """`TrackingEnv`'s pre-physics part (its buffers live in the env)."""

    def _safe_action(self, action: Tensor) -> Tensor:
        """``action [N, 29]`` clipped to ``±cfg.action_clip``, with the rows holding a
        non-finite value replaced by 0 (the default pose) and marked to end this step."""
        finite = torch.isfinite(action).all(-1)  # [N]
        self._action_bad.copy_(~finite)
        clip = self._action_clip
        s = self._stats
        s["clipped"] += (action.abs() > clip).sum()
        s["actions"] += action.numel()
        return torch.where(finite.unsqueeze(-1), action, 0.0).clamp(-clip, clip)

    def _pre_physics(self, action: Tensor) -> Tensor:
        """Actuator delay, pushes and disturbances; returns this step's PD targets ``[N, 29]``."""
        targets = self._delayed_targets(action)
        if self._pushes:
            self._push(self.step_count + 1)
        self._disturb()
        return targets

    def set_disturbances(self, pushes) -> None:
        """Apply ``pushes`` (`pgmt.pushes.Push`; empty: none) to every episode from now on."""
        from pgmt.envs.disturbances import Disturbances

        self.disturbances = (Disturbances(pushes, self.dt, self.cfg.num_envs, self.device)
                             if pushes else None)  # fmt: skip
        self.sim.set_body_force(torch.zeros(self.cfg.num_envs, robot.NUM_BODIES, 3,
                                            device=self.device))  # fmt: skip

    def _disturb(self) -> None:
        if self.disturbances is not None:
            self.sim.set_body_force(
                self.disturbances.forces(self.step_count + 1, self.sim.qpos[:, 3:7])
            )

    def _delayed_targets(self, action: Tensor) -> Tensor:
        """The PD targets ``[N, 29]`` of this step's delayed actions (pushes the action ring)."""
        # actuator delay: ring of the last D+1 actions, newest first
        self.action_ring.copy_(torch.cat((action.unsqueeze(1), self.action_ring[:, :-1]), dim=1))
        idx = self.action_delay.view(-1, 1, 1).expand(-1, 1, action.shape[-1])
        applied = self.action_ring.gather(1, idx).squeeze(1)
        return self._default_q + self._action_scale * applied

    def _pre_traced(
        self, action: Tensor
    ) -> tuple[Tensor, Tensor, Tensor | None, Tensor | None]:
        """What the compiled "pre" part computes (mask path): the guarded action
        (`_safe_action`), the targets, and which envs are pushed with what root velocity
        change ``[N, 3]`` (applied to the sim outside; None without pushes)."""
        action = self._safe_action(action)
        targets = self._delayed_targets(action)
        if not self._pushes:
            return action, targets, None, None
        return action, targets, *self._push_draws(self.step_count + 1)

    def _push(self, step: Tensor) -> None:
        """Velocity kicks where ``step [N]`` (the step being taken, 1-based) hits an env's push
        interval; applied to the state this step's physics starts from."""
        if self.sync_free:
            self._apply_push(*self._push_draws(step))
            return
        push = (step % self.push_interval) == 0
        if not bool(push.any()):
            return
        ids = push.nonzero().squeeze(-1)
        dv = rnd.push_velocity(self.episode_seed[ids], step[ids], self._push_scale)
        qvel = self.sim.qvel[ids].clone()
        qvel[:, :3] += dv
        self.sim.set_qvel(ids, qvel, refresh=False)

    def _push_draws(self, step: Tensor) -> tuple[Tensor, Tensor]:
        """Mask path: which envs step ``step [N]`` pushes, and every env's velocity kick."""
        push = (step % self.push_interval) == 0
        return push, rnd.push_velocity(self.episode_seed, step, self._push_scale)

    def _apply_push(self, push: Tensor, dv: Tensor) -> None:
        """Add ``dv [N, 3]`` to the root velocity of the envs in ``push [N]``: every world
        rewritten (unpushed ones unchanged); the step follows."""
        qvel = self.sim.qvel.clone()
        qvel[:, :3] += dv * push.unsqueeze(-1)
        self.sim.set_qvel(push, qvel, refresh=False)
