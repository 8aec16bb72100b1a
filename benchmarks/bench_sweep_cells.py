"""One heuristic sweep on each cell of the generalisation suite: how it ends, by lean side.

Usage: .venv/bin/python benchmarks/bench_sweep_cells.py [--first-seed 0] [--seeds 200]
       [--jobs 2] [--json PATH] [--press-gain G] [--cross-gain C|none] [--rotation-gain R]

The cells are :mod:`bench_generalize`'s (tuning seeds 0-199 by default: tune only there).
Each cell is built for its seed, and the sweep runs once with the heuristic's parameters
(:meth:`executive.cell.skills.CellSkills.heuristic` on the scene of the cell's perception,
ground truth for the suite's cells: no retry, no fallback, no tree), from the arm's home
posture. Its end is one of: ``upright`` (the execution succeeded and every shelf object
stands within the cell's ``max_tilt_deg`` and inside: the step's verification), ``leaning``
(succeeded, verification failed), or the suite's class of the failure's reason
(:func:`bench_generalize.reason_class`): ``unreachable`` (a key pose or the posture not
reached in time), ``robot fault`` (an arm link touched a fixture), ``timeout`` (the sweep's
time limit) or ``other``. Counts are printed per lean side
(``-y wall``: the free space lies towards the robot's axis; ``+y wall``: towards the far side
of the shelf, offset 5 cm from the robot's axis), each seed's line as it ends. One sweep is
about 1-4 s of wall time; a cell's build about 1 s. ``--jobs`` worker processes.

Each cell's line and JSON row also say how far the grip site stopped short of the sweep's
end pose along the shelf (``short_mm``, measured when the slide ended: reached or out of
its time; negative: past it), which tells a sweep that stalled against the stack from one
that got there and still left it leaning. ``--press-gain G``, ``--cross-gain C`` (``none``:
the press gain in every direction) and ``--rotation-gain R`` run the slide pressed otherwise
than shipped (an experiment: ``skills/sweep.py``'s ``press``, :class:`skills.robot.KeyPoseSettings`).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

ENDS = ("upright", "leaning", "unreachable", "robot fault", "timeout", "other")


def _sweep_once(seed: int, press: dict | None = None) -> dict:
    """One heuristic sweep on the suite's cell of ``seed``; ``press``: the slide's
    :class:`~skills.robot.KeyPoseSettings` fields to replace (``gain``, ``cross_gain``,
    ``rotation_gain``)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import dataclasses

    import numpy as np
    import torch

    torch.set_num_threads(1)
    import bench_generalize

    from skills.sweep import Sweep

    if press:  # this worker process's sweeps only
        Sweep.specs = tuple(
            dataclasses.replace(spec, **press) if spec.label == "sweep" else spec for spec in Sweep.specs
        )

    from executive.cell.open import open_cell
    from executive.cell.skills import CellSkills
    from executive.config.loading import load_cell

    drawn = bench_generalize.draw_cell(
        seed, bench_generalize.load_template(), bench_generalize.load_catalog()
    )
    with tempfile.TemporaryDirectory() as folder:
        cell = load_cell(str(bench_generalize.write_cell(Path(folder), drawn.name, drawn.data)))
        with open_cell(cell, seed) as session:
            skills = CellSkills(cell, session.robot, session.perceive)
            side = "-y wall" if skills.context(session.perceive()).lean_sign > 0 else "+y wall"
            parameters = skills.heuristic("sweep")
            slide_end_m = {}

            def on_reached(label: str, robot=session.robot) -> None:
                if label == "sweep":
                    slide_end_m["sweep"] = np.array(robot.state().position_in_world_m)

            session.robot.on_key_pose_reached = on_reached
            started = time.perf_counter()
            outcome = skills.execute("sweep", parameters)
            wall_s = time.perf_counter() - started
            short_mm = None
            labels = [pose.settings.label for pose in outcome.key_poses]
            if "sweep" in slide_end_m and "sweep" in labels:
                start = np.array(outcome.key_poses[labels.index("sweep") - 1].position_in_world_m)
                target = np.array(outcome.key_poses[labels.index("sweep")].position_in_world_m)
                direction = (target - start) / max(float(np.linalg.norm(target - start)), 1e-9)
                short_mm = round(float(np.dot(target - slide_end_m["sweep"], direction)) * 1000, 1)
    reason = outcome.reason or ""
    end = end_of(outcome)
    return {
        "seed": seed,
        "lean_wall": side,
        "width_m": float(drawn.data["shelf"]["width_m"]),
        "end": end,
        "reason": reason,
        "worst_tilt_deg": outcome.checks.get("worst_tilt_deg"),
        "short_mm": short_mm,
        "parameters": {name: round(value, 4) for name, value in parameters.items()},
        "robot_time_s": round(outcome.robot_time_s, 2),
        "wall_s": round(wall_s, 2),
    }


