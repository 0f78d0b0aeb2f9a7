"""Learning curves vs GPU-minutes: resume dedup, stage continuation, world size, CSV, figure."""

import csv
import json
import math

import matplotlib
import pytest

from pgmt.rl.curves import (
    curve_rows,
    drop_repeated,
    main,
    plot_curves,
    running_median,
    write_csv,
)
from pgmt.rl.rundir import write_run_info

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _rec(it, wall, steps, length, timeout, level, failure=None, **returns):
    record = {
        "iteration": it,
        "env_steps": steps,
        "stage": "stage1",
        "episode/length_mean": length,
        "episode/timeout_rate": timeout,
        "episode/failure_rate": failure,
        "curriculum/terrain_level_mean": level,
        "time/wall_s": wall,
        "perf/s_per_iteration": 1.0,
    }
    record.update({f"episode/return/{g}": v for g, v in returns.items()})
    return record


def _write(path, records):
    path.parent.mkdir(parents=True, exist_ok=True)
    # json.dumps writes float("nan") as NaN, which json.loads reads back.
    path.write_text("".join(json.dumps(r) + "\n" for r in records))


@pytest.fixture
def runs(tmp_path):
    """Stage 1 (no seeds.json: 1 GPU) killed after iteration 4, resumed from the iteration-2
    checkpoint; stage 2 with world size 2 in seeds.json and 4 in its second record."""
    s1 = tmp_path / "s1"
    _write(
        s1 / "metrics.jsonl",
        [
            _rec(1, 30.0, 100, 50.0, 0.0, 0.0, tracking=1.0, regularization=-0.5),
            _rec(2, 60.0, 200, None, None, 0.5, tracking=None, regularization=-0.4),
            _rec(3, 90.0, 300, 999.0, 0.9, 9.0, tracking=9.0, regularization=9.0),  # lost
            _rec(4, 120.0, 400, 999.0, 0.9, 9.0, tracking=9.0, regularization=9.0),  # lost
            {
                **_rec(3, 72.0, 300, 75.0, 0.25, 1.0, 0.5, tracking=2.0, regularization=-0.25),
                "run/resumed": 1,  # the trainer's tag on the first record after a resume
            },
            _rec(4, 84.0, 400, 100.0, 0.5, 1.5, tracking=3.0, regularization=-0.125),
        ],
    )
    s2 = tmp_path / "s2"
    write_run_info(s2, {"x": 1}, seed=0, world_size=2, repo_dir=tmp_path)
    _write(
        s2 / "metrics.jsonl",
        [
            _rec(1, 6.0, 50, 25.0, 0.0, 2.0, tracking=float("nan"), perception=0.5),
            {**_rec(2, 15.0, 100, 150.0, 1.0, 2.5, tracking=4.0, perception=0.75), "world_size": 4},
        ],
    )
    return s1, s2


# By hand: stage 1 GPU-seconds 30, 60, then after the resume 72, 84 (1 GPU);
# stage 2 starts at 84: +6 s x 2 GPUs = 96, then +9 s x 4 GPUs = 132. Minutes = /60.
# Episode length: control steps x 0.02 s.
EXPECTED = [
    "stage,iteration,env_steps,gpu_minutes,episode_length_s,timeout_rate,failure_rate,"
    "terrain_level,resumed,return_perception,return_regularization,return_tracking",
    "pre,1,100,0.5,1.0,0.0,,0.0,,,-0.5,1.0",
    "pre,2,200,1.0,,,,0.5,,,-0.4,",
    "pre,3,300,1.2,1.5,0.25,0.5,1.0,1,,-0.25,2.0",
    "pre,4,400,1.4,2.0,0.5,,1.5,,,-0.125,3.0",
    "perc,1,50,1.6,0.5,0.0,,2.0,,0.5,,",
    "perc,2,100,2.2,3.0,1.0,,2.5,,0.75,,4.0",
]


def test_csv_rows_exact(runs, tmp_path):
    s1, s2 = runs
    rows = curve_rows([s1, s2 / "metrics.jsonl"], labels=["pre", "perc"])
    out = write_csv(rows, tmp_path / "curves.csv")
    assert out.read_text().splitlines() == EXPECTED


def test_drop_repeated_keeps_resumed_timeline():
    recs = [{"iteration": i, "k": k} for k, i in enumerate([1, 2, 3, 2, 3, 4, 1, 2])]
    kept = drop_repeated(recs)
    assert [(r["iteration"], r["k"]) for r in kept] == [(1, 6), (2, 7)]
    recs = [{"iteration": i, "k": k} for k, i in enumerate([1, 2, 3, 4, 3, 4, 5])]
    assert [r["k"] for r in drop_repeated(recs)] == [0, 1, 4, 5, 6]
    with pytest.raises(ValueError, match="iteration"):
        drop_repeated([{"env_steps": 1}])


def test_default_labels_and_bad_input(runs, tmp_path):
    s1, s2 = runs
    with pytest.raises(ValueError, match="--label"):
        curve_rows([s1, s2])  # both stages' records say "stage1"
    assert {r["stage"] for r in curve_rows([s1])} == {"stage1"}
    with pytest.raises(ValueError, match="2 labels for 1 inputs"):
        curve_rows([s1], labels=["a", "b"])
    with pytest.raises(FileNotFoundError, match="metrics"):
        curve_rows([tmp_path / "missing"])
    rows = curve_rows([s1], control_dt_s=0.01)
    assert rows[0]["episode_length_s"] == 0.5


