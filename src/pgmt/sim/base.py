"""`BatchedSim`: the backend-independent part of the batched physics interface.

A backend holds ``num_worlds`` copies of one scene and exposes its raw MuJoCo fields as torch
tensors; this base class checks every input, maps joint targets to actuators, and derives the
read-outs (`robot.BODY_NAMES` order, world body excluded) from those raw fields, so both backends
give read-outs of the same meaning.

State after `step`: ``qpos``/``qvel`` are the current state; body poses and velocities and
position/velocity sensors are recomputed at that state; acceleration-stage sensors (foot and body
contact forces, accelerometers) are those of the last physics substep. After `reset` they read
zero in the reset worlds (no substep has run there yet).

Worlds are selected by ``env_ids``: long indices ``[M]`` (values ``[M, ...]``), or a bool mask
``[N]`` (values ``[N, ...]``, unselected rows ignored). The mask form never reads device values
on the host, so on CUDA it keeps an env step free of synchronisation; there it skips the value
checks (e.g. friction >= 0) that the index form makes (``check_mask_values``, on on the CPU).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import mujoco
import numpy as np
import torch
from torch import Tensor

from pgmt import robot
from pgmt.sim.scene import BODY_FORCE_SENSOR_PREFIX, FOOT_FORCE_SENSOR_NAMES

FREE_QPOS = 7  # root position (3) + root quaternion wxyz (4)
FREE_QVEL = 6  # root linear velocity world (3) + root angular velocity local (3)


def concrete_device(device: str | torch.device) -> torch.device:
    """``device`` with its index: ``cuda`` becomes ``cuda:<current>`` (tensors report theirs)."""
    device = torch.device(device)
    if device.type == "cuda" and device.index is None:
        return torch.device("cuda", torch.cuda.current_device())
    return device


BATCHED_MODEL_FIELDS: tuple[str, ...] = (
    "geom_friction",
    "body_mass",
    "body_subtreemass",
    "body_ipos",
    "actuator_gainprm",
    "actuator_biasprm",
)
"""Model fields given one value per world (the randomisation setters write them)."""


@dataclass(frozen=True)
class RobotLayout:
    """Indices that map `pgmt.robot` order onto one compiled scene."""

    body_ids: np.ndarray
    """MuJoCo body id of each `robot.BODY_NAMES` entry, ``[B]``."""
    root_ids: np.ndarray
    """``body_rootid`` of each of those bodies, ``[B]`` (where ``cvel`` is referenced)."""
    actuator_of_joint: np.ndarray
    """Actuator id driving each `robot.JOINT_NAMES` joint, ``[J]``."""
    foot_sensor_adr: np.ndarray
    """``sensor_adr`` of the (left, right) foot force sensors, ``[2]``."""
    contact_body_idx: np.ndarray
    """Index into `robot.BODY_NAMES` of each body with collision geoms, ``[K]`` (ascending)."""
    contact_sensor_adr: np.ndarray
    """``sensor_adr`` of the net contact force sensor of each of those bodies, ``[K]``."""
    subtree: np.ndarray
    """``subtree[i, j] = 1`` if body j is body i or one of its descendants, ``[nbody, nbody]``."""


def resolve_layout(model: mujoco.MjModel) -> RobotLayout:
    """Check that ``model`` is a pgmt scene and return its index maps.

    Raises:
        ValueError: when a robot joint, body, actuator or foot sensor is missing or the qpos
            layout is not ``[free joint (7), robot.JOINT_NAMES]``.
    """
    num_joints = len(robot.JOINT_NAMES)
    if model.nq != FREE_QPOS + num_joints or model.nv != FREE_QVEL + num_joints:
        raise ValueError(
            f"scene has nq={model.nq}, nv={model.nv}; expected {FREE_QPOS + num_joints} and "
            f"{FREE_QVEL + num_joints} (one free-floating G1; terrain must add no joints)"
        )
    if model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:
        raise ValueError("the scene's first joint must be the G1's free joint")
    joint_ids = []
    for k, name in enumerate(robot.JOINT_NAMES):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ValueError(f"joint {name!r} of robot.JOINT_NAMES is not in the scene")
        if model.jnt_qposadr[jid] != FREE_QPOS + k or model.jnt_dofadr[jid] != FREE_QVEL + k:
            raise ValueError(
                f"joint {name!r} sits at qpos {model.jnt_qposadr[jid]}, expected {FREE_QPOS + k}: "
                "the MJCF joint order must equal robot.JOINT_NAMES"
            )
        joint_ids.append(jid)

    actuator_of_joint = np.full(num_joints, -1, dtype=np.int64)
    for aid in range(model.nu):
        if model.actuator_trntype[aid] != mujoco.mjtTrn.mjTRN_JOINT:
            raise ValueError(f"actuator {aid} does not drive a joint")
        jid = int(model.actuator_trnid[aid, 0])
        if jid in joint_ids:
            actuator_of_joint[joint_ids.index(jid)] = aid
        if (
            model.actuator_gaintype[aid] != mujoco.mjtGain.mjGAIN_FIXED
            or model.actuator_biastype[aid] != mujoco.mjtBias.mjBIAS_AFFINE
        ):
            raise ValueError(
                f"actuator {aid} is not a <position> actuator (fixed gain, affine bias)"
            )
    missing = [robot.JOINT_NAMES[k] for k in np.flatnonzero(actuator_of_joint < 0)]
    if missing:
        raise ValueError(f"joints without an actuator: {missing}")

    body_ids = []
    for name in robot.BODY_NAMES:
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            raise ValueError(f"body {name!r} of robot.BODY_NAMES is not in the scene")
        body_ids.append(bid)
    body_ids_np = np.asarray(body_ids, dtype=np.int64)

    foot_adr = []
    for name in FOOT_FORCE_SENSOR_NAMES:
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        if sid < 0:
            raise ValueError(f"sensor {name!r} missing: build the model with pgmt.sim.build_scene")
        foot_adr.append(int(model.sensor_adr[sid]))

    collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    contact_idx, contact_adr = [], []
    for k, (name, bid) in enumerate(zip(robot.BODY_NAMES, body_ids, strict=True)):
        if name in robot.FEET_BODY_NAMES:
            adr = foot_adr[robot.FEET_BODY_NAMES.index(name)]
        else:
            sid = mujoco.mj_name2id(
                model, mujoco.mjtObj.mjOBJ_SENSOR, BODY_FORCE_SENSOR_PREFIX + name
            )
            if sid < 0:
                if collides[model.geom_bodyid == bid].any():
                    raise ValueError(
                        f"sensor {BODY_FORCE_SENSOR_PREFIX + name!r} missing for body {name!r} "
                        "(it has collision geoms): build the model with pgmt.sim.build_scene"
                    )
                continue  # no collision geom: this body never carries a contact force
            adr = int(model.sensor_adr[sid])
        contact_idx.append(k)
        contact_adr.append(adr)

    subtree = np.zeros((model.nbody, model.nbody))
    for j in range(model.nbody):
        i = j
        while True:
            subtree[i, j] = 1.0
            if i == 0:
                break
            i = int(model.body_parentid[i])
    return RobotLayout(
        body_ids=body_ids_np,
        root_ids=model.body_rootid[body_ids_np].astype(np.int64),
        actuator_of_joint=actuator_of_joint,
        foot_sensor_adr=np.asarray(foot_adr, dtype=np.int64),
        contact_body_idx=np.asarray(contact_idx, dtype=np.int64),
        contact_sensor_adr=np.asarray(contact_adr, dtype=np.int64),
        subtree=subtree,
    )


def _as_slice(ids: np.ndarray) -> slice | None:
    """``ids`` as a slice if they are consecutive integers, else None."""
    if len(ids) and np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids))):
        return slice(int(ids[0]), int(ids[0]) + len(ids))
    return None


class BatchedSim(ABC):
    """``num_worlds`` worlds of one scene, stepped in lock-step; torch in/out on ``device``.

    Subclasses implement the ``_`` hooks on raw MuJoCo fields; everything public is here.
    """

    backend: str = ""

    def __init__(
        self, model: mujoco.MjModel, num_worlds: int, device: str | torch.device, decimation: int
    ):
        if not isinstance(num_worlds, int) or num_worlds < 1:
            raise ValueError(f"num_worlds must be a positive int, got {num_worlds!r}")
        if not isinstance(decimation, int) or decimation < 1:
            raise ValueError(f"decimation must be a positive int, got {decimation!r}")
        self.model = model
        self.num_worlds = num_worlds
        self.device = concrete_device(device)
        self.decimation = decimation
        self.physics_dt = float(model.opt.timestep)
        self.control_dt = self.physics_dt * decimation
        self.layout = resolve_layout(model)
        self.num_joints = len(robot.JOINT_NAMES)
        self.num_bodies = len(robot.BODY_NAMES)
        lay = self.layout
        dev = self.device
        self._body_ids = torch.as_tensor(lay.body_ids, device=dev)
        # read-outs select bodies with basic slices where possible (no gather kernel)
        self._body_sel = _as_slice(lay.body_ids) or self._body_ids
        self._root_sel = _as_slice(lay.root_ids) or torch.as_tensor(lay.root_ids, device=dev)
        if np.all(lay.root_ids == lay.root_ids[0]):
            self._root_sel = slice(int(lay.root_ids[0]), int(lay.root_ids[0]) + 1)
        self._act_ids = torch.as_tensor(lay.actuator_of_joint, device=dev)
        self._act_sel = _as_slice(lay.actuator_of_joint) or self._act_ids
        self._subtree_t = torch.as_tensor(lay.subtree, dtype=torch.float64, device=dev)
        self.contact_body_names: tuple[str, ...] = tuple(
            robot.BODY_NAMES[k] for k in lay.contact_body_idx
        )
        self._contact_body_idx = torch.as_tensor(lay.contact_body_idx, device=dev)
        cols = lay.contact_sensor_adr[:, None] + np.arange(3)  # [K, 3] sensordata columns
        self._contact_cols = torch.as_tensor(cols.reshape(-1), device=dev)
        f32 = torch.float32
        self.default_body_mass = torch.as_tensor(
            model.body_mass[lay.body_ids], dtype=f32, device=dev
        )  # [B] kg
        self.default_body_com_b = torch.as_tensor(
            model.body_ipos[lay.body_ids], dtype=f32, device=dev
        )  # [B, 3] m, body frame
        self.default_kp = torch.as_tensor(
            model.actuator_gainprm[lay.actuator_of_joint, 0], dtype=f32, device=dev
        )  # [J] N m / rad
        self.default_kd = torch.as_tensor(
            -model.actuator_biasprm[lay.actuator_of_joint, 2], dtype=f32, device=dev
        )  # [J] N m s / rad
        self._cache: dict[str, Tensor] = {}
        self._checked_ids: Tensor | None = None  # the last index tensor _check_ids passed
        self._checked_version = -1
        self.check_mask_values = self.device.type == "cpu"
        """Check values given with a mask too (a host read; on by default on the CPU only)."""

    # ------------------------------------------------------------------ backend hooks
    @abstractmethod
    def _reset(self, env_ids: Tensor, qpos: Tensor, qvel: Tensor, ctrl: Tensor) -> None:
        """Set the state of worlds ``env_ids`` (actuator-ordered ``ctrl``) and run forward."""

    @abstractmethod
    def _step(self, ctrl: Tensor) -> None:
        """Write actuator-ordered ``ctrl [N, nu]`` and advance ``decimation`` substeps."""

    @abstractmethod
    def _set_qvel(self, env_ids: Tensor, qvel: Tensor) -> None:
        """Overwrite ``qvel`` of worlds ``env_ids`` and refresh velocity-dependent fields."""

    @abstractmethod
    def _raw(self, name: str) -> Tensor:
        """Raw field ``[N, ...]`` (any float dtype, on ``device``): one of ``qpos``, ``qvel``,
        ``xpos``, ``xquat``, ``cvel``, ``subtree_com``, ``sensordata``."""

    @abstractmethod
    def _applied_wrench(self) -> Tensor:
        """The live ``xfrc_applied [N, nbody, 6]`` (force, torque at each body's centre of mass,
        world frame); it acts in every substep until rewritten, and a reset clears it."""

    @abstractmethod
    def _model_field(self, name: str) -> Tensor:
        """Writable per-world model field ``[N, ...]``, one of `BATCHED_MODEL_FIELDS`."""

    @abstractmethod
    def _overflowed(self) -> Tensor:
        """``[N]`` bool: worlds that lost contacts or constraint rows since their last reset."""

    def _model_changed(self) -> None:  # noqa: B027 (optional hook)
        """Called after per-world model fields were written."""

    # ------------------------------------------------------------------ input checks
    def _check_float(self, name: str, x: Tensor, shape: tuple[int, ...]) -> Tensor:
        if not isinstance(x, Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
        if x.device != self.device:
            raise ValueError(f"{name} is on {x.device}, the sim is on {self.device}: move it first")
        if x.dtype != torch.float32:
            raise TypeError(f"{name} has dtype {x.dtype}; pass torch.float32")
        if tuple(x.shape) != shape:
            raise ValueError(f"{name} has shape {tuple(x.shape)}, expected {list(shape)}")
        return x.detach()

    def _check_ids(self, env_ids: Tensor) -> Tensor:
        """``env_ids`` checked: long ``[M]`` in range and duplicate-free, or bool ``[N]``.

        The last index tensor that passed is remembered with its version counter, so the
        same, unmodified tensor passed again (an env resetting worlds: reset, friction, masses,
        COMs) is not read on the host again."""
        if env_ids is self._checked_ids and env_ids._version == self._checked_version:
            return env_ids
        if not isinstance(env_ids, Tensor):
            raise TypeError(f"env_ids must be a torch.Tensor, got {type(env_ids).__name__}")
        if env_ids.device != self.device:
            raise ValueError(
                f"env_ids is on {env_ids.device}, the sim is on {self.device}: move it first"
            )
        if env_ids.dtype == torch.bool:
            if tuple(env_ids.shape) != (self.num_worlds,):
                raise ValueError(
                    f"a world mask must have shape [{self.num_worlds}], got {tuple(env_ids.shape)}"
                )
            return env_ids
        if env_ids.dtype != torch.long:
            raise TypeError(
                f"env_ids has dtype {env_ids.dtype}; pass torch.long indices or a bool mask"
            )
        if env_ids.dim() != 1:
            raise ValueError(f"env_ids must be 1-D [M], got shape {tuple(env_ids.shape)}")
        m = env_ids.numel()
        if m:
            # fast path: strictly increasing ids (e.g. from ``nonzero``) are duplicate-free and
            # bounded by their first and last entries (no sort for ``unique``)
            if m == 1 or bool((env_ids[1:] > env_ids[:-1]).all()):
                lo, hi = int(env_ids[0]), int(env_ids[-1])
                unique = True
            else:
                lo, hi = int(env_ids.min()), int(env_ids.max())
                unique = None
            if lo < 0 or hi >= self.num_worlds:
                raise ValueError(
                    f"env_ids out of range [{lo}, {hi}]: valid ids are 0..{self.num_worlds - 1}"
                )
            if unique is None and torch.unique(env_ids).numel() != m:
                raise ValueError("env_ids contains duplicates; pass each world once")
        if not env_ids.is_inference():  # (inference tensors have no version counter)
            self._checked_ids, self._checked_version = env_ids, env_ids._version
        return env_ids

    def _inspect_values(self, env_ids: Tensor) -> bool:
        """Whether value checks may read tensors on the host: not for masks, unless
        ``check_mask_values``, and never inside ``torch.compile``-d code (a host read would
        break its graph; `TrackingEnv` compiles only its own draws, from checked configs)."""
        if torch.compiler.is_compiling():
            return False
        return env_ids.dtype != torch.bool or self.check_mask_values

    @staticmethod
    def _write_rows(field: Tensor, env_ids: Tensor, fill) -> None:
        """``fill(rows)`` edits the selected worlds' rows of ``field`` in place (a copy)."""
        if env_ids.dtype == torch.bool:
            rows = field.clone()
            fill(rows)
            torch.where(env_ids.view(-1, *([1] * (field.dim() - 1))), rows, field, out=field)
        else:
            rows = field[env_ids]
            fill(rows)
            field[env_ids] = rows

    # ------------------------------------------------------------------ control
    def reset(self, env_ids: Tensor, qpos: Tensor, qvel: Tensor) -> None:
        """Put the selected worlds into state ``qpos [·, 36]``, ``qvel [·, 35]``.

        Time, warm start and applied forces are cleared and the actuator targets are set to the
        reset joint positions; positions, velocities and their sensors are current afterwards,
        acceleration-stage sensors read zero there. Other worlds are untouched.
        """
        env_ids = self._check_ids(env_ids)
        m = self._num_selected(env_ids)
        qpos = self._check_float("qpos", qpos, (m, FREE_QPOS + self.num_joints))
        qvel = self._check_float("qvel", qvel, (m, FREE_QVEL + self.num_joints))
        if m == 0:
            return
        ctrl = qpos.new_zeros(m, self.model.nu)
        ctrl[:, self._act_sel] = qpos[:, FREE_QPOS:]
        if env_ids.dtype == torch.bool:
            self._reset_masked(env_ids, qpos, qvel, ctrl)
        else:
            self._reset(env_ids, qpos, qvel, ctrl)
        self._cache.clear()

    def _num_selected(self, env_ids: Tensor) -> int:
        """Rows the values of a selection have: ``M`` for ids, ``N`` for a mask."""
        return self.num_worlds if env_ids.dtype == torch.bool else env_ids.numel()

    def _reset_masked(self, mask: Tensor, qpos: Tensor, qvel: Tensor, ctrl: Tensor) -> None:
        """`_reset` of the worlds in ``mask [N]`` (values ``[N, ·]``); backends on a GPU
        override it without host reads."""
        ids = mask.nonzero().squeeze(-1)
        if ids.numel():
            self._reset(ids, qpos[ids], qvel[ids], ctrl[ids])

    def step(self, joint_pos_targets: Tensor) -> None:
        """Hold ``joint_pos_targets [N, 29]`` (rad, `robot.JOINT_NAMES` order) for
        ``decimation`` physics substeps."""
        targets = self._check_float(
            "joint_pos_targets", joint_pos_targets, (self.num_worlds, self.num_joints)
        )
        if isinstance(self._act_sel, slice) and self._act_sel == slice(0, self.model.nu):
            ctrl = targets  # actuators are in joint order
        else:
            ctrl = targets.new_zeros(self.num_worlds, self.model.nu)
            ctrl[:, self._act_sel] = targets
        self._step(ctrl)
        self._cache.clear()

    def set_qvel(self, env_ids: Tensor, qvel: Tensor, refresh: bool = True) -> None:
        """Overwrite the velocity ``qvel [·, 35]`` of the selected worlds (e.g. pushes).

        ``refresh=False`` skips recomputing the velocity read-outs: only for a write that a
        `step` follows before anything is read.
        """
        env_ids = self._check_ids(env_ids)
        qvel = self._check_float(
            "qvel", qvel, (self._num_selected(env_ids), FREE_QVEL + self.num_joints)
        )
        if env_ids.dtype == torch.bool:
            self._set_qvel_masked(env_ids, qvel, refresh)
        elif env_ids.numel():
            self._set_qvel(env_ids, qvel)
        self._cache.clear()

    def _set_qvel_masked(self, mask: Tensor, qvel: Tensor, refresh: bool) -> None:
        """`_set_qvel` of the worlds in ``mask [N]`` (values ``[N, 35]``); backends on a GPU
        override it without host reads (and may skip the refresh when told)."""
        ids = mask.nonzero().squeeze(-1)
        if ids.numel():
            self._set_qvel(ids, qvel[ids])

    def set_body_force(self, force_w: Tensor) -> None:
        """Hold a force ``force_w [N, B, 3]`` (N, world frame) at each robot body's centre of
        mass of every world, from the next `step` until set again (a reset clears a world's)."""
        force_w = self._check_float("force_w", force_w, (self.num_worlds, self.num_bodies, 3))
        wrench = self._applied_wrench()
        wrench[:, self._body_sel, :3] = force_w.to(wrench.dtype)

    # ------------------------------------------------------------------ randomisation
    def set_friction(self, env_ids: Tensor, friction: Tensor) -> None:
        """Sliding friction ``friction [·]`` of every geom in the selected worlds.

        MuJoCo combines two geoms' friction by the maximum, so robot and ground geoms are set
        alike: the value is the robot-ground friction coefficient of that world.
        """
        env_ids = self._check_ids(env_ids)
        friction = self._check_float("friction", friction, (self._num_selected(env_ids),))
        if self._inspect_values(env_ids) and bool((friction < 0).any()):
            raise ValueError("friction must be >= 0")
        field = self._model_field("geom_friction")  # [N, ngeom, 3]
        value = friction.to(field.dtype)[:, None]

        def fill(rows: Tensor) -> None:
            rows[:, :, 0] = value

        self._write_rows(field, env_ids, fill)
        self._model_changed()

    def set_body_mass(self, env_ids: Tensor, mass: Tensor) -> None:
        """Masses ``mass [·, B]`` (kg) of the robot bodies in the selected worlds.

        Inertias are kept; subtree masses follow. Constants MuJoCo derives at compile time
        (``body_invweight0``, ``dof_invweight0``, used only to scale constraint softness) are
        not recomputed.
        """
        env_ids = self._check_ids(env_ids)
        mass = self._check_float("mass", mass, (self._num_selected(env_ids), self.num_bodies))
        if self._inspect_values(env_ids) and bool((mass <= 0).any()):
            raise ValueError("body masses must be > 0")
        body_mass = self._model_field("body_mass")  # [N, nbody]

        def fill(rows: Tensor) -> None:
            rows[:, self._body_ids] = mass.to(rows.dtype)

        self._write_rows(body_mass, env_ids, fill)
        subtree = self._model_field("body_subtreemass")  # [N, nbody]
        masses = body_mass if env_ids.dtype == torch.bool else body_mass[env_ids]
        # in float64: a float32 matmul rounds differently with the number of rows, and a world's
        # subtree masses must not depend on how many worlds are written at once
        totals = (masses.double() @ self._subtree_t.T).to(subtree.dtype)
        self._write_rows(subtree, env_ids, lambda rows: rows.copy_(totals))
        self._model_changed()

    def set_body_com(self, env_ids: Tensor, com_b: Tensor) -> None:
        """Centre-of-mass offsets ``com_b [·, B, 3]`` (m, body frame) in the selected worlds."""
        env_ids = self._check_ids(env_ids)
        com_b = self._check_float("com_b", com_b, (self._num_selected(env_ids), self.num_bodies, 3))

        def fill(rows: Tensor) -> None:
            rows[:, self._body_ids] = com_b.to(rows.dtype)

        self._write_rows(self._model_field("body_ipos"), env_ids, fill)  # [N, nbody, 3]
        self._model_changed()

    def set_actuator_gains(self, env_ids: Tensor, kp: Tensor, kd: Tensor) -> None:
        """PD gains ``kp [·, 29]`` (N m/rad), ``kd [·, 29]`` (N m s/rad) in the selected worlds."""
        env_ids = self._check_ids(env_ids)
        m = self._num_selected(env_ids)
        kp = self._check_float("kp", kp, (m, self.num_joints))
        kd = self._check_float("kd", kd, (m, self.num_joints))

        def fill_gain(rows: Tensor) -> None:
            rows[:, self._act_ids, 0] = kp.to(rows.dtype)

        def fill_bias(rows: Tensor) -> None:
            rows[:, self._act_ids, 1] = -kp.to(rows.dtype)
            rows[:, self._act_ids, 2] = -kd.to(rows.dtype)

        self._write_rows(self._model_field("actuator_gainprm"), env_ids, fill_gain)  # [N, nu, 10]
        self._write_rows(self._model_field("actuator_biasprm"), env_ids, fill_bias)  # [N, nu, 10]
        self._model_changed()

    # ------------------------------------------------------------------ read-outs
    def clear_readouts(self) -> None:
        """Forget memoised read-outs (they are recomputed on the next access); e.g. before a
        CUDA graph capture, so that the graph computes them itself."""
        self._cache.clear()

    def _cached(self, key: str, fn) -> Tensor:
        out = self._cache.get(key)
        if out is None:
            out = fn()
            self._cache[key] = out
        return out

    @property
    def overflowed(self) -> Tensor:
        """``[N]`` bool: worlds whose contacts or constraint rows did not all fit the backend's
        buffers in some substep since their last reset, so that step's physics left them out
        (mjwarp: ``nconmax``, ``njmax``, ``nccdmax``; C MuJoCo: its arena). Such a world's
        episode is not the physics it claims to be; the env counts them."""
        return self._overflowed()

    @property
    def qpos(self) -> Tensor:
        """``[N, 36]``: root position (m, world), root quaternion (wxyz), joint positions (rad)."""
        return self._cached("qpos", lambda: self._raw("qpos").to(torch.float32, copy=True))

    @property
    def qvel(self) -> Tensor:
        """``[N, 35]``: root linear velocity (world), root angular velocity (local), joints."""
        return self._cached("qvel", lambda: self._raw("qvel").to(torch.float32, copy=True))

    @property
    def body_pos_w(self) -> Tensor:
        """``[N, B, 3]`` body origin positions (m, world)."""
        return self._cached(
            "body_pos_w", lambda: self._raw("xpos")[:, self._body_sel].to(torch.float32, copy=True)
        )

    @property
    def body_quat_w(self) -> Tensor:
        """``[N, B, 4]`` body orientations (wxyz, body to world)."""
        return self._cached(
            "body_quat_w",
            lambda: self._raw("xquat")[:, self._body_sel].to(torch.float32, copy=True),
        )

    def _body_vel(self) -> tuple[Tensor, Tensor]:
        cvel = self._raw("cvel")[:, self._body_sel]  # [N, B, 6] (ang, lin) at subtree_com[root]
        ref = self._raw("subtree_com")[:, self._root_sel]  # [N, B or 1, 3]
        offset = self._raw("xpos")[:, self._body_sel] - ref  # [N, B, 3]
        ang = cvel[..., :3]
        lin = cvel[..., 3:] + torch.cross(ang, offset, dim=-1)
        return lin.to(torch.float32), ang.to(torch.float32)

    @property
    def body_lin_vel_w(self) -> Tensor:
        """``[N, B, 3]`` linear velocity of each body's origin (m/s, world frame)."""
        if "body_lin_vel_w" not in self._cache:
            self._cache["body_lin_vel_w"], self._cache["body_ang_vel_w"] = self._body_vel()
        return self._cache["body_lin_vel_w"]

    @property
    def body_ang_vel_w(self) -> Tensor:
        """``[N, B, 3]`` angular velocity of each body (rad/s, world frame)."""
        if "body_ang_vel_w" not in self._cache:
            self._cache["body_lin_vel_w"], self._cache["body_ang_vel_w"] = self._body_vel()
        return self._cache["body_ang_vel_w"]

    @property
    def foot_contact_force_w(self) -> Tensor:
        """``[N, 2, 3]`` net contact force on the (left, right) foot (N, world frame)."""

        def fn() -> Tensor:
            data = self._raw("sensordata")
            adr = self.layout.foot_sensor_adr
            # the sensor reports the force the foot exerts on the ground: negate it
            return -torch.stack([data[:, a : a + 3] for a in adr], dim=1).to(torch.float32)

        return self._cached("foot_contact_force_w", fn)

    @property
    def body_contact_force_w(self) -> Tensor:
        """``[N, B, 3]`` net contact force on each body from the ground (N, world frame).

        B = `robot.BODY_NAMES` order. Bodies without collision geoms (not in
        ``contact_body_names``) read exactly zero; the feet equal `foot_contact_force_w`.
        """

        def fn() -> Tensor:
            data = self._raw("sensordata")
            n, k = data.shape[0], len(self.contact_body_names)
            force = torch.index_select(data, 1, self._contact_cols).reshape(n, k, 3)
            force = force.to(torch.float32)
            out = torch.zeros(n, self.num_bodies, 3, dtype=torch.float32, device=self.device)
            out[:, self._contact_body_idx] = -force  # sensors report the body's force on the ground
            return out

        return self._cached("body_contact_force_w", fn)

    def sensor(self, name: str) -> Tensor:
        """``[N, dim]`` values of the MuJoCo sensor ``name`` (see `robot.SENSOR_NAMES`)."""
        sid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        if sid < 0:
            names = [self.model.sensor(i).name for i in range(self.model.nsensor)]
            raise ValueError(f"unknown sensor {name!r}; the scene has {names}")
        adr, dim = int(self.model.sensor_adr[sid]), int(self.model.sensor_dim[sid])
        return self._raw("sensordata")[:, adr : adr + dim].to(torch.float32, copy=True)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(backend={self.backend!r}, num_worlds={self.num_worlds}, "
            f"device={self.device}, decimation={self.decimation}, physics_dt={self.physics_dt})"
        )
