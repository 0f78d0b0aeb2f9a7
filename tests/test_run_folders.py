"""Runs own their folder: one process at a time, a resume keeps the run's first config (and
refuses changes to what it learns unless asked, then compares with the accepted segment), a cut
checkpoint falls back to the one before, a checkpoint is evaluated under its own row, wandb
chunks share a group."""

from __future__ import annotations

import importlib.machinery
import json
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from pgmt.config import ConfigError
from pgmt.rl.rundir import RunFolderBusy, RunLock
from pgmt.runconfig import conf_dir, parse, pretrain_key
from pgmt.stages import run

pytestmark = pytest.mark.slow


def _compose(overrides: list[str]):
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose(config_name="config", overrides=overrides)
    return parse(OmegaConf.to_container(cfg, resolve=False))


def _smoke(tmp_path: Path, *extra: str):
    return _compose(["train=smoke", f"cache_dir={tmp_path / 'cache'}",
                     f"results_dir={tmp_path / 'res'}", *extra])  # fmt: skip


def _chunk(cfg, run_dir: Path) -> None:
    """One call of a run that goes on past it (its call budget spent after one iteration)."""
    with pytest.raises(SystemExit) as stop:
        run(cfg, run_dir)
    assert stop.value.code == 0


CHUNK = ("iteration_cap=50", "trainer.time_budget_s=0.001", "trainer.save_every=1")


def _hold_lock(folder: Path) -> subprocess.Popen:
    """Another process that owns ``folder`` until killed."""
    code = (f"from pgmt.rl.rundir import RunLock\nimport time\n"
            f"with RunLock({str(folder)!r}, 'holding'):\n    print('held', flush=True)\n"
            f"    time.sleep(120)\n")  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_second_run_on_a_folder_stops_at_once_naming_the_first(tmp_path):
    run_dir = tmp_path / "run"
    holder = _hold_lock(run_dir)
    try:
        start = time.perf_counter()
        with pytest.raises(RunFolderBusy, match=rf"in use by pid {holder.pid} .*holding"):
            run(_smoke(tmp_path), run_dir)
        assert time.perf_counter() - start < 30  # stops before building or training anything
        assert not (run_dir / "metrics.jsonl").exists()
    finally:
        holder.kill()
        holder.wait()
    run(_smoke(tmp_path), run_dir)  # the lock went with its process
    assert (run_dir / "checkpoints" / "iter_0000001.pt").is_file()


def test_a_shared_stage1_cache_entry_is_locked_while_it_trains(tmp_path):
    cfg = _smoke(tmp_path, "+ablation=ours")
    entry = tmp_path / "cache" / f"pretrain-{pretrain_key(cfg)}"
    with RunLock(entry, "another row's stage 1"):
        with pytest.raises(RunFolderBusy, match="another row's stage 1"):
            run(cfg, tmp_path / "ours")


