"""`pgmt.sim2sim`: an exported policy in plain MuJoCo with numpy and onnxruntime only.

The loop is checked against ``task=eval`` of the same checkpoint on the same clip and start
(nominal robot, flat ground): the two build their observations independently (the env from
simulator state in torch, the loop from sensors and the file's metadata in numpy), so their
agreement checks the exported layout end to end. Measured: every metric within 1e-4 relative
and the same contact decisions; the stated tolerance is 1% and 3 contact decisions (the env
computes in float32, the loop in float64, and the env stands on terrain boxes where the loop
has a plane).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from pgmt.export import export_checkpoint  # noqa: E402
from pgmt.motion import builtin_clips  # noqa: E402
from pgmt.motion.formats import write_holosoma_npz  # noqa: E402
from pgmt.sim2sim.__main__ import main  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CHECKPOINTS = {
    "pretrain": REPO / "benchmarks/runs/stage1/checkpoints/iter_0003077.pt",
    "inject": REPO / "benchmarks/runs/stage2/checkpoints/iter_0000532.pt",
}
HORIZON_S = 4.0
REL_TOL, CONTACT_TOL = 1e-2, 3


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The committed checkpoints exported to ONNX, and the built-in ``walk`` clip as a file."""
    missing = [str(p) for p in CHECKPOINTS.values() if not p.is_file()]
    if missing:
        pytest.skip(f"committed checkpoints not in this checkout: {missing}")
    out = tmp_path_factory.mktemp("sim2sim")
    policies = {}
    for stage, ckpt in CHECKPOINTS.items():
        policies[stage] = export_checkpoint(ckpt, out / f"{stage}.onnx", check_samples=0).onnx_path
    clip = next(c for c in builtin_clips() if c.name == "walk")
    path = out / "walk.npz"
    write_holosoma_npz(path, clip.fps, clip.body_pos_w[:, 0], clip.body_quat_w[:, 0],
                       clip.joint_pos, clip.joint_vel)  # fmt: skip
    return {"policies": policies, "clip": path, "dir": out}


def sim2sim(files, stage: str, *extra: str, name: str = "result") -> dict:
    out = files["dir"] / f"{stage}-{name}.json"
    rc = main([str(files["policies"][stage]), "--motion", str(files["clip"]), "--out", str(out),
               *extra])  # fmt: skip
    assert rc == 0
    return json.loads(out.read_text())


def task_eval(files, stage: str, tmp_path: Path) -> dict:
    """One matched episode of ``task=eval``: flat level 0, the nominal robot, the clip file."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from pgmt.eval.results import read_result
    from pgmt.runconfig import conf_dir, parse
    from pgmt.stages import run

    overrides = ["task=eval", f"checkpoint={CHECKPOINTS[stage]}", f"motion.dataset={files['clip']}",
                 "eval.randomization=false", "eval.families=[flat]", "eval.levels=[0]",
                 "eval.episodes_per_cell=1", "eval.batch_size=1", f"eval.horizon_s={HORIZON_S}",
                 f"cache_dir={tmp_path / 'cache'}"]  # fmt: skip
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = parse(OmegaConf.to_container(compose(config_name="config", overrides=overrides)))
    result = read_result(run(cfg, tmp_path / "eval")["result"])  # the reader checks the schema
    assert result["protocol"]["randomization"] is False
    return {k: v[0] for k, v in result["episodes"].items()}


@pytest.mark.slow
@pytest.mark.parametrize(
    ("stage", "ground"), [("pretrain", []), ("inject", ["--terrain", "flat:0"])]
)
def test_agrees_with_task_eval_on_the_same_clip(files, stage, ground, tmp_path):
    ev = task_eval(files, stage, tmp_path)
    start_s = ev["start_frame"] / 50.0
    got = sim2sim(files, stage, "--start", f"{start_s}", "--duration", f"{HORIZON_S}", *ground)
    m = got["metrics"]
    assert got["start_frame"] == ev["start_frame"]
    assert (m["completed"], m["length_steps"]) == (ev["completed"], ev["length_steps"])
    for key in ("body_pos_err_m", "body_ori_err_deg", "joint_rmse_rad"):
        assert m[key] == pytest.approx(ev[key], rel=REL_TOL), key
    for i, key in enumerate(("contact_tp", "contact_fp", "contact_fn")):
        assert abs(m["contact_tp_fp_fn"][i] - ev[key]) <= CONTACT_TOL, key


def test_runs_without_torch(files):
    """The loop imports no torch, tensordict or torchrl (a deployment machine has none)."""
    code = (
        "import sys\n"
        "class NoTorch:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('torch', 'tensordict', 'torchrl'):\n"
        "            raise ImportError(f'{name} is not installed here')\n"
        "sys.meta_path.insert(0, NoTorch())\n"
        "from pgmt.sim2sim.__main__ import main\n"
        f"rc = main([{str(files['policies']['inject'])!r}, '--motion', {str(files['clip'])!r},\n"
        "           '--duration', '0.5', '--terrain', 'stairs:2'])\n"
        "assert 'torch' not in sys.modules\n"
        "sys.exit(rc)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "completed after 25/25 steps" in proc.stdout and "stairs L2" in proc.stdout


def motor_model(path: Path) -> Path:
    """pgmt's G1 with torque motors instead of position servos and no pelvis IMU sensors."""
    import mujoco

    from pgmt import robot

    spec = robot.load_g1_spec()
    for a in spec.actuators:
        a.gaintype, a.biastype = mujoco.mjtGain.mjGAIN_FIXED, mujoco.mjtBias.mjBIAS_NONE
        a.gainprm[0], a.biasprm[:3] = 1.0, [0.0, 0.0, 0.0]
        a.ctrllimited = 0
    for s in [s for s in spec.sensors if s.name.startswith("imu_pelvis")]:
        spec.delete(s)
    path.write_text(spec.to_xml())
    return path


