"""``pgmt.bench memory``: the table's arithmetic, and a clear refusal without a card."""

from __future__ import annotations

import pytest
import torch

from pgmt.bench.__main__ import main
from pgmt.bench.memory import Snapshot, format_table, local_reserve_gib


def test_local_reserve_is_one_frame_per_resident_thread():
    # an H100 SXM: 132 SMs x 2048 threads; a 16 KiB frame each is 132 * 2048 * 16 KiB = 4.125 GiB
    assert local_reserve_gib(16 * 1024, 132, 2048) == pytest.approx(4.125)
    assert local_reserve_gib(0, 132, 2048) == 0.0


def test_table_growth_outside_and_reserve():
    shots = [
        Snapshot("context", 0.50, 0.0, 0.0, 0.0, 1024, 0.0, 0.0),
        Snapshot("env built", 3.00, 1.00, 1.25, 1.50, 8192, 1.75, 0.125),
        Snapshot("trained", 9.75, 4.00, 6.00, 1.50, None),
        # torch's cache emptied after a 7.25-GiB peak reserve
        Snapshot("released", 5.25, 4.00, 4.50, 0.0, None, torch_peak_reserved_gib=7.25),
    ]
    rows = format_table(shots, sm_count=2, threads_per_sm=1024).splitlines()[2:]
    cells = [[c.strip() for c in row.strip("|").split("|")] for row in rows]
    # growth since the row before; outside = used - torch reserved - warp pool
    assert [c[2] for c in cells] == ["+0.50", "+2.50", "+6.75", "-4.50"]
    assert [c[6] for c in cells] == ["0.50", "0.25", "2.25", "0.75"]
    # the driver's pools as given; stack KiB, then the reserve: 8192 B x 2 SMs x 1024 threads
    # = 16 MiB = 0.015625 GiB; n/a where the driver gave no figure
    assert cells[1][7:] == ["1.75", "0.12", "8.0", "0.02", "n/a"]
    assert cells[2][7:] == ["n/a", "n/a", "n/a", "n/a", "n/a"]
    assert cells[3][-1] == "8.00"  # card peak: 5.25 - 4.50 + 7.25


@pytest.mark.skipif(torch.cuda.is_available(), reason="the refusal is for machines without CUDA")
def test_refuses_without_a_card():
    with pytest.raises(SystemExit, match="no CUDA device"):
        main(["memory", "--worlds", "4"])


def test_bad_counts_are_named_before_anything_runs():
    with pytest.raises(SystemExit, match="--iters=0: use >= 1"):
        main(["memory", "--iters", "0"])
