"""Benchmark of the vision pipeline over random scenes of the cell files. Prints its figures.

Usage: .venv/bin/python benchmarks/bench_perception.py [--scenes 50] [--first-seed 1000]
       [--cells cell_configs/shelf_035.yaml ...] [--json PATH]

Scenes go round-robin over the cells (by default every task cell: 0.35 and 0.18 m shelves,
catalog and random objects, each cell's own tilt range up to its maximum), seeds from
``--first-seed`` up. Each scene is settled by the simulator, both cameras are rendered at
their configured resolution and the pipeline runs once per frame. Per camera it prints
the fraction of objects found, the median position error (distance between centres) and
median angle error (angle of the rotation between estimate and truth, so it includes the
degrees of freedom the cell's geometry fixes), and median ms per frame (SIFT, matching,
homographies, lifting; rendering excluded). The pipeline's targets (found >= 95 % per
object, median errors <= 5 mm and <= 3 deg) are printed beside them. Development looked at
seeds 0-9 only; the default seeds are unseen.
"""

from __future__ import annotations

import argparse
import glob
import json
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

from executive.backends.session import CellSession
from executive.cell.open import load_or_build_database, open_cell
from executive.config.loading import load_cell
from executive.perceive import perceive_scene

TASK_CELLS = sorted(p for p in glob.glob("cell_configs/*.yaml") if not p.endswith("collection.yaml"))
TARGET_FOUND, TARGET_POSITION_MM, TARGET_ANGLE_DEG = 0.95, 5.0, 3.0


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=50)
    parser.add_argument("--first-seed", type=int, default=1000)
    parser.add_argument("--cells", nargs="+", default=TASK_CELLS)
    parser.add_argument("--json", type=Path, help="write every object's result as JSON")
    args = parser.parse_args()

    cells = [load_cell(path) for path in args.cells]
    plan = [(cells[index % len(cells)], args.first_seed + index) for index in range(args.scenes)]
    databases = {cell.config.cell_id: load_or_build_database(cell, None)[0] for cell in cells}
    rows, frames_ms = [], defaultdict(list)
    started = time.perf_counter()
    sessions: dict[str, CellSession] = {}
    try:
        for done, (cell, seed) in enumerate(plan, start=1):
            cell_id = cell.config.cell_id
            if cell_id not in sessions:
                sessions[cell_id] = open_cell(cell, seed, render=True, database=databases[cell_id])
            else:
                sessions[cell_id].reset(seed)
            result = perceive_scene(sessions[cell_id], databases[cell_id])
            for obj in result.report["objects"]:
                rows.append({"cell": cell_id, "seed": seed, **obj})
            for camera, ms in result.report["ms_per_frame"].items():
                frames_ms[camera].append(ms)
            found = sum(o["found"] for o in result.report["objects"])
            elapsed = time.perf_counter() - started
            print(
                f"\r[{done:>3}/{len(plan)}] {cell_id:<10} seed {seed}: {found}/{len(result.report['objects'])} found"
                f"  ({elapsed:.0f} s, ~{elapsed / done * (len(plan) - done):.0f} s left)   ",
                end="",
                file=sys.stderr,
                flush=True,
            )
    finally:
        for session in sessions.values():
            session.close()
    print(file=sys.stderr)

    print(
        f"{len(plan)} scenes, seeds {args.first_seed}-{args.first_seed + len(plan) - 1}, cells {', '.join(c.config.cell_id for c in cells)}"
    )
    print(
        f"targets: found >= {TARGET_FOUND:.0%} per object, median <= {TARGET_POSITION_MM:g} mm and <= {TARGET_ANGLE_DEG:g} deg"
    )
    header = f"{'camera':<6} {'resolution':>10} {'objects':>7} {'found':>7} {'median mm':>9} {'p90 mm':>7} {'median deg':>10} {'p90 deg':>7} {'ms/frame':>8}"
    print(header)
    resolutions = {c.name: c.resolution_px for c in cells[0].config.cameras}
    for camera in sorted(frames_ms):
        mine = [r for r in rows if r["camera"] == camera]
        found = [r for r in mine if r["found"]]
        positions = sorted(r["position_error_mm"] for r in found)
        angles = sorted(r["angle_error_deg"] for r in found)
        p90 = lambda v: v[int(0.9 * (len(v) - 1))] if v else float("nan")  # noqa: E731
        width, height = resolutions[camera]
        print(
            f"{camera:<6} {f'{width}x{height}':>10} {len(mine):>7} {len(found) / max(1, len(mine)):>7.1%} "
            f"{_median(positions):>9.1f} {p90(positions):>7.1f} {_median(angles):>10.2f} {p90(angles):>7.2f} "
            f"{_median(frames_ms[camera]):>8.1f}"
        )
    print("found per cell and object (scenes found / scenes):")
    by_cell = defaultdict(lambda: defaultdict(list))
    for r in rows:
        by_cell[r["cell"]][r["name"]].append(r["found"])
    for cell_id, objects in by_cell.items():
        parts = ", ".join(f"{name} {sum(v)}/{len(v)}" for name, v in sorted(objects.items()))
        print(f"  {cell_id:<10} {parts}")
    misses = defaultdict(int)
    for r in rows:
        if not r["found"]:
            misses[
                r["reason"].split(",")[0].split(" ", 1)[-1] if "fewer" in r["reason"] else r["reason"]
            ] += 1
    if misses:
        print(
            "why objects were not found: "
            + "; ".join(
                f"{reason} x{count}" for reason, count in sorted(misses.items(), key=lambda kv: -kv[1])
            )
        )
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "ms_per_frame": frames_ms}, indent=1) + "\n")


if __name__ == "__main__":
    main()
