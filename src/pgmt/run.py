"""Entry point: ``python -m pgmt.run [+ablation=NAME] [task=eval checkpoint=PATH] [key=value ...]``.

With no arguments it trains stage 1 (tracking pretraining) on the built-in motions; without a
GPU it picks the CPU backend and a bounded wall-clock budget and says so. A paper row
(``+ablation=NAME``) trains every stage it needs, reusing a cached stage-1 run where one fits,
then evaluates on the matched protocol. Each run folder describes itself (resolved config, git
state, seeds, motion-set id) and survives interruption (checkpoints; rerun to resume).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import os
from collections.abc import MutableMapping
from contextlib import nullcontext
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from hydra.core.config_store import ConfigStore
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from pgmt.config import ConfigError, to_mapping
from pgmt.rl.distributed import distributed_session, get_dist_info
from pgmt.runconfig import RunConfig, default_mapping, parse, parse_saved, pretrain_key

log = logging.getLogger("pgmt.run")
DONE_FILE = "stage_done.json"


def conf_dir() -> Path:
    """The Hydra config tree: inside the package in a wheel, else the repository's ``conf/``."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "conf", here.parents[1] / "conf"):
        if (candidate / "config.yaml").is_file():
            return candidate
    raise FileNotFoundError(
        f"pgmt's Hydra configs were not found in {here / 'conf'} or {here.parents[1] / 'conf'}; "
        "reinstall pgmt (pip install -e .) from a full checkout"
    )


# ---------------------------------------------------------------------------- hardware
ALLOC_CONF_VAR = "PYTORCH_CUDA_ALLOC_CONF"


def apply_cuda_alloc_conf(conf: str | None, environ: MutableMapping[str, str]) -> str | None:
    """Set ``conf`` as torch's CUDA allocator settings in ``environ`` unless the variable is
    already set there; returns the settings in effect (None: torch's defaults). Torch reads
    them once, when CUDA starts, so a change after that is refused."""
    current = environ.get(ALLOC_CONF_VAR)
    if current is not None or conf is None:
        return current
    if torch.cuda.is_initialized():
        raise RuntimeError(
            f"cuda_alloc_conf={conf!r} cannot take effect: CUDA has already started in this "
            f"process; set {ALLOC_CONF_VAR} before it starts, or pass cuda_alloc_conf=null"
        )
    environ[ALLOC_CONF_VAR] = conf
    return conf


def resolve_hardware(cfg: RunConfig) -> RunConfig:
    """Fill in ``device``, ``backend``, ``num_envs`` and budgets from what the machine has;
    set torch's float32 matmul precision."""
    device = cfg.device
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and get_dist_info().world_size > 1:
        device = f"cuda:{get_dist_info().local_rank}"  # one GPU per rank under torchrun
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise RuntimeError(f"device={device!r} but torch sees no CUDA device; use device=cpu")
    if device == "cuda":
        device = f"cuda:{torch.cuda.current_device()}"
    backend = cfg.backend
    if backend == "auto":
        backend = "mjwarp" if device.startswith("cuda") else "mujoco"
    if backend == "mujoco" and device != "cpu":
        raise ValueError(f"backend=mujoco runs on the CPU only, not device={device!r}")
    num_envs = cfg.num_envs or (8192 if device.startswith("cuda") else 64)
    on_cpu = device == "cpu"
    if on_cpu and backend == "mujoco":
        # The physics threads share the cores with torch's: oversubscribed OpenMP barriers
        # made some PPO updates 20x slower on 2 cores; one torch thread keeps them steady.
        torch.set_num_threads(1)
    torch.set_float32_matmul_precision(cfg.matmul_precision)
    budget = stage_budget_s(cfg, device)
    if on_cpu and budget and cfg.task == "train":
        log.info(
            "no GPU in use: training on the CPU (%s backend, %d envs) for at most %.1f min per "
            "stage (cpu_budget_minutes=%s; device=cuda for real training)",
            backend, num_envs, budget / 60, cfg.cpu_budget_minutes,
        )  # fmt: skip
    cfg = dataclasses.replace(cfg, device=device, backend=backend)
    return with_num_envs(cfg, num_envs)


def stage_budget_s(cfg: RunConfig, device: str) -> float | None:
    """Wall-clock seconds after which a training stage counts as finished (CPU runs only)."""
    if device == "cpu" and cfg.cpu_budget_minutes:
        return cfg.cpu_budget_minutes * 60.0
    return None


