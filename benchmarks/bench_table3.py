"""The paper's Table 3 in simulation: every cell, method and skill set, in parallel shards.

Each shard is one ``executive bench control`` process (one cell, one method, one skill set,
one thread), ``--jobs`` of them at a time; a shard whose JSON already exists is not run
again, so an interrupted run resumes. Every finished trial is printed as it comes. At the
end the shards' rows are merged into one markdown table (also ``table3.md`` and
``table3.json`` in ``--out``).

Layout (the paper's Table 3 on this project's cells): shelf_035 and shelf_018 with 20 seeds, setup_a..f
with 10, for ours with 3 skills, ours with 2 skills (push, transport), RoboCraft and the
heuristic; the oracle on 5 seeds of shelf_035. Shards run cell by cell in that order.

Usage::

    python benchmarks/bench_table3.py [--jobs 2] [--out out/table3] [--cells shelf_035,setup_a]
        [--methods ours,ours_2skill,robocraft,heuristic,oracle] [--trials-scale 1.0]
        [--second-opinion cell|none|KIND] [--cost cell|keyframe|success] [--ensemble cell|none|KINDS]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from executive.cell.control_benchmark import decisions_text  # noqa: E402

CELLS = {"shelf_035": 20, "shelf_018": 20, **{f"setup_{s}": 10 for s in "abcdef"}}
ORACLE_CELLS = {"shelf_035": 5}
METHODS = ("ours", "heuristic", "ours_2skill", "robocraft", "oracle")
_print_lock = threading.Lock()


def shards(
    cells: list[str],
    methods: list[str],
    scale: float,
    second_opinion: str = "cell",
    cost: str = "cell",
    ensemble: str = "cell",
) -> list[dict]:
    """Every shard, in priority order: cell by cell (shelf_035 first, with the oracle), each
    cell's methods, so an interrupted run has whole rows for the first cells."""
    out = []
    ordered = [
        (cell, method) for cell in CELLS for method in METHODS if method != "oracle" or cell in ORACLE_CELLS
    ]
    for cell, method in ordered:
        if cell not in cells or method not in methods:
            continue
        table = ORACLE_CELLS if method == "oracle" else CELLS
        trials = max(1, round(table[cell] * scale))
        # One thread per shard, shards side by side: no rollout workers on top.
        arguments = [f"cell_configs/{cell}.yaml", "--trials", str(trials), "--workers", "0"]
        if method == "ours_2skill":
            arguments += ["--methods", "ours", "--skills", "push,transport"]
        else:
            arguments += ["--methods", method]
        if method != "heuristic":
            arguments += ["--second-opinion", second_opinion, "--cost", cost, "--ensemble", ensemble]
        out.append({"name": f"{cell}_{method}", "method": method, "arguments": arguments})
    return out


def run_shard(shard: dict, out_dir: Path, executable: str) -> dict:
    """Runs one shard (unless its JSON exists); returns its rows, each tagged with the skill set."""
    json_path = out_dir / f"{shard['name']}.json"
    if not json_path.exists():
        command = [executable, "bench", "control", *shard["arguments"], "--report", str(json_path)]
        environment = {**os.environ, "OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        started = time.perf_counter()
        with open(out_dir / f"{shard['name']}.log", "w") as log:
            process = subprocess.Popen(
                command,
                cwd=ROOT,
                env=environment,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            for line in process.stdout:
                log.write(line)
                log.flush()
                if " seed " in line or line.startswith("error"):
                    with _print_lock:
                        print(f"[{shard['name']}] {line.rstrip()}", flush=True)
            code = process.wait()
        with _print_lock:
            print(
                f"[{shard['name']}] done (exit {code}) in {time.perf_counter() - started:.0f} s", flush=True
            )
        if code != 0 or not json_path.exists():
            return {}
    data = json.loads(json_path.read_text())
    skills = data.get("skills") or ["sweep", "push", "transport"]
    rows = {}
    for row in data["rows"].values():
        method = "ours (2 skills)" if shard["method"] == "ours_2skill" else row["method"]
        rows[f"{row['cell']}/{method}"] = {**row, "method": method, "skills": skills}
    return rows


def markdown(rows: dict) -> str:
    """One table: cell, method, skills, trials, success, item stowed, metrics, plan time."""
    lines = [
        "| cell | method | trials | success | item stowed | MSE mm^2 | EMD mm | CD mm | plan s per skill "
        "| plans: what became of the heuristic |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    order = {cell: i for i, cell in enumerate(CELLS)}
    methods = {m: i for i, m in enumerate(("ours", "ours (2 skills)", "robocraft", "heuristic", "oracle"))}
    for row in sorted(rows.values(), key=lambda r: (order.get(r["cell"], 99), methods.get(r["method"], 99))):
        plan = ", ".join(f"{skill} {seconds:.1f}" for skill, seconds in row["plan_time_s"].items())
        success = round(row["success_rate"] * row["trials"])
        stowed = round(row["item_stowed_rate"] * row["trials"])
        lines.append(
            f"| {row['cell']} | {row['method']} | {row['trials']} | {success}/{row['trials']} | "
            f"{stowed}/{row['trials']} | {row['mse_mm2']['mean']:.0f} ± {row['mse_mm2']['std']:.0f} | "
            f"{row['emd_mm']['mean']:.1f} | {row['cd_mm']['mean']:.1f} | {plan} | "
            f"{decisions_text(row.get('decisions', {})) or '-'} |"
        )
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2, help="shards at a time (one thread each)")
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "table3")
    parser.add_argument("--cells", default=",".join(CELLS))
    parser.add_argument("--methods", default=",".join(METHODS))
    parser.add_argument("--trials-scale", type=float, default=1.0, help="fraction of each cell's seeds")
    parser.add_argument("--executive", default=str(ROOT / ".venv" / "bin" / "executive"))
    parser.add_argument(
        "--second-opinion",
        default="cell",
        help="bench control --second-opinion for the planned methods: cell (each cell's own), none, or a kind",
    )
    parser.add_argument("--cost", default="cell", help="bench control --cost for the planned methods")
    parser.add_argument("--ensemble", default="cell", help="bench control --ensemble for the planned methods")
    args = parser.parse_args()
    cells = [c.strip() for c in args.cells.split(",") if c.strip()]
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [c for c in cells if c not in CELLS] + [m for m in methods if m not in METHODS]
    if unknown:
        print(f"error: unknown cells or methods {unknown}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    todo = shards(cells, methods, args.trials_scale, args.second_opinion, args.cost, args.ensemble)
    print(f"{len(todo)} shards, {args.jobs} at a time; logs and JSON in {args.out}", flush=True)
    rows: dict = {}
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for result in pool.map(lambda shard: run_shard(shard, args.out, args.executive), todo):
            rows.update(result)
    table = markdown(rows)
    print(table)
    (args.out / "table3.md").write_text(table + "\n")
    (args.out / "table3.json").write_text(json.dumps(rows, indent=2) + "\n")
    missing = [s["name"] for s in todo if not (args.out / f"{s['name']}.json").exists()]
    if missing:
        print(f"shards that failed: {missing}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
