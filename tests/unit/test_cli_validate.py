"""``executive validate``: a summary and exit 0, or one line per bad field and exit 2."""

import glob
import shutil

import pytest
import yaml

from tests.cli_helpers import run_executive


def _write_cell(tmp_path, data, name="cell.yaml"):
    catalog = tmp_path / "catalog"
    if not catalog.exists():
        catalog.mkdir()
        shutil.copy("cell_configs/catalog/objects.yaml", catalog / "objects.yaml")
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def _base():
    return yaml.safe_load(open("cell_configs/shelf_035.yaml"))


def test_every_cell_file_validates():
    result = run_executive("validate", *sorted(glob.glob("cell_configs/*.yaml")))
    assert result.returncode == 0, result.stderr
    assert result.stdout.count(": valid (") == len(glob.glob("cell_configs/*.yaml"))
    assert "shelf_035: valid" in result.stdout and "sweep -> push -> transport" in result.stdout


def _mutated(mutate):
    data = _base()
    mutate(data)
    return data


@pytest.mark.parametrize(
    "content, expected",
    [
        (
            _mutated(lambda d: d["shelf"].update(width_m=0.5)),
            "shelf.width_m: must be within 0.18-0.35 m (got 0.5 m)",
        ),
        (
            _mutated(
                lambda d: d["shelf_objects"]["objects"][1]["random_box"]["density_kg_m3"].update(min=-40)
            ),
            "shelf_objects.objects[1].random_box.density_kg_m3: must be positive",
        ),
        (_mutated(lambda d: d.update(gripper_colour="red")), "gripper_colour: unknown key"),
        (
            _mutated(lambda d: d["skills"][1]["fallbacks"].append("retry_forever")),
            "skills[1].fallbacks[1]: Input should be 'replan', 'heuristic', 'operator' or 'abort'",
        ),
        ("cell_id: x\nshelf: [1, 2\n", "bad YAML syntax: line 3"),
    ],
    ids=["width", "negative-density", "unknown-key", "fallback-vocabulary", "yaml-syntax"],
)
def test_bad_cell_one_line_error_exit_2(tmp_path, content, expected):
    result = run_executive("validate", str(_write_cell(tmp_path, content)))
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert any(expected in line for line in lines), result.stderr
    assert all(line.startswith("error: ") for line in lines)
    assert "Traceback" not in result.stderr


def test_missing_file(tmp_path):
    result = run_executive("validate", str(tmp_path / "absent.yaml"))
    assert result.returncode == 2
    assert result.stderr.strip() == f"error: {tmp_path / 'absent.yaml'}: file not found"


def test_each_problem_named_and_good_files_still_summarised(tmp_path):
    bad = _write_cell(
        tmp_path, _mutated(lambda d: (d["shelf"].update(width_m=0.5), d.update(colour=1))), "bad.yaml"
    )
    result = run_executive("validate", str(bad), "cell_configs/shelf_018.yaml")
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 2
    assert "shelf_018: valid" in result.stdout


def test_plush_toy_is_rejected_until_deformables_exist(tmp_path):
    data = _mutated(lambda d: d["table_item"].update(object={"catalog": "red_plush_toy"}))
    result = run_executive("validate", str(_write_cell(tmp_path, data)))
    assert result.returncode == 2
    assert "table_item.object.catalog: 'red_plush_toy' is deformable" in result.stderr