def test_a_resume_keeps_the_first_config_and_refuses_learning_changes(tmp_path):
    run_dir = tmp_path / "run"
    _chunk(_smoke(tmp_path, *CHUNK), run_dir)
    first = (run_dir / "config.yaml").read_text()
    seeds = (run_dir / "seeds.json").read_text()
    for change in ("ppo.entropy_coeff=0.02", "seed=3", "env.action_clip=5.0"):
        with pytest.raises(ConfigError, match=change.split("=")[0] + r".*resume_with_changes"):
            run(_smoke(tmp_path, *CHUNK, change), run_dir)
    # how it runs, logs and checkpoints may change freely
    _chunk(_smoke(tmp_path, *CHUNK, "trainer.plot_every=7", "env.compile=false"), run_dir)
    _chunk(_smoke(tmp_path, *CHUNK, "ppo.entropy_coeff=0.02", "+resume_with_changes=true"),
           run_dir)  # fmt: skip
    assert (run_dir / "config.yaml").read_text() == first
    assert (run_dir / "seeds.json").read_text() == seeds
    resumes = [json.loads(ln) for ln in (run_dir / "resumes.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in resumes] == [1, 2]
    assert resumes[0]["changes"] == []
    assert resumes[1]["changes"] == [{"key": "ppo.entropy_coeff", "was": 0.005, "now": 0.02}]
    segment = yaml.safe_load((run_dir / resumes[1]["config"]).read_text())
    assert segment["ppo"]["entropy_coeff"] == 0.02
    # the accepted segment is what later resumes compare with: its values go on without the
    # flag, and going back to the first config's value is a change again
    _chunk(_smoke(tmp_path, *CHUNK, "ppo.entropy_coeff=0.02"), run_dir)
    with pytest.raises(ConfigError, match=r"config.resume-iter_0000002.yaml.*entropy_coeff"):
        run(_smoke(tmp_path, *CHUNK), run_dir)
    resumes = [json.loads(ln) for ln in (run_dir / "resumes.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in resumes] == [1, 2, 3]
    assert resumes[2]["changes"] == []
    devices = [json.loads(ln) for ln in (run_dir / "devices.jsonl").read_text().splitlines()]
    assert [(d["from_iteration"], d["device"]) for d in devices] == [(i, "cpu") for i in (1, 2, 3, 4)]
    last = json.loads((run_dir / "metrics.jsonl").read_text().splitlines()[-1])
    assert last["iteration"] == 4


def test_a_cut_latest_checkpoint_falls_back_to_the_one_before(tmp_path, caplog):
    run_dir = tmp_path / "run"
    for _ in range(2):
        _chunk(_smoke(tmp_path, *CHUNK), run_dir)
    latest = run_dir / "checkpoints" / "iter_0000002.pt"
    data = latest.read_bytes()
    latest.write_bytes(data[: len(data) // 3])  # a copy that did not finish
    _chunk(_smoke(tmp_path, *CHUNK), run_dir)
    assert (run_dir / "checkpoints" / "iter_0000002.pt.corrupt").stat().st_size == len(data) // 3
    resumes = [json.loads(ln) for ln in (run_dir / "resumes.jsonl").read_text().splitlines()]
    assert resumes[-1]["iteration"] == 1  # from the one before
    assert "set aside" in caplog.text
    assert (run_dir / "checkpoints" / "iter_0000002.pt").is_file()  # trained again from 1


def test_the_summary_names_the_limit_that_ended_the_stage(tmp_path):
    assert run(_smoke(tmp_path), tmp_path / "a")["stopped_by"] == "its 1 iterations"
    cut = run(_smoke(tmp_path, "iteration_cap=50", "cpu_budget_minutes=0.0001"), tmp_path / "b")
    assert cut["stopped_by"] == "cpu_budget_minutes=0.0001"
    done = json.loads((tmp_path / "b" / "stage_done.json").read_text())
    assert (done["reason"], done["iteration"]) == ("budget", 1)


def test_a_checkpoint_is_evaluated_under_its_own_row_only(tmp_path):
    adhoc = Path(run(_smoke(tmp_path), tmp_path / "adhoc")["checkpoint"])
    with pytest.raises(ConfigError, match=r"trained as row None, not 'ours'.*no \+ablation"):
        run(_smoke(tmp_path, "+ablation=ours", "task=eval", f"checkpoint={adhoc}"),
            tmp_path / "eval")  # fmt: skip
    assert not (tmp_path / "res" / "ours.json").exists()
    out = run(_smoke(tmp_path, "task=eval", f"checkpoint={adhoc}"), tmp_path / "eval2")
    assert json.loads(Path(out["result"]).read_text())["row"] == "adhoc"


def _fake_wandb(monkeypatch) -> list[dict]:
    calls: list[dict] = []

    class Run:
        def __init__(self, kwargs):
            self.id = kwargs.get("id") or f"id{len(calls)}"
            self.artifacts = kwargs["artifacts"] = []  # what this run uploaded

        def log(self, *a, **k):
            pass

        def define_metric(self, *a, **k):
            pass

        def log_artifact(self, art):
            self.artifacts.append(art)

        def finish(self):
            pass

    class Artifact:
        def __init__(self, name, type, metadata):  # noqa: A002 (wandb's keyword)
            self.name, self.type, self.metadata, self.files = name, type, metadata, []

        def add_file(self, path):
            self.files.append(Path(path).name)

    def init(**kwargs):
        made = Run(kwargs)  # the first run's id is "id0"
        calls.append(kwargs)
        return made

    fake = types.ModuleType("wandb")
    fake.__spec__ = importlib.machinery.ModuleSpec("wandb", None)
    fake.init = init
    fake.Artifact = Artifact
    fake.Image = lambda path: ("image", path)
    monkeypatch.setitem(sys.modules, "wandb", fake)
    return calls


@pytest.mark.parametrize("mode", ["offline", "online"])
def test_wandb_chunks_of_a_run_share_its_group(tmp_path, monkeypatch, mode):
    """Offline (the default): one wandb run per chunk, all in the run's group; online: the
    resume continues the first wandb run."""
    calls = _fake_wandb(monkeypatch)
    monkeypatch.setenv("WANDB_MODE", mode)
    run_dir = tmp_path / "run"
    for _ in range(2):
        _chunk(_smoke(tmp_path, *CHUNK, "trainer.loggers=[jsonl,wandb]"), run_dir)
    first, second = calls
    assert first["mode"] == second["mode"] == mode
    assert first["group"] == second["group"] and first["group"].startswith("run-")
    assert (first["name"], first["id"], first["resume"]) == ("run@1", None, None)
    if mode == "offline":
        assert (second["name"], second["id"], second["resume"]) == ("run@2", None, None)
        assert first["artifacts"] == second["artifacts"] == []  # offline: nothing copied
    else:
        assert (second["id"], second["resume"]) == ("id0", "allow")
        # online: each saved checkpoint a new version of the run's model artifact
        for chunk in (first, second):
            assert [(a.name, a.type) for a in chunk["artifacts"]] == [("run-pretrain", "model")]
        assert second["artifacts"][0].files == ["iter_0000002.pt"]
        assert second["artifacts"][0].metadata["iteration"] == 2


@pytest.mark.slow
def test_a_finished_run_reports_its_evaluation_in_the_mirrors(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out = run(_smoke(tmp_path, "evaluate=true", "trainer.loggers=[jsonl,tensorboard]",
                     "eval.horizon_s=0.5", "eval.episodes_per_cell=1", "eval.families=[flat]",
                     "eval.levels=[0]", "eval.batch_size=1"), tmp_path / "run")  # fmt: skip
    assert "result" in out
    events = EventAccumulator(str(tmp_path / "run" / "tensorboard" / "chunk@report"),
                              size_guidance={"tensors": 0}).Reload()  # fmt: skip
    (text,) = events.Tensors("eval/by_family/text_summary")
    table = text.tensor_proto.string_val[0].decode()
    assert table.startswith("| family | episodes | completion") and "| flat | 1 |" in table
    assert text.step == json.loads((tmp_path / "run" / "metrics.jsonl").read_text()
                                   .splitlines()[-1])["env_steps"]  # fmt: skip


def test_a_named_wandb_group_is_used_by_every_chunk(tmp_path, monkeypatch):
    calls = _fake_wandb(monkeypatch)
    monkeypatch.setenv("WANDB_MODE", "offline")
    for _ in range(2):
        _chunk(_smoke(tmp_path, *CHUNK, "trainer.loggers=[jsonl,wandb]",
                      "trainer.wandb_group=sweep-7"), tmp_path / "run")  # fmt: skip
    assert [c["group"] for c in calls] == ["sweep-7", "sweep-7"]


@pytest.mark.slow
def test_an_evaluation_reports_its_table_in_the_mirrors(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    trained = Path(run(_smoke(tmp_path), tmp_path / "train")["checkpoint"])
    run(_smoke(tmp_path, "task=eval", f"checkpoint={trained}",
               "trainer.loggers=[jsonl,tensorboard]"), tmp_path / "eval")  # fmt: skip
    events = EventAccumulator(str(tmp_path / "eval" / "tensorboard" / "chunk@report"),
                              size_guidance={"tensors": 0}).Reload()  # fmt: skip
    assert "eval/by_family/text_summary" in events.Tags()["tensors"]
