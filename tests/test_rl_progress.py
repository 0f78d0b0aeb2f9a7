"""The progress bar tells the truth: a call bounded by a time budget shows the budget (or the
sooner end of its iterations) and that limit's ETA, not the stage's iteration count."""

from __future__ import annotations

import io

import pytest

from pgmt.rl import progress as progress_mod
from pgmt.rl.progress import TrainingProgress


class Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock(monkeypatch) -> Clock:
    c = Clock()
    monkeypatch.setattr(progress_mod.time, "perf_counter", c)
    return c


def test_a_budget_shorter_than_the_iterations_is_the_bar(clock):
    out = io.StringIO()
    bar = TrainingProgress(stage="pretrain", iteration=0, stop_at=10_000, budget_s=240.0, file=out)
    for it in range(1, 61):  # 4 s an iteration: 10,000 would take 11 h, the budget 4 min
        clock.now += 4.0
        bar.update(it, {"len": "30"})
    assert bar.limit(60) == "budget"
    assert bar.bar.total == 240.0 and bar.bar.n == 240.0
    bar.close()
    text = out.getvalue().rsplit("\r", 1)[-1]
    assert "240/240 s" in text and "it=60/10000" in text and "ends on=budget" in text
    assert "10000" not in text.replace("it=60/10000", "")  # no bar of the stage's iterations


def test_iterations_that_end_before_the_budget_set_the_bar_end(clock):
    bar = TrainingProgress(stage="pretrain", iteration=100, stop_at=200, budget_s=3600.0,
                           file=io.StringIO())  # fmt: skip
    for it in range(101, 126):  # 2 s an iteration: 100 more take 200 s, well inside an hour
        clock.now += 2.0
        bar.update(it, {})
    assert bar.limit(125) == "iterations"
    assert bar.bar.total == pytest.approx(200.0)  # 50 s spent + 75 iterations x 2 s
    assert bar.bar.n == pytest.approx(50.0)
    bar.close()


def test_without_a_budget_the_bar_counts_iterations_from_the_resume(clock):
    out = io.StringIO()
    bar = TrainingProgress(stage="inject", iteration=40, stop_at=50, budget_s=None, file=out)
    for it in range(41, 46):
        bar.update(it, {})
    assert (bar.bar.n, bar.bar.total) == (45, 50)
    assert bar.limit(45) == "iterations"
    bar.close()
    assert "45/50" in out.getvalue()
