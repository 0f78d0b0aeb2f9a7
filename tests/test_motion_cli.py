"""`python -m pgmt.motion import/show` end to end on a small synthetic CSV."""

from __future__ import annotations

import numpy as np
import pytest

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


def test_inputs_with_the_same_stem_get_distinct_outputs(tmp_path, capsys):
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        _csv(tmp_path / folder / "walk.csv", speed=0.3 if folder == "a" else 0.6)
    out = tmp_path / "out"
    rc = main(["import", str(tmp_path / "a" / "walk.csv"), str(tmp_path / "b" / "walk.csv"),
               "--out", str(out), "--cache-dir", str(tmp_path / "c")])  # fmt: skip
    text = capsys.readouterr().out
    assert rc == 0
    assert sorted(p.name for p in out.glob("*.npz")) == ["walk-2.npz", "walk.npz"]
    assert "2 clip(s) written" in text and "walk-2: renamed from walk" in text
    first, second = load_processed(out / "walk.npz"), load_processed(out / "walk-2.npz")
    assert (first.name, second.name) == ("walk", "walk-2")
    assert second.body_pos_w[-1, 0, 0] > first.body_pos_w[-1, 0, 0]  # b's faster clip, kept


@pytest.mark.parametrize(
    "option",
    [["--fps", "0"], ["--fps", "-50"], ["--fps", "nan"], ["--fps", "inf"], ["--fps", "abc"],
     ["--max-frames", "0"], ["--max-frames", "-1"], ["--max-frames", "nan"]],
)  # fmt: skip
def test_bad_options_are_refused_before_any_work(tmp_path, capsys, option):
    src = _csv(tmp_path / "clip.csv")
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as info:
        main(["import", str(src), "--out", str(out), *option])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert f"error: argument {option[0]}: " in err[-1] and "use " in err[-1]
    assert not out.exists()  # nothing done


@pytest.mark.parametrize("where", ["file", "under_a_file"])
def test_an_unwritable_out_is_refused_before_processing(tmp_path, capsys, where, monkeypatch):
    from pgmt.motion import cache

    src = _csv(tmp_path / "clip.csv")
    blocker = tmp_path / "taken.txt"
    blocker.write_text("a file, not a folder")
    out = blocker if where == "file" else blocker / "out"
    monkeypatch.setattr(cache, "process_clip", lambda *a, **k: pytest.fail("processed"))
    rc = main(["import", str(src), "--out", str(out), "--cache-dir", str(tmp_path / "c")])
    captured = capsys.readouterr()
    assert rc == 2
    assert captured.err.strip().startswith(f"error: --out {out}: ")
    assert len(captured.err.strip().splitlines()) == 1 and captured.out == ""
