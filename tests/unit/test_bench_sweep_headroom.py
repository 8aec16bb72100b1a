"""The sweep headroom benchmark's summary (``benchmarks/bench_sweep_headroom.py``): the
heuristic's ends, the variants' upright share, the oracle and the cells won and lost."""

from __future__ import annotations

import pytest

from benchmarks import bench_sweep_headroom as headroom


def _cell(seed: int, ends: list[str], offsets: list[float]) -> dict:
    """A cell whose sweep ``i`` ended ``ends[i]`` with every parameter offset by ``offsets[i]``."""
    return {
        "seed": seed,
        "sweeps": [
            {"variant": i, "end": end, "offset": {"y_m": offset, "d_m": -offset}}
            for i, (end, offset) in enumerate(zip(ends, offsets, strict=True))
        ],
    }


def test_the_summary_counts_the_oracle_and_the_swaps():
    cells = [
        _cell(0, ["upright", "leaning", "leaning"], [0.0, 0.1, -0.1]),  # won by the heuristic only
        _cell(1, ["leaning", "upright", "robot fault"], [0.0, 0.2, 0.3]),  # lost, a variant wins
        _cell(2, ["unreachable", "unreachable", "unreachable"], [0.0, 0.1, 0.1]),  # nothing wins
        _cell(3, ["upright", "upright", "upright"], [0.0, 0.1, 0.4]),  # every set wins
    ]
    table = headroom.summary(cells)
    assert table["cells"] == 4 and table["heuristic_upright"] == 2
    assert table["heuristic_ends"]["leaning"] == 1 and table["heuristic_ends"]["unreachable"] == 1
    assert table["variant_upright_share"] == pytest.approx(3 / 8)
    assert table["oracle_upright"] == 3
    assert table["heuristic_lost_variant_won"] == 1
    assert table["heuristic_won_variants_mostly_lost"] == 1  # cell 0; cell 3's variants all win
    assert table["winning_variants"] == 1
    assert table["winning_offset_mean"] == {"y_m": 0.2, "d_m": -0.2}


def test_with_no_winning_variant_the_offsets_are_unknown():
    table = headroom.summary([_cell(0, ["leaning", "leaning"], [0.0, 0.3])])
    assert table["oracle_upright"] == 0 and table["winning_offset_mean"] == {"y_m": None, "d_m": None}
