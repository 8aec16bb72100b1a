"""``executive skill`` and ``executive run --heuristic`` as a user runs them."""

import json

import pytest

from tests.cli_helpers import run_executive


@pytest.mark.parametrize(
    "params, message",
    [
        ("x_m=0,y_m=-0.15", "missing parameter(s) ['d_m']"),
        ("x_m=0,y_m=-0.15,d_m=nan", "d_m must be a finite number"),
        ("x_m=0,y_m=-0.15,d_m=0.9", "outside the cell's bounds"),
        ("x_m=0,y_m=-0.15,d_m=0.05,theta_deg=3", "unknown parameter(s) ['theta_deg']"),
    ],
    ids=["wrong-count", "nan", "out-of-bounds", "unknown-name"],
)
def test_bad_parameters_exit_2_before_the_robot_moves(params, message):
    result = run_executive("skill", "cell_configs/shelf_035.yaml", "--skill", "push", "--params", params)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert "key poses" not in result.stdout


def test_push_with_explicit_parameters_reports_key_poses_and_objects(tmp_path):
    report = tmp_path / "push.json"
    result = run_executive(
        "skill",
        "cell_configs/shelf_035.yaml",
        "--skill",
        "push",
        "--params",
        "x_m=0,y_m=-0.16,d_m=0.1",
        "--seed",
        "1",
        "--report",
        str(report),
    )
    assert result.returncode == 0, result.stderr
    assert (
        "key poses (grip site, world frame):" in result.stdout and "objects before -> after" in result.stdout
    )
    payload = json.loads(report.read_text())
    assert [pose["label"] for pose in payload["key_poses"]] == ["above", "down", "push", "back_off", "lift"]
    assert payload["result"]["status"] == "succeeded" and payload["checks"]["graspable"] is True
    before = {o["name"]: o for o in payload["objects_before"]}
    after = {o["name"]: o for o in payload["objects_after"]}
    assert after["item"]["position_m"][1] - before["item"]["position_m"][1] > 0.05  # pushed towards the edge


def test_run_heuristic_fills_the_steps(tmp_path):
    report = tmp_path / "run.json"
    result = run_executive(
        "run", "cell_configs/shelf_035.yaml", "--heuristic", "--seed", "2", "--report", str(report)
    )
    assert result.returncode in (0, 1), result.stderr
    payload = json.loads(report.read_text())
    assert [s["skill"] for s in payload["steps"]] == ["sweep", "push", "transport"]
    for step in payload["steps"]:
        assert step["status"] == "succeeded" and step["attempts"] == 1 and set(step["params"])
    item = next(o for o in payload["objects"] if o["name"] == "item")
    assert item["in_shelf"] is True and item["tilt_deg"] <= 10
    # The success check decides: the shelf objects must be upright too.
    assert payload["success"] == all(o["in_shelf"] and o["tilt_deg"] <= 10 for o in payload["objects"])
    assert (result.returncode == 0) == payload["success"]