def with_num_envs(cfg: RunConfig, num_envs: int) -> RunConfig:
    """``cfg`` with ``num_envs`` envs, written into every section that records it."""
    env = dataclasses.replace(cfg.env, num_envs=num_envs, backend=cfg.backend, device=cfg.device)
    sim = dataclasses.replace(cfg.sim, backend=cfg.backend, num_worlds=num_envs, device=cfg.device,
                              decimation=env.decimation)  # fmt: skip
    return dataclasses.replace(cfg, num_envs=num_envs, env=env, sim=sim)


# ---------------------------------------------------------------------------- building
def build_env(cfg: RunConfig, stage: str, motions, seed: int):
    """The tracking env of ``stage`` with its simulator, terrain, sampler and curricula."""
    from pgmt.envs.tracking_env import TrackingEnv
    from pgmt.motion import AdaptiveSampler
    from pgmt.sim import build_scene, make_sim_from_config
    from pgmt.terrain import ElevationMap, TerrainCurriculum, generate_terrain

    env_cfg = dataclasses.replace(cfg.env, stage=stage, seed=seed)
    terrain = generate_terrain(cfg.terrain, seed=seed) if stage == "inject" else None
    if env_cfg.recovery.enabled and env_cfg.recovery.pool_path is None:
        pool = recovery_pool(cfg, terrain, seed)  # stage 2: fallen on this terrain's tiles
        env_cfg = dataclasses.replace(
            env_cfg, recovery=dataclasses.replace(env_cfg.recovery, pool_path=str(pool))
        )
    sim = make_sim_from_config(cfg.sim, build_scene(terrain))
    sampler = (
        AdaptiveSampler(motions.num_frames, motions.fps, cfg.sampler, device=cfg.device)
        if env_cfg.adaptive_sampling
        else None
    )
    curriculum = elevation = None
    if terrain is not None:
        curriculum = TerrainCurriculum(terrain, cfg.curriculum, cfg.num_envs, cfg.device, seed)
        elevation = ElevationMap(terrain, cfg.elevation, cfg.num_envs, cfg.device, seed)
    return TrackingEnv(env_cfg, motions, sim=sim, terrain=terrain, sampler=sampler,
                       curriculum=curriculum, elevation=elevation)  # fmt: skip