def test_figure_axes_gaps_and_boundary(runs, tmp_path):
    rows = curve_rows(list(runs), labels=["pre", "perc"])
    png = tmp_path / "c.png"
    fig = plot_curves(rows, png)
    assert matplotlib.get_backend().lower() == "agg"
    data = png.read_bytes()
    assert data.startswith(PNG_SIGNATURE) and len(data) > 1000
    axes = fig.get_axes()
    assert [ax.get_title() for ax in axes] == [
        "episode length (s)",
        "return per group",
        "timeout and failure rate",
        "curriculum terrain level",
    ]
    length_ax, return_ax = axes[0], axes[1]
    curve, boundary, resume = length_ax.lines  # the curve, the stage boundary, the resume
    assert list(curve.get_xdata()) == [0.5, 1.0, 1.2, 1.4, 1.6, 2.2]
    y = list(curve.get_ydata())
    assert y[1] != y[1] and y[0] == 1.0 and y[2] == 1.5  # None is a NaN gap, not 0
    assert list(boundary.get_xdata()) == [1.4, 1.4]  # end of stage 1
    assert list(resume.get_xdata()) == [1.2, 1.2]  # the first iteration after the resume
    assert resume.get_linestyle() == ":" and boundary.get_linestyle() == "--"
    assert [t.get_text() for t in length_ax.texts] == ["perc", "resume"]
    group_lines = [ln.get_label() for ln in return_ax.lines if not ln.get_label().startswith("_")]
    assert group_lines == ["perception", "regularization", "tracking"]
    rate_ax = axes[2]
    timeout, failure = rate_ax.lines[:2]
    assert [timeout.get_label(), failure.get_label()] == ["timeout", "failure"]
    assert list(failure.get_ydata())[2] == 0.5 and rate_ax.get_legend() is not None


def test_cli_writes_png_and_csv(runs, tmp_path, capsys):
    s1, s2 = runs
    png, out = tmp_path / "o.png", tmp_path / "o.csv"
    main(
        [
            str(s1),
            str(s2),
            "--png",
            str(png),
            "--csv",
            str(out),
            "--label",
            "pre",
            "--label",
            "perc",
        ]
    )
    assert png.read_bytes().startswith(PNG_SIGNATURE)
    with open(out) as f:
        table = list(csv.reader(f))
    assert [",".join(r) for r in table] == EXPECTED
    assert "6 rows" in capsys.readouterr().out


def test_missing_wall_time_is_a_gap(tmp_path):
    a, b = tmp_path / "a.jsonl", tmp_path / "b.jsonl"
    _write(a, [_rec(1, 60.0, 10, 5.0, 0.0, 0.0), _rec(2, None, 20, 5.0, 0.0, 0.0)])
    _write(b, [_rec(1, 120.0, 10, 5.0, 0.0, 0.0)])
    rows = curve_rows([a, b], labels=["a", "b"])
    assert [r["gpu_minutes"] for r in rows] == [1.0, None, 3.0]
    fig = plot_curves(rows)
    boundary = fig.get_axes()[3].lines[1]  # the terrain-level curve, then the stage boundary
    assert list(boundary.get_xdata()) == [1.0, 1.0]  # last known x of "a"


def test_running_median_within_stages_over_gaps():
    nan = float("nan")
    spike = [1.0, 1.0, 9.0, 1.0, 1.0]
    assert running_median(spike, ["a"] * 5, 3) == [1.0] * 5  # a one-row spike is gone
    assert running_median(spike, ["a"] * 5, 1) == spike  # window 1: the values
    # row 0 sees only its own stage: 1, not the median 3 of (1, 5)
    assert running_median([1.0, 5.0, 5.0, 5.0], ["a", "b", "b", "b"], 3) == [1.0, 5.0, 5.0, 5.0]
    out = running_median([2.0, nan, 4.0, nan, nan, nan], ["a"] * 6, 3)
    assert out[:3] == [2.0, 3.0, 4.0] and out[3] == 4.0 and math.isnan(out[4])


def test_smoothed_figure_draws_the_median_over_the_faint_raw_values(runs):
    rows = curve_rows(list(runs), labels=["pre", "perc"])
    fig = plot_curves(rows, smooth=3)
    length_ax = fig.get_axes()[0]
    raw, smoothed = length_ax.lines[:2]
    y = [r["episode_length_s"] for r in rows]  # 1.0, None, 1.5, 2.0 | 0.5, 3.0
    assert list(smoothed.get_ydata()) == [1.0, 1.25, 1.75, 1.75, 1.75, 1.75]
    assert raw.get_alpha() == 0.3 and raw.get_color() == smoothed.get_color()
    assert [v for v in raw.get_ydata() if v == v] == [v for v in y if v is not None]
    assert raw.get_label().startswith("_")  # unlabelled: the legend names the smoothed lines


def test_cli_refuses_a_negative_window(runs, tmp_path):
    with pytest.raises(SystemExit):
        main([str(runs[0]), "--png", str(tmp_path / "p.png"), "--csv", str(tmp_path / "c.csv"),
              "--smooth", "-1"])  # fmt: skip


def test_close_resumes_share_one_label():
    """Every resume gets its dotted line; a label only where it would not overlap the last one
    (closer than 10% of the x span)."""
    rows = [{"stage": "s", "gpu_minutes": float(m), "episode_length_s": 1.0,
             "resumed": 1 if m in (20, 22, 50) else None} for m in range(101)]  # fmt: skip
    length_ax = plot_curves(rows).get_axes()[0]
    dotted = [ln.get_xdata()[0] for ln in length_ax.lines if ln.get_linestyle() == ":"]
    assert dotted == [20.0, 22.0, 50.0]
    labels = [t.xy[0] for t in length_ax.texts if t.get_text() == "resume"]
    assert labels == [20.0, 50.0]
