"""The cell file's camera calibration fields and the camera model built from them."""

import copy
import shutil
from pathlib import Path

import pytest
import yaml

from executive.config.geometry import camera_model
from executive.config.loading import ConfigError, load_cell

with open("cell_configs/shelf_035.yaml") as stream:
    BASE = yaml.safe_load(stream)


@pytest.fixture
def _parse(tmp_path):
    (tmp_path / "catalog").mkdir()
    shutil.copy("cell_configs/catalog/objects.yaml", tmp_path / "catalog" / "objects.yaml")
    shutil.copytree("cell_configs/demos", tmp_path / "demos", dirs_exist_ok=True)

    def parse(mutate):
        data = copy.deepcopy(BASE)
        mutate(data)
        path = Path(tmp_path) / "cell.yaml"
        path.write_text(yaml.safe_dump(data))
        return load_cell(path)

    return parse


def test_existing_camera_sections_still_validate_and_give_ideal_cameras(_parse):
    cell = _parse(lambda data: None)
    side = camera_model(next(c for c in cell.config.cameras if c.name == "side"))
    assert side.distortion == (0.0,) * 5
    assert side.intrinsics.width_px == 640 and side.intrinsics.cx_px == 319.5


def test_calibration_is_for_real_cameras_only(_parse):
    def calibrate(data):
        data["cameras"][0]["intrinsics"] = {"fx_px": 290.0, "fy_px": 290.0, "cx_px": 160.0, "cy_px": 120.0}

    with pytest.raises(ConfigError) as raised:
        _parse(calibrate)
    assert any(
        "cameras[0].intrinsics: the simulator renders ideal cameras" in line for line in raised.value.problems
    )


def test_calibrated_real_camera_model(_parse):
    def real(data):
        data["backend"] = {"kind": "zenoh", "endpoints": ["tcp/127.0.0.1:7447"], "key_prefix": "stow/cell"}
        data["cameras"][0]["intrinsics"] = {"fx_px": 300.0, "fy_px": 301.0, "cx_px": 161.0, "cy_px": 119.0}
        data["cameras"][0]["distortion"] = [-0.1, 0.01, 0.0, 0.0, 0.0]

    cell = _parse(real)
    model = camera_model(cell.config.cameras[0])
    assert (model.intrinsics.fx_px, model.intrinsics.fy_px, model.intrinsics.cx_px) == (300.0, 301.0, 161.0)
    assert model.distortion == (-0.1, 0.01, 0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (
            lambda d: d["cameras"][0].update(intrinsics={"fx_px": 300.0, "fy_px": 300.0, "cx_px": 160.0}),
            "cameras[0].intrinsics.cy_px: required field is missing",
        ),
        (
            lambda d: d["cameras"][0].update(
                intrinsics={"fx_px": -3.0, "fy_px": 300.0, "cx_px": 160.0, "cy_px": 120.0}
            ),
            "cameras[0].intrinsics.fx_px",
        ),
        (lambda d: d["cameras"][0].update(distortion=[0.1, 0.0]), "cameras[0].distortion"),
        (
            lambda d: d["cameras"][0].update(
                intrinsics={"fx_px": 300.0, "fy_px": 300.0, "cx_px": 900.0, "cy_px": 120.0}
            ),
            "principal point (900.0, 120.0) lies outside the 640x480 image",
        ),
        (lambda d: d["cameras"][0].update(focal_px=300.0), "cameras[0].focal_px: unknown key"),
    ],
)
def test_bad_calibration_is_one_line_naming_the_field(_parse, mutate, expected):
    def real(data):
        data["backend"] = {"kind": "zenoh", "endpoints": ["tcp/127.0.0.1:7447"], "key_prefix": "stow/cell"}
        mutate(data)

    with pytest.raises(ConfigError) as raised:
        _parse(real)
    assert any(expected in line for line in raised.value.problems), raised.value.problems
    assert all("\n" not in line for line in raised.value.problems)
