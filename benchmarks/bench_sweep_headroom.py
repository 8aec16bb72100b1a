"""What choosing the sweep's parameters could gain: the heuristic against varied parameters, per cell.

Usage: .venv/bin/python benchmarks/bench_sweep_headroom.py [--first-seed 0] [--seeds 100]
       [--variants 8] [--spread 0.15] [--jobs 2] [--json PATH]

The cells are :mod:`bench_generalize`'s (tuning seeds by default: tune only there). Each cell
is built for its seed once and its physics state kept; then the sweep runs ``--variants``
times from that same state, each time from the arm's home posture, once per parameter set
(no retry, no fallback, no tree), and ends as in :mod:`bench_sweep_cells` (``upright``: the
step's verification passed; ``leaning``; ``unreachable``; ``robot fault``; ``timeout``;
``other``). Variant 0 is the heuristic (:meth:`executive.cell.skills.CellSkills.heuristic`).
The others are the heuristic moved by a normal offset of every parameter, its standard
deviation ``--spread`` times the width of the parameter's scene-feasible interval
(:func:`skills.feasibility.scene_space`, where every planner samples), clipped into it: the
neighbourhood a planner seeded by the heuristic searches. The offsets are drawn from the
cell's seed, so a rerun gives the same parameter sets.

Printed, over the cells: the heuristic's ends; the share of all variants that end upright;
the oracle (the cells where any variant ends upright: what a planner that always picked a
working set could reach with these draws); the cells the heuristic loses and a variant wins,
and those the heuristic wins and the average variant loses. Each parameter's mean offset
(normalised to its feasible interval) among the variants that won cells the heuristic lost
says which way a planner would have to move. ``--json``: per cell its scene summary (the
decision context's width, tallest top, stack thickness, free room, mean tilt) and feasible
interval, per sweep its parameters, normalised offset and end: the rows a success model
would train on.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_sweep_cells  # noqa: E402
from bench_sweep_cells import ENDS  # noqa: E402


def _cell_variants(seed: int, variants: int, spread: float) -> dict:
    """The sweep ``variants`` times on the suite's cell of ``seed``, from the same state."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import numpy as np
    import torch

    torch.set_num_threads(1)
    import bench_generalize

    from executive.cell.open import open_cell
    from executive.cell.skills import CellSkills
    from executive.config.loading import load_cell
    from skills.feasibility import scene_space
    from skills.heuristics import heuristic_parameters
    from skills.sweep import mean_shelf_tilt_deg

    drawn = bench_generalize.draw_cell(
        seed, bench_generalize.load_template(), bench_generalize.load_catalog()
    )
    rng = np.random.default_rng([seed, 7])
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        cell = load_cell(str(bench_generalize.write_cell(Path(folder), drawn.name, drawn.data)))
        with open_cell(cell, seed) as session:
            start = session.snapshot()
            skills = CellSkills(cell, session.robot, session.perceive)
            scene = session.perceive()
            context = skills.context(scene)
            lean_sign = float(context.lean_sign)
            mean_tilt_deg = mean_shelf_tilt_deg(scene)
            space = scene_space("sweep", context, skills.space("sweep"))
            heuristic = heuristic_parameters("sweep", context, skills.space("sweep"))  # skills.heuristic's
            sets = [dict(heuristic)]
            for _ in range(variants - 1):
                offsets = rng.standard_normal(len(space.bounds))
                sets.append(
                    {
                        name: float(np.clip(heuristic[name] + z * spread * (high - low), low, high))
                        for z, (name, low, high) in zip(offsets, space.bounds, strict=True)
                    }
                )
            for index, parameters in enumerate(sets):
                if index:
                    session.restore(start)
                skills = CellSkills(cell, session.robot, session.perceive)
                skills.lean_sign = lean_sign  # the run's side, as the tree keeps it
                outcome = skills.execute("sweep", parameters)
                rows.append(
                    {
                        "variant": index,
                        "parameters": {name: round(value, 5) for name, value in parameters.items()},
                        "offset": {
                            name: round((parameters[name] - heuristic[name]) / max(high - low, 1e-9), 4)
                            for name, low, high in space.bounds
                        },
                        "end": bench_sweep_cells.end_of(outcome),
                        "reason": outcome.reason,
                        "worst_tilt_deg": outcome.checks.get("worst_tilt_deg"),
                    }
                )
    return {
        "seed": seed,
        "lean_wall": "-y wall" if lean_sign > 0 else "+y wall",
        "width_m": float(drawn.data["shelf"]["width_m"]),
        "objects": len(drawn.data["shelf_objects"]["objects"]),
        "context": {
            "shelf_width_m": round(float(context.shelf_width_m), 5),
            "tallest_top_m": round(float(context.tallest_top_m), 5),
            "stack_thickness_m": round(float(context.stack_thickness_m), 5),
            "free_room_m": round(lean_sign * float(context.free_end_m - context.free_start_m), 5),
            "mean_tilt_deg": round(mean_tilt_deg, 3),
        },
        "feasible": {name: [round(low, 5), round(high, 5)] for name, low, high in space.bounds},
        "sweeps": rows,
    }


