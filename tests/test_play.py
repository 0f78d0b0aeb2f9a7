"""`python -m pgmt.play`: a committed checkpoint to a video, and every refusal on one line."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pgmt.play import main

REPO = Path(__file__).resolve().parents[1]
STAGE2 = REPO / "benchmarks/runs/stage2/checkpoints/iter_0000532.pt"


def _run(args: list[str], **env_changes: str | None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    for key, value in env_changes.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env,
                          timeout=120, cwd=REPO)  # fmt: skip


def _one_line_error(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    return lines[0]


def test_an_unknown_mujoco_gl_is_one_line_naming_the_variable():
    proc = _run(["-m", "pgmt.play", str(STAGE2)], MUJOCO_GL="bogus")
    line = _one_line_error(proc)
    assert "MUJOCO_GL='bogus'" in line and "MUJOCO_GL=egl" in line and "osmesa" in line


def test_no_offscreen_context_is_one_line_naming_the_variable():
    # GLFW without a display cannot make a context: the renderer says what to set instead
    proc = _run(["-m", "pgmt.motion", "replay", "builtin:walk", "--out", "never.mp4"],
                MUJOCO_GL="glfw", DISPLAY=None, WAYLAND_DISPLAY=None)  # fmt: skip
    line = _one_line_error(proc)
    assert "cannot render offscreen (MUJOCO_GL=glfw)" in line and "MUJOCO_GL=egl" in line
    assert not (REPO / "never.mp4").exists()


def test_video_packages_are_optional_and_named_when_missing(tmp_path):
    code = (
        "import sys; sys.modules['imageio'] = None; sys.modules['imageio_ffmpeg'] = None\n"
        "import pgmt.play, pgmt.render.episode, pgmt.render.clip, pgmt.motion.__main__\n"
        "from pgmt.render.video import VideoDependencyError, VideoWriter\n"
        "import numpy as np\n"
        f"w = VideoWriter({str(tmp_path / 'a.gif')!r}, 10)\n"
        "w.append(np.zeros((8, 8, 3), np.uint8)); w.close()\n"
        "try:\n"
        f"    VideoWriter({str(tmp_path / 'a.mp4')!r}, 10)\n"
        "except VideoDependencyError as err:\n"
        "    print(err)\n"
    )
    proc = _run(["-c", code])
    assert proc.returncode == 0, proc.stderr
    assert "pip install 'pgmt[video]'" in proc.stdout and "imageio" in proc.stdout
    assert (tmp_path / "a.gif").is_file() and not (tmp_path / "a.mp4").exists()


def test_viewer_without_a_display_is_refused_before_any_work(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main([str(REPO / "no-such.pt"), "--viewer"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --viewer needs a desktop display") and "\n" not in err


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["no-such.pt"], "does not exist"),
        (["checkpoint=no-such.pt"], "no-such.pt does not exist"),
        ([str(STAGE2), "--clip", "moonwalk"], "no clip of that name"),
        ([str(STAGE2), "--terrain", "stairs:99"], "levels 0..9"),
        ([str(STAGE2), "--start", "99"], "lasts"),
        ([str(STAGE2), "--motion", "/no/such/folder"], "check the dataset path"),
        ([str(STAGE2), "--size", "161x120"], "even width and height"),
        ([str(STAGE2), "--commands", "1:0.5,0,0"], "start at 0"),
        ([str(STAGE2), "--commands", "keys"], "add --viewer"),
    ],
)
def test_bad_requests_are_one_line(args, words, capsys, tmp_path):
    assert main([*args, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and words in err and "\n" not in err
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
def test_a_committed_stage2_checkpoint_plays_to_mp4_and_gif(tmp_path, monkeypatch, capsys):
    import imageio.v3 as iio
    from PIL import Image

    monkeypatch.setenv("MUJOCO_GL", "egl")
    out = tmp_path / "stairs.mp4"
    rc = main([str(STAGE2), "--clip", "walk", "--terrain", "stairs:5", "--duration", "0.2",
               "--size", "160x120", "--out", str(out), "--gif"])  # fmt: skip
    text = capsys.readouterr()
    assert rc == 0, text.err
    assert "env 0: " in text.out and str(out) in text.out
    line = text.out.strip().splitlines()[-1]
    fell = "FELL" in line
    assert fell or "completed 0.20 s" in line
    video = iio.imread(out, index=None)
    # 10 control steps: 11 states (fewer if it fell), then the outcome held 1 s at 50 fps
    assert video.shape[1:] == (120, 160, 3)
    assert video.shape[0] == 11 + 50 or (fell and video.shape[0] < 61)
    with Image.open(out.with_suffix(".gif")) as im:  # the same frames, identical ones merged
        assert im.size == (160, 120) and im.n_frames == video.shape[0] - 49
        total_ms = 0
        for i in range(im.n_frames):
            im.seek(i)
            total_ms += im.info["duration"]
    assert total_ms == 20 * video.shape[0]  # the GIF lasts as long as the MP4
    low = video[:11, 60:].astype(int)
    assert np.abs(low[-1] - low[0]).mean() > 1.0  # the robot walks up the stairs


@pytest.mark.slow
def test_a_joystick_route_plays_to_mp4(tmp_path, monkeypatch, capsys):
    """``--commands``: the motion-matched route instead of a clip, one video."""
    import imageio.v3 as iio

    monkeypatch.setenv("MUJOCO_GL", "egl")
    out = tmp_path / "joy.mp4"
    rc = main([str(STAGE2), "--commands", "0:0.6,0,0;0.1:0.6,0,0.4", "--duration", "0.2",
               "--size", "160x120", "--out", str(out)])  # fmt: skip
    text = capsys.readouterr()
    assert rc == 0, text.err
    assert "env 0: " in text.out and str(out) in text.out
    assert iio.imread(out, index=None).shape[1:] == (120, 160, 3)
