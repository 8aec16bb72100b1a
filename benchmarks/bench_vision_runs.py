"""Executive runs with ground truth and with vision, side by side. Prints its figures.

Usage: .venv/bin/python benchmarks/bench_vision_runs.py [--cell cell_configs/shelf_035.yaml]
       [--seeds 0,1,2] [--samples 800] [--heuristic] [--json PATH]

For each seed it runs the cell's behavior tree twice, once on the simulator's ground truth
and once on the vision pipeline (``perception: vision``), and prints per step the status,
attempts, fallbacks, predicted error and parameters of both runs, and each run's verdict.
In both runs every Perceive call also runs vision and records its error against the truth
(the ground-truth run still acts on the truth), so one sees where vision's estimate first
changed what the robot did.

``--samples N`` sets a fixed candidate budget per plan with no binding time limit: the
shipped cells stop planning after ``time_limit_s``, so the candidates a plan sees (and the
plan) depend on the machine's load, and two runs differ even without vision. Rendering
does not change the physics, so with a fixed budget the two runs differ only by perception.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from executive.cell import vision
from executive.cell.run import RunOptions, run_tree_trials
from executive.config.loading import load_cell

PERCEIVE_LOG: list[dict] = []
CURRENT_SEED: list[int] = []  # the seed of the run now going (set by the runner's on_start)


def _logging_perceiver(act_on: str):
    """A ``VisionPerceiver.__call__`` that records vision against the truth at every call and
    returns the truth (``act_on="ground_truth"``) or the estimate (``"vision"``)."""
    estimate_scene = vision.VisionPerceiver.__call__

    def perceive(self):
        truth = self.scene_template()  # the session's ground truth (the simulator's scene)
        try:
            estimate, reason = estimate_scene(self), ""
        except vision.ObjectsNotFoundError as error:
            estimate, reason = None, str(error)
        entry = {"seed": CURRENT_SEED[-1], "robot_time_s": round(float(truth.time_s), 2)}
        entry["not_found"] = reason
        entry["objects"] = {}
        for true in truth.objects:
            row = {"true_tilt_deg": round(true.tilt_deg(), 2)}
            if estimate is not None:
                est = next(o for o in estimate.objects if o.name == true.name)
                row["position_error_mm"] = round(
                    1000
                    * float(np.linalg.norm(np.subtract(est.position_in_world_m, true.position_in_world_m))),
                    1,
                )
                row["angle_error_deg"] = round(
                    vision.rotation_error_deg(est.quaternion_wxyz_in_world, true.quaternion_wxyz_in_world), 2
                )
                row["estimated_tilt_deg"] = round(est.tilt_deg(), 2)
            entry["objects"][true.name] = row
        PERCEIVE_LOG.append(entry)
        if act_on == "ground_truth":
            return truth
        if estimate is None:
            raise vision.ObjectsNotFoundError(reason)
        return estimate

    return perceive


def _run(cell, seeds: list[int], act_on: str, heuristic: bool) -> tuple[list[dict], list[dict]]:
    # NB: the runner builds the VisionPerceiver itself; the cell asks for vision in both runs
    # (so every Perceive renders and is logged) and the patched call decides what to act on.
    original = vision.VisionPerceiver.__call__
    vision.VisionPerceiver.__call__ = _logging_perceiver(act_on)
    PERCEIVE_LOG.clear()
    try:
        options = RunOptions(heuristic=heuristic, on_start=lambda session, seed: CURRENT_SEED.append(seed))
        reports = run_tree_trials(cell, seeds, options)
    finally:
        vision.VisionPerceiver.__call__ = original
    return reports, list(PERCEIVE_LOG)


def _step_line(step: dict) -> str:
    params = ", ".join(f"{k}={v:.4g}" for k, v in (step.get("params") or {}).items())
    predicted = step.get("predicted_error_mm")
    predicted_text = "-" if predicted is None else f"{predicted:.1f} mm"
    fallbacks = "+".join(str(f) for f in step.get("fallbacks") or []) or "-"
    return f"{step['status']:<9} att {step['attempts']} fb {fallbacks:<22} pred {predicted_text:>8}  {params}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cell", default="cell_configs/shelf_035.yaml")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--samples", type=int, help="fixed candidates per plan (no binding time limit)")
    parser.add_argument("--heuristic", action="store_true")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()

    seeds = [int(seed) for seed in args.seeds.split(",")]
    cell = load_cell(args.cell)
    update = {"perception": cell.config.perception.model_copy(update={"source": "vision"})}
    if args.samples is not None:
        update["planner"] = cell.config.planner.model_copy(
            update={"samples": args.samples, "time_limit_s": 3600.0}
        )
    cell = replace(cell, config=cell.config.model_copy(update=update))
    results = {}
    for act_on in ("ground_truth", "vision"):
        print(f"running {len(seeds)} seed(s) on {act_on} ...", file=sys.stderr, flush=True)
        results[act_on] = _run(cell, seeds, act_on, args.heuristic)

    mode = "heuristic" if args.heuristic else "planned"
    budget = f"{args.samples} candidates per plan" if args.samples else "the cell's planner budget"
    print(f"{cell.config.cell_id}, {mode}, {budget}, seeds {args.seeds}")
    for index, seed in enumerate(seeds):
        truth_report, vision_report = results["ground_truth"][0][index], results["vision"][0][index]
        print(
            f"seed {seed}: success ground truth {truth_report['success']}, vision {vision_report['success']}"
        )
        for truth_step, vision_step in zip(truth_report["steps"], vision_report["steps"]):
            print(f"  {truth_step['skill']:<9} truth  {_step_line(truth_step)}")
            print(f"  {'':<9} vision {_step_line(vision_step)}")
        for act_on in ("ground_truth", "vision"):
            calls = [c for c in results[act_on][1] if c["seed"] == seed]
            worst = []
            for call in calls:
                if call["not_found"]:
                    worst.append(f"t={call['robot_time_s']:g} s: {call['not_found']}")
                    continue
                name, row = max(call["objects"].items(), key=lambda kv: kv[1]["position_error_mm"])
                worst.append(
                    f"t={call['robot_time_s']:g} s: worst {name} {row['position_error_mm']:.0f} mm {row['angle_error_deg']:.1f} deg"
                )
            unique = list(dict.fromkeys(worst))
            print(f"  vision during the {act_on} run: " + "; ".join(unique))
    if args.json:
        args.json.write_text(
            json.dumps(
                {act_on: {"reports": r, "perceive_calls": c} for act_on, (r, c) in results.items()},
                indent=1,
                default=str,
            )
            + "\n"
        )


if __name__ == "__main__":
    main()