def summary(cells: list[dict]) -> dict:
    """The heuristic's ends, the variants' upright share, the oracle and the swaps."""
    heuristic_ends = Counter(cell["sweeps"][0]["end"] for cell in cells)
    others = [row for cell in cells for row in cell["sweeps"][1:]]
    heuristic_up = [cell["sweeps"][0]["end"] == "upright" for cell in cells]
    any_up = [any(row["end"] == "upright" for row in cell["sweeps"]) for cell in cells]
    variant_share = [
        sum(row["end"] == "upright" for row in cell["sweeps"][1:]) / max(len(cell["sweeps"]) - 1, 1)
        for cell in cells
    ]
    won = [
        row
        for cell, up in zip(cells, heuristic_up, strict=True)
        if not up
        for row in cell["sweeps"][1:]
        if row["end"] == "upright"
    ]
    names = list(cells[0]["sweeps"][0]["offset"]) if cells else []
    return {
        "cells": len(cells),
        "heuristic_ends": {end: heuristic_ends.get(end, 0) for end in ENDS},
        "heuristic_upright": sum(heuristic_up),
        "variant_ends": dict(Counter(row["end"] for row in others)),
        "variant_upright_share": (sum(row["end"] == "upright" for row in others) / len(others))
        if others
        else None,
        "oracle_upright": sum(any_up),
        "heuristic_lost_variant_won": sum(a and not h for a, h in zip(any_up, heuristic_up, strict=True)),
        "heuristic_won_variants_mostly_lost": sum(
            h and share < 0.5 for h, share in zip(heuristic_up, variant_share, strict=True)
        ),
        "winning_offset_mean": {
            name: round(sum(row["offset"][name] for row in won) / len(won), 3) if won else None
            for name in names
        },
        "winning_variants": len(won),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--seeds", type=int, default=100, help="how many seeds from --first-seed")
    parser.add_argument(
        "--variants", type=int, default=8, help="parameter sets per cell, the heuristic first"
    )
    parser.add_argument(
        "--spread", type=float, default=0.15, help="offset std, fraction of each feasible interval"
    )
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.jobs < 1:
        parser.error("--seeds and --jobs must be at least 1")
    if args.variants < 2:
        parser.error(f"--variants must be at least 2 (the heuristic and one other), not {args.variants}")
    if not 0.0 < args.spread <= 1.0:
        parser.error(f"--spread must be within (0, 1], not {args.spread:g}")
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    cells, started = [], time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        runs = pool.map(_cell_variants, seeds, [args.variants] * len(seeds), [args.spread] * len(seeds))
        for done, cell in enumerate(runs, start=1):
            cells.append(cell)
            ends = " ".join(row["end"].replace(" ", "_") for row in cell["sweeps"])
            print(
                f"[{done}/{len(seeds)}] seed {cell['seed']} ({cell['lean_wall']}, width {cell['width_m']:.3f} m):"
                f" heuristic {cell['sweeps'][0]['end']}; all: {ends}",
                flush=True,
            )
    table = summary(cells)
    n = table["cells"]
    print(
        f"\nthe sweep {args.variants} times per cell (the heuristic and {args.variants - 1} sets around it,"
        f" spread {args.spread:g}), seeds {seeds[0]}-{seeds[-1]} ({time.perf_counter() - started:.0f} s)"
    )
    print("  heuristic: " + ", ".join(f"{end} {count}" for end, count in table["heuristic_ends"].items()))
    print(
        f"  variants upright: {100 * table['variant_upright_share']:.1f} % of {n * (args.variants - 1)} sweeps;"
        f" ends: {', '.join(f'{end} {count}' for end, count in sorted(table['variant_ends'].items()))}"
    )
    print(
        f"  oracle (any set upright): {table['oracle_upright']}/{n} (heuristic {table['heuristic_upright']}/{n})"
    )
    print(
        f"  cells the heuristic loses and a variant wins: {table['heuristic_lost_variant_won']};"
        f" cells the heuristic wins and most variants lose: {table['heuristic_won_variants_mostly_lost']}"
    )
    print(
        f"  mean normalised offset of the {table['winning_variants']} winning variants on lost cells: "
        + ", ".join(
            f"{name} {value:+.3f}"
            for name, value in table["winning_offset_mean"].items()
            if value is not None
        )
    )
    if args.json:
        bench_sweep_cells.write_json(args.json, "benchmarks/bench_sweep_headroom.py", argv, table, cells)
    return 0


if __name__ == "__main__":
    sys.exit(main())
