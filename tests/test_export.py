"""ONNX export (`pgmt.export`): the graph's actions equal the torch policy's on observations
recorded from real env rollouts, the normaliser and the elevation map are inside the graph,
the metadata round-trips, and bad input gets a one-line error."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

from pgmt import robot  # noqa: E402
from pgmt.build import build_env, build_policy_for, load_eval_policy, load_motions  # noqa: E402
from pgmt.config import to_mapping  # noqa: E402
from pgmt.export import PARITY_TOLERANCE, export_checkpoint, read_metadata  # noqa: E402
from pgmt.export.__main__ import main  # noqa: E402
from pgmt.hardware import with_num_envs  # noqa: E402
from pgmt.rl.checkpoint import (  # noqa: E402
    architecture_signature,
    load_checkpoint,
    save_checkpoint,
    write_weights_only,
)
from pgmt.rl.normalizer import ObservationNormalizer  # noqa: E402
from pgmt.runconfig import RunConfig, parse_saved  # noqa: E402
from pgmt.terrain import TerrainConfig  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
STAGE2_CHECKPOINT = REPO / "benchmarks/runs/stage2/checkpoints/iter_0000532.pt"
SMALL_TERRAIN = TerrainConfig(tile_size_m=4.0, num_levels=3, num_cols=5, border_m=1.0)
NUM_ENVS, STEPS = 4, 6
INPUTS = {"pretrain": ["proprio", "history", "reference"],
          "inject": ["proprio", "history", "reference", "elevation"]}  # fmt: skip


def small_config(stage: str, base: RunConfig | None = None) -> RunConfig:
    """``base`` (default: the defaults) on the CPU with a few envs, the small terrain and no
    recovery starts or adaptive sampling (nothing to build beyond the env itself)."""
    cfg = base or RunConfig()
    env = dataclasses.replace(
        cfg.env,
        stage=stage,
        adaptive_sampling=False,
        recovery=dataclasses.replace(cfg.env.recovery, enabled=False),
    )
    cfg = dataclasses.replace(cfg, device="cpu", backend="mujoco", stage=stage, env=env,
                              terrain=SMALL_TERRAIN)  # fmt: skip
    return with_num_envs(cfg, NUM_ENVS)


def rollout(env, act, steps: int, seed: int) -> TensorDict:
    """The observations ``[steps * N]`` an env shows while ``act(td) -> [N, 29]`` drives it."""
    torch.manual_seed(seed)
    td = env.reset()
    seen = []
    for _ in range(steps):
        seen.append(td["obs"].clone())
        td["action"] = act(td)
        _, td = env.step_and_maybe_reset(td)
    return TensorDict({"obs": torch.cat(seen)}, batch_size=[steps * env.batch_size[0]])


def perturbed_policy(cfg: RunConfig, env, stage: str):
    """A fresh policy with every linear layer at its standard init (the actor's last layer and
    the glimpse selector start 100x smaller) and the terrain gate open, so every input moves
    the action."""
    policy = build_policy_for(cfg, env, stage)
    torch.manual_seed(3)
    with torch.no_grad():
        for m in policy.modules():
            if isinstance(m, nn.Linear):
                m.reset_parameters()
        policy.training_schedule(10**6)  # a scheduled gate opens fully
    return policy.eval()


def acting_action(acting, obs: TensorDict) -> np.ndarray:
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        return acting(obs.clone())["action"].numpy()


def onnx_action(path: Path, obs: TensorDict, names: list[str]) -> np.ndarray:
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(["action"], {n: obs["obs", n].numpy() for n in names})[0]


@pytest.fixture(scope="module", params=["pretrain", "inject"])
def exported(request, tmp_path_factory, two_clip_world):
    """A fresh stage-1 or stage-2 policy with a normaliser fitted on a rollout, saved as a
    training checkpoint and exported; plus the observations of a second rollout it drove."""
    stage = request.param
    _, motions = two_clip_world
    cfg = small_config(stage)
    env = build_env(cfg, stage, motions, seed=0)
    warmup = rollout(env, lambda td: 0.3 * torch.randn(NUM_ENVS, robot.NUM_JOINTS), STEPS, 0)
    shapes = {k: v.shape[1:] for k, v in warmup.items(include_nested=True, leaves_only=True)}
    normalizer = ObservationNormalizer(shapes)
    normalizer.update(warmup)
    policy = perturbed_policy(cfg, env, stage)
    folder = tmp_path_factory.mktemp(stage)
    path = save_checkpoint(folder / "iter_0000007.pt", {
        "stage": stage, "architecture": architecture_signature(policy),
        "model": policy.state_dict(), "normalizer": normalizer.state_dict(),
        "iteration": 7, "env_steps": 7 * NUM_ENVS, "config": to_mapping(cfg),
    })  # fmt: skip
    state = load_checkpoint(path)
    acting = load_eval_policy(state, env)
    driven = rollout(env, lambda td: torch.as_tensor(acting_action(acting, td)), STEPS, 1)
    observations = torch.cat((warmup, driven))
    result = export_checkpoint(path, folder / "policy.onnx", check_samples=16)
    return dict(stage=stage, path=path, state=state, env=env, acting=acting, result=result,
                observations=observations, normalizer=normalizer)  # fmt: skip


def test_graph_matches_torch_on_recorded_observations(exported):
    obs, acting = exported["observations"], exported["acting"]
    names = INPUTS[exported["stage"]]
    got = onnx_action(exported["result"].onnx_path, obs, names)
    want = acting_action(acting, obs)
    assert got.shape == (len(obs), robot.NUM_JOINTS)
    assert np.abs(want).max() > 0.1  # a policy whose actions move
    assert np.abs(got - want).max() <= PARITY_TOLERANCE
    assert exported["result"].max_abs_diff <= PARITY_TOLERANCE  # the export's own check ran
    # any batch size: one row alone gives that row's action
    one = onnx_action(exported["result"].onnx_path, obs[3:4], names)
    assert np.abs(one - want[3:4]).max() <= PARITY_TOLERANCE


def test_graph_contains_the_normaliser(exported):
    obs, acting = exported["observations"], exported["acting"]
    names = INPUTS[exported["stage"]]
    got = onnx_action(exported["result"].onnx_path, obs, names)
    # the statistics are far from identity, so a graph that skipped them would be far off
    mean = exported["normalizer"].shift_scale(("obs", "proprio"), torch.float32)[0]
    assert mean.abs().max() > 0.1
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        raw = acting.module(obs.clone())["action"].numpy()  # the bare actor on raw inputs
    assert np.abs(raw - got).max() > 100 * PARITY_TOLERANCE
    # inputs far outside the statistics are clipped inside the graph as in torch
    wild = obs[:4].clone()
    wild["obs", "proprio"] = wild["obs", "proprio"] * 1000.0
    assert np.abs(onnx_action(exported["result"].onnx_path, wild, names)
                  - acting_action(acting, wild)).max() <= PARITY_TOLERANCE  # fmt: skip


def test_checkpoint_without_normaliser(exported, tmp_path):
    state = {**exported["state"], "normalizer": None}  # trainer.normalize_observations=false
    path = save_checkpoint(tmp_path / "iter_0000007.pt", state)
    result = export_checkpoint(path, tmp_path / "policy.onnx", check_samples=8)
    assert result.metadata["observations"]["normalization"]["in_graph"] == []
    obs, names = exported["observations"], INPUTS[exported["stage"]]
    want = acting_action(load_eval_policy(load_checkpoint(path), exported["env"]), obs)
    assert np.abs(onnx_action(result.onnx_path, obs, names) - want).max() <= PARITY_TOLERANCE


def test_a_weights_only_copy_exports_the_same_graph(exported, tmp_path):
    """A full training checkpoint (optimiser and RNG states added) and its weights-only copy
    give the same actions through their graphs."""
    full = save_checkpoint(tmp_path / "iter_0000007.pt", {
        **exported["state"], "ppo": {"lr": 1e-3, "moments": torch.ones(3)},
        "ranks": [{"rng": {"torch": torch.get_rng_state()}}],
    })  # fmt: skip
    light = write_weights_only(full, tmp_path / "weights.pt")
    a = export_checkpoint(full, tmp_path / "full.onnx", check_samples=8)
    b = export_checkpoint(light, tmp_path / "light.onnx", check_samples=8)
    obs, names = exported["observations"], INPUTS[exported["stage"]]
    got_a, got_b = (onnx_action(r.onnx_path, obs, names) for r in (a, b))
    assert np.array_equal(got_a, got_b)


def test_elevation_input_only_in_stage2_and_read(exported):
    path, stage = exported["result"].onnx_path, exported["stage"]
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert ("elevation" in [i.name for i in session.get_inputs()]) == (stage == "inject")
    if stage == "pretrain":
        return
    obs = exported["observations"]
    raised = obs.clone()  # a slope along the map's columns (x_b): the terrain encoder sees it
    raised["obs", "elevation"] = raised["obs", "elevation"] + 0.3 * torch.linspace(-1, 1, 21)
    names = INPUTS["inject"]
    moved = np.abs(onnx_action(path, raised, names) - onnx_action(path, obs, names)).max()
    assert moved > 100 * PARITY_TOLERANCE
    assert np.abs(onnx_action(path, raised, names)
                  - acting_action(exported["acting"], raised)).max() <= PARITY_TOLERANCE  # fmt: skip


def test_metadata_round_trips(exported):
    result, stage, state = exported["result"], exported["stage"], exported["state"]
    meta = read_metadata(result.onnx_path)
    assert meta == json.loads(result.json_path.read_text())
    r = meta["robot"]
    assert r["joint_names"] == list(robot.JOINT_NAMES)
    for key, value in (("default_joint_pos", robot.DEFAULT_JOINT_POS), ("kp", robot.KP),
                       ("kd", robot.KD), ("action_scale", robot.ACTION_SCALE)):  # fmt: skip
        np.testing.assert_array_equal(np.array(r[key]), value)
    t = meta["timing"]
    assert t["physics_dt_s"] == robot.load_g1_model().opt.timestep
    assert t["decimation"] == parse_saved(state["config"]).env.decimation
    assert t["control_dt_s"] == pytest.approx(t["physics_dt_s"] * t["decimation"])
    c = meta["checkpoint"]
    assert c["sha256"] == hashlib.sha256(exported["path"].read_bytes()).hexdigest()
    assert (c["stage"], c["iteration"]) == (stage, 7)
    assert meta["config"] == state["config"]
    session = ort.InferenceSession(str(result.onnx_path), providers=["CPUExecutionProvider"])
    graph_inputs = {i.name: i.shape for i in session.get_inputs()}
    assert list(graph_inputs) == INPUTS[stage] == list(meta["inputs"])
    assert graph_inputs == meta["inputs"]
    obs = meta["observations"]
    assert obs["reference"]["frame_offsets_steps"] == [2**k - 1 for k in range(5)]
    assert obs["proprio"]["slices"]["prev_action"] == [67, 96]
    assert obs["normalization"]["in_graph"] == INPUTS[stage]
    assert ("elevation" in meta) == (stage == "inject")
    if stage == "inject":
        assert meta["elevation"]["shape"] == [21, 21]
        assert meta["elevation"]["resolution_m"] == RunConfig().elevation.resolution_m


def test_help(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    assert "--checkpoint" in capsys.readouterr().out


def _errors(capsys, argv) -> tuple[int, list[str]]:
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


def test_bad_checkpoints_get_one_line_errors(tmp_path, capsys):
    out = str(tmp_path / "p.onnx")
    text = tmp_path / "notes.pt"
    text.write_text("not a checkpoint")
    plain = tmp_path / "weights.pt"
    torch.save({"weight": torch.zeros(3)}, plain)
    module = tmp_path / "module.pt"
    torch.save(nn.Linear(2, 2), module)
    partial = save_checkpoint(tmp_path / "partial.pt", {"model": {}})
    cases = {
        tmp_path / "missing.pt": "does not exist",
        tmp_path: "is a folder",
        text: "is not a torch checkpoint",
        plain: "is not a pgmt checkpoint",
        module: "holds objects other than tensors",
        partial: "not a training checkpoint",
    }
    for path, words in cases.items():
        rc, err = _errors(capsys, ["--checkpoint", str(path), "--out", out])
        assert rc == 2 and len(err) == 1, (path, err)
        assert err[0].startswith("error: ") and words in err[0], err
        assert "iter_" in err[0]  # names the fix: what to pass instead
    assert not (tmp_path / "p.onnx").exists()


def test_bad_out_or_opset_gets_one_line_error(exported, tmp_path, capsys):
    ckpt, onnx = str(exported["path"]), str(tmp_path / "p.onnx")
    cases = (
        (["--out", str(tmp_path / "policy.txt")], "*.onnx"),
        (["--out", str(tmp_path / "nowhere" / "p.onnx")], "does not exist"),
        (["--out", onnx, "--opset", "16"], "use 17 or later"),
        (["--out", onnx, "--opset", "99"], "highest opset version supported"),
    )
    for args, words in cases:
        rc, err = _errors(capsys, ["--checkpoint", ckpt, *args])
        assert rc == 2 and len(err) == 1 and words in err[0], err
    assert list(tmp_path.iterdir()) == []


def test_failed_check_writes_nothing(exported, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("pgmt.export.PARITY_TOLERANCE", -1.0)  # no graph can pass
    out = tmp_path / "policy.onnx"
    rc, err = _errors(capsys, ["--checkpoint", str(exported["path"]), "--out", str(out),
                               "--check-samples", "4"])  # fmt: skip
    assert rc == 1 and len(err) == 1 and "nothing was written" in err[0], err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.skipif(not STAGE2_CHECKPOINT.is_file(), reason="committed checkpoint not here")
def test_committed_stage2_checkpoint_exports_and_matches(tmp_path, capsys):
    out = tmp_path / "policy.onnx"
    assert main(["--checkpoint", str(STAGE2_CHECKPOINT), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "stage inject iteration 532" in printed and "max |action difference|" in printed
    # observations of its own training setting (built-in clips, randomisation) on a small
    # terrain, recorded while the torch policy drives the env
    state = load_checkpoint(STAGE2_CHECKPOINT)
    cfg = small_config("inject", parse_saved(state["config"]))
    env = build_env(cfg, "inject", load_motions(cfg), seed=0)
    acting = load_eval_policy(state, env)
    obs = rollout(env, lambda td: torch.as_tensor(acting_action(acting, td)), STEPS, 0)
    got = onnx_action(out, obs, INPUTS["inject"])
    assert np.abs(got - acting_action(acting, obs)).max() <= PARITY_TOLERANCE
    assert read_metadata(out)["checkpoint"]["iteration"] == 532