@pytest.mark.slow
def test_another_model_driven_by_pd_torques_at_1khz(files):
    servo = sim2sim(files, "pretrain", "--duration", "3")
    mjcf = motor_model(files["dir"] / "g1_motors.xml")
    torque = sim2sim(files, "pretrain", "--duration", "3", "--mjcf", str(mjcf),
                     "--physics-hz", "1000", name="motors")  # fmt: skip
    assert (
        torque["actuation"] == "PD torques in the loop" and servo["actuation"] == "position servos"
    )
    assert torque["imu"].startswith("free joint") and servo["imu"].startswith("imu_pelvis")
    assert torque["physics_hz"] == pytest.approx(1000.0) and servo["physics_hz"] == pytest.approx(
        200.0
    )
    a, b = servo["metrics"], torque["metrics"]
    assert a["completed"] and b["completed"]
    # the same robot and gains: explicit PD at 1 kHz tracks like the implicit servos at 200 Hz
    assert abs(a["body_pos_err_m"] - b["body_pos_err_m"]) < 0.005
    assert abs(a["joint_rmse_rad"] - b["joint_rmse_rad"]) < 0.01


def test_writes_a_video_of_the_episode(files, monkeypatch):
    import imageio.v3 as iio

    from pgmt.render.gl import RenderUnavailable, check_offscreen

    monkeypatch.setenv("MUJOCO_GL", "egl")
    try:
        check_offscreen()
    except RenderUnavailable as err:
        pytest.skip(f"no offscreen OpenGL here: {err}")
    video = files["dir"] / "episode.mp4"
    got = sim2sim(files, "inject", "--duration", "0.4", "--video", str(video), "--size", "160x120")
    frames = iio.imread(video, index=None)
    assert got["video"] == str(video)
    assert frames.shape == (21, 120, 160, 3)  # the start and 20 control steps
    assert frames[:, 60:].std() > 5  # a scene, not a blank buffer


