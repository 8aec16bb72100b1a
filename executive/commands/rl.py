"""``executive rl train``, ``protocol`` and ``eval``: the model-free RL baselines of Table 2.

``train`` trains one method (sac, ppo, param_ppo) on one cell under a budget of environment
steps, with checkpoints, logs and a provenance file (:mod:`executive.rl.training`);
``protocol`` runs the shipped policies' training, a learning-rate sweep and the best at full
budget, and ships it (:mod:`executive.rl.protocol`); ``eval`` scores a trained policy on
evaluation seeds (:mod:`executive.rl.evaluation`). Both need the
optional ``rl`` extra; without it they exit 2 with one line saying how to install it.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from executive.commands.common import (
    EXIT_BAD_INPUT,
    EXIT_SUCCESS,
    Output,
    claim_outputs,
    load_supported_cell,
    positive_int,
)
from executive.rl.methods import METHOD_NAMES, METHODS
from executive.rl.seeds import EVALUATION_SEEDS, TRAINING_SEEDS, SeedError, describe


def _learning_rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must lie between 0 and 1, got {text!r}")
    return value


def _whole_number(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def register(subparsers: argparse._SubParsersAction) -> None:
    rl = subparsers.add_parser(
        "rl", help="model-free RL baselines (SAC, PPO, parameterised PPO): train, protocol, eval"
    )
    commands = rl.add_subparsers(dest="rl_command", required=True, metavar="COMMAND")

    train = commands.add_parser(
        "train", help="train one baseline on one cell (checkpoints, logs, provenance)"
    )
    train.add_argument("--method", required=True, choices=METHOD_NAMES)
    train.add_argument("--cell", required=True, type=Path, metavar="CELL.yaml")
    train.add_argument("--out", required=True, type=Path, help="output folder (policy, logs, checkpoints)")
    budgets = ", ".join(f"{name} {method.default_steps:,}" for name, method in METHODS.items())
    train.add_argument(
        "--steps",
        type=positive_int,
        help=f"budget of environment steps (control steps, or primitive executions); default: {budgets}",
    )
    train.add_argument(
        "--seed",
        type=_whole_number,
        default=TRAINING_SEEDS.start,
        help=f"training seed, {describe(TRAINING_SEEDS)} (default {TRAINING_SEEDS.start})",
    )
    train.add_argument(
        "--envs", type=positive_int, default=2, help="environment processes (default 2: one per core)"
    )
    train.add_argument("--learning-rate", type=_learning_rate, help="constant learning rate (default 3e-4)")
    train.add_argument(
        "--resume", action="store_true", help="continue the run in --out from its latest checkpoint"
    )
    train.add_argument(
        "--checkpoint-every",
        type=positive_int,
        help="environment steps between checkpoints (default: the method's)",
    )
    train.add_argument(
        "--rollout-steps", type=positive_int, help="PPO: steps per environment per update (n_steps)"
    )
    train.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="a progress bar (default: when stderr is a terminal)",
    )
    train.set_defaults(handler=run_train)

    protocol = commands.add_parser(
        "protocol",
        help="the shipped policies' training: a learning-rate sweep at a quarter budget, the best at full budget",
    )
    protocol.add_argument("--cell", required=True, type=Path, metavar="CELL.yaml")
    protocol.add_argument(
        "--method",
        action="append",
        choices=METHOD_NAMES,
        help="a method (repeatable; default: all of them)",
    )
    protocol.add_argument(
        "--work", type=Path, default=Path("build/rl"), help="the runs' folder (default build/rl)"
    )
    protocol.add_argument(
        "--ship",
        type=Path,
        default=Path("models/policies"),
        help="where the chosen policies go, CELL_ID/METHOD (default models/policies)",
    )
    protocol.add_argument(
        "--envs", type=positive_int, default=2, help="environment processes (default 2: one per core)"
    )
    protocol.set_defaults(handler=run_protocol_command)

    evaluate = commands.add_parser("eval", help="score a trained policy on evaluation seeds")
    evaluate.add_argument(
        "--policy", required=True, type=Path, help="a folder written by rl train (or a checkpoint in it)"
    )
    evaluate.add_argument("--cell", required=True, type=Path, metavar="CELL.yaml")
    evaluate.add_argument(
        "--seeds",
        default=describe(EVALUATION_SEEDS),
        help=f"scene seeds within {describe(EVALUATION_SEEDS)}, e.g. 0-19 or 0,3",
    )
    evaluate.add_argument(
        "--report", type=Path, metavar="PATH", help="write the per-seed results and the summary as JSON"
    )
    evaluate.add_argument("--json", type=Path, dest="report", help=argparse.SUPPRESS)  # the old name
    evaluate.set_defaults(handler=run_eval)


def _error(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _simulator_cell(path: Path):
    """The cell, or None after printing why it cannot be used (one line per problem)."""
    cell = load_supported_cell(path)
    if cell is not None and cell.config.backend.kind != "sim":
        print(
            f"error: {path}: backend.kind: the RL environments run on the simulator; they need 'sim' "
            f"(got {cell.config.backend.kind!r})",
            file=sys.stderr,
        )
        return None
    return cell


def _envs_problem(envs: int) -> str | None:
    """Why ``--envs`` cannot be used on this machine (one line), or None."""
    cpus = os.cpu_count() or 1
    if envs > cpus:
        return f"--envs: {envs} environment processes on {cpus} cores; give at most {cpus}"
    return None


def _trainable_cell(path: Path):
    """The simulator cell, with the ``rl`` extra installed; or None after printing why not."""
    cell = _simulator_cell(path)
    if cell is None:
        return None
    missing = _extra_missing()
    if missing:
        _error(missing)
        return None
    return cell


def _extra_missing() -> str | None:
    from executive.rl.dependencies import MissingExtraError, check_installed

    try:
        check_installed()
    except MissingExtraError as error:
        return f"executive rl: {error}"
    return None


def run_train(args: argparse.Namespace) -> int:
    """``executive rl train``: every input checked first (exit 2), then the training."""
    if args.seed not in TRAINING_SEEDS:
        return _error(f"--seed: training seeds lie in {describe(TRAINING_SEEDS)} (got {args.seed})")
    if (problem := _envs_problem(args.envs)) is not None:
        return _error(problem)
    if args.rollout_steps is not None and METHODS[args.method].algorithm != "PPO":
        return _error(f"--rollout-steps applies to PPO methods (ppo, param_ppo), not {args.method}")
    cell = _trainable_cell(args.cell)
    if cell is None:
        return EXIT_BAD_INPUT
    claim = claim_outputs(
        Output("--out", args.out, directory=True, lock=False),
        Output("--out (its policy)", args.out / "policy.zip"),
    )
    if claim is None:
        return EXIT_BAD_INPUT
    from executive.backends.session import SceneError, SimulationError, UnsupportedCellError
    from executive.rl.training import TrainingError, TrainingRequest, train

    method = METHODS[args.method]
    request = TrainingRequest(
        method=args.method,
        cell_path=args.cell,
        out=args.out,
        steps=args.steps or method.default_steps,
        seed=args.seed,
        envs=args.envs,
        learning_rate=args.learning_rate,
        resume=args.resume,
        checkpoint_every_steps=args.checkpoint_every,
        rollout_steps=args.rollout_steps,
        progress_bar=sys.stderr.isatty() if args.progress is None else args.progress,
        command=" ".join(["executive", *sys.argv[1:]]),
    )
    with claim:
        try:
            summary = train(request)
        except (TrainingError, UnsupportedCellError) as error:
            return _error(str(error))
        except (SceneError, SimulationError) as error:
            return _error(f"{args.cell}: {error}")
    print(
        f"saved {args.out / 'policy.zip'}: {summary.env_steps} environment steps in all "
        f"({summary.segment_steps} now, {summary.segment_wall_time_s:.0f} s; {summary.wall_time_s:.0f} s in all)"
    )
    return EXIT_SUCCESS


def run_protocol_command(args: argparse.Namespace) -> int:
    """``executive rl protocol``: the cell checked first (exit 2), then each method in turn."""
    if (problem := _envs_problem(args.envs)) is not None:
        return _error(problem)
    cell = _trainable_cell(args.cell)
    if cell is None:
        return EXIT_BAD_INPUT
    from executive.backends.session import SceneError, SimulationError, UnsupportedCellError
    from executive.rl.protocol import run_protocol
    from executive.rl.training import TrainingError

    for method in args.method or METHOD_NAMES:
        try:
            run_protocol(method, args.cell, cell.config.cell_id, args.work, args.ship, envs=args.envs)
        except (TrainingError, UnsupportedCellError) as error:
            return _error(str(error))
        except (SceneError, SimulationError) as error:
            return _error(f"{args.cell}: {error}")
    return EXIT_SUCCESS


def run_eval(args: argparse.Namespace) -> int:
    """``executive rl eval``: the seeds, cell, policy and output checked first (exit 2)."""
    from executive.rl.seeds import parse_evaluation_seeds

    try:
        seeds = parse_evaluation_seeds(args.seeds)
    except SeedError as error:
        return _error(f"--seeds: {error}")
    cell = _simulator_cell(args.cell)
    if cell is None:
        return EXIT_BAD_INPUT
    if not args.policy.is_dir():
        return _error(f"--policy: {args.policy} is not a folder written by executive rl train")
    missing = _extra_missing()
    if missing:
        return _error(missing)
    claim = claim_outputs(Output("--report", args.report))
    if claim is None:
        return EXIT_BAD_INPUT
    from executive.backends.session import SceneError, SimulationError, UnsupportedCellError
    from executive.rl.evaluation import evaluate, load_policy, report, summarise
    from executive.rl.training import TrainingError

    with claim:
        try:
            policy = load_policy(args.policy)
            results = evaluate(policy, args.cell, seeds)
        except (TrainingError, UnsupportedCellError) as error:
            return _error(f"--policy: {error}" if isinstance(error, TrainingError) else str(error))
        except (SceneError, SimulationError) as error:
            return _error(f"{args.cell}: {error}")
        summary = summarise(results)
        print(
            f"{policy.provenance['cell_id']} {policy.provenance['method']} over {summary['episodes']} seeds: "
            f"MSE {summary['mse_mm2']['mean']:.0f} ± {summary['mse_mm2']['std']:.0f} mm^2 "
            f"({summary['mse_1000_mm2']['mean']:.3f} x 10^3 mm^2), "
            f"EMD {summary['emd_mm']['mean']:.1f} ± {summary['emd_mm']['std']:.1f} mm, "
            f"CD {summary['cd_mm']['mean']:.1f} ± {summary['cd_mm']['std']:.1f} mm, "
            f"success {summary['success_rate']:.2f}, item stowed {summary['item_stowed_rate']:.2f}"
        )
        if args.report is not None:
            from executive.cell.report import write_json_atomically

            write_json_atomically(args.report, report(policy, args.cell, results))
            print(f"report written to {args.report}")
    return EXIT_SUCCESS
