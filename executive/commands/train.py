"""``executive train``: train a dynamics model on a collected dataset."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from executive.commands.common import (
    EXIT_BAD_INPUT,
    EXIT_SUCCESS,
    Output,
    claim_outputs,
    non_negative_int,
    positive_int,
    positive_seconds,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    from skills.registry import skill_names

    parser = subparsers.add_parser("train", help="train a dynamics model on a collected dataset")
    parser.add_argument("--skill", required=True, choices=skill_names(), help="the primitive the data is of")
    parser.add_argument(
        "--model",
        required=True,
        choices=["ours", "robocraft", "object"],
        help="the particle GNN, the RoboCraft baseline, or the object-level baseline",
    )
    parser.add_argument(
        "--data",
        type=Path,
        action="append",
        required=True,
        help="a dataset folder; give it again to train on several joined (each keeps its own split)",
    )
    parser.add_argument(
        "--out", type=Path, required=True, help="checkpoint path (.pt); figures go beside it as .json"
    )
    parser.add_argument(
        "--epochs", type=positive_int, default=200, help="passes over the training episodes, at most"
    )
    parser.add_argument("--seed", type=non_negative_int, default=0, help="the training's random seed")
    parser.add_argument(
        "--steps",
        "--max-steps",
        dest="steps",
        type=positive_int,
        default=3000,
        help="optimiser steps to train for (default 3000): the budget, the same on any machine",
    )
    parser.add_argument(
        "--time-budget-s", type=positive_seconds, help="also stop after this much wall time (default: none)"
    )
    parser.add_argument(
        "--patience",
        type=positive_int,
        help="also stop after this many epochs without a better validation loss",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the interrupted training of --out from its resume file (OUT.resume.pt)",
    )
    parser.add_argument(
        "--particle-layout",
        choices=["uniform", "corners", "corners_grid"],
        default="corners",
        help="an object's particles: its box's 8 corners (default), corners and a 3x3x3 interior "
        "grid, or a prefix of the recorded uniform samples",
    )
    parser.add_argument("--mass-feature", action="store_true", help="each object's mass is a node attribute")
    parser.add_argument(
        "--shuffle-mass",
        action="store_true",
        help="with --mass-feature: train on masses shuffled between objects (the control)",
    )
    parser.add_argument(
        "--max-episodes", type=positive_int, help="train on the first N training episodes only"
    )
    parser.add_argument("--hidden", type=positive_int, help="MLP width (default 96)")
    parser.add_argument(
        "--particles-per-object",
        type=positive_int,
        help="--particle-layout uniform: use a prefix of the recorded particles",
    )
    parser.add_argument(
        "--max-neighbours", type=positive_int, help="senders kept per receiver and relation (default 12)"
    )
    parser.add_argument(
        "--propagation-steps", type=positive_int, help="rounds of message passing (default 3)"
    )
    parser.add_argument(
        "--gripper-particles",
        type=positive_int,
        help="gripper particles per frame, a strided subset of the recorded 32 (default all)",
    )
    parser.add_argument(
        "--mode",
        choices=["rollout", "one_step"],
        default="rollout",
        help="train on rollouts through each episode's key poses (default) or on single transitions",
    )
    parser.add_argument(
        "--no-object-pooling", action="store_true", help="particle models: no per-object pooling (ablation)"
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """``executive train``: the checkpoint path checked first (exit 2), then the training."""
    if args.out.suffix == ".json":
        print(
            f"error: --out: {args.out}: give a checkpoint path (.pt); its figures go beside it as .json",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    if args.particles_per_object and args.particle_layout != "uniform":
        print("error: --particles-per-object applies to --particle-layout uniform only", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.shuffle_mass and not args.mass_feature:
        print("error: --shuffle-mass is the control of a --mass-feature model; give both", file=sys.stderr)
        return EXIT_BAD_INPUT
    claim = claim_outputs(
        Output("--out", args.out),
        Output("--out (its .json figures)", args.out.with_suffix(".json"), lock=False),
    )
    if claim is None:
        return EXIT_BAD_INPUT
    with claim:
        from models.dynamics.dataset import DatasetError, dataset_attributes

        try:
            # Another skill's dataset (or an unreadable one) is refused before any file is written.
            for folder in args.data:
                dataset_attributes(folder, skill=args.skill)
        except DatasetError as error:
            print(f"error: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    import os

    from executive.cell.report import atomic_output
    from models.dynamics.dataset import DatasetError
    from models.dynamics.training import TrainingError, resume_path, train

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
    overrides["particle_layout"] = args.particle_layout
    if args.mass_feature:
        overrides["mass_feature"] = True
    try:
        # Both files are written beside their paths and renamed there at the end: a failed or
        # interrupted training leaves the previous checkpoint (if any) as it was.
        with atomic_output(args.out) as temporary:
            figures_temporary = temporary.with_suffix(".json")
            try:
                figures = _train(train, args, temporary, overrides, resume_path(args.out))
                os.replace(figures_temporary, args.out.with_suffix(".json"))
            except BaseException:
                figures_temporary.unlink(missing_ok=True)
                raise
    except (DatasetError, TrainingError) as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(
        f"{args.model} {args.skill}: {figures['epochs']} epochs ({figures['steps']} steps) in {figures['train_time_s']} s, "
        f"best validation loss {figures['best_validation_loss']:.4f}; checkpoint {args.out}"
    )
    return EXIT_SUCCESS


def _train(train, args: argparse.Namespace, out, overrides: dict, resume_file: Path) -> dict:
    return train(
        args.data[0] if len(args.data) == 1 else args.data,
        skill=args.skill,
        kind=args.model,
        out=out,
        epochs=args.epochs,
        seed=args.seed,
        steps=args.steps,
        time_budget_s=args.time_budget_s,
        patience=args.patience,
        shuffle_mass=args.shuffle_mass,
        resume=args.resume,
        resume_file=resume_file,
        max_episodes=args.max_episodes,
        mode=args.mode,
        **overrides,
    )
