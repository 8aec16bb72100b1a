"""``executive eval-dynamics``: Table 1, the rollout errors of dynamics models on a dataset split."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from executive.commands.common import EXIT_BAD_INPUT, EXIT_SUCCESS, Output, claim_outputs, positive_int
from executive.config.loading import CHECKPOINT_DIR

DEFAULT_CHECKPOINT_DIR = CHECKPOINT_DIR
logger = logging.getLogger(__name__)


def register(subparsers: argparse._SubParsersAction) -> None:
    from skills.registry import skill_names

    parser = subparsers.add_parser("eval-dynamics", help="Table 1: rollout errors of dynamics models")
    parser.add_argument("--skill", required=True, choices=skill_names(), help="the primitive the data is of")
    parser.add_argument("--data", type=Path, required=True, help="a dataset folder (executive collect --out)")
    parser.add_argument(
        "--split", default="test", choices=["test", "validation", "train", "all"], help="the episodes scored"
    )
    parser.add_argument("--models", default="ours,robocraft,object", help="shipped checkpoints by name")
    parser.add_argument("checkpoints", nargs="*", help="checkpoint files (instead of --models)")
    parser.add_argument(
        "--report", type=Path, metavar="PATH", help="write the errors and paired bootstraps as JSON"
    )
    parser.add_argument("--json", type=Path, dest="report", help=argparse.SUPPRESS)  # the old name
    parser.add_argument("--figure", type=Path, help="PNG comparing predicted and true particles")
    parser.add_argument(
        "--figure-episodes", type=positive_int, default=3, help="episodes (rows) in the --figure"
    )
    parser.add_argument(
        "--record",
        type=Path,
        help="merge each checkpoint's mean test MSE into this JSON (models/checkpoints/test_errors.json "
        "is what the planner's trust margin reads)",
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """``executive eval-dynamics``: the outputs checked first (exit 2), then the evaluation."""
    if args.figure is not None and not _writable_image(args.figure):
        print(f"error: --figure: {args.figure}: give an image file name, e.g. figure.png", file=sys.stderr)
        return EXIT_BAD_INPUT
    claim = claim_outputs(
        Output("--report", args.report),
        Output("--figure", args.figure),
        # The record merges under its own lock (models.dynamics.test_errors): two
        # evaluations recording at once both land, so it is not claimed here.
        Output("--record", args.record, lock=False),
    )
    if claim is None:
        return EXIT_BAD_INPUT
    with claim:
        return _run(args)


def _writable_image(path: Path) -> bool:
    """Whether matplotlib writes an image format with ``path``'s extension (png, svg, pdf, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return path.suffix[1:].lower() in FigureCanvasBase.get_supported_filetypes()


def _run(args: argparse.Namespace) -> int:
    import numpy as np

    from executive.cell.report import atomic_output, write_json_atomically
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
        # Another skill's episodes would give a wrong error figure, which --record would
        # write where the planner's trust margin reads it: refused here, before any output.
        _, episodes, _ = load_dataset(
            args.data, None if args.split == "all" else args.split, skill=args.skill
        )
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
        logger.info("evaluated %s on %d episodes", name, len(episodes))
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
    if args.report:
        payload = {name: row for name, row in summary.items()}
        payload["paired_bootstrap"] = comparisons
        write_json_atomically(args.report, payload)
        print(f"report written to {args.report}")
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

        with atomic_output(args.figure) as temporary:
            prediction_figure(models, episodes[: args.figure_episodes], temporary)
        print(f"figure written to {args.figure}")
    return EXIT_SUCCESS
