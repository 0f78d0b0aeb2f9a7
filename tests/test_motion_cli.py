"""`python -m pgmt.motion import/show` end to end on a small synthetic CSV."""

from __future__ import annotations

import numpy as np

from pgmt.motion.__main__ import main
from pgmt.motion.cache import load_processed
from pgmt.motion.formats import write_lafan_csv
from pgmt.motion.testing import synthetic_raw_clip


def _csv(path, **kw):
    raw = synthetic_raw_clip(num_frames=60, fps=30.0, **kw)
    write_lafan_csv(path, raw.root_pos_w, raw.root_quat_w, raw.joint_pos)
    return path


def test_import_writes_one_npz_per_clip_and_a_table(tmp_path, capsys):
    src = tmp_path / "src"
    src.mkdir()
    _csv(src / "good.csv")
    bad = _csv(src / "flipped.csv")
    table = np.loadtxt(bad, delimiter=",")
    table[30:, 3:7] *= -1  # a sign flip: repaired with a warning
    np.savetxt(bad, table, delimiter=",")
    (src / "broken.csv").write_text("1,2,3\n")
    out = tmp_path / "out"
    rc = main(["import", str(src), "--out", str(out), "--cache-dir", str(tmp_path / "c")])
    text = capsys.readouterr().out
    assert rc == 1  # one file failed
    assert sorted(p.name for p in out.glob("*.npz")) == ["flipped.npz", "good.npz"]
    lines = {ln.split()[0]: ln for ln in text.splitlines() if ln.strip()}
    assert "lafan_csv" in lines["good"] and "30->50" in lines["good"] and " 99 " in lines["good"]
    assert "sign flips" in lines["flipped"]
    assert "ERROR" in lines["broken"] and "3 columns" in lines["broken"]
    clip = load_processed(out / "good.npz")
    assert clip.num_frames == 99 and clip.fps == 50


def test_show_writes_a_png(tmp_path, capsys):
    src = _csv(tmp_path / "clip.csv")
    png = tmp_path / "clip.png"
    assert main(["show", str(src), "--out", str(png), "--cache-dir", str(tmp_path / "c")]) == 0
    data = png.read_bytes()
    assert data[:4] == b"\x89PNG"
    assert len(data) > 20_000  # a real figure, not an empty canvas
    assert "plot written" in capsys.readouterr().out