def end_of(outcome) -> str:
    """How a sweep's :class:`~executive.cell.skills.StepOutcome` ended (one of :data:`ENDS`)."""
    import bench_generalize

    if outcome.state.value == "succeeded":
        return "upright" if outcome.checks.get("shelf_upright") else "leaning"
    end = bench_generalize.reason_class(outcome.reason or "")
    return end if end in ENDS else "other"


def write_json(path: Path, script: str, argv: list[str] | None, table: dict, cells: list[dict]) -> None:
    """Writes a run's figures to ``path``: the command, commit and time, ``table`` (the
    summary) and ``cells`` (one entry per cell)."""
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        json.dumps(
            {
                "command": " ".join([script, *(argv if argv is not None else sys.argv[1:])]),
                "commit": commit,
                "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "summary": table,
                "cells": cells,
            },
            indent=2,
        )
        + "\n"
    )


def summary(results: list[dict]) -> dict[str, dict[str, int]]:
    """Counts of each end per lean side and over all: side -> end -> count (with ``cells``)."""
    table = {}
    for side in ("-y wall", "+y wall", "all"):
        chosen = [r for r in results if side in ("all", r["lean_wall"])]
        counts = Counter(r["end"] for r in chosen)
        table[side] = {"cells": len(chosen), **{end: counts.get(end, 0) for end in ENDS}}
    return table


def _gain_or_none(text: str) -> float | str:
    """``--cross-gain``'s value: a gain within [0.5, 5], or ``none``."""
    if text == "none":
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number or none, not {text!r}") from None
    if not 0.5 <= value <= 5.0:
        raise argparse.ArgumentTypeError(f"must be within [0.5, 5], not {text}")
    return value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--seeds", type=int, default=200, help="how many seeds from --first-seed")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", type=Path)
    parser.add_argument(
        "--press-gain", type=float, help="the slide's press gain along its way (default: the shipped sweep's)"
    )
    parser.add_argument(
        "--cross-gain",
        type=_gain_or_none,
        help="the slide's press gain across its way, or none for the press gain (default: shipped)",
    )
    parser.add_argument("--rotation-gain", type=float, help="the slide's orientation gain (default: shipped)")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.jobs < 1:
        parser.error("--seeds and --jobs must be at least 1")
    if args.press_gain is not None and not 0.5 <= args.press_gain <= 5.0:
        parser.error(f"--press-gain must be within [0.5, 5], not {args.press_gain:g}")
    press = {} if args.press_gain is None else {"gain": args.press_gain}
    if args.cross_gain is not None:
        press["cross_gain"] = None if args.cross_gain == "none" else args.cross_gain
    if args.rotation_gain is not None:
        if not 0.5 <= args.rotation_gain <= 10.0:
            parser.error(f"--rotation-gain must be within [0.5, 10], not {args.rotation_gain:g}")
        press["rotation_gain"] = args.rotation_gain
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    results, started = [], time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for done, result in enumerate(pool.map(_sweep_once, seeds, [press] * len(seeds)), start=1):
            results.append(result)
            print(
                f"[{done}/{len(seeds)}] seed {result['seed']} ({result['lean_wall']}, width {result['width_m']:.3f} m):"
                f" {result['end']}"
                + (f", {result['short_mm']:g} mm short" if result["short_mm"] is not None else "")
                + (f" ({result['reason'][:90]})" if result["reason"] else ""),
                flush=True,
            )
    table = summary(results)
    print(
        f"\none heuristic sweep per cell, seeds {seeds[0]}-{seeds[-1]} ({time.perf_counter() - started:.0f} s)"
    )
    print(f"  {'objects lean on':<16}{'cells':>6}" + "".join(f"{end:>12}" for end in ENDS))
    for side, counts in table.items():
        print(f"  {side:<16}{counts['cells']:>6}" + "".join(f"{counts[end]:>12}" for end in ENDS))
    for end in ("upright", "leaning"):
        shorts = sorted(r["short_mm"] for r in results if r["end"] == end and r["short_mm"] is not None)
        if shorts:
            print(
                f"  the slide's end, {end} cells: median {shorts[len(shorts) // 2]:g} mm short of its pose"
                f" (range {shorts[0]:g} to {shorts[-1]:g} mm)"
            )
    if args.json:
        write_json(args.json, "benchmarks/bench_sweep_cells.py", argv, table, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
