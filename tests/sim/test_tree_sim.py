"""The behavior tree on the simulated shelf_035 cell: end to end, recovery, preemption.

Heuristic-mode leaves keep these fast (about 8 s of wall time per run); the planned runs
with the shipped models are below, the full-budget one behind the ``slow`` marker.
"""

import json

import pytest

from executive.cell.run import RunOptions, run_tree_trials
from executive.config.loading import load_cell
from tests.cli_helpers import ROOT, run_executive
from tests.sim.test_run_command import REPORT_KEYS, STEP_KEYS

CELL = ROOT / "cell_configs" / "shelf_035.yaml"
# The injected mistake: an insertion offset 0.5 m off the shelf centre, outside the cell's
# bounds, so the execution refuses it before the arm moves. NB: mistakes inside the bounds
# lose the item (measured on seed 2: y_m -0.15 leaves it on the leaning objects, a 6 cm /
# 20 deg insertion drops it to the floor), which no retry of transport can recover.
BAD_TRANSPORT = {"y_m": 0.5}


def test_heuristic_run_through_the_cli_with_log_video_and_report(tmp_path):
    report_path, log_path, video_path = tmp_path / "run.json", tmp_path / "run.jsonl", tmp_path / "run.mp4"
    result = run_executive(
        "run", str(CELL), "--heuristic", "--seed", "0",  # seed 1: the sweep tips the stack over (benchmarks/README.md)
        "--report", str(report_path), "--log", str(log_path), "--video", str(video_path),
    )  # fmt: skip
    assert result.returncode in (0, 1), result.stderr
    out = result.stdout
    assert "compiled tree (heuristic):" in out and "{o} transport" in out
    assert "transport: verify transport (item inside, <= 10 deg, released): SUCCESS" in out
    report = json.loads(report_path.read_text())
    assert REPORT_KEYS | {"interrupted"} <= set(report)
    assert [s["skill"] for s in report["steps"]] == ["sweep", "push", "transport"]
    for step in report["steps"]:
        assert STEP_KEYS <= set(step)
        assert step["status"] == "succeeded" and step["attempts"] == 1 and step["fallbacks"] == []
    # The tree's VerifyCell and the report's success check agree.
    assert (report["tree_status"] == "SUCCESS") == report["success"]
    assert (result.returncode == 0) == report["success"]
    records = [json.loads(line) for line in log_path.read_text().splitlines()]
    assert records[0]["event"] == "start" and records[-1]["event"] == "end"
    assert records[-1]["success"] == report["success"]
    replay = run_executive("replay", str(log_path))
    assert replay.returncode == 0 and "transport: execute transport (<= 25 s): RUNNING" in replay.stdout
    import cv2

    video = cv2.VideoCapture(str(video_path))
    frames = int(video.get(cv2.CAP_PROP_FRAME_COUNT))
    width, height = int(video.get(cv2.CAP_PROP_FRAME_WIDTH)), int(video.get(cv2.CAP_PROP_FRAME_HEIGHT))
    video.release()
    assert (width, height) == (640, 480) and frames > 100  # ~33 s of robot time at 5 fps


def test_a_mis_parameterised_first_transport_is_recovered_by_the_retry():
    """The first transport gets deliberately bad parameters; the retry re-perceives and re-plans."""
    injected = []

    class MisParameteriseFirstTransport:
        def __init__(self, services):
            self._services = services

        def __getattr__(self, name):
            return getattr(self._services, name)

        def heuristic(self, request, scene):
            planned = self._services.heuristic(request, scene)
            if request.skill == "transport" and not injected:
                injected.append(planned)
                bad = {**planned.parameters, **BAD_TRANSPORT}
                return type(planned)(planned.skill, planned.source, bad)
            return planned

    reports = run_tree_trials(
        load_cell(CELL), [2], RunOptions(heuristic=True, wrap_services=MisParameteriseFirstTransport)
    )
    transport = reports[0]["steps"][2]
    assert injected, "the transport step never ran"
    assert transport["status"] == "succeeded"
    assert transport["attempts"] == 2 and transport["fallbacks"] == []  # the retry, not a fallback, saved it
    assert transport["history"][0].startswith("transport: ")  # the failed first attempt, with its reason
    assert transport["checks"]["stowed"] is True


def test_a_stop_request_halts_the_running_leaf_and_cancels_the_robot_goal():
    captured = {}
    options = RunOptions(heuristic=True)

    def capture(services):
        captured["robot"] = services.robot
        return services

    def stop_when_push_runs(line):
        if "push: execute push (<= 10 s): RUNNING" in line:
            options.stop_event.set()  # what Ctrl-C does

    options.wrap_services = capture
    options.on_line = stop_when_push_runs
    reports = run_tree_trials(load_cell(CELL), [3, 4], options)
    assert len(reports) == 1  # the second seed never started
    report = reports[0]
    assert report["interrupted"]["node"] == "push: execute push (<= 10 s)"
    assert report["interrupted"]["step"] == "push"
    assert [s["status"] for s in report["steps"]] == ["succeeded", "interrupted", "not_run"]
    assert report["steps"][1]["reason"] == "interrupted during push: execute push (<= 10 s)"
    assert report["success"] is False and report["tree_status"] == "INVALID"
    status = captured["robot"].poll()
    assert status.state.name == "CANCELED"


def test_planned_shelf_035_stows_on_two_seeds_with_the_shipped_models_at_a_tenth_of_the_budget():
    """The product's job, planned, end to end: success on seeds 4 and 5 (about 30 s each).

    A tenth of the cell's samples keeps this in the default suite; the full-budget figure
    (19 of 20 seeds) is in benchmarks/README.md ("Twenty seeds per cell on the tree") and in
    the slow test below.
    """
    reports = run_tree_trials(
        load_cell(CELL), [4, 5], RunOptions(budget_scale=0.1, on_line=lambda line: None)
    )
    for report in reports:
        steps = report["steps"]
        assert report["success"], (report["seed"], [(s["skill"], s["status"], s["reason"]) for s in steps])
        assert all(s["parameter_source"].startswith("planner") or s["fallbacks"] for s in steps)
        assert all(s["plan_time_s"] is not None and s["predicted_error_mm"] is not None for s in steps)


@pytest.mark.slow
def test_planned_run_fills_the_planner_keys_with_a_small_budget():
    """The planned tree with the shipped models at 2 % of the cell's samples.

    Slow: a plan costs 20-40 s on 2 cores whatever its sample count (measured), and
    a run plans at least three times.
    """
    reports = run_tree_trials(load_cell(CELL), [0], RunOptions(budget_scale=0.02))
    steps = reports[0]["steps"]
    planned = [s for s in steps if s["plan_time_s"] is not None]
    assert planned, steps
    for step in planned:
        assert step["predicted_error_mm"] is not None and step["params"] is not None
        if step["status"] == "succeeded":
            assert step["achieved_error_mm"] is not None


@pytest.mark.slow
def test_planned_shelf_035_succeeds_on_several_seeds_with_the_shipped_models():
    """The product's figure: the full-budget planned tree stows and proves it (about a minute per seed).

    NB: seed 1 is the one failure of the twenty-seed measurement (19 of seeds 0-19 succeed,
    benchmarks/README.md): the heuristic transport, after the second opinion's veto, pushes
    shelf_2 over.
    """
    reports = run_tree_trials(load_cell(CELL), [0, 1, 2])
    assert [r["success"] for r in reports] == [True, True, True], [
        (r["seed"], [(s["skill"], s["status"], s["attempts"], s["fallbacks"]) for s in r["steps"]])
        for r in reports
    ]