def test_help_lists_the_options(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for option in ("--motion", "--terrain", "--physics-hz", "--mjcf", "--video", "--out"):
        assert option in text


def test_bad_requests_are_one_line(files, tmp_path, capsys):
    import onnx

    plain = tmp_path / "plain.onnx"
    model = onnx.load(str(files["policies"]["pretrain"]))
    del model.metadata_props[:]
    onnx.save(model, str(plain))
    (tmp_path / "text.onnx").write_text("not a model")
    (tmp_path / "empty.xml").write_text("<mujoco/>")
    policy, clip = str(files["policies"]["pretrain"]), str(files["clip"])
    cases = [
        ([str(tmp_path / "none.onnx"), "--motion", clip], "does not exist"),
        ([str(tmp_path / "text.onnx"), "--motion", clip], "not a readable ONNX model"),
        ([str(plain), "--motion", clip], "python -m pgmt.export"),
        ([policy, "--motion", str(tmp_path / "none.csv")], "no such file"),
        ([policy, "--motion", clip, "--start", "99"], "lasts"),
        ([policy, "--motion", clip, "--physics-hz", "70"], "whole number of physics steps"),
        ([policy, "--motion", clip, "--terrain", "stairs:99"], "levels 0..9"),
        ([policy, "--motion", clip, "--mjcf", str(tmp_path / "none.xml")], "no such file"),
        ([policy, "--motion", clip, "--mjcf", str(tmp_path / "empty.xml")], "no foot body"),
        ([policy, "--motion", clip, "--video", str(tmp_path / "x.avi")], ".mp4 or .gif"),
    ]
    for args, words in cases:
        assert main(args) == 2, args
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and words in err and "\n" not in err, (args, err)


def test_protocol_env_follows_the_checkpoint_stage():
    from pgmt.build import protocol_env_config
    from pgmt.envs.config import EnvConfig
    from pgmt.terrain import ElevationConfig

    env = EnvConfig()
    assert env.position_correction.lambda_pos > 0 and env.randomization.enabled
    stage1 = protocol_env_config(env, "pretrain", 30.0)
    stage2 = protocol_env_config(env, "inject", 30.0, randomization=False)
    assert stage1.position_correction.lambda_pos == 0.0 and stage1.randomization.enabled
    assert stage2.position_correction == env.position_correction
    assert not stage2.randomization.enabled
    assert stage2.terminations.horizon_s == 31.0 and stage2.terminations.end_of_clip == "hold"
    clean = ElevationConfig().uncorrupted()
    assert (clean.noise_std_m, clean.offset_max_m, clean.dropout_prob, clean.delay_max_frames) == (
        0.0, 0.0, 0.0, 0)  # fmt: skip
    assert clean.size == ElevationConfig().size


def test_reference_frames_hold_the_last_frame(files):
    from pgmt.motion import process_clip, read_clip
    from pgmt.sim2sim.reference import ReferenceTrack

    clip = process_clip(read_clip(files["clip"]))
    track = ReferenceTrack(clip, (0, 1, 3, 7, 15))
    last = clip.num_frames - 1
    step = track.at(last - 2)
    np.testing.assert_array_equal(step.fut_joint_pos[0], clip.joint_pos[last - 2])
    np.testing.assert_array_equal(step.fut_joint_pos[1], clip.joint_pos[last - 1])
    for k in (2, 3, 4):  # offsets 3, 7, 15 lie past the end: the last frame
        np.testing.assert_array_equal(step.fut_joint_pos[k], clip.joint_pos[last])
    # each frame's planar velocity in its own heading frame: the same for the clip turned
    # about z (a wrong rotation sign would turn it with the clip)
    import dataclasses

    from pgmt import quat_np as Q

    turn = Q.quat_from_yaw(np.float64(1.2))
    turned = dataclasses.replace(
        clip,
        body_quat_w=Q.quat_mul(turn, clip.body_quat_w.astype(float)).astype(np.float32),
        body_lin_vel_w=Q.quat_apply(turn, clip.body_lin_vel_w.astype(float)).astype(np.float32),
    )
    np.testing.assert_allclose(ReferenceTrack(turned, (0, 1, 3, 7, 15)).root_vel_h,
                               track.root_vel_h, atol=1e-5)  # fmt: skip
    forward = track.root_vel_h[:, 0]
    assert np.median(forward) > 0.3  # walking forward: along the heading, at walking speed


def test_a_nonfinite_action_ends_the_episode_at_once(files):
    from pgmt.motion import process_clip, read_clip
    from pgmt.sim2sim.loop import Terminations, run_episode
    from pgmt.sim2sim.policy import OnnxPolicy
    from pgmt.sim2sim.reference import ReferenceTrack
    from pgmt.sim2sim.world import World, build_model, load_spec

    policy = OnnxPolicy(files["policies"]["pretrain"])
    s = policy.spec
    steps = []

    class Failing:  # the real policy for three steps, then NaN
        spec = s

        def act(self, obs):
            steps.append(obs)
            return policy.act(obs) if len(steps) <= 3 else np.full(29, np.nan)

    world = World(build_model(load_spec(None)), s.decimation, s.kp, s.kd, s.effort_limit)
    track = ReferenceTrack(process_clip(read_clip(files["clip"])), s.frame_offsets_steps)
    m = run_episode(Failing(), world, track, 0, 50, Terminations.of(s.config, 0))
    assert m["terminated_early"] and m["end_cause"] == "nonfinite"
    assert m["length_steps"] == 3 and len(steps) == 4  # the NaN step is not counted
    assert np.isfinite(world.data.qpos).all()  # the NaN never reached the simulator


def test_an_unknown_mujoco_gl_is_one_line(files, monkeypatch, capsys):
    from pgmt.sim2sim.disturb import main as disturb

    monkeypatch.setenv("MUJOCO_GL", "bogus")
    for command in (main, disturb):
        assert command([str(files["policies"]["pretrain"]), "--motion", str(files["clip"])]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: MUJOCO_GL='bogus'") and "\n" not in err
