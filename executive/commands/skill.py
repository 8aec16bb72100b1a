"""``executive skill``: run one primitive in simulation and show its key poses and effect."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from executive.commands.common import (
    EXIT_BAD_INPUT,
    EXIT_SUCCESS,
    EXIT_TASK_FAILED,
    Output,
    claim_outputs,
    load_supported_cell,
    non_negative_int,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    from skills.registry import skill_names

    parser = subparsers.add_parser("skill", help="run one primitive and show its key poses and effect")
    parser.add_argument("cell", type=Path, metavar="CELL.yaml")
    parser.add_argument("--skill", required=True, choices=skill_names())
    chosen = parser.add_mutually_exclusive_group(required=True)
    chosen.add_argument("--params", help="physical parameters, e.g. x_m=0,y_m=-0.15,d_m=0.08")
    chosen.add_argument("--heuristic", action="store_true", help="heuristic parameters")
    parser.add_argument(
        "--after", default="", help="skills to run first with heuristic parameters, e.g. sweep,push"
    )
    parser.add_argument("--seed", type=non_negative_int, help="scene seed (default: the cell's seed)")
    parser.add_argument("--report", type=Path, help="write key poses, result and object poses as JSON")
    parser.set_defaults(handler=run)


def _pose_rows(scene) -> list[dict[str, Any]]:
    return [
        {
            "name": obj.name,
            "position_m": [round(v, 4) for v in obj.position_in_world_m],
            "quaternion_wxyz": [round(v, 4) for v in obj.quaternion_wxyz_in_world],
            "tilt_deg": round(obj.tilt_deg(), 2),
        }
        for obj in scene.objects
    ]


def run(args: argparse.Namespace) -> int:
    """``executive skill``: the arguments and the output checked first (exit 2), then the run."""
    if args.params is not None and not args.params.strip():
        print(
            "error: --params: empty; give NAME=VALUE,... (e.g. x_m=0,y_m=-0.15,d_m=0.08) or use --heuristic",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    claim = claim_outputs(Output("--report", args.report))
    if claim is None:
        return EXIT_BAD_INPUT
    with claim:
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    from executive.cell.report import write_json_atomically
    from skills.parameter_spaces import ParameterError

    cell = load_supported_cell(args.cell)
    if cell is None:
        return EXIT_BAD_INPUT
    steps = {step.skill for step in cell.config.skills}
    after = [name.strip() for name in args.after.split(",") if name.strip()]
    for name in [*after, args.skill]:
        if name not in steps:
            print(
                f"error: {cell.path}: skill {name!r} is not a step of this cell ({sorted(steps)})",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT

    import dataclasses

    from executive.cell.open import open_cell
    from executive.cell.run import RunOptions, run_on_session
    from executive.cell.skills import CellSkills
    from skills.execution import ExecutionState

    seed = cell.config.seed if args.seed is None else args.seed
    with open_cell(cell, seed) as session:
        skills = CellSkills(cell, session.robot, session.perceive)
        try:
            parameters = skills.space(args.skill).parse(args.params) if args.params is not None else None
        except ParameterError as error:
            print(f"error: --params: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
        if after:
            # The skills before run as the cell's own tree does, with heuristic parameters and
            # no recovery (the chain runner of ``executive run`` and ``bench control``).
            by_name = {step.skill: step for step in cell.config.skills}
            prefix = dataclasses.replace(
                cell, config=cell.config.model_copy(update={"skills": [by_name[name] for name in after]})
            )
            report = run_on_session(prefix, session, seed, RunOptions(heuristic=True, recovery="none"))
            for step in report["steps"]:
                print(f"before: {step['skill']} {step['status']} {step['checks']}")
                if step["status"] != "succeeded":
                    print(f"error: --after {step['skill']} failed: {step['reason']}", file=sys.stderr)
                    return EXIT_TASK_FAILED
            skills = CellSkills(cell, session.robot, session.perceive)
        if parameters is None:
            parameters = skills.heuristic(args.skill)
        outcome = skills.execute(args.skill, parameters)
    print(
        f"{args.skill} on {cell.config.cell_id} seed {seed}: "
        + ", ".join(f"{k}={v:.4f}" for k, v in outcome.parameters.items())
    )
    print("key poses (grip site, world frame):")
    reached = {label for label, _ in outcome.reached}
    for pose in outcome.key_poses:
        position = ", ".join(f"{v:+.3f}" for v in pose.position_in_world_m)
        print(
            f"  {pose.label:<10} ({position})  gripper {pose.gripper.value:<5} {'reached' if pose.label in reached else 'not reached'}"
        )
    print(
        f"result: {outcome.state.value}"
        + (f" ({outcome.reason})" if outcome.reason else "")
        + f", {outcome.robot_time_s:.1f} s of robot time, {outcome.wall_time_s:.1f} s wall"
    )
    print(f"checks: {outcome.checks}")
    print("objects before -> after (position m, tilt deg):")
    for before, after_obj in zip(outcome.before.objects, outcome.after.objects):
        b = ", ".join(f"{v:+.3f}" for v in before.position_in_world_m)
        a = ", ".join(f"{v:+.3f}" for v in after_obj.position_in_world_m)
        print(f"  {before.name:<8} ({b}) {before.tilt_deg():5.1f} -> ({a}) {after_obj.tilt_deg():5.1f}")
    if args.report:
        write_json_atomically(
            args.report,
            {
                "cell": cell.config.cell_id,
                "seed": seed,
                "skill": args.skill,
                "after": after,
                "params": outcome.parameters,
                "key_poses": [
                    {
                        "label": pose.label,
                        "position_in_world_m": list(pose.position_in_world_m),
                        "quaternion_wxyz_in_world": list(pose.quaternion_wxyz_in_world),
                        "gripper": pose.gripper.value,
                    }
                    for pose in outcome.key_poses
                ],
                "result": {
                    "status": outcome.state.value,
                    "reason": outcome.reason,
                    "robot_time_s": outcome.robot_time_s,
                    "reached": outcome.reached,
                },
                "checks": outcome.checks,
                "objects_before": _pose_rows(outcome.before),
                "objects_after": _pose_rows(outcome.after),
            },
        )
        print(f"report written to {args.report}")
    return EXIT_SUCCESS if outcome.state is ExecutionState.SUCCEEDED else EXIT_TASK_FAILED
