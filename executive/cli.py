"""The ``executive`` command: one sub-command per verb.

Exit codes: 0 success, 1 the task failed or stopped, 2 bad input (a clear one-line message
per problem on stderr, never a traceback).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from executive.config.loading import CHECKPOINT_DIR, ConfigError, LoadedCell, load_cell

EXIT_SUCCESS, EXIT_TASK_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"must be within 0..{2**32 - 1}, got {value}")
    return value


def _positive_int(text: str) -> int:
    value = _non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _describe_object(cell: LoadedCell, choice: Any) -> str:
    return choice.catalog if choice.catalog is not None else "random_box"


def summarise(cell: LoadedCell) -> str:
    """A short human summary of a valid cell."""
    config = cell.config
    backend = config.backend
    backend_text = (
        f"sim ({backend.control_rate_hz:g} Hz)"
        if backend.kind == "sim"
        else f"zenoh {backend.endpoints} {backend.key_prefix}"
    )
    shelf = config.shelf
    objects = ", ".join(_describe_object(cell, choice) for choice in config.shelf_objects.objects)
    tilt = config.shelf_objects.tilt_deg
    cameras = ", ".join(f"{c.name} {c.resolution_px[0]}x{c.resolution_px[1]}" for c in config.cameras)
    lines = [
        f"{config.cell_id}: valid ({cell.path})",
        f"  backend     {backend_text}",
        f"  shelf       {shelf.width_m:g} m wide, {shelf.depth_m:g} m deep, walls {shelf.wall_height_m:g} m",
        f"  on shelf    {len(config.shelf_objects.objects)} objects: {objects}; tilt {tilt.min:g}-{tilt.max:g} deg",
        f"  to stow     {_describe_object(cell, config.table_item.object)}",
        f"  skills      {' -> '.join(step.skill for step in config.skills)}",
        f"  cameras     {cameras}",
        f"  success     tilt <= {config.success.max_tilt_deg:g} deg, in shelf within {config.success.in_shelf_margin_m:g} m",
        f"  planner     {config.planner.optimizer}, {config.planner.samples} samples, prior {config.planner.prior}, "
        f"trust margin {config.planner.trust_margin}, model {config.model.kind}"
        f"{' (compiled)' if config.model.compile else ''}"
        f"{f', second opinion {config.model.second_opinion}' if config.model.second_opinion else ''}"
        f"{f', {config.planner.workers} rollout workers' if config.planner.workers else ''}",
        f"  perception  {config.perception.source}; seed {config.seed}",
    ]
    return "\n".join(lines)


def _print_problems(error: ConfigError) -> None:
    for line in error.problems:
        print(f"error: {error.source}: {line}", file=sys.stderr)


def command_validate(args: argparse.Namespace) -> int:
    status = EXIT_SUCCESS
    for path in args.cells:
        try:
            cell = load_cell(path)
        except ConfigError as error:
            _print_problems(error)
            status = EXIT_BAD_INPUT
            continue
        print(summarise(cell))
    return status


def _object_table(report: dict[str, Any]) -> str:
    header = f"  {'object':<8} {'kind':<16} {'in shelf':>8} {'tilt deg':>9} {'goal mm':>8}  position m"
    rows = [header]
    for obj in report["objects"]:
        position = ", ".join(f"{v:+.3f}" for v in obj["position_m"])
        goal = "-" if obj["goal_error_mm"] is None else f"{obj['goal_error_mm']:.1f}"
        rows.append(
            f"  {obj['name']:<8} {obj['kind']:<16} {('yes' if obj['in_shelf'] else 'no'):>8} {obj['tilt_deg']:>9.1f} {goal:>8}  ({position})"
        )
    return "\n".join(rows)


def _step_table(report: dict[str, Any]) -> str:
    rows = [f"  {'step':<10} {'status':<11} {'attempts':>8}  fallbacks / parameters"]
    for step in report["steps"]:
        params = ", ".join(f"{k}={v:g}" for k, v in (step["params"] or {}).items())
        fallbacks = f"fallbacks {step['fallbacks']}; " if step["fallbacks"] else ""
        rows.append(f"  {step['skill']:<10} {step['status']:<11} {step['attempts']:>8}  {fallbacks}{params}")
    return "\n".join(rows)


def command_run(args: argparse.Namespace) -> int:
    import signal
    import threading

    import py_trees

    from executive.run_report import trials_report, write_json_atomically
    from executive.run_setup import UnsupportedCellError
    from executive.tree.compiler import compile_tree
    from executive.tree.runner import RunOptions, run_tree_trials
    from executive.tree.video import VideoError

    try:
        cell = load_cell(args.cell)
    except ConfigError as error:
        _print_problems(error)
        return EXIT_BAD_INPUT
    seed = cell.config.seed if args.seed is None else args.seed
    seeds = [seed + offset for offset in range(args.trials or 1)]
    mode = "heuristic" if args.heuristic else "planned"
    print(f"compiled tree ({mode}):")
    print(py_trees.display.ascii_tree(compile_tree(cell.config, mode=mode)))

    def show(report: dict[str, Any]) -> None:
        verdict = "SUCCESS" if report["success"] else "FAILED"
        print(f"{report['cell']} seed {report['seed']}: {verdict} ({report['duration_s']:.2f} s)")
        print(_step_table(report))
        print(_object_table(report))
        if report["operator_request"]:
            print(f"  operator request: {report['operator_request']}")
        for note in report["notes"]:
            print(f"  note: {note}")

    from executive.backends.sim.cell import SimulationError
    from executive.backends.sim.scene_sampling import SceneError

    stop_event = threading.Event()

    def request_stop(signum, frame) -> None:
        if stop_event.is_set():
            raise KeyboardInterrupt  # a second Ctrl-C: stop at once
        print("interrupt: halting the tree after this tick (Ctrl-C again to quit at once)", file=sys.stderr)
        stop_event.set()

    options = RunOptions(
        heuristic=args.heuristic,
        log_path=args.log,
        video_path=args.video,
        stop_event=stop_event,
        on_line=lambda line: print(line, flush=True),
        on_report=show,
    )
    previous_handler = signal.signal(signal.SIGINT, request_stop)
    try:
        reports = run_tree_trials(cell, seeds, options)
    except UnsupportedCellError as error:
        print(f"error: {cell.path}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SceneError as error:
        print(f"error: {cell.path}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except VideoError as error:
        print(f"error: --video: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SimulationError as error:
        print(f"error: {cell.path}: simulation: {error}", file=sys.stderr)
        return EXIT_TASK_FAILED
    finally:
        signal.signal(signal.SIGINT, previous_handler)
        from executive.tree.skill_leaves import wait_for_abandoned_plans

        if wait_for_abandoned_plans():  # else the process can abort at exit (exit 134)
            print("waited for an abandoned plan to reach its time limit", file=sys.stderr)
    if not reports:
        print("interrupted before the first run", file=sys.stderr)
        return EXIT_TASK_FAILED
    payload = trials_report(reports) if args.trials else reports[0]
    if args.trials:
        print(
            f"success rate: {payload['success_rate']:.2f} over {len(reports)} seeds ({seeds[0]}..{seeds[len(reports) - 1]})"
        )
    if args.report:
        write_json_atomically(args.report, payload)
        print(f"report written to {args.report}")
    if args.log:
        print(f"run log written to {args.log} (executive replay {args.log})")
    if args.video:
        print(f"video written to {args.video}")
    return EXIT_SUCCESS if all(report["success"] for report in reports) else EXIT_TASK_FAILED


def command_tree(args: argparse.Namespace) -> int:
    import shutil

    import py_trees

    from executive.tree.compiler import compile_tree

    try:
        cell = load_cell(args.cell)
    except ConfigError as error:
        _print_problems(error)
        return EXIT_BAD_INPUT
    root = compile_tree(cell.config, mode="heuristic" if args.heuristic else "planned")
    if args.format == "ascii":
        print(py_trees.display.ascii_tree(root), end="")
        return EXIT_SUCCESS
    try:
        import pydot  # noqa: F401 - py_trees' dot export needs it
    except ImportError:
        print("error: --format dot/png needs the pydot package, which is not installed", file=sys.stderr)
        return EXIT_BAD_INPUT
    graph = py_trees.display.dot_tree(root)
    if args.format == "dot":
        print(graph.to_string(), end="")
        return EXIT_SUCCESS
    if shutil.which("dot") is None:
        print(
            "error: --format png needs Graphviz's 'dot' program on PATH (not found); "
            "use --format dot and render it elsewhere",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    out = args.out or Path(f"{cell.config.cell_id}_tree.png")
    out.parent.mkdir(parents=True, exist_ok=True)
    graph.write_png(str(out))
    print(f"tree written to {out}")
    return EXIT_SUCCESS


def command_replay(args: argparse.Namespace) -> int:
    from executive.tree.run_log import LogError, format_record, read_log

    try:
        for record in read_log(args.log):
            if record["event"] == "start":
                print(
                    f"== {record['cell']} seed {record['seed']} ({record['mode']}), started {record['wall_clock']} =="
                )
                if args.tree:
                    print(record["tree"])
                continue
            for line in format_record(record, blackboard=args.blackboard):
                print(line)
    except LogError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_SUCCESS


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


def _load_supported_cell(path: Path) -> LoadedCell | None:
    """The validated cell this build can run, or None after printing why not (exit 2)."""
    from executive.run_setup import UnsupportedCellError, check_supported

    try:
        cell = load_cell(path)
        check_supported(cell)
    except ConfigError as error:
        _print_problems(error)
        return None
    except UnsupportedCellError as error:
        print(f"error: {path}: {error}", file=sys.stderr)
        return None
    return cell


def command_skill(args: argparse.Namespace) -> int:
    from executive.run_report import write_json_atomically
    from skills.parameter_spaces import ParameterError

    cell = _load_supported_cell(args.cell)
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

    from executive.backends.sim.cell import SimCell
    from executive.backends.sim.robot import SimRobot
    from executive.skill_runner import CellSkills
    from skills.execution import ExecutionState

    seed = cell.config.seed if args.seed is None else args.seed
    sim = SimCell(cell, seed)
    try:
        skills = CellSkills(cell, SimRobot(sim), sim.state)
        try:
            parameters = skills.space(args.skill).parse(args.params) if args.params else None
        except ParameterError as error:
            print(f"error: --params: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
        for name in after:
            outcome = skills.execute(name, skills.heuristic(name))
            print(f"before: {name} {outcome.state.value} {outcome.checks}")
            if outcome.state is not ExecutionState.SUCCEEDED:
                print(f"error: --after {name} failed: {outcome.reason}", file=sys.stderr)
                return EXIT_TASK_FAILED
        if parameters is None:
            parameters = skills.heuristic(args.skill)
        outcome = skills.execute(args.skill, parameters)
    finally:
        sim.close()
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


def command_collect(args: argparse.Namespace) -> int:
    import executive.backends.sim  # noqa: F401 - chooses headless rendering before mujoco loads
    from executive.collect import CollectionError, collect

    try:
        counts = collect(
            args.cell,
            skill=args.skill,
            episodes=args.episodes,
            workers=args.workers,
            seed=args.seed,
            out=args.out,
            particles_per_object=args.particles_per_object,
            near_heuristic_fraction=args.near_heuristic,
        )
    except CollectionError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(
        f"{args.skill}: {counts['recorded']} recorded, {counts['skipped']} skipped, "
        f"{counts['already_done']} already in {args.out}"
    )
    for reason, count in sorted(counts["reasons"].items(), key=lambda item: -item[1]):
        print(f"  skipped {count}: {reason}")
    return EXIT_SUCCESS


def command_demo_record(args: argparse.Namespace) -> int:
    from executive.demonstrations import RecordingError, record_demonstration, write_demonstration
    from skills.parameter_spaces import ParameterError, ParameterSpace

    cell = _load_supported_cell(args.cell)
    if cell is None:
        return EXIT_BAD_INPUT
    steps = {step.skill: step for step in cell.config.skills}
    chosen = [name for name in ("sweep", "push", "transport") if getattr(args, name) is not None]
    if not chosen:
        print(
            "error: give the parameters of at least one skill (--sweep, --push, --transport)", file=sys.stderr
        )
        return EXIT_BAD_INPUT
    parameters = {}
    for name in chosen:
        if name not in steps:
            print(f"error: {cell.path}: skill {name!r} is not a step of this cell", file=sys.stderr)
            return EXIT_BAD_INPUT
        try:
            parameters[name] = ParameterSpace.from_bounds(name, steps[name].bounds).parse(getattr(args, name))
        except ParameterError as error:
            print(f"error: --{name}: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
    seed = cell.config.seed if args.seed is None else args.seed
    try:
        demonstration = record_demonstration(cell, seed, parameters)
    except RecordingError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_TASK_FAILED
    command = "executive demo record " + " ".join(
        [str(args.cell), f"--seed {seed}"]
        + [f'--{name} "{getattr(args, name)}"' for name in chosen]
        + [f"--out {args.out}"]
    )
    try:
        relative = cell.path.resolve().relative_to(Path(__file__).resolve().parents[1] / "cell_configs")
    except ValueError:
        relative = cell.path
    write_demonstration(args.out, demonstration, cell=str(relative), command=command)
    print(f"demonstration of {', '.join(chosen)} on {cell.config.cell_id} seed {seed}: {args.out}")
    return EXIT_SUCCESS


def command_bench_control(args: argparse.Namespace) -> int:
    from executive.bench_control import METHODS, markdown, run_control, summarise
    from executive.run_setup import UnsupportedCellError

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        print(f"error: --methods: unknown {unknown} (expected some of {', '.join(METHODS)})", file=sys.stderr)
        return EXIT_BAD_INPUT
    chain = tuple(s.strip() for s in args.skills.split(",")) if args.skills else None
    if chain is not None and chain not in (("push", "transport"), ("sweep", "push", "transport")):
        print(
            "error: --skills: the shipped demonstrations cover push,transport and sweep,push,transport",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    cells = []
    for path in args.cells:
        try:
            cell = load_cell(path)
        except ConfigError as error:
            _print_problems(error)
            return EXIT_BAD_INPUT
        if args.second_opinion != "cell":
            model = cell.config.model.model_copy(
                update={"second_opinion": None if args.second_opinion == "none" else args.second_opinion}
            )
            cell = dataclasses.replace(cell, config=cell.config.model_copy(update={"model": model}))
        cells.append(cell)
    results = []
    from executive.run_setup import start_pool

    workers = args.workers if args.workers is not None else max(cell.config.planner.workers for cell in cells)
    pool = start_pool(cells[0], workers) if any(method != "heuristic" for method in methods) else None
    try:
        for method in methods:
            trials = args.oracle_trials if method == "oracle" and args.oracle_trials else args.trials
            seeds = {cell.config.cell_id: list(range(args.seed, args.seed + trials)) for cell in cells}
            results += run_control(
                cells,
                [method],
                seeds,
                skills_override=chain,
                budget_scale=args.budget_scale,
                oracle_candidates=args.oracle_candidates,
                prior=None if args.prior == "cell" else args.prior,
                pool=pool,
                progress=lambda line: print(line, flush=True),
            )
    except UnsupportedCellError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        if pool is not None:
            pool.close()
    table = summarise(results)
    print(markdown(table))
    if args.json:
        from executive.run_report import write_json_atomically

        write_json_atomically(args.json, {"skills": list(chain) if chain else None, "rows": table})
        print(f"written to {args.json}")
    return EXIT_SUCCESS


DEFAULT_CHECKPOINT_DIR = CHECKPOINT_DIR


def command_train(args: argparse.Namespace) -> int:
    from models.dynamics.dataset import DatasetError
    from models.dynamics.training import TrainingError, train

    overrides = {
        key: value
        for key, value in (
            ("hidden", args.hidden),
            ("particles_per_object", args.particles_per_object),
            ("max_neighbours", args.max_neighbours),
            ("propagation_steps", args.propagation_steps),
            ("gripper_particles", args.gripper_particles),
        )
        if value
    }
    if args.no_object_pooling:
        overrides["object_pooling"] = False
    try:
        figures = train(
            args.data,
            skill=args.skill,
            kind=args.model,
            out=args.out,
            epochs=args.epochs,
            seed=args.seed,
            time_budget_s=args.time_budget_s,
            max_steps=args.max_steps,
            max_episodes=args.max_episodes,
            mode=args.mode,
            **overrides,
        )
    except (DatasetError, TrainingError) as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(
        f"{args.model} {args.skill}: {figures['epochs']} epochs ({figures['steps']} steps) in {figures['train_time_s']} s, "
        f"best validation loss {figures['best_validation_loss']:.4f}; checkpoint {args.out}"
    )
    return EXIT_SUCCESS


def command_eval_dynamics(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from models.dynamics.dataset import DatasetError, load_dataset
    from models.dynamics.evaluation import episode_errors, paired_bootstrap, static_errors, summarise
    from models.dynamics.training import TrainingError, load_model

    if args.checkpoints:
        stems = [Path(path).stem for path in args.checkpoints]
        checkpoints = {
            (f"{Path(path).parent.name}/{stem}" if stems.count(stem) > 1 else stem): Path(path)
            for path, stem in zip(args.checkpoints, stems)
        }
    else:
        names = args.models.split(",")
        checkpoints = {name: DEFAULT_CHECKPOINT_DIR / f"{args.skill}_{name}.pt" for name in names}
    try:
        _, episodes, _ = load_dataset(args.data, None if args.split == "all" else args.split)
        # NB: not the recorded test error: this measures it (and must, for a retrained model).
        models = {name: load_model(path, test_error=False) for name, path in checkpoints.items()}
    except (DatasetError, TrainingError) as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not episodes:
        print(f"error: {args.data}: no {args.split} episodes", file=sys.stderr)
        return EXIT_BAD_INPUT
    errors = {"static (no motion)": [static_errors(episode) for episode in episodes]}
    for name, model in models.items():
        errors[name] = [episode_errors(model, episode) for episode in episodes]
        print(f"evaluated {name} on {len(episodes)} episodes", file=sys.stderr)
    summary = {name: summarise(values) for name, values in errors.items()}
    print(
        f'| {args.skill} | MSE mm^2 | MSE / 1000 (the paper\'s "MSE (mm)" column) | EMD mm | CD mm | episodes |'
    )
    print("|---|---|---|---|---|---|")
    for name, row in summary.items():
        mse, emd, cd = row["mse_mm2"], row["emd_mm"], row["cd_mm"]
        print(
            f"| {name} | {mse['mean']:.2f} ± {mse['std']:.2f} | {mse['mean'] / 1000:.4f} ± {mse['std'] / 1000:.4f} | "
            f"{emd['mean']:.2f} ± {emd['std']:.2f} | {cd['mean']:.2f} ± {cd['std']:.2f} | {row['episodes']} |"
        )
    names = list(models)
    comparisons = {}
    for first in names:
        for second in names:
            if first < second:
                a = np.array([e.mse_mm2 for e in errors[first]])
                b = np.array([e.mse_mm2 for e in errors[second]])
                mean, low, high = paired_bootstrap(a, b)
                comparisons[f"{first} - {second}"] = {"mse_mm2_difference": mean, "ci95": [low, high]}
                print(
                    f"paired MSE difference {first} - {second}: {mean:.2f} mm^2, 95% CI [{low:.2f}, {high:.2f}]"
                )
    if args.json:
        payload = {name: row for name, row in summary.items()}
        payload["paired_bootstrap"] = comparisons
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(payload, indent=2) + "\n")
    if args.record:
        from models.dynamics.test_errors import record_test_errors

        record_test_errors(
            args.record,
            {str(path): summary[name]["mse_mm2"]["mean"] for name, path in checkpoints.items()},
            data=str(args.data),
            split=args.split,
            episodes=len(episodes),
        )
        print(f"test errors recorded in {args.record}")
    if args.figure:
        from models.dynamics.figures import prediction_figure

        prediction_figure(models, episodes[: args.figure_episodes], args.figure)
        print(f"figure written to {args.figure}")
    return EXIT_SUCCESS


def command_perceive(args: argparse.Namespace) -> int:
    from executive.perceive import command_perceive as perceive

    try:
        cell = load_cell(args.cell)
    except ConfigError as error:
        _print_problems(error)
        return EXIT_BAD_INPUT
    return perceive(cell, args.seed, args.save_images, args.json, args.db)


def command_build_db(args: argparse.Namespace) -> int:
    from executive.perceive import command_build_database

    try:
        cell = load_cell(args.cell)
    except ConfigError as error:
        _print_problems(error)
        return EXIT_BAD_INPUT
    return command_build_database(cell, args.out, " ".join(["executive", *sys.argv[1:]]))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="executive", description="Behavior-tree task executive for robotic shelf stowing."
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    validate = commands.add_parser("validate", help="check cell files and summarise them")
    validate.add_argument("cells", nargs="+", type=Path, metavar="CELL.yaml")
    validate.set_defaults(handler=command_validate)

    run = commands.add_parser("run", help="run a cell and report the outcome")
    run.add_argument("cell", type=Path, metavar="CELL.yaml")
    run.add_argument("--seed", type=_non_negative_int, help="scene seed (default: the cell's seed)")
    run.add_argument(
        "--trials", type=_positive_int, help="run seeds SEED..SEED+N-1 and report the success rate"
    )
    run.add_argument("--report", type=Path, help="write the run report as JSON")
    run.add_argument("--heuristic", action="store_true", help="run the skills with heuristic parameters")
    run.add_argument(
        "--log", type=Path, metavar="PATH", help="write the run log (JSON lines) for executive replay"
    )
    run.add_argument("--video", type=Path, metavar="PATH", help="write an MP4 of the side camera")
    run.set_defaults(handler=command_run)

    tree = commands.add_parser("tree", help="show the behavior tree a cell compiles to, without running it")
    tree.add_argument("cell", type=Path, metavar="CELL.yaml")
    tree.add_argument("--format", choices=["ascii", "dot", "png"], default="ascii")
    tree.add_argument("--heuristic", action="store_true", help="the tree of a --heuristic run")
    tree.add_argument("--out", type=Path, help="png file (default: CELL_ID_tree.png)")
    tree.set_defaults(handler=command_tree)

    replay = commands.add_parser("replay", help="print a run log (executive run --log) tick by tick")
    replay.add_argument("log", type=Path, metavar="LOG")
    replay.add_argument("--blackboard", action="store_true", help="also print each blackboard write")
    replay.add_argument("--tree", action="store_true", help="also print the compiled tree")
    replay.set_defaults(handler=command_replay)

    skill = commands.add_parser("skill", help="run one primitive and show its key poses and effect")
    skill.add_argument("cell", type=Path, metavar="CELL.yaml")
    skill.add_argument("--skill", required=True, choices=["sweep", "push", "transport"])
    chosen = skill.add_mutually_exclusive_group(required=True)
    chosen.add_argument("--params", help="physical parameters, e.g. x_m=0,y_m=-0.15,d_m=0.08")
    chosen.add_argument("--heuristic", action="store_true", help="heuristic parameters")
    skill.add_argument(
        "--after", default="", help="skills to run first with heuristic parameters, e.g. sweep,push"
    )
    skill.add_argument("--seed", type=_non_negative_int, help="scene seed (default: the cell's seed)")
    skill.add_argument("--report", type=Path, help="write key poses, result and object poses as JSON")
    skill.set_defaults(handler=command_skill)

    collect = commands.add_parser("collect", help="collect dynamics data (random cells and skill parameters)")
    collect.add_argument(
        "--cell", type=Path, default=Path("cell_configs/collection.yaml"), help="a collection cell"
    )
    collect.add_argument("--skill", required=True, choices=["sweep", "push", "transport"])
    collect.add_argument("--episodes", type=_positive_int, default=300)
    collect.add_argument("--workers", type=_positive_int, default=2)
    collect.add_argument("--seed", type=_non_negative_int, default=0)
    collect.add_argument("--particles-per-object", type=_positive_int, default=64)
    collect.add_argument(
        "--near-heuristic",
        type=float,
        default=0.0,
        metavar="FRACTION",
        help="share of episodes whose parameters are the heuristic's plus noise (default 0: all uniform)",
    )
    collect.add_argument("--out", type=Path, required=True, help="dataset folder (resumed if it exists)")
    collect.set_defaults(handler=command_collect)

    bench = commands.add_parser("bench", help="evaluation benchmarks")
    bench_commands = bench.add_subparsers(dest="bench_command", required=True)
    control = bench_commands.add_parser(
        "control", help="Tables 2 and 3 in simulation: whole skill chains per method"
    )
    control.add_argument("cells", type=Path, nargs="+")
    control.add_argument("--trials", type=_positive_int, default=20, help="seeds per cell (from --seed)")
    control.add_argument("--seed", type=_non_negative_int, default=0)
    control.add_argument("--methods", default="ours,robocraft,heuristic,oracle")
    control.add_argument("--oracle-trials", type=_positive_int, help="fewer seeds for the (slow) oracle")
    control.add_argument(
        "--oracle-candidates", type=_positive_int, default=32, help="GNN-best candidates re-scored in sim"
    )
    control.add_argument("--skills", help="skill set, e.g. push,transport (default: the cell's)")
    control.add_argument(
        "--budget-scale", type=float, default=1.0, help="multiplies the cell's planner samples"
    )
    control.add_argument(
        "--prior",
        choices=["cell", "heuristic", "none"],
        default="cell",
        help="the planner's search prior: the cell's planner.prior (default), or override it",
    )
    control.add_argument(
        "--second-opinion",
        default="cell",
        metavar="KIND",
        help="the cell's model.second_opinion (default 'cell'), 'none', or a checkpoint kind (ours_p16)",
    )
    control.add_argument(
        "--workers",
        type=_non_negative_int,
        help="rollout worker processes for the planned methods (default: the cells' planner.workers; 0: none)",
    )
    control.add_argument("--json", type=Path)
    control.set_defaults(handler=command_bench_control)

    demo = commands.add_parser("demo", help="record demonstrations")
    demo_commands = demo.add_subparsers(dest="demo_command", required=True)
    record = demo_commands.add_parser(
        "record", help="execute skills with explicit parameters and save the keyframes as a demonstration"
    )
    record.add_argument("cell", type=Path)
    record.add_argument("--seed", type=_non_negative_int, help="scene seed (default: the cell's)")
    for name in ("sweep", "push", "transport"):
        record.add_argument(f"--{name}", metavar="NAME=VALUE,...", help=f"{name} parameters (physical units)")
    record.add_argument("--out", type=Path, required=True, help="demonstration file (.yaml)")
    record.set_defaults(handler=command_demo_record)

    train = commands.add_parser("train", help="train a dynamics model on a collected dataset")
    train.add_argument("--skill", required=True, choices=["sweep", "push", "transport"])
    train.add_argument("--model", required=True, choices=["ours", "robocraft", "object"])
    train.add_argument("--data", type=Path, required=True)
    train.add_argument(
        "--out", type=Path, required=True, help="checkpoint path (.pt); figures go beside it as .json"
    )
    train.add_argument("--epochs", type=_positive_int, default=200)
    train.add_argument("--seed", type=_non_negative_int, default=0)
    train.add_argument("--time-budget-s", type=float, default=1800.0)
    train.add_argument("--max-steps", type=_positive_int, help="stop after this many optimiser steps")
    train.add_argument(
        "--max-episodes", type=_positive_int, help="train on the first N training episodes only"
    )
    train.add_argument("--hidden", type=_positive_int, help="MLP width (default 96)")
    train.add_argument(
        "--particles-per-object", type=_positive_int, help="use a prefix of the recorded particles"
    )
    train.add_argument(
        "--max-neighbours", type=_positive_int, help="senders kept per receiver and relation (default 12)"
    )
    train.add_argument(
        "--propagation-steps", type=_positive_int, help="rounds of message passing (default 3)"
    )
    train.add_argument(
        "--gripper-particles",
        type=_positive_int,
        help="gripper particles per frame, a strided subset of the recorded 32 (default all)",
    )
    train.add_argument(
        "--mode",
        choices=["rollout", "one_step"],
        default="rollout",
        help="train on rollouts through each episode's key poses (default) or on single transitions",
    )
    train.add_argument(
        "--no-object-pooling", action="store_true", help="particle models: no per-object pooling (ablation)"
    )
    train.set_defaults(handler=command_train)

    evaluate = commands.add_parser("eval-dynamics", help="Table 1: rollout errors of dynamics models")
    evaluate.add_argument("--skill", required=True, choices=["sweep", "push", "transport"])
    evaluate.add_argument("--data", type=Path, required=True)
    evaluate.add_argument("--split", default="test", choices=["test", "validation", "train", "all"])
    evaluate.add_argument("--models", default="ours,robocraft,object", help="shipped checkpoints by name")
    evaluate.add_argument("checkpoints", nargs="*", help="checkpoint files (instead of --models)")
    evaluate.add_argument("--json", type=Path)
    evaluate.add_argument("--figure", type=Path, help="PNG comparing predicted and true particles")
    evaluate.add_argument("--figure-episodes", type=_positive_int, default=3)
    evaluate.add_argument(
        "--record",
        type=Path,
        help="merge each checkpoint's mean test MSE into this JSON (models/checkpoints/test_errors.json "
        "is what the planner's trust margin reads)",
    )
    evaluate.set_defaults(handler=command_eval_dynamics)

    perception = commands.add_parser("perception", help="the vision pipeline's object database")
    perception_commands = perception.add_subparsers(
        dest="perception_command", required=True, metavar="COMMAND"
    )
    build_db = perception_commands.add_parser(
        "build-db", help="render reference images of the cell's objects"
    )
    build_db.add_argument("cell", type=Path, metavar="CELL.yaml")
    build_db.add_argument("--out", type=Path, default=Path("build/perception_db"), help="database folder")
    build_db.set_defaults(handler=command_build_db)

    perceive = commands.add_parser("perceive", help="estimate object poses from both cameras vs ground truth")
    perceive.add_argument("cell", type=Path, metavar="CELL.yaml")
    perceive.add_argument("--seed", type=_non_negative_int, help="scene seed (default: the cell's seed)")
    perceive.add_argument("--save-images", type=Path, metavar="DIR", help="write annotated camera images")
    perceive.add_argument("--json", type=Path, metavar="PATH", help="write the per-object report as JSON")
    perceive.add_argument(
        "--db",
        type=Path,
        default=Path("build/perception_db"),
        help="object database (missing entries are rendered)",
    )
    perceive.set_defaults(handler=command_perceive)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``executive`` console command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_TASK_FAILED
    except BrokenPipeError:
        # Output piped into e.g. `head`: stop quietly, as Unix tools do.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_SUCCESS


if __name__ == "__main__":
    sys.exit(main())
