"""``executive run``: builds and settles the cell and reports it against the contract."""

import json
import shutil

import yaml

from tests.cli_helpers import run_executive

REPORT_KEYS = {"success", "seed", "cell", "duration_s", "objects", "steps", "operator_request"}
OBJECT_KEYS = {"name", "in_shelf", "tilt_deg", "position_m", "goal_error_mm"}
STEP_KEYS = {
    "skill",
    "params",
    "status",
    "attempts",
    "fallbacks",
    "plan_time_s",
    "predicted_error_mm",
    "achieved_error_mm",
}


def test_run_report_keeps_the_contract(tmp_path):
    report_path = tmp_path / "reports" / "run.json"
    result = run_executive(
        "run", "cell_configs/shelf_035.yaml", "--heuristic", "--seed", "2", "--report", str(report_path)
    )
    report = json.loads(report_path.read_text())
    # Exit 0 only when the success check passed (the heuristic leaves the shelf objects leaning).
    assert result.returncode == (0 if report["success"] else 1), result.stderr
    assert f"shelf_035 seed 2: {'SUCCESS' if report['success'] else 'FAILED'}" in result.stdout
    assert REPORT_KEYS <= set(report)
    assert report["seed"] == 2 and report["cell"] == "shelf_035"
    assert report["operator_request"] is None and report["interrupted"] is None
    assert [o["name"] for o in report["objects"]] == ["shelf_0", "shelf_1", "shelf_2", "item"]
    for obj in report["objects"]:
        assert OBJECT_KEYS <= set(obj) and obj["goal_error_mm"] is None  # no plan, no goal
    assert [s["skill"] for s in report["steps"]] == ["sweep", "push", "transport"]
    for step in report["steps"]:
        assert STEP_KEYS <= set(step) and step["attempts"] >= 1
    assert not list(report_path.parent.glob(".*.tmp"))  # written atomically


def test_trials_report_success_rate(tmp_path):
    report_path = tmp_path / "trials.json"
    result = run_executive(
        "run",
        "cell_configs/shelf_018.yaml",
        "--heuristic",
        "--trials",
        "2",
        "--seed",
        "5",
        "--report",
        str(report_path),
    )
    payload = json.loads(report_path.read_text())
    assert [t["seed"] for t in payload["trials"]] == [5, 6]
    successes = [t["success"] for t in payload["trials"]]
    assert payload["success_rate"] == sum(successes) / 2
    assert result.returncode == (0 if all(successes) else 1), result.stderr


def test_a_zenoh_cell_whose_driver_is_not_running_is_bad_input_naming_the_endpoint(tmp_path):
    import socket

    with socket.socket() as probe:  # a loopback port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    data = yaml.safe_load(open("cell_configs/shelf_035.yaml"))
    data["backend"] = {"kind": "zenoh", "endpoints": [f"tcp/127.0.0.1:{port}"], "key_prefix": "stow/test"}
    data.pop("demonstration")  # its relative path does not resolve from tmp_path
    (tmp_path / "catalog").mkdir()
    shutil.copy("cell_configs/catalog/objects.yaml", tmp_path / "catalog" / "objects.yaml")
    (tmp_path / "zenoh.yaml").write_text(yaml.safe_dump(data))
    assert run_executive("validate", str(tmp_path / "zenoh.yaml")).returncode == 0
    result = run_executive("run", str(tmp_path / "zenoh.yaml"), "--heuristic")
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1
    assert f"no zenoh robot driver reachable at tcp/127.0.0.1:{port}" in result.stderr
    assert "Traceback" not in result.stderr


def test_bad_seed_is_bad_input():
    result = run_executive("run", "cell_configs/shelf_035.yaml", "--seed", "-3")
    assert result.returncode == 2 and "--seed" in result.stderr
