"""The executive with ``perception: vision`` reaches the same outcome as with ground truth."""

import json
import shutil

import yaml

from tests.cli_helpers import ROOT, run_executive


def _cell_copy(tmp_path, source: str):
    data = yaml.safe_load((ROOT / "cell_configs" / "shelf_035.yaml").read_text())
    data["perception"]["source"] = source
    shutil.copytree(ROOT / "cell_configs" / "catalog", tmp_path / "catalog", dirs_exist_ok=True)
    shutil.copytree(ROOT / "cell_configs" / "demos", tmp_path / "demos", dirs_exist_ok=True)
    path = tmp_path / f"shelf_035_{source}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_vision_run_matches_the_ground_truth_run(tmp_path):
    outcomes = {}
    for source in ("ground_truth", "vision"):
        report_path = tmp_path / f"{source}.json"
        result = run_executive(
            "run",
            str(_cell_copy(tmp_path, source)),
            "--heuristic",
            "--seed",
            "0",
            "--report",
            str(report_path),
        )
        assert result.returncode in (0, 1), result.stderr[-2000:]
        report = json.loads(report_path.read_text())
        outcomes[source] = report
    truth, vision = outcomes["ground_truth"], outcomes["vision"]
    assert (
        [s["status"] for s in vision["steps"]] == [s["status"] for s in truth["steps"]] == ["succeeded"] * 3
    )
    assert vision["success"] == truth["success"]
    by_name = {o["name"]: o for o in truth["objects"]}
    for obj in vision["objects"]:
        assert obj["in_shelf"] == by_name[obj["name"]]["in_shelf"]
        assert abs(obj["tilt_deg"] - by_name[obj["name"]]["tilt_deg"]) < 2.0
    # Vision-planned parameters differ from ground truth only by the perception error.
    for planned, exact in zip(vision["steps"], truth["steps"]):
        for name, value in exact["params"].items():
            assert abs(planned["params"][name] - value) < 0.01 or name.endswith("deg"), (
                name,
                planned["params"],
            )
