"""The matched protocol end to end on the CPU: same episodes for every policy, replayable."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from pgmt.paper import build
from pgmt.runconfig import conf_dir, parse
from pgmt.stages import run

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def _compose(overrides: list[str]):
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose(config_name="config", overrides=overrides)
    return parse(OmegaConf.to_container(cfg, resolve=False))


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> dict[str, Path]:
    """Two different stage-1 policies (seeds 0 and 1) from one smoke iteration each."""
    out = {}
    for seed in (0, 1):
        run_dir = tmp_path_factory.mktemp(f"seed{seed}")
        cfg = _compose(["train=smoke", f"seed={seed}", f"cache_dir={run_dir}/cache"])
        out[f"seed{seed}"] = Path(run(cfg, run_dir)["checkpoint"])
    return out


def _evaluate(
    checkpoint: Path, out_dir: Path, spy: list | None = None, batch: int = 3, extra=()
) -> dict:
    cfg = _compose([
        "train=smoke", "task=eval", f"checkpoint={checkpoint}", "eval.horizon_s=0.5",
        "eval.episodes_per_cell=2", f"eval.batch_size={batch}", f"cache_dir={out_dir}/cache",
        *extra,
    ])  # fmt: skip
    if spy is not None:
        from pgmt.envs.tracking_env import TrackingEnv

        original = TrackingEnv.set_episode_specs

        def record(self, env_ids, **specs):
            spy.append({k: v.clone() for k, v in specs.items()})
            return original(self, env_ids, **specs)

        TrackingEnv.set_episode_specs = record
        try:
            run(cfg, out_dir)
        finally:
            TrackingEnv.set_episode_specs = original
    else:
        run(cfg, out_dir)
    return json.loads((out_dir / "eval_result.json").read_text())


def test_two_policies_get_identical_episodes_and_the_same_policy_identical_results(
    trained, tmp_path
):
    specs_a, specs_b = [], []
    a1 = _evaluate(trained["seed0"], tmp_path / "a1", specs_a)
    b = _evaluate(trained["seed1"], tmp_path / "b", specs_b)
    a2 = _evaluate(trained["seed0"], tmp_path / "a2")
    # 2 families x 2 levels x 2 episodes, in batches of 3 envs (the last one padded), set once
    # for the placement check before any episode runs and once to run them, the same both times
    assert len(a1["episodes"]["index"]) == 8 and len(specs_a) == 6
    for first, second in zip(specs_a[:3], specs_a[3:], strict=True):
        assert all(torch.equal(first[k], second[k]) for k in first)
    for sa, sb in zip(specs_a, specs_b, strict=True):
        for key in sa:
            assert torch.equal(sa[key], sb[key]), key
    assert a1["episodes"]["clip"] == b["episodes"]["clip"]
    # the same policy twice: bit-identical outcomes and errors
    for key in ("completed", "length_steps", "body_pos_err_m", "joint_rmse_rad", "contact_tp"):
        assert a1["episodes"][key] == a2["episodes"][key], key
    # different policies behave differently on those same episodes
    assert a1["episodes"]["joint_rmse_rad"] != b["episodes"]["joint_rmse_rad"]
    # a batch larger than the protocol: one env per episode (8), the same outcomes (the
    # policy's matmuls of another batch size round differently in the last bits)
    specs_big = []
    big = _evaluate(trained["seed0"], tmp_path / "big", specs_big, batch=64)
    assert len(specs_big) == 2 and len(specs_big[0]["clip_ids"]) == 8
    for key in ("completed", "length_steps"):
        assert big["episodes"][key] == a1["episodes"][key], key
    for key in ("body_pos_err_m", "joint_rmse_rad"):
        assert big["episodes"][key] == pytest.approx(a1["episodes"][key], rel=1e-4), key


def test_pushes_are_recorded_measured_and_a_zero_push_changes_nothing(trained, tmp_path, capsys):
    """``eval.pushes``: an impulse of 0 gives the plain run's numbers bit for bit; a hard kick
    on the pelvis raises the errors; the result names its push and every episode's recovery,
    and ``python -m pgmt.eval.recovery`` tabulates the sweep."""
    from pgmt.eval.recovery import main as recovery_table

    plain = _evaluate(trained["seed0"], tmp_path / "plain")
    zero = _evaluate(trained["seed0"], tmp_path / "zero", extra=["eval.pushes=[pelvis:0@0.1]"])
    kick = _evaluate(trained["seed0"], tmp_path / "kick", extra=["eval.pushes=[pelvis:40@0.1]"])
    for key in ("completed", "length_steps", "body_pos_err_m", "joint_rmse_rad"):
        assert zero["episodes"][key] == plain["episodes"][key], key
    assert "pushes" not in plain["protocol"] and "recovery_s" not in plain["episodes"]
    assert kick["protocol"]["pushes"] == [{"body": "pelvis", "impulse_ns": 40.0, "at_s": 0.1,
                                           "direction_deg": 0.0, "duration_s": 0.1}]  # fmt: skip
    assert len(kick["episodes"]["recovery_s"]) == 8
    assert zero["episodes"]["recovery_s"] == [0.1] * 8  # back at once (the push's end)
    pos = lambda r: sum(r["episodes"]["body_pos_err_m"])  # noqa: E731
    assert pos(kick) > pos(plain) * 1.2
    assert recovery_table([str(tmp_path / d / "eval_result.json") for d in ("zero", "kick")]) == 0
    table = capsys.readouterr().out
    assert "| pelvis 0 N s @ 0.1 s | 8/8" in table and "pelvis 40 N s @ 0.1 s" in table


def test_a_row_ends_with_evaluation_and_appears_in_the_rebuilt_table(tmp_path):
    results = tmp_path / "results"
    cfg = _compose([
        "+ablation=pretrain", "train=smoke", f"cache_dir={tmp_path}/cache",
        f"results_dir={results}",
    ])  # fmt: skip
    summary = run(cfg, tmp_path / "run")
    assert Path(summary["result"]).is_file() and (results / "pretrain.json").is_file()
    build(results, tmp_path / "paper", ROOT / "ablations" / "manifest.yaml")
    table = (tmp_path / "paper" / "main_table.md").read_text()
    row = next(line for line in table.splitlines() if "Pretrain" in line)
    done = json.loads((results / "pretrain.json").read_text())
    completion = 100.0 * sum(done["episodes"]["completed"]) / len(done["episodes"]["completed"])
    assert f"{completion:.2f}" in row
    ours = next(line for line in table.splitlines() if "Ours" in line)
    assert "missing" in ours.lower() or "—" in ours  # not trained here: shown as missing


def test_every_episode_reference_moves_for_the_whole_horizon(trained, tmp_path):
    """Start frames leave the horizon's frames of clip (no held last frame); a clip too short
    is left out and named; a protocol no clip can fill is refused before anything runs."""
    spy: list = []
    _evaluate(trained["seed0"], tmp_path / "a", spy=spy)
    from pgmt.motion.library import MotionLibrary

    lib = MotionLibrary.from_config(_compose(["train=smoke"]).motion)
    need = round(0.5 / 0.02) + 1  # frames a 0.5-s episode reads at 50 Hz
    for batch in spy:
        clip, start = batch["clip_ids"].long(), batch["start_frames"].long()
        assert bool((start + need <= lib.num_frames[clip] - 1).all())
    result = json.loads((tmp_path / "a" / "eval_result.json").read_text())
    assert result["protocol"]["held_frames"] is False
    assert result["protocol"]["excluded_clips"] == []  # every built-in clip outlasts 0.5 s
    cfg = _compose(["train=smoke", "task=eval", f"checkpoint={trained['seed0']}",
                    "eval.horizon_s=30", f"cache_dir={tmp_path}/cache"])  # fmt: skip
    with pytest.raises(ValueError, match=r"no clip of the motion set lasts the 30-s .*"
                                         r"motion=lafan1.*eval.held_frames=true"):  # fmt: skip
        run(cfg, tmp_path / "b")


def test_a_family_whose_terrain_the_references_hardly_meet_is_refused(trained, tmp_path):
    """Half-second references barely leave their start, and the boxes cover little of a
    tile: the boxes family is refused before any episode runs (measured median share 0.0;
    slopes 1.0); each result episode records both shares."""
    result = _evaluate(trained["seed0"], tmp_path / "ok")
    for col in ("nonflat_share", "ref_nonflat_share"):
        values = result["episodes"][col]
        assert len(values) == 8 and all(0.0 <= v <= 1.0 for v in values)
    medians = result["protocol"]["ref_nonflat_share_median"]
    assert set(medians) == {"flat", "stairs"} and medians["flat"] == 0.0
    cfg = _compose(["train=smoke", "task=eval", f"checkpoint={trained['seed0']}",
                    "eval.horizon_s=0.5", "eval.episodes_per_cell=2", "eval.min_nonflat_share=0.3",
                    "eval.families=[flat,slopes,boxes]", f"cache_dir={tmp_path}/cache"])  # fmt: skip
    with pytest.raises(ValueError, match=r"hardly meet the terrain of \['boxes'\]"):
        run(cfg, tmp_path / "refused")
    assert not (tmp_path / "refused" / "eval_result.json").exists()


def test_the_worst_and_best_episodes_replay_exactly_as_videos(trained, tmp_path, monkeypatch):
    import imageio.v3 as iio

    monkeypatch.setenv("MUJOCO_GL", "egl")
    cfg = _compose([
        "train=smoke", "task=eval", f"checkpoint={trained['seed0']}", "eval.horizon_s=1.0",
        "eval.episodes_per_cell=2", "eval.batch_size=8", f"cache_dir={tmp_path}/cache",
        "eval.videos=2", "eval.video_s=1.0",
    ])  # fmt: skip
    run(cfg, tmp_path)
    result = json.loads((tmp_path / "eval_result.json").read_text())
    videos, episodes = result["videos"], result["episodes"]
    assert [v["rank"] for v in videos] == ["worst-0", "worst-1", "best-0", "best-1"]
    lengths = episodes["length_steps"]
    worst, best = videos[0]["episode"], videos[2]["episode"]
    assert lengths[worst] == min(lengths) and lengths[best] >= max(
        lengths[v["episode"]] for v in videos[:2]
    )  # fmt: skip
    for v in videos:  # the replay is the evaluated episode: same length, outcome and error
        row = v["episode"]
        assert v["steps"] - v["fell"] == lengths[row]  # a video counts the step it fell in
        assert v["fell"] == episodes["terminated_early"][row]
        assert v["body_pos_err_mean_m"] == pytest.approx(episodes["body_pos_err_m"][row], rel=1e-4)
        frames = iio.imread(v["file"])
        assert frames.shape[0] >= lengths[row] + 1 and frames.shape[1:] == (480, 640, 3)
