"""Demonstration files: the shipped ones load, bad ones are refused with the field path."""

import copy

import pytest
import yaml

from executive.config.demonstrations import (
    DEMOS_DIR,
    DemonstrationError,
    load_demonstration,
    parse_demonstration,
)

SHIPPED = sorted(DEMOS_DIR.glob("*.yaml"))


def test_two_demonstrations_are_shipped():
    names = {path.stem for path in SHIPPED}
    assert {"shelf_035_sweep_push_transport", "shelf_035_push_transport"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_demonstrations_load(path):
    demonstration = load_demonstration(path)
    assert demonstration.cell_id == "shelf_035"
    assert [frame.after_skill for frame in demonstration.keyframes] == list(demonstration.skills)
    assert sum(obj.role == "item" for obj in demonstration.start.objects) == 1


def _data():
    return yaml.safe_load(SHIPPED[0].read_text())


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(format="stowing-demonstration/2"), "format"),
        (lambda d: d.update(seed="0"), "seed"),
        (lambda d: d["keyframes"].reverse(), "keyframes must follow skills"),
        (lambda d: d["start"]["objects"][0].update(quaternion_wxyz_in_shelf=[1, 1, 0, 0]), "norm"),
        (lambda d: d["start"]["objects"][0].update(size_m=[0.1, -0.2, 0.3]), "start.objects.0.size_m.1"),
        (lambda d: d["keyframes"][0]["objects"][0].update(colour="red"), "keyframes.0.objects.0.colour"),
        (lambda d: d["parameters"].pop(d["skills"][0]), "parameters must name exactly"),
    ],
)
def test_bad_demonstrations_are_refused(edit, message):
    data = copy.deepcopy(_data())
    edit(data)
    with pytest.raises(DemonstrationError, match=message):
        parse_demonstration(data, "demo.yaml")


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(DemonstrationError, match="not found"):
        load_demonstration(tmp_path / "none.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("format: [unclosed\n")
    with pytest.raises(DemonstrationError, match="not valid YAML at line"):
        load_demonstration(broken)
    scalar = tmp_path / "scalar.yaml"
    scalar.write_text("42\n")
    with pytest.raises(DemonstrationError, match="scalar.yaml"):
        load_demonstration(scalar)
