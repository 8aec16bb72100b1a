"""Variants of the heuristic sweep on fixed seeds: the worst shelf-object tilt each leaves.

Usage: .venv/bin/python benchmarks/sweep_heuristic_grid.py CELL.yaml --seeds 0-9 \
           --grid '[{"SWEEP_TILT_DEG": 0}, {"SWEEP_TILT_DEG": 5, "SWEEP_OVERTRAVEL_M": -0.01}]' [--json PATH]

Each grid entry overrides constants of :mod:`skills.sweep` (any ``SWEEP_*`` name); an
empty entry ``{}`` is the shipped rule. Per seed the cell is reset once and every variant
runs from the same physics snapshot (the session's ``snapshot`` / ``restore``). Prints one
JSON line per run (parameters, execution state, per-object tilt, whether every shelf object
ends upright and inside) and a summary per variant. This is how the shipped sweep rule was
chosen (benchmarks/README.md); develop on a cell's seeds 0-9 and judge on others.
"""

from __future__ import annotations

import argparse
import json
import time

import skills.sweep as heuristics  # the sweep rule's tuned constants live with the sweep
from executive.cell.open import open_cell
from executive.cell.skills import CellSkills
from executive.config.loading import load_cell


def _seeds(text: str) -> list[int]:
    if "-" in text:
        first, last = text.split("-")
        return list(range(int(first), int(last) + 1))
    return [int(s) for s in text.split(",")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cell")
    parser.add_argument("--seeds", type=_seeds, default=_seeds("0-9"))
    parser.add_argument("--grid", type=json.loads, default=[{}])
    parser.add_argument("--json")
    args = parser.parse_args()
    names = [name for name in dir(heuristics) if name.startswith("SWEEP_")]
    shipped = {name: getattr(heuristics, name) for name in names}
    for variant in args.grid:
        unknown = set(variant) - set(names)
        if unknown:
            parser.error(f"--grid: unknown constants {sorted(unknown)} (known: {', '.join(names)})")
    cell = load_cell(args.cell)
    rows = []
    with open_cell(cell, args.seeds[0]) as session:
        for seed in args.seeds:
            session.reset(seed)
            start = session.snapshot()
            for variant in args.grid:
                session.restore(start)  # a new robot: read it below
                for name, value in shipped.items():
                    setattr(heuristics, name, variant.get(name, value))
                runner = CellSkills(cell, session.robot, session.ground_truth)
                parameters = runner.heuristic("sweep")
                started = time.perf_counter()
                outcome = runner.execute("sweep", parameters)
                row = {
                    "seed": seed,
                    "variant": variant,
                    "parameters": {k: round(v, 4) for k, v in parameters.items()},
                    "state": outcome.state.value,
                    "reason": outcome.reason,
                    "tilts_deg": [round(o.tilt_deg(), 1) for o in outcome.after.objects if o.role == "shelf"],
                    "upright": bool(outcome.checks["shelf_upright"]) and outcome.state.value == "succeeded",
                    "wall_s": round(time.perf_counter() - started, 1),
                }
                rows.append(row)
                print(json.dumps(row), flush=True)
    for name, value in shipped.items():
        setattr(heuristics, name, value)
    print("\n| variant | executed | upright and inside | worst tilt per seed (deg) |\n|---|---|---|---|")
    for variant in args.grid:
        mine = [r for r in rows if r["variant"] == variant]
        worst = ", ".join(f"{max(r['tilts_deg']):.0f}" for r in mine)
        print(
            f"| {json.dumps(variant) or 'shipped'} | {sum(r['state'] == 'succeeded' for r in mine)}/{len(mine)} "
            f"| {sum(r['upright'] for r in mine)}/{len(mine)} | {worst} |"
        )
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(rows, handle, indent=1)


if __name__ == "__main__":
    main()
