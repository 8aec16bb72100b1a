"""A cell whose objects lean on the +y wall: the heuristic chain is the mirror of shelf_035's."""

import json

from tests.cli_helpers import ROOT, run_executive


def test_shelf_035_mirrored_is_stowed_by_the_heuristic(tmp_path):
    text = (ROOT / "cell_configs" / "shelf_035.yaml").read_text()
    assert "lean_towards: negative_y" in text
    text = text.replace("lean_towards: negative_y", "lean_towards: positive_y")
    text = text.replace("demonstration: demos/", f"demonstration: {ROOT}/cell_configs/demos/")
    (tmp_path / "catalog").symlink_to(ROOT / "cell_configs" / "catalog")
    cell = tmp_path / "shelf_035_mirrored.yaml"
    cell.write_text(text)
    report = tmp_path / "run.json"
    result = run_executive("run", str(cell), "--heuristic", "--seed", "0", "--report", str(report))
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr
    steps = json.loads(report.read_text())["steps"]
    assert [(s["skill"], s["status"], s["attempts"]) for s in steps] == [
        ("sweep", "succeeded", 1),
        ("push", "succeeded", 1),
        ("transport", "succeeded", 1),
    ]
    assert steps[0]["params"]["y_m"] < 0  # the free space is on the -y side
