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


def test_run_reports_the_unchanged_scene_as_failed(tmp_path):
    report_path = tmp_path / "reports" / "run.json"
    result = run_executive("run", "cell_configs/shelf_035.yaml", "--seed", "2", "--report", str(report_path))
    # The item still lies on the table: the success check fails, so the run exits 1.
    assert result.returncode == 1, result.stderr
    assert "shelf_035 seed 2: FAILED" in result.stdout
    report = json.loads(report_path.read_text())
    assert REPORT_KEYS <= set(report)
    assert report["success"] is False and report["seed"] == 2 and report["cell"] == "shelf_035"
    assert report["operator_request"] is None
    assert [o["name"] for o in report["objects"]] == ["shelf_0", "shelf_1", "shelf_2", "item"]
    for obj in report["objects"]:
        assert OBJECT_KEYS <= set(obj) and obj["goal_error_mm"] is None
    item = report["objects"][-1]
    assert item["in_shelf"] is False and abs(item["tilt_deg"] - 90) < 2
    assert [s["skill"] for s in report["steps"]] == ["sweep", "push", "transport"]
    for step in report["steps"]:
        assert set(step) == STEP_KEYS and step["status"] == "not_run" and step["attempts"] == 0
    assert not list(report_path.parent.glob(".*.tmp"))  # written atomically


def test_trials_report_success_rate(tmp_path):
    report_path = tmp_path / "trials.json"
    result = run_executive(
        "run", "cell_configs/shelf_018.yaml", "--trials", "2", "--seed", "5", "--report", str(report_path)
    )
    assert result.returncode == 1, result.stderr
    payload = json.loads(report_path.read_text())
    assert [t["seed"] for t in payload["trials"]] == [5, 6]
    assert payload["success_rate"] == 0.0


def test_valid_but_unsupported_backend_is_bad_input(tmp_path):
    data = yaml.safe_load(open("cell_configs/shelf_035.yaml"))
    data["backend"] = {"kind": "zenoh", "endpoints": ["tcp/127.0.0.1:7447"], "key_prefix": "stow/test"}
    (tmp_path / "catalog").mkdir()
    shutil.copy("cell_configs/catalog/objects.yaml", tmp_path / "catalog" / "objects.yaml")
    (tmp_path / "zenoh.yaml").write_text(yaml.safe_dump(data))
    assert run_executive("validate", str(tmp_path / "zenoh.yaml")).returncode == 0
    result = run_executive("run", str(tmp_path / "zenoh.yaml"))
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1
    assert (
        "backend.kind: 'zenoh' is valid but the zenoh robot backend is not implemented yet" in result.stderr
    )


def test_bad_seed_is_bad_input():
    result = run_executive("run", "cell_configs/shelf_035.yaml", "--seed", "-3")
    assert result.returncode == 2 and "--seed" in result.stderr
