"""What a run does: train its stages (resuming, locking its folder, from a shared stage 1),
then evaluate; ``run`` is the whole of ``python -m pgmt.run`` after Hydra composed the config."""

from __future__ import annotations

import dataclasses
import json
import logging
import os
from contextlib import nullcontext
from pathlib import Path
from typing import Any, NamedTuple

import torch

from pgmt.build import build_env, build_policy_for, load_motions, motion_set_record
from pgmt.config import ConfigError, to_mapping
from pgmt.evaluate import eval_clips, evaluate_checkpoint
from pgmt.hardware import (
    ALLOC_CONF_VAR,
    apply_cuda_alloc_conf,
    device_name,
    resolve_hardware,
    stage_budget_s,
)
from pgmt.rl.distributed import distributed_session, get_dist_info
from pgmt.rl.mirrors import check_mirrors_installed
from pgmt.runconfig import RunConfig, parse_saved, pretrain_key

log = logging.getLogger("pgmt.run")
DONE_FILE = "stage_done.json"


class StageResult(NamedTuple):
    checkpoint: Path
    stopped_by: str  # the limit that ended the stage, in words


def stage_done(run_dir: Path) -> dict[str, Any] | None:
    path = run_dir / DONE_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def train_stage(
    cfg: RunConfig, stage: str, run_dir: Path, motions, init_checkpoint: Path | None = None
) -> StageResult:
    """Train ``stage`` in ``run_dir`` (resuming a checkpoint there); returns the final
    checkpoint and what ended the stage.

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
    """What shapes learning and differs between the config the run trains with now (its
    ``config.yaml``, or that of its last resume with changes; else the checkpoint's) and this
    one, motion content included; refused unless ``+resume_with_changes=true``. Keys the saved
    config lacks (newer than it) take today's defaults."""
    from pgmt.rl.checkpoint import load_checkpoint
    from pgmt.rl.rundir import current_config
    from pgmt.runconfig import learning_changes

    found = current_config(run_dir)
    saved, where = found if found is not None else (None, None)
    if saved is None:
        saved = load_checkpoint(candidates[0]).get("config") or {}
        where = candidates[0].name
    saved = to_mapping(parse_saved({k: v for k, v in saved.items() if k != "hydra"}))
    for section in (saved, saved["env"], saved["trainer"]):
        section["stage"] = resolved["stage"]
    changes = learning_changes(saved, resolved)
    saved_set = run_dir / "motion_set.json"
    if saved_set.is_file():
        was = json.loads(saved_set.read_text()).get("id")
        if was != motions.set_id:
            changes.append(("motion set id", was, motions.set_id))
    if changes and not cfg.resume_with_changes:
        listed = "; ".join(f"{k}: {a!r} -> {b!r}" for k, a, b in changes[:12])
        more = f" (and {len(changes) - 12} more)" if len(changes) > 12 else ""
        raise ConfigError(
            f"{run_dir} holds a run trained with another config ({where}), and these changes "
            f"shape what it learns: {listed}{more}. Resume with the run's own settings, start a "
            "new run folder, or pass +resume_with_changes=true to continue with them (recorded "
            "as a new segment of the run)"
        )
    return changes


def _train_stage(
    cfg: RunConfig, stage: str, run_dir: Path, motions, init_checkpoint: Path | None
) -> StageResult:
    from pgmt.models import inject_perception
    from pgmt.rl.checkpoint import CorruptCheckpointError
    from pgmt.rl.rundir import record_device, record_resume, write_run_info
    from pgmt.rl.trainer import CHECKPOINT_DIR, Trainer, latest_checkpoint

    done = stage_done(run_dir)
    if done is not None:
        log.info("%s: already trained in %s (%s)", stage, run_dir, done["reason"])
        return StageResult(Path(done["checkpoint"]), f"trained before ({done['reason']})")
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
    if dist_info.is_main:
        record_device(run_dir, trainer.iteration + 1, device_name(env.device),
                      dist_info.world_size)  # fmt: skip
    if not resumed and init_checkpoint is not None:
        log.info("%s: starting from stage-1 checkpoint %s", stage, init_checkpoint)

        def load_stage1(model, state):
            from pgmt.models import build_policy
            from pgmt.reward_groups import REWARD_GROUPS

            stage1_cfg = dataclasses.replace(
                policy.cfg, stage="pretrain", reward_groups=list(REWARD_GROUPS["pretrain"])
            )
            stage1 = build_policy(stage1_cfg).to(env.device)
            stage1.load_state_dict(state)
            inject_perception(stage1, reward_groups=list(env.reward_groups),
                              priv_dim=policy.cfg.priv_dim, into=model)  # fmt: skip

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
    if reason == "budget":
        stopped_by = (f"cpu_budget_minutes={cfg.cpu_budget_minutes:g}" if stage_over
                      else f"trainer.time_budget_s={call_budget:g}")  # fmt: skip
    else:
        stopped_by = f"its {trainer_cfg.max_iterations} iterations" if reason == "done" else (
            "a signal"
        )  # fmt: skip
    log.info("%s: stopped by %s at iteration %d", stage, stopped_by, trainer.iteration)
    if stage_over and dist_info.is_main:
        (run_dir / DONE_FILE).write_text(json.dumps({
            "stage": stage, "reason": reason, "stopped_by": stopped_by,
            "iteration": trainer.iteration, "checkpoint": str(final),
        }) + "\n")  # fmt: skip
    if reason == "interrupted":
        raise SystemExit(f"interrupted: checkpoint saved in {run_dir}; rerun the same command "
                         f"with hydra.run.dir={run_dir} to resume")  # fmt: skip
    if not stage_over:  # not an error: the next invocation continues from the checkpoint
        log.warning("%s: trainer.time_budget_s=%s spent at iteration %d; rerun with "
                    "hydra.run.dir=%s to continue", stage, call_budget, trainer.iteration,
                    run_dir)  # fmt: skip
        raise SystemExit(0)
    return StageResult(final, stopped_by)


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
    return train_stage(cfg, "pretrain", cache, motions).checkpoint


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
    check_mirrors_installed(cfg.trainer.loggers)  # before any work: a report opens them last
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
        _report(cfg, run_dir, Path(cfg.checkpoint), summary)  # in the checkpoint's wandb group
        return summary
    if cfg.stage == "pretrain":
        final, stopped_by = train_stage(cfg, "pretrain", run_dir, motions)
    else:
        init = pretrain_checkpoint(cfg, motions)
        summary["pretrain_checkpoint"] = str(init)
        final, stopped_by = train_stage(cfg, "inject", run_dir, motions, init_checkpoint=init)
    if not main_rank:  # rank 0 reports, and evaluates alone
        return {}
    summary["checkpoint"] = str(final)
    summary["stopped_by"] = stopped_by
    if cfg.video_s > 0:
        video = _final_video(final, cfg.video_s, run_dir / "videos" / "final.mp4")
        if video is not None:
            summary["video"] = str(video)
    if cfg.evaluate:
        summary["result"] = str(_evaluate_locked(cfg, final, run_dir, motions))
    _report(cfg, run_dir, final, summary)
    return summary


def _report(cfg: RunConfig, run_dir: Path, final: Path, summary: dict[str, Any]) -> None:
    """The run's outputs in its metric mirrors (`pgmt.rl.media.run_report`): the final video,
    the evaluation's per-family table, and online the final policy's ONNX export."""
    from pgmt.rl.checkpoint import load_checkpoint
    from pgmt.rl.media import family_table, run_report
    from pgmt.rl.mirrors import wandb_online

    tr = cfg.trainer
    online = wandb_online() and "wandb" in tr.loggers
    if set(tr.loggers) <= {"jsonl"} or not ("video" in summary or "result" in summary or online):
        return
    state = load_checkpoint(final, map_location="cpu")
    step = int(state.get("env_steps", 0))
    with run_report(run_dir, tr.loggers, state, tr.wandb_project, tr.wandb_entity,
                    tr.wandb_tags, tr.wandb_group) as media:  # fmt: skip
        if "video" in summary:
            media.video("videos/final", summary["video"], step)
        if "result" in summary:
            from pgmt.eval.results import read_result

            result = read_result(summary["result"])
            media.table("eval/by_family", *family_table(result), step)
            for v in result.get("videos") or []:  # eval.videos: the worst and best episodes
                media.video(f"eval/{v['rank']}", v["file"], step)
        if online:
            onnx = _export_for_report(final, run_dir / "policy.onnx")
            if onnx is not None:
                media.artifact(onnx, f"{run_dir.name}-onnx", "model",
                               {"checkpoint": str(final), "env_steps": step})  # fmt: skip


def _export_for_report(checkpoint: Path, out: Path) -> Path | None:
    """The ONNX export of ``checkpoint`` (`pgmt.export`), or None with a warning saying why."""
    try:
        from pgmt.export import export_checkpoint

        return export_checkpoint(checkpoint, out).onnx_path
    except (ImportError, ValueError, RuntimeError) as err:
        log.warning("no ONNX artifact: %s", err)
        return None


def _final_video(checkpoint: Path, seconds: float, out: Path) -> Path | None:
    """The end-of-run video (`pgmt.play.final_video`), or None with a warning saying why."""
    from pgmt.play import PlayError, final_video
    from pgmt.render.gl import RenderUnavailable
    from pgmt.render.video import VideoDependencyError

    try:
        final_video(checkpoint, seconds, out)
    except (PlayError, RenderUnavailable, VideoDependencyError) as err:
        log.warning("no end-of-run video: %s", err)
        return None
    log.info("the final policy on video: %s", out)
    return out


def _evaluate_locked(cfg: RunConfig, checkpoint: Path, run_dir: Path, motions) -> Path:
    from pgmt.rl.rundir import RunLock

    with RunLock(run_dir, "evaluation"):
        return evaluate_checkpoint(cfg, checkpoint, run_dir, motions)
