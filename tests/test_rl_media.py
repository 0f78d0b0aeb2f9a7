"""Figures, videos, tables and artifacts in the metric mirrors (`pgmt.rl.media`), offline:
what lands in the wandb run folder and the TensorBoard events, and which uploads happen only
online."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from eval_synthetic import make_result
from pgmt.rl.media import Media, artifact_name, family_table, run_report


def tiny_video(path: Path) -> Path:
    import imageio.v3 as iio

    frames = np.zeros((5, 32, 48, 3), dtype=np.uint8)
    frames[:, 8:24, 8:40] = 200
    iio.imwrite(path, frames, fps=10, codec="libx264")
    return path


def test_family_table_rows_follow_the_result():
    result = make_result("ours", 0.9, seed=1)
    columns, rows = family_table(result)
    agg = result["aggregates"]
    assert [r[0] for r in rows] == [*agg["by_family"], "all"]
    assert all(len(r) == len(columns) for r in rows)
    all_row = dict(zip(columns, rows[-1], strict=True))
    assert all_row["episodes"] == agg["overall"]["episodes"]
    assert all_row["completion"] == agg["overall"]["completion"]
    assert [all_row["ci95_low"], all_row["ci95_high"]] == agg["overall"]["completion_ci95"]


def test_artifacts_only_online(tmp_path, monkeypatch):
    class FakeRun:
        def __init__(self):
            self.artifacts = []

        def log_artifact(self, art):
            self.artifacts.append(art)

    path = tmp_path / "iter_0000002.pt"
    path.write_bytes(b"checkpoint")
    run = FakeRun()
    monkeypatch.delenv("WANDB_MODE", raising=False)
    assert not Media(run).artifact(path, "my run/stage1", "model")  # offline: no copy made
    monkeypatch.setenv("WANDB_MODE", "online")
    assert not Media(None).artifact(path, "x", "model")  # no wandb run: nowhere to go
    assert Media(run).artifact(path, "my run/stage1", "model", {"iteration": 2})
    (art,) = run.artifacts
    assert art.name == "my-run-stage1" and art.type == "model" and art.metadata == {"iteration": 2}
    assert list(art.manifest.entries) == ["iter_0000002.pt"]
    assert artifact_name("a b:c/d") == "a-b-c-d"


@pytest.mark.slow
def test_report_puts_video_and_table_into_an_offline_run(tmp_path, monkeypatch):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    pytest.importorskip("imageio")
    monkeypatch.delenv("WANDB_MODE", raising=False)
    video = tiny_video(tmp_path / "final.mp4")
    result = make_result("ours", 0.9, seed=1)
    state = {"config": {"k": 1}, "wandb_id": None, "wandb_group": "run-abc"}
    with run_report(tmp_path, ["jsonl", "wandb", "tensorboard"], state) as media:
        media.video("videos/final", video, 100)
        media.table("eval/by_family", *family_table(result), 100)
    (run,) = (tmp_path / "wandb").glob("offline-run-*")
    files = [p.name for p in run.rglob("*") if p.is_file()]
    assert any(f.endswith(".mp4") for f in files), files
    tables = list(run.rglob("*.table.json"))
    assert len(tables) == 1
    table = json.loads(tables[0].read_text())
    assert table["columns"][0] == "family" and table["data"][-1][0] == "all"
    events = EventAccumulator(str(tmp_path / "tensorboard" / "chunk@report"),
                              size_guidance={"tensors": 0}).Reload()  # fmt: skip
    assert "eval/by_family/text_summary" in events.Tags()["tensors"]


@pytest.mark.slow
def test_training_shows_its_curve_in_both_mirrors(tmp_path, monkeypatch):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from test_rl_trainer import _trainer

    monkeypatch.delenv("WANDB_MODE", raising=False)
    trainer = _trainer(tmp_path, loggers=["jsonl", "wandb", "tensorboard"])
    trainer.train(2)  # plot_every=2: one plot in the loop, one at the end
    (chunk,) = (tmp_path / "tensorboard").iterdir()
    events = EventAccumulator(str(chunk)).Reload()
    images = events.Images("curves/learning_curve")
    records = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert images and images[-1].step == records[-1]["env_steps"]
    assert images[-1].width > 100 and images[-1].height > 100
    (run,) = (tmp_path / "wandb").glob("offline-run-*")
    assert any(p.suffix == ".png" for p in run.rglob("*") if "media" in p.parts)


def test_the_report_joins_the_named_group_or_the_checkpoints(tmp_path, monkeypatch):
    from test_run_folders import _fake_wandb

    calls = _fake_wandb(monkeypatch)
    monkeypatch.setenv("WANDB_MODE", "offline")
    state = {"config": {}, "wandb_id": "id-run", "wandb_group": "run-abc"}
    for group in (None, "sweep-7"):
        with run_report(tmp_path, ["jsonl", "wandb"], state, group=group):
            pass
    assert [(c["name"], c["group"]) for c in calls] == [
        (f"{tmp_path.name}@report", "run-abc"), (f"{tmp_path.name}@report", "sweep-7")]
