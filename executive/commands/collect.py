"""``executive collect``: collect dynamics data from random cells and skill parameters."""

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
)


def register(subparsers: argparse._SubParsersAction) -> None:
    from skills.registry import skill_names

    parser = subparsers.add_parser(
        "collect", help="collect dynamics data (random cells and skill parameters)"
    )
    parser.add_argument(
        "--cell", type=Path, default=Path("cell_configs/collection.yaml"), help="a collection cell"
    )
    parser.add_argument("--skill", required=True, choices=skill_names(), help="the primitive executed")
    parser.add_argument("--episodes", type=positive_int, default=300, help="episodes to record in all")
    parser.add_argument("--workers", type=positive_int, default=2, help="simulator processes")
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="seed of the cells and parameters drawn"
    )
    parser.add_argument(
        "--particles-per-object",
        type=positive_int,
        default=64,
        help="points recorded per object, uniform in its volume",
    )
    parser.add_argument(
        "--near-heuristic",
        type=float,
        default=0.0,
        metavar="FRACTION",
        help="share of episodes whose parameters are the heuristic's plus noise (default 0: all uniform)",
    )
    parser.add_argument(
        "--near-spread",
        choices=["band", "wide"],
        default="band",
        help="how far from the heuristic: band (std 5 mm, 1.25 deg; default) or wide (15%% of each bound)",
    )
    parser.add_argument("--out", type=Path, required=True, help="dataset folder (resumed if it exists)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    # A folder (resumed if it exists), checked before the simulator starts.
    if claim_outputs(Output("--out", args.out, directory=True)) is None:
        return EXIT_BAD_INPUT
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
            near_heuristic_spread=args.near_spread,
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