def recovery_pool(cfg: RunConfig, terrain=None, terrain_seed: int | None = None) -> Path:
    """The offline pool of post-fall states for the recovery curriculum, built once per seed,
    robot model and terrain into ``cache_dir``: on flat ground (about 8 s of CPU simulation),
    or fallen on every tile of ``terrain`` (stage 2; generated with ``terrain_seed``)."""
    from pgmt.envs.recovery import build_recovery_pool
    from pgmt.robot import g1_mjcf_path

    model_id = hashlib.sha256(g1_mjcf_path().read_bytes()).hexdigest()[:8]
    where = ""
    if terrain is not None:
        blob = json.dumps([to_mapping(cfg.terrain), terrain_seed], sort_keys=True, default=str)
        where = f"-terrain{hashlib.sha256(blob.encode()).hexdigest()[:8]}"
    path = Path(cfg.cache_dir) / f"recovery_pool-g1{model_id}{where}-seed{cfg.seed}.npz"
    if not path.is_file():
        log.info("building the recovery pool (post-fall states) into %s", path)
        tmp = path.with_name(f"{path.stem}.rank{get_dist_info().rank}.tmp.npz")
        if terrain is None:
            pool = build_recovery_pool(seed=cfg.seed)
        else:  # every tile a few times: a round per 64 tiles, twice
            rounds = 2 * -(-terrain.num_levels * terrain.num_cols // 64)
            pool = build_recovery_pool(seed=cfg.seed, terrain=terrain, rounds=rounds)
        pool.save(tmp)
        os.replace(tmp, path)  # atomic: ranks building the same pool never see half a file
    return path


def build_policy_for(cfg: RunConfig, env, stage: str):
    """The policy of ``stage`` sized to ``env`` (privileged width, reward groups, K); its parts
    compiled with ``trainer.compile_model``."""
    from pgmt.models import build_policy

    priv_dim = env.observation_spec["obs", "privileged"].shape[-1]
    model_cfg = dataclasses.replace(
        cfg.model,
        priv_dim=int(priv_dim),
        num_ref_frames=cfg.env.num_future,
        history_len=cfg.env.history_len,
        reward_groups=list(env.reward_groups),
        perception=stage == "inject",
    )
    policy = build_policy(model_cfg).to(env.device)
    if cfg.trainer.compile_model:
        policy.compile_parts()
    return policy


def motion_set_record(cfg: RunConfig, motions) -> dict[str, Any]:
    """What a run or a result says of its motions: the set's content id, the dataset, the
    tag rules and each clip's motion group."""
    return {
        "id": motions.set_id, "dataset": cfg.motion.dataset, "tag_rules": cfg.motion.tag_rules,
        "clips": list(motions.clip_names), "tags": list(motions.tags),
    }  # fmt: skip


def load_motions(cfg: RunConfig):
    from pgmt.motion import MotionLibrary

    return MotionLibrary.from_config(cfg.motion, device=cfg.device)


# ---------------------------------------------------------------------------- stages
def stage_done(run_dir: Path) -> dict[str, Any] | None:
    path = run_dir / DONE_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def train_stage(
    cfg: RunConfig, stage: str, run_dir: Path, motions, init_checkpoint: Path | None = None
) -> Path:
    """Train ``stage`` in ``run_dir`` (resuming a checkpoint there); returns the final checkpoint.

    ``init_checkpoint``: the stage-1 checkpoint a stage-2 run starts from. The folder is
    locked for this process (rank 0) while it trains: a second run on it stops at once.
    """
    from pgmt.rl.rundir import RunLock

    lock = RunLock(run_dir, f"training {stage}") if get_dist_info().is_main else nullcontext()
    with lock:
        return _train_stage(cfg, stage, run_dir, motions, init_checkpoint)


def resume_candidates(cfg: RunConfig, stage: str, run_dir: Path) -> list[Path]:
    """Checkpoints to resume from, newest first: the run folder's own, else ``checkpoint``."""
    from pgmt.rl.trainer import CHECKPOINT_DIR

    own = sorted((run_dir / CHECKPOINT_DIR).glob("iter_*.pt"), reverse=True)
    if own:
        return own
    return [Path(cfg.checkpoint)] if cfg.checkpoint and stage == cfg.stage else []


def resume_changes(
    cfg: RunConfig, resolved: dict[str, Any], run_dir: Path, motions, candidates: list[Path]
) -> list[tuple]:
    """What shapes learning and differs between the run's first config (its ``config.yaml``,
    else the checkpoint's) and this one, motion content included; refused unless
    ``+resume_with_changes=true``. Keys the first config lacks (newer than it) take today's
    defaults."""
    from pgmt.rl.checkpoint import load_checkpoint
    from pgmt.rl.rundir import read_config
    from pgmt.runconfig import learning_changes

    first = read_config(run_dir)
    if first is None:
        first = load_checkpoint(candidates[0]).get("config") or {}
    first = to_mapping(parse_saved({k: v for k, v in first.items() if k != "hydra"}))
    for section in (first, first["env"], first["trainer"]):
        section["stage"] = resolved["stage"]
    changes = learning_changes(first, resolved)
    saved_set = run_dir / "motion_set.json"
    if saved_set.is_file():
        was = json.loads(saved_set.read_text()).get("id")
        if was != motions.set_id:
            changes.append(("motion set id", was, motions.set_id))
    if changes and not cfg.resume_with_changes:
        listed = "; ".join(f"{k}: {a!r} -> {b!r}" for k, a, b in changes[:12])
        more = f" (and {len(changes) - 12} more)" if len(changes) > 12 else ""
        raise ConfigError(
            f"{run_dir} holds a run trained with another config, and these changes shape what "
            f"it learns: {listed}{more}. Resume with the run's own settings, start a new run "
            "folder, or pass +resume_with_changes=true to continue with them (recorded as a "
            "new segment of the run)"
        )
    return changes


def _train_stage(
    cfg: RunConfig, stage: str, run_dir: Path, motions, init_checkpoint: Path | None
) -> Path:
    from pgmt.models import inject_perception
    from pgmt.rl.checkpoint import CorruptCheckpointError
    from pgmt.rl.rundir import record_resume, write_run_info
    from pgmt.rl.trainer import CHECKPOINT_DIR, Trainer, latest_checkpoint

    done = stage_done(run_dir)
    if done is not None:
        log.info("%s: already trained in %s (%s)", stage, run_dir, done["reason"])
        return Path(done["checkpoint"])
    dist_info = get_dist_info()
    resolved = to_mapping(cfg)
    for section in (resolved, resolved["env"], resolved["trainer"]):  # as built, not the defaults
        section["stage"] = stage
    candidates = resume_candidates(cfg, stage, run_dir)
    changes = resume_changes(cfg, resolved, run_dir, motions, candidates) if candidates else []
    seed = cfg.seed + dist_info.rank
    torch.manual_seed(seed)
    env = build_env(cfg, stage, motions, seed)
    policy = build_policy_for(cfg, env, stage)
    if dist_info.is_main and not candidates:  # a new run: it describes itself once
        write_run_info(run_dir, resolved, cfg.seed, dist_info.world_size)
        (run_dir / "motion_set.json").write_text(
            json.dumps(motion_set_record(cfg, motions), indent=2) + "\n"
        )
    # trainer.time_budget_s bounds this invocation (a stop on it is resumed by rerunning);
    # the CPU's stage budget ends the stage
    call_budget, stage_budget = cfg.trainer.time_budget_s, stage_budget_s(cfg, cfg.device)
    budgets = [b for b in (call_budget, stage_budget) if b]
    trainer_cfg = dataclasses.replace(
        cfg.trainer, stage=stage, seed=cfg.seed, max_iterations=cfg.stage_iterations(stage),
        time_budget_s=min(budgets) if budgets else None,
    )  # fmt: skip
    trainer = Trainer(env, policy.actor, policy.critic, cfg.ppo, trainer_cfg, run_dir, resolved,
                      model=policy, critic_head=policy.critic_head_module)  # fmt: skip
    resumed = False
    for path in candidates:
        try:
            trainer.resume(path)
        except CorruptCheckpointError as err:
            if path.parent != run_dir / CHECKPOINT_DIR or path == candidates[-1]:
                raise
            # a copy cut short: keep it aside (nothing is deleted) and take the one before
            aside = path.with_name(path.name + ".corrupt")
            if dist_info.is_main:
                path.rename(aside)
            log.warning("%s: %s; set aside as %s, resuming the one before", stage, err, aside)
            continue
        log.info("%s: resuming %s", stage, path)
        resumed = True
        break
    if resumed and dist_info.is_main:
        record_resume(run_dir, trainer.iteration, resolved, changes)
    if not resumed and init_checkpoint is not None:
        log.info("%s: starting from stage-1 checkpoint %s", stage, init_checkpoint)

        def load_stage1(model, state):
            from pgmt.models import build_policy
            from pgmt.models.config import STAGE1_GROUPS

            stage1_cfg = dataclasses.replace(
                policy.cfg, perception=False, reward_groups=list(STAGE1_GROUPS)
            )
            stage1 = build_policy(stage1_cfg).to(env.device)
            stage1.load_state_dict(state)
            injected = inject_perception(
                stage1, reward_groups=list(env.reward_groups), priv_dim=policy.cfg.priv_dim
            )
            model.load_state_dict(injected.state_dict())

        trainer.warm_start(init_checkpoint, load_stage1)
        log.info("%s: learning rate %.3g at the start (ppo.warm_start_lr=%s)",
                 stage, trainer.ppo.lr, cfg.ppo.warm_start_lr)  # fmt: skip
    reason = trainer.train()
    trainer.close()
    final = latest_checkpoint(run_dir)
    stage_over = reason == "done" or (
        reason == "budget" and stage_budget is not None
        and (call_budget is None or stage_budget <= call_budget)
    )  # fmt: skip
    if stage_over and dist_info.is_main:
        (run_dir / DONE_FILE).write_text(json.dumps({
            "stage": stage, "reason": reason, "iteration": trainer.iteration,
            "checkpoint": str(final),
        }) + "\n")  # fmt: skip
    if reason == "interrupted":
        raise SystemExit(f"interrupted: checkpoint saved in {run_dir}; rerun the same command "
                         f"with hydra.run.dir={run_dir} to resume")  # fmt: skip
    if not stage_over:  # not an error: the next invocation continues from the checkpoint
        log.warning("%s: trainer.time_budget_s=%s spent at iteration %d; rerun with "
                    "hydra.run.dir=%s to continue", stage, call_budget, trainer.iteration,
                    run_dir)  # fmt: skip
        raise SystemExit(0)
    return final


def pretrain_checkpoint(cfg: RunConfig, motions) -> Path:
    """The stage-1 checkpoint a stage-2 run starts from: given, cached, or trained now."""
    if cfg.pretrain_checkpoint:
        path = Path(cfg.pretrain_checkpoint)
        if not path.is_file():
            raise FileNotFoundError(f"pretrain_checkpoint={path} does not exist")
        return path
    cache = Path(cfg.cache_dir) / f"pretrain-{pretrain_key(cfg)}"
    cache.mkdir(parents=True, exist_ok=True)
    log.info("stage 1 for this config lives in %s (reused by every row that shares it)", cache)
    return train_stage(cfg, "pretrain", cache, motions)


def horizon_frames(horizon_s: float, control_dt: float, fps: float) -> int:
    """Motion frames an episode of ``horizon_s`` reads (the last one included)."""
    return math.ceil(round(horizon_s / control_dt) * control_dt * fps - 1e-6) + 1


def eval_clips(cfg: RunConfig, motions, control_dt: float) -> np.ndarray:
    """``[C]`` bool: the clips the protocol may use (long enough for a moving reference over
    the whole horizon, unless ``eval.held_frames``); an error naming the fix if none is."""
    num_frames = motions.num_frames.cpu().numpy()
    if cfg.eval.held_frames:
        return np.ones(len(num_frames), bool)
    need = horizon_frames(cfg.eval.horizon_s, control_dt, motions.fps)
    ok = num_frames >= need + 1
    if not ok.any():
        longest = int(num_frames.argmax())
        raise ValueError(
            f"no clip of the motion set lasts the {cfg.eval.horizon_s:g}-s evaluation horizon "
            f"with a start to choose (longest: {motions.clip_names[longest]}, "
            f"{(num_frames[longest] - 1) / motions.fps:.1f} s): evaluate on real motions "
            "(motion=lafan1), shorten eval.horizon_s, or pass eval.held_frames=true (the last "
            "frame is then held; results say so)"
        )
    return ok


def load_eval_policy(state: dict[str, Any], env):
    """The deterministic, normalised actor of a training checkpoint, sized from the checkpoint."""
    from pgmt.models import build_policy
    from pgmt.models.config import STAGE1_GROUPS, STAGE2_GROUPS
    from pgmt.rl.normalizer import NormalizedModule, ObservationNormalizer

    stage = state["stage"]
    trained = parse_saved(state["config"])
    backbone = state["model"]["critic_head.backbone.0.weight"]  # [hidden, P + D]
    model_cfg = dataclasses.replace(
        trained.model,
        priv_dim=int(backbone.shape[1]) - trained.model.token_dim,
        num_ref_frames=trained.env.num_future,
        history_len=trained.env.history_len,
        perception=stage == "inject",
        reward_groups=list(STAGE2_GROUPS if stage == "inject" else STAGE1_GROUPS),
    )
    policy = build_policy(model_cfg).to(env.device)
    policy.load_state_dict(state["model"])
    policy.eval()
    normalizer = None
    if state.get("normalizer"):
        shapes = {
            tuple(name[: -len("__mean")].split("__")): tuple(value.shape)
            for name, value in state["normalizer"].items()
            if name.endswith("__mean")
        }
        normalizer = ObservationNormalizer(shapes).to(env.device)
        normalizer.load_state_dict(state["normalizer"])
    return NormalizedModule(normalizer, policy.actor)


def evaluate_checkpoint(cfg: RunConfig, checkpoint: Path, run_dir: Path, motions) -> Path:
    """Evaluate ``checkpoint`` on the matched protocol of ``cfg.eval``; writes the result JSON."""
    from pgmt.eval.coverage import SIGMA_WARN, reference_coverage, warn_uncovered
    from pgmt.eval.protocol import episode_specs
    from pgmt.eval.results import build_result, collect, write_result
    from pgmt.eval.runner import reference_nonflat_shares, run_protocol
    from pgmt.rl.checkpoint import load_checkpoint
    from pgmt.terrain import FAMILIES

    ev = cfg.eval
    state = load_checkpoint(checkpoint, map_location=cfg.device)
    if "config" not in state or "stage" not in state:
        raise ValueError(f"{checkpoint} is not a pgmt training checkpoint (no stage/config)")
    trained = parse_saved(state["config"])
    if cfg.row and trained.row != cfg.row:
        raise ConfigError(
            f"{checkpoint} was trained as row {trained.row!r}, not {cfg.row!r}: its result "
            f"would stand in the paper's table as {cfg.row!r}. Evaluate it under its own row "
            f"({'+ablation=' + trained.row if trained.row else 'no +ablation'}), or without "
            "+ablation for a result outside the table"
        )
    # the protocol's env: the trained observation layout, the protocol's terrain and seeds,
    # specs instead of samplers, no recovery starts, and a time-out beyond the horizon
    env_cfg = dataclasses.replace(
        trained.env,
        adaptive_sampling=False,
        recovery=dataclasses.replace(trained.env.recovery, enabled=False),
        terminations=dataclasses.replace(
            trained.env.terminations, horizon_s=ev.horizon_s + 1.0, end_of_clip="hold"
        ),
    )
    num_episodes = len(ev.families) * len(ev.levels) * ev.episodes_per_cell
    eval_cfg = with_num_envs(dataclasses.replace(cfg, env=env_cfg),
                             min(ev.batch_size, num_episodes))  # fmt: skip
    env = build_env(eval_cfg, "inject", motions, seed=ev.protocol_seed)
    policy = load_eval_policy(state, env)
    coverage = []
    if policy.normalizer is not None:
        coverage = reference_coverage(motions, policy.normalizer, env.layout.default_joint_pos)
        warn_uncovered(coverage)
    horizon_steps = round(ev.horizon_s / env.dt)
    tags = [motions.tag_names[int(t)] for t in motions.tag_ids.tolist()]
    allowed = None
    if env.curriculum is not None and hasattr(env.curriculum, "max_level_table"):
        table = env.curriculum.max_level_table(motions.tag_names).cpu().numpy()  # [tags, F]
        fam_index = [list(FAMILIES).index(f) for f in ev.families]
        allowed = np.stack([table[motions.tag_ids.cpu().numpy(), f] >= 0 for f in fam_index])
    long_enough = eval_clips(cfg, motions, env.dt)  # [C] bool
    allowed = long_enough[None].repeat(len(ev.families), 0) if allowed is None else (
        allowed & long_enough[None]
    )  # fmt: skip
    specs = episode_specs(ev.protocol_seed, ev.episodes_per_cell, ev.families, ev.levels,
                          tags, allowed)  # fmt: skip
    num_frames = motions.num_frames.cpu().numpy()
    start_frames = specs.start_frames(num_frames, 0 if ev.held_frames else horizon_frames(
        ev.horizon_s, env.dt, motions.fps))  # fmt: skip
    tile_cols = specs.tile_columns({f: env.terrain.family_columns(f) for f in ev.families})
    shares = reference_nonflat_shares(env, specs, start_frames, tile_cols)
    medians = {f: float(np.median(shares[specs.family_id == i])) for i, f in enumerate(ev.families)}
    log.info("median share of each episode's reference on non-flat ground: %s",
             ", ".join(f"{f} {m:.2f}" for f, m in medians.items()))  # fmt: skip
    low = {f: m for f, m in medians.items() if f != "flat" and m < ev.min_nonflat_share}
    if low:
        raise ValueError(
            f"the protocol's references hardly meet the terrain of {sorted(low)} (median share "
            f"of frames with a foot on non-flat ground {low}, below "
            f"eval.min_nonflat_share={ev.min_nonflat_share}): evaluate motions that travel "
            "(motion=lafan1) over a long enough horizon, or lower eval.min_nonflat_share"
        )
    log.info("evaluating %s on %d matched episodes of %g s", checkpoint, len(specs), ev.horizon_s)
    metrics = run_protocol(env, policy, specs, start_frames, tile_cols, horizon_steps,
                           ev.contact_force_threshold_n)  # fmt: skip
    result = build_result(
        row=cfg.row or trained.row or "adhoc", checkpoint=str(checkpoint),
        config=to_mapping(trained),
        specs=specs, metrics=metrics, clip_names=motions.clip_names,
        protocol_seed=ev.protocol_seed, episodes_per_cell=ev.episodes_per_cell,
        horizon_s=ev.horizon_s, horizon_steps=horizon_steps,
    )  # fmt: skip
    result["protocol"]["held_frames"] = bool(ev.held_frames)
    result["protocol"]["ref_nonflat_share_median"] = medians
    result["protocol"]["excluded_clips"] = [
        n for n, ok in zip(motions.clip_names, long_enough.tolist(), strict=True) if not ok
    ]
    result["motion_set"] = motion_set_record(cfg, motions)
    result["reference_coverage"] = {"sigma": SIGMA_WARN, "clips": [c.as_dict() for c in coverage]}
    path = write_result(result, run_dir / ev.result_name)
    if cfg.row:
        stage1_dir = Path(cfg.cache_dir) / f"pretrain-{pretrain_key(cfg)}"
        runs = [stage1_dir, run_dir] if cfg.stage == "inject" else [run_dir]
        metrics_paths = [d / "metrics.jsonl" for d in runs if (d / "metrics.jsonl").is_file()]
        collected = collect(run_dir, Path(cfg.results_dir), metrics_paths=metrics_paths,
                            result_name=ev.result_name, row=cfg.row)  # fmt: skip
        log.info("result collected as %s", collected)
    return path


def run(cfg: RunConfig, run_dir: Path) -> dict[str, Any]:
    """Do what ``cfg`` asks in ``run_dir``; returns a summary (paths of what was written),
    empty on the ranks after the first under torchrun."""
    # Tiny observation values (decaying buffers, near-zero velocities) become subnormal floats,
    # which make CPU matmuls and elementwise kernels 10-50x slower; flush them to zero.
    torch.set_flush_denormal(True)
    on_cuda = cfg.device.startswith("cuda") or (cfg.device == "auto" and torch.cuda.is_available())
    if on_cuda:  # before the session below starts CUDA (torchrun: set_device)
        alloc = apply_cuda_alloc_conf(cfg.cuda_alloc_conf, os.environ)
        log.info("CUDA allocator settings (%s): %s", ALLOC_CONF_VAR, alloc or "torch's defaults")
    # under torchrun: gloo for a CPU run, else NCCL where CUDA is (the session's default)
    backend = "gloo" if cfg.device == "cpu" else None
    with distributed_session(backend) as info:  # nothing without torchrun
        if not info.is_main:  # rank 0 tells the story; the other ranks only warn
            logging.getLogger("pgmt").setLevel(logging.WARNING)
        return _run(cfg, run_dir)


def _run(cfg: RunConfig, run_dir: Path) -> dict[str, Any]:
    cfg = resolve_hardware(cfg)
    main_rank = get_dist_info().is_main
    if cfg.task == "eval" and not main_rank:  # rank 0 evaluates alone
        return {}
    motions = load_motions(cfg)
    if cfg.task == "eval" or cfg.evaluate:  # before any training: the protocol must be possible
        from pgmt.robot import load_g1_model

        eval_clips(cfg, motions, float(load_g1_model().opt.timestep) * cfg.env.decimation)
    summary: dict[str, Any] = {"run_dir": str(run_dir)}
    if cfg.task == "eval":
        summary["result"] = str(_evaluate_locked(cfg, Path(cfg.checkpoint), run_dir, motions))
        return summary
    if cfg.stage == "pretrain":
        final = train_stage(cfg, "pretrain", run_dir, motions)
    else:
        init = pretrain_checkpoint(cfg, motions)
        summary["pretrain_checkpoint"] = str(init)
        final = train_stage(cfg, "inject", run_dir, motions, init_checkpoint=init)
    if not main_rank:  # rank 0 reports, and evaluates alone
        return {}
    summary["checkpoint"] = str(final)
    if cfg.evaluate:
        summary["result"] = str(_evaluate_locked(cfg, final, run_dir, motions))
    return summary


def _evaluate_locked(cfg: RunConfig, checkpoint: Path, run_dir: Path, motions) -> Path:
    from pgmt.rl.rundir import RunLock

    with RunLock(run_dir, "evaluation"):
        return evaluate_checkpoint(cfg, checkpoint, run_dir, motions)


# ---------------------------------------------------------------------------- Hydra
ConfigStore.instance().store(name="pgmt_defaults", node=OmegaConf.create(default_mapping()))
# the run folder's suffix (conf/config.yaml): the paper row, or "main" for the main job
# (``oc.select`` falls back only for a missing key, and ``row`` is present as null)
OmegaConf.register_new_resolver("row_or_main", lambda row: row or "main", replace=True)


@hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
def main(hydra_cfg: DictConfig) -> None:
    cfg = parse(OmegaConf.to_container(hydra_cfg, resolve=True))
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    summary = run(cfg, run_dir)
    for key, value in summary.items():
        print(f"{key}: {value}")


if __name__ == "__main__":
    main()
