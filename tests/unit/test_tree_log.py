"""The run log: what each tick changed, written as JSON lines and replayed."""

import json

from py_trees.common import Status

from executive.tree import compile_tree
from executive.tree.run_log import RunLog, TickWatcher, format_record, read_log
from tests.cli_helpers import run_executive
from tests.unit.tree_fakes import PUSH_BOUNDS, FakeRobot, FakeServices, build_tree, cell_config


def _run_logged(path):
    config = cell_config([{"skill": "push", "bounds": PUSH_BOUNDS, "max_duration_s": 10, "retry": 1}])
    services = FakeServices(FakeRobot(polls_per_goal=2), {"push": [False, True]})
    tree = build_tree(compile_tree(config, mode="heuristic"), services)
    watcher = TickWatcher(tree.root)
    tree.visitors.append(watcher)
    log = RunLog(path)
    log.write(
        {
            "event": "start",
            "cell": "shelf_035",
            "seed": 0,
            "mode": "heuristic",
            "tree": "",
            "wall_clock": "now",
        }
    )
    tick = 0
    while tree.root.status not in (Status.SUCCESS, Status.FAILURE):
        tick += 1
        tree.tick()
        changes, written = watcher.changes()
        log.write(
            {
                "event": "tick",
                "tick": tick,
                "wall_s": 0.0,
                "robot_time_s": 0.0,
                "changes": changes,
                "blackboard": written,
            }
        )
    log.write(
        {
            "event": "end",
            "tick": tick,
            "wall_s": 0.0,
            "status": tree.root.status.name,
            "success": True,
            "interrupted": None,
            "operator_request": None,
        }
    )
    log.close()
    return tick


def test_each_tick_records_the_leaves_that_ran_and_the_blackboard_writes(tmp_path):
    path = tmp_path / "run.jsonl"
    ticks = _run_logged(path)
    records = list(read_log(path))
    assert [r["event"] for r in records] == ["start", *["tick"] * ticks, "end"]
    ran = [
        [c["node"] for c in r["changes"] if c["leaf"] and c["to"] in ("SUCCESS", "FAILURE")]
        for r in records[1:-1]
    ]
    expected = [
        # tick 1: the attempt starts; the goal is sent
        [
            "guard: robot fault",
            "guard: workspace",
            "push begin",
            "push: perceive",
            "push: plan push [heuristic]",
        ],
        # tick 2: goal done, verification fails
        ["push: execute push (<= 10 s)", "push: verify push (item graspable)"],
        # tick 3: the retry re-runs the instant leaves (already SUCCESS, so only "ran again" shows it)
        ["push begin", "push: perceive", "push: plan push [heuristic]"],
        # tick 4: the second goal is done, verified, then the cell
        ["push: execute push (<= 10 s)", "push: verify push (item graspable)", "verify cell"],
    ]
    assert ran == expected
    written = records[3]["blackboard"]
    assert "/steps/push/parameters" in written and written["/steps/push/parameters"].startswith("heuristic")
    assert any("FAILED" in line for line in format_record(records[2]))


def test_replay_prints_the_run_tick_by_tick(tmp_path):
    path = tmp_path / "run.jsonl"
    _run_logged(path)
    result = run_executive("replay", str(path), "--blackboard")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith("== shelf_035 seed 0 (heuristic)")
    assert any("push: verify push (item graspable): FAILURE" in line for line in lines)
    assert any("/steps/push/record = succeeded" in line for line in lines)
    assert "root SUCCESS" in lines[-1]


def test_replay_rejects_a_file_that_is_not_a_run_log(tmp_path):
    path = tmp_path / "not_a_log.jsonl"
    path.write_text(json.dumps({"hello": 1}) + "\n")
    result = run_executive("replay", str(path))
    assert result.returncode == 2 and "not a run-log record" in result.stderr
