"""``executive bench control``: Tables 2 and 3 in simulation, whole skill chains per method."""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
from pathlib import Path

from executive.commands.common import (
    EXIT_BAD_INPUT,
    EXIT_SUCCESS,
    Output,
    claim_outputs,
    non_negative_int,
    positive_int,
    print_problems,
)
from executive.config.loading import ConfigError, load_cell


def register(subparsers: argparse._SubParsersAction) -> None:
    bench = subparsers.add_parser("bench", help="evaluation benchmarks")
    bench_commands = bench.add_subparsers(dest="bench_command", required=True)
    control = bench_commands.add_parser(
        "control", help="Tables 2 and 3 in simulation: whole skill chains per method"
    )
    control.add_argument("cells", type=Path, nargs="+", metavar="CELL.yaml", help="simulator cells")
    control.add_argument("--trials", type=positive_int, default=20, help="seeds per cell (from --seed)")
    control.add_argument("--seed", type=non_negative_int, default=0, help="the first scene seed")
    control.add_argument(
        "--methods",
        default="ours,robocraft,heuristic,oracle",
        help="comma-separated methods to compare: ours, ours_rs, robocraft, object, heuristic, oracle, sac, ppo, param_ppo",
    )
    control.add_argument("--oracle-trials", type=positive_int, help="fewer seeds for the (slow) oracle")
    control.add_argument(
        "--oracle-candidates", type=positive_int, default=32, help="GNN-best candidates re-scored in sim"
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
        "--cost",
        choices=["cell", "keyframe", "success"],
        default="cell",
        help="what the plans minimise: the cell's planner.cost (default), or override it",
    )
    control.add_argument(
        "--ensemble",
        default="cell",
        metavar="KINDS",
        help="the cell's model.ensemble (default 'cell'), 'none', or comma-separated checkpoint kinds (ours_e1,ours_e2)",
    )
    control.add_argument(
        "--workers",
        type=non_negative_int,
        help="rollout worker processes for the planned methods (default: the cells' planner.workers; 0: none)",
    )
    control.add_argument(
        "--policies",
        type=Path,
        default=Path("models/policies"),
        metavar="DIR",
        help="the RL methods' trained policies, one folder per cell and method: DIR/CELL_ID/METHOD",
    )
    control.add_argument(
        "--report", type=Path, metavar="PATH", help="write the table and every trial as JSON"
    )
    control.add_argument("--json", type=Path, dest="report", help=argparse.SUPPRESS)  # the old name
    control.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """``executive bench control``: the output checked first (exit 2), then the benchmark."""
    claim = claim_outputs(Output("--report", args.report))
    if claim is None:
        return EXIT_BAD_INPUT
    with claim:
        return _bench(args)


def _with_section(cell, section: str, **update):
    """``cell`` with fields of its config's ``section`` (``model``, ``planner``) replaced."""
    changed = getattr(cell.config, section).model_copy(update=update)
    return dataclasses.replace(cell, config=cell.config.model_copy(update={section: changed}))


def _bench(args: argparse.Namespace) -> int:
    from executive.cell.control_benchmark import (
        METHODS,
        RL_METHODS,
        markdown,
        run_control,
        summarise,
        table2_markdown,
    )
    from executive.cell.open import UnsupportedCellError
    from executive.rl.table2 import PolicyError  # no rl extra needed: evaluation is imported on use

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
    if chain is not None and any(method in RL_METHODS for method in methods):
        print("error: --skills: the RL policies act on the cell's whole skill chain", file=sys.stderr)
        return EXIT_BAD_INPUT
    cells = []
    for path in args.cells:
        try:
            cell = load_cell(path)
        except ConfigError as error:
            print_problems(error)
            return EXIT_BAD_INPUT
        if cell.config.backend.kind != "sim":
            # NB: the metrics need the true final scene and the oracle the simulator's snapshots.
            print(
                f"error: {path}: backend.kind: bench control runs on the simulator; it needs 'sim' "
                f"(got {cell.config.backend.kind!r})",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT
        if args.second_opinion != "cell":
            cell = _with_section(
                cell, "model", second_opinion=None if args.second_opinion == "none" else args.second_opinion
            )
        if args.ensemble != "cell":
            kinds = (
                [] if args.ensemble == "none" else [k.strip() for k in args.ensemble.split(",") if k.strip()]
            )
            bad = [k for k in kinds if not re.fullmatch(r"[a-z0-9_]+", k)]
            if bad:
                print(f"error: --ensemble: not checkpoint kinds: {bad}", file=sys.stderr)
                return EXIT_BAD_INPUT
            cell = _with_section(cell, "model", ensemble=kinds)
        if args.cost != "cell":
            cell = _with_section(cell, "planner", cost=args.cost)
        cells.append(cell)
    results = []
    from executive.cell.planning import start_pool

    workers = args.workers if args.workers is not None else max(cell.config.planner.workers for cell in cells)
    planned = [method for method in methods if method != "heuristic" and method not in RL_METHODS]
    pool = start_pool(cells[0], workers) if planned else None
    try:
        for method in methods:
            trials = args.oracle_trials if method == "oracle" and args.oracle_trials else args.trials
            seeds = {cell.config.cell_id: list(range(args.seed, args.seed + trials)) for cell in cells}
            if method in RL_METHODS:
                from executive.rl.table2 import policy_trials

                for cell in cells:
                    results += policy_trials(
                        cell,
                        method,
                        seeds[cell.config.cell_id],
                        args.policies,
                        progress=lambda line: print(line, flush=True),
                    )
                continue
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
    except (UnsupportedCellError, PolicyError) as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        if pool is not None:
            pool.close()
    table = summarise(results)
    # Table 2's layout where its methods are compared (the paper's planner or a model-free
    # baseline among them), else Table 3's.
    paper_table2 = any(method in RL_METHODS or method == "ours_rs" for method in methods)
    print(table2_markdown(table) if paper_table2 else markdown(table))
    if args.report:
        from executive.cell.report import write_json_atomically

        trials = [dataclasses.asdict(result) for result in results]  # per (cell, method, seed)
        write_json_atomically(
            args.report, {"skills": list(chain) if chain else None, "rows": table, "trials": trials}
        )
        print(f"report written to {args.report}")
    return EXIT_SUCCESS
