"""The root config of a run: every subpackage's config plus what the entry point decides.

Field defaults of the subpackage dataclasses are the single source of default values; Hydra
composes ``conf/`` over `default_mapping()` and `parse` turns the result back into typed
configs, refusing unknown keys.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pgmt.config import ConfigError, from_mapping, to_mapping
from pgmt.envs.config import EnvConfig
from pgmt.eval.config import EvalConfig
from pgmt.models.config import TERRAIN_ENCODERS, CriticConfig, PolicyConfig
from pgmt.motion.config import MotionConfig, SamplerConfig
from pgmt.reward_groups import STAGES
from pgmt.rl.config import PPOConfig, TrainerConfig
from pgmt.sim.config import SimConfig
from pgmt.terrain.config import CurriculumConfig, ElevationConfig, TerrainConfig

TASKS = ("train", "eval")
MATMUL_PRECISIONS = ("highest", "high")


@dataclass
class StageIterations:
    """PPO iterations per training stage (each stage stops at its count, over resumes)."""

    pretrain: int = 10_000
    """Tracking pretraining (stage 1)."""
    inject: int = 10_000
    """Perception injection (stage 2)."""


@dataclass
class RunConfig:
    """One invocation of ``python -m pgmt.run``."""

    task: str = "train"
    """``train`` (train up to ``stage``, then evaluate if ``evaluate``) or ``eval`` (evaluate
    ``checkpoint`` on the matched protocol)."""
    row: str | None = None
    """Paper row this run reproduces (set by ``+ablation=NAME``); None for ad-hoc runs."""
    stage: str = "pretrain"
    """Last stage to train: ``pretrain`` or ``inject`` (which first needs a pretrain checkpoint)."""
    seed: int = 0
    """Base seed of the run (envs, sampler, curricula, policy initialisation)."""
    device: str = "auto"
    """``auto`` (CUDA when available, else CPU), ``cpu`` or ``cuda``/``cuda:K``."""
    backend: str = "auto"
    """Physics backend: ``auto`` (mjwarp on CUDA, mujoco on CPU), ``mujoco`` or ``mjwarp``."""
    num_envs: int | None = None
    """Parallel envs per process; None: 8192 on CUDA, 64 on the CPU."""
    matmul_precision: str = "highest"
    """float32 matmuls: ``highest`` (full float32) or ``high`` (TF32 tensor cores on CUDA:
    faster, ~1e-3 relative error per product); `torch.set_float32_matmul_precision`."""
    cuda_alloc_conf: str | None = "expandable_segments:True"
    """torch's CUDA allocator settings, set as ``PYTORCH_CUDA_ALLOC_CONF`` before CUDA starts
    when that variable is unset (a value in the environment wins); None: torch's defaults.
    Expandable segments grow a few large blocks instead of caching many fixed-size ones, which
    holds less of the card at large env counts for the same speed (`benchmarks/RESULTS.md`)."""
    iterations: StageIterations = field(default_factory=StageIterations)
    iteration_cap: int | None = None
    """Upper bound on every stage's iterations, over what rows set (``train=smoke``: 1)."""
    cpu_budget_minutes: float | None = 4.0
    """Wall-clock budget per training stage when the run is on the CPU (None: no budget)."""
    video_s: float = 3.0
    """Seconds of the video of the final policy a training run ends with (``videos/final.mp4``
    in the run folder, `pgmt.play.final_video`; extra ``video``, a renderer: ``MUJOCO_GL=egl``
    without a display; 0: none). A missing renderer or package only warns."""
    evaluate: bool = False
    """After training, evaluate the final policy on the matched protocol (rows set this)."""
    checkpoint: str | None = None
    """``task=eval``: the policy to evaluate. ``task=train``: resume this checkpoint."""
    pretrain_checkpoint: str | None = None
    """Stage-1 checkpoint for ``stage=inject``; None: reuse (or train) the cached one."""
    resume_with_changes: bool = False
    """Resume a run whose config differs from its first in keys that shape what it learns
    (given on the command line as ``+resume_with_changes=true``; the new config is recorded
    as a segment of the run, the first never rewritten)."""
    cache_dir: str = "runs/cache"
    """Where stage-1 runs are kept for reuse, keyed by the config that shapes them."""
    results_dir: str = "ablations/results"
    """Where a row's evaluation result is collected as ``<row>.json`` (read by pgmt.paper)."""
    motion: MotionConfig = field(default_factory=MotionConfig)
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    elevation: ElevationConfig = field(default_factory=ElevationConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    """Backend options (``nthread``, ``nconmax``, ``njmax``, ``nccdmax``, ``use_cuda_graph``);
    backend, device, world count and decimation come from the run and the env config."""
    env: EnvConfig = field(default_factory=EnvConfig)
    model: PolicyConfig = field(default_factory=PolicyConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)

    def stage_iterations(self, stage: str) -> int:
        """PPO iterations of ``stage`` after the cap."""
        n = getattr(self.iterations, stage)
        return n if self.iteration_cap is None else min(n, self.iteration_cap)

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ConfigError(f"task={self.task!r}; use one of {TASKS}")
        if self.stage not in STAGES:
            raise ConfigError(f"stage={self.stage!r}; use one of {STAGES}")
        if self.task == "eval" and not self.checkpoint:
            raise ConfigError("task=eval needs checkpoint=PATH (a checkpoint written by training)")
        if self.matmul_precision not in MATMUL_PRECISIONS:
            raise ConfigError(
                f"matmul_precision={self.matmul_precision!r}; use one of {MATMUL_PRECISIONS}"
            )
        if self.num_envs is not None and self.num_envs < 1:
            raise ConfigError(f"num_envs={self.num_envs}; use at least 1")


COMMAND_LINE_ONLY = ("resume_with_changes",)
"""Fields that are not part of the composed defaults: the command line adds them with ``+``."""


def default_mapping() -> dict[str, Any]:
    """The defaults as the plain mapping Hydra composes over."""
    out = to_mapping(RunConfig())
    for key in COMMAND_LINE_ONLY:
        out.pop(key)
    return out


def parse(mapping: Mapping[str, Any]) -> RunConfig:
    """The typed run config of a composed mapping (``hydra`` keys are ignored)."""
    data = {k: v for k, v in dict(mapping).items() if k != "hydra"}
    return from_mapping(RunConfig, data)


COPIED_KEYS: dict[str, str] = {
    "sim.backend": "backend", "sim.device": "device", "sim.num_worlds": "num_envs",
    "sim.decimation": "env.decimation", "env.num_envs": "num_envs", "env.backend": "backend",
    "env.device": "device", "env.seed": "seed", "env.stage": "stage", "trainer.seed": "seed",
    "trainer.stage": "stage", "trainer.max_iterations": "iterations.pretrain/inject",
    # the policy's input and output widths follow the env it is built for (`build.sized_to_env`)
    "model.history_len": "env.history_len", "model.num_ref_frames": "env.num_future",
    "model.map_size": "elevation.size", "model.map_resolution_m": "elevation.resolution_m",
    "model.obs_dim": "the env's proprio layout", "model.ref_dim": "the env's reference layout",
    "model.priv_dim": "the env's privileged layout", "model.action_dim": "the robot's joints",
    "model.reward_groups": "the stage's reward groups", "model.stage": "stage",
}  # fmt: skip
"""Keys of the subpackage configs that a run fills from another key (or from what it builds)
before anything reads them -> that source. Set on the command line they would have no effect,
so they are refused."""


def refuse_copied_keys(cfg: RunConfig) -> None:
    """A `ConfigError` naming each `COPIED_KEYS` entry whose value differs from its default
    (it was set, and would be overwritten), and the key to set instead."""
    defaults, set_here = RunConfig(), []
    for dotted, source in COPIED_KEYS.items():
        section, leaf = dotted.split(".")
        value = getattr(getattr(cfg, section), leaf)
        if value != getattr(getattr(defaults, section), leaf):
            fix = f"read from {source}" if " " in source else f"set {source} instead"
            set_here.append(f"{dotted}={value!r} ({fix})")
    if set_here:
        raise ConfigError(
            f"{'; '.join(set_here)}: the run fills these from what is named, so the value "
            "given would have no effect"
        )


RETIRED_KEYS: dict[str, str] = {
    "trainer.cuda_graph_policy": "2026-12-12: TorchRL's policy CUDA graph failed its GPU check",
    "curriculum.spawn_offset_m": "2026-12-21: episodes are placed by env.placement",
    "trainer.wandb": "2026-12-21: trainer.loggers names where the metrics go",
}
"""Dotted config keys that older checkpoints may still hold -> when and why they went. None of
them changed what a checkpoint's weights mean."""


def parse_saved(mapping: Mapping[str, Any]) -> RunConfig:
    """The typed run config stored in a checkpoint, minus keys retired since it was written
    (``RETIRED_KEYS``) and in today's shape (`_migrate_model_terrain`, `_migrate_model_critic`,
    `_migrate_model_stage`); any other unknown key is still an error."""
    data = json.loads(json.dumps(dict(mapping), default=str))  # a deep copy of plain values
    _migrate_model_terrain(data)
    _migrate_model_critic(data)
    _migrate_model_stage(data)
    for dotted in RETIRED_KEYS:
        *parents, leaf = dotted.split(".")
        node: Any = data
        for part in parents:
            if not isinstance(node.get(part), Mapping):
                break
            node = node[part]
        else:
            node.pop(leaf, None)
    return parse(data)


_OLD_TERRAIN_FIELDS: dict[str, dict[str, str]] = {
    "glimpse": {k: k for k in ("num_glimpses", "max_offset_m", "crop_size", "crop_spacing_m",
                               "selector_hidden_dims", "token_hidden_dims")},
    "fixed": {"fixed_locations_m": "locations_m", "crop_size": "crop_size",
              "crop_spacing_m": "crop_spacing_m", "token_hidden_dims": "token_hidden_dims"},
    "cnn": {"cnn_channels": "channels"},
}  # fmt: skip
_OLD_TERRAIN_FIELDS["none"] = _OLD_TERRAIN_FIELDS["glimpse"]
_OLD_GATE_FIELDS = {"gate": "mode", "gate_open_iterations": "open_iterations", "gate_init": "init"}
_OLD_TERRAIN_KEYS = {"encoder", *_OLD_GATE_FIELDS, *_OLD_TERRAIN_FIELDS["glimpse"],
                     *_OLD_TERRAIN_FIELDS["fixed"], *_OLD_TERRAIN_FIELDS["cnn"]}  # fmt: skip


def _migrate_model_stage(data: dict[str, Any]) -> None:
    """Configs written before 2026-12-22 (session 19) say the policy's stage as
    ``model.perception`` (False: stage 1); today it is ``model.stage``, a name of `STAGES`."""
    model = data.get("model")
    if isinstance(model, dict) and "perception" in model and "stage" not in model:
        model["stage"] = "inject" if model.pop("perception") is True else "pretrain"


def _migrate_model_critic(data: dict[str, Any]) -> None:
    """Configs written before 2026-12-22 hold the critic as ``model.critic_type`` and
    ``model.critic_hidden_dims``; today it is the chosen ``model/critic`` option."""
    model = data.get("model")
    if not isinstance(model, dict) or "critic" in model:
        return
    old = {k: model.pop(k) for k in ("critic_type", "critic_hidden_dims") if k in model}
    if old:
        model["critic"] = {"_target_": CriticConfig._target_, **{
            {"critic_hidden_dims": "hidden_dims"}.get(k, k): v for k, v in old.items()}}


def _migrate_model_terrain(data: dict[str, Any]) -> None:
    """Configs written before 2026-12-22 hold ``model.terrain`` as one node for every encoder
    (``encoder`` names the one used, the others' fields unused) with the gate inside; today it
    is the chosen ``model/terrain`` option and the gate is ``model.terrain_gate``. Configs
    older than 2026-12-21 have no gate key: their gate was ``learned``."""
    model = data.get("model")
    old = model.get("terrain") if isinstance(model, dict) else None
    if not isinstance(old, dict) or "_target_" in old:
        return
    kind = old.get("encoder", "glimpse")
    if kind not in TERRAIN_ENCODERS:
        raise ConfigError(f"model.terrain.encoder={kind!r}: use one of {tuple(TERRAIN_ENCODERS)}")
    fields = _OLD_TERRAIN_FIELDS[kind]
    new = {"_target_": TERRAIN_ENCODERS[kind]._target_}
    new.update({fields[k]: v for k, v in old.items() if k in fields})
    new.update({k: v for k, v in old.items() if k not in _OLD_TERRAIN_KEYS})  # refused by parse
    gate = {"mode": "learned"}
    gate.update({_OLD_GATE_FIELDS[k]: v for k, v in old.items() if k in _OLD_GATE_FIELDS})
    model["terrain"], model["terrain_gate"] = new, gate


EXECUTION_KEYS: tuple[str, ...] = (
    # what to do and where: the task, the files around the run, budgets and caps
    "task", "row", "evaluate", "checkpoint", "pretrain_checkpoint", "cache_dir", "results_dir",
    "cpu_budget_minutes", "iteration_cap", "iterations", "eval", "resume_with_changes", "video_s",
    # the machine: which device and backend compute the same physics and network
    "device", "backend", "cuda_alloc_conf", "sim.backend", "sim.device", "sim.nthread",
    "sim.use_cuda_graph", "env.backend", "env.device",
    # where the clips are read from (their content is the motion set's id, compared apart)
    "motion.dataset", "motion.cache_dir",
    # copies of a top-level value or of the stage being trained
    "sim.num_worlds", "sim.decimation", "env.num_envs", "env.seed", "env.stage",
    "trainer.seed", "trainer.stage", "trainer.max_iterations",
    # the same computation to float rounding: CUDA graphs, compilation, micro-batches
    "env.cuda_graphs", "env.compile", "trainer.compile_model", "ppo.micro_batches",
    "trainer.release_cache",
    # logging, checkpoint cadence, one call's budget
    "trainer.time_budget_s", "trainer.save_every", "trainer.plot_every", "trainer.progress_bar",
    "trainer.loggers", "trainer.wandb_project", "trainer.wandb_entity", "trainer.wandb_tags",
    "trainer.wandb_group",
    # read once when a stage starts from another stage's checkpoint, never on a resume
    "ppo.warm_start_lr",
)  # fmt: skip
"""Dotted config keys (or their parents) that change how a run is executed, logged or
checkpointed, not what it learns: a resume may change them freely, and two rows whose stage 1
differs only in them share it."""


VARIANT_FREE_KEYS: tuple[str, ...] = ("ablation", "motion", "train", "num_envs",
                                      "matmul_precision")  # fmt: skip
"""Command-line keys a paper row's run may set and still be the row: the row choice, the
motion data and training preset groups, the env count (recorded as the training cost) and
the float32 matmul precision (GPU runs use ``high``)."""


def variant_of(overrides: Sequence[str]) -> str | None:
    """What makes a row's run a variant of the row: its command-line overrides (Hydra's task
    overrides, e.g. ``model.terrain.num_glimpses=2``) other than `VARIANT_FREE_KEYS` and the
    keys that change only how the run is executed (`EXECUTION_KEYS`), sorted and joined by
    commas; None when none is left (the run is the row)."""
    kept = []
    for text in overrides:
        key, _, value = text.partition("=")
        dotted = key.lstrip("+~").replace("/", ".")
        if dotted in VARIANT_FREE_KEYS or _is_execution_key(dotted) or dotted.startswith("hydra."):
            continue
        kept.append(f"{dotted}={value}")
    return ",".join(sorted(kept)) or None


def _is_execution_key(dotted: str) -> bool:
    return any(dotted == k or dotted.startswith(k + ".") for k in EXECUTION_KEYS)


def _flatten(mapping: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out.update(_flatten(value, dotted + "."))
        else:
            out[dotted] = value
    return out


def learning_changes(saved: Mapping[str, Any], current: Mapping[str, Any]) -> list[tuple]:
    """``(dotted key, saved value, current value)`` of every key that shapes what a run
    learns (not in `EXECUTION_KEYS`) and differs between two resolved configs."""
    a, b = _flatten(saved), _flatten(current)
    keys = sorted(k for k in set(a) | set(b) if not _is_execution_key(k))
    norm = lambda v: json.dumps(v, sort_keys=True, default=str)  # noqa: E731 (tuple == list)
    return [(k, a.get(k), b.get(k)) for k in keys if norm(a.get(k)) != norm(b.get(k))]


STAGE2_MODEL_KEYS = ("model.terrain.", "model.terrain_gate.")
"""Prefixes of the dotted model keys that only stage 2 reads."""


def refuse_stage2_keys(cfg: RunConfig, overrides: list[str]) -> None:
    """A `ConfigError` naming each command-line override (Hydra's ``key=value`` strings) of a
    `STAGE2_MODEL_KEYS` key or the ``model/terrain`` group in a run that trains stage 1 alone:
    it would have no effect there (a row's own YAML may still choose its encoder)."""
    if cfg.task != "train" or cfg.stage != "pretrain":
        return
    unused = []
    for item in overrides:
        key = item.split("=", 1)[0].lstrip("+~")
        if key.replace("/", ".").startswith(tuple(p.rstrip(".") for p in STAGE2_MODEL_KEYS)):
            unused.append(key)
    if unused:
        raise ConfigError(
            f"{', '.join(unused)}: only stage 2 reads {'this' if len(unused) == 1 else 'these'}, "
            "and this run trains stage 1 alone (stage=pretrain); add stage=inject (or "
            "+ablation=ROW), or leave them out"
        )


def pretrain_key(cfg: RunConfig) -> str:
    """Identity of the stage-1 run a config asks for: everything that shapes stage 1.

    Two rows whose stage 1 would train identically (e.g. ``ours`` and ``cnn``) share it;
    `EXECUTION_KEYS` (logging, checkpoint cadence, call budgets, CUDA-graph replay,
    compilation, micro-batching, ...) and the stage-2 terrain encoder do not count.
    """
    stage1 = ("seed", "num_envs", "matmul_precision", "motion", "sampler", "env", "model",
              "ppo", "trainer")  # fmt: skip
    full = to_mapping(cfg)
    shaping = {k: v for k, v in _flatten({k: full[k] for k in stage1}).items()
               if not _is_execution_key(k) and not k.startswith(STAGE2_MODEL_KEYS)}  # fmt: skip
    shaping["iterations"] = cfg.stage_iterations("pretrain")
    blob = json.dumps(shaping, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:12]


def conf_dir() -> Path:
    """The Hydra config tree (inside the package in a wheel, else the repository's ``conf/``),
    ready to compose: pgmt's defaults are registered in Hydra's ConfigStore as
    ``pgmt_defaults`` and ``model/terrain/base_<option>`` (once; `conf/config.yaml` and
    `conf/model/terrain/` compose over them)."""
    _register_defaults()
    here = Path(__file__).resolve().parent
    for candidate in (here / "conf", here.parents[1] / "conf"):
        if (candidate / "config.yaml").is_file():
            return candidate
    raise FileNotFoundError(
        f"pgmt's Hydra configs were not found in {here / 'conf'} or {here.parents[1] / 'conf'}; "
        "reinstall pgmt (pip install -e .) from a full checkout"
    )


def _register_defaults() -> None:
    from hydra.core.config_store import ConfigStore
    from omegaconf import OmegaConf

    store = ConfigStore.instance()
    if "pgmt_defaults.yaml" not in store.repo:
        defaults = default_mapping()
        for group in ("terrain", "critic"):  # the model/<group> options (conf/config.yaml)
            del defaults["model"][group]
        store.store(name="pgmt_defaults", node=OmegaConf.create(defaults))
        # the fields and defaults that conf/model/{terrain/<option>,critic/*}.yaml extend
        for kind, cls in TERRAIN_ENCODERS.items():
            store.store(group="pgmt_schema/terrain", name=kind, node=to_mapping(cls()))
        store.store(group="pgmt_schema", name="critic", node=to_mapping(CriticConfig()))
    # the run folder's suffix (conf/config.yaml): the paper row, or "main" for the main job
    # (``oc.select`` falls back only for a missing key, and ``row`` is present as null)
    if not OmegaConf.has_resolver("row_or_main"):
        OmegaConf.register_new_resolver("row_or_main", lambda row: row or "main")
