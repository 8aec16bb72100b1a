"""The vision pipeline on rendered scenes: a few fixed scenes with honest tolerances.

Tolerances: the benchmark's medians are about 0.5 mm / 0.01 deg (top) and 1 mm / 0.1 deg
(side); a found object here must be within 5 mm and 2 deg, the pipeline's targets (5 mm,
3 deg) with a margin only on the angle. Seeds 0 of setup_a, setup_c, setup_d and setup_f were looked at
during development (setup_d: the 2.8 cm book and the 4 cm sugar box, thin front faces;
setup_c and setup_f: the lint roller and the Clorox bottle, which are no cuboids). setup_f
seed 0 holds the book between the Kellogg's box and the leaning lint roller: with OpenCV's
default SIFT contrast threshold its dim spine gave 11 matches and it was not found.
"""

import json

import numpy as np
import pytest

from executive.cell.open import open_cell, reference_database
from executive.config.geometry import camera_model, cell_geometry
from executive.config.loading import load_cell
from executive.perceive import perceive_scene
from perception.camera import Camera
from perception.pipeline import ObjectView, PosePipeline
from tests.cli_helpers import run_executive


@pytest.fixture(scope="module", params=["setup_a", "setup_c", "setup_d", "setup_f"])
def perceived(request):
    cell = load_cell(f"cell_configs/{request.param}.yaml")
    database = reference_database(cell, source="")
    with open_cell(cell, 0, render=True) as session:
        yield session, database, perceive_scene(session, database)


def test_every_object_found_within_tolerance(perceived):
    _, _, result = perceived
    objects = result.report["objects"]
    assert {o["camera"] for o in objects} == {"top", "side"}
    for obj in objects:
        assert obj["found"], obj
        assert obj["inliers"] >= 12
        assert obj["position_error_mm"] < 5.0, obj
        assert obj["angle_error_deg"] < 2.0, obj


def test_an_object_out_of_view_is_not_found(perceived):
    session, database, _ = perceived
    item = next(entry for entry in session.manifest if entry.role == "item")
    camera = session.cameras["side"]
    assert isinstance(camera, Camera)
    # The side camera faces the shelf; the item lies on the table behind it.
    view = ObjectView("item", item.texture_key, "item", item.size_m, 1, "+z", "table")
    frame = PosePipeline(database, cell_geometry(session.cell.config)).perceive(
        "side", camera.model, camera.capture(), [view]
    )
    assert not frame.detections[0].found and frame.detections[0].state is None


def test_rendered_camera_matches_the_camera_model(perceived):
    session, _, _ = perceived
    # The item's top-face centre, projected with perception's model, lands on the item in
    # the rendered frame (its texture differs from the white table around it).
    camera = session.cameras["top"]
    item = next(o for o in session.ground_truth().objects if o.role == "item")
    centre = np.array(item.position_in_world_m) + [0, 0, item.size_m[2] / 2]
    top = next(c for c in session.cell.config.cameras if c.name == "top")
    u, v = camera_model(top).project(centre[None])[0]
    image = camera.capture()
    assert image.shape == (480, 640, 3)
    assert image[int(round(v)), int(round(u))].astype(int).sum() < 3 * 240  # not the white table


def test_renders_filter_textures_anisotropically(perceived):
    session, _, _ = perceived
    from executive.backends.sim.texture_filtering import enable_anisotropic_filtering

    sim = session.simulator  # the renderer's GL context is the simulator's own

    sim.render("side")  # binds the cell's GL context
    context = sim.env.sim._render_context_offscreen
    assert enable_anisotropic_filtering(sim.env.sim.model._model, context.con) >= len(
        sim.scene_sample.objects
    )


def test_the_curved_clorox_bottle_is_found_by_its_relief():
    # setup_f seed 0: the jug lies on the table; its top is two cylinders, not a plane.
    cell = load_cell("cell_configs/setup_f.yaml")
    database = reference_database(cell, source="")
    assert "+z" in database.entry("clorox_bottle").reliefs_m
    assert not database.entry("kelloggs_box").reliefs_m  # a box is its own cuboid
    with open_cell(cell, 0, render=True) as session:
        report = perceive_scene(session, database).report
    item = next(o for o in report["objects"] if o["name"] == "item")
    assert item["found"], item
    assert item["position_error_mm"] < 5.0 and item["angle_error_deg"] < 2.0, item


def test_random_box_textures_do_not_depend_on_the_seed():
    cell = load_cell("cell_configs/shelf_035.yaml")
    from executive.backends.sim.scene_sampling import sample_scene

    keys = [tuple(p.spec.texture_key for p in sample_scene(cell, seed).objects) for seed in (0, 1, 2)]
    assert keys[0] == keys[1] == keys[2]
    assert len(set(keys[0])) == len(keys[0])  # one texture per slot


def test_perceive_and_build_db_commands(tmp_path):
    built = run_executive(
        "perception", "build-db", "cell_configs/setup_a.yaml", "--out", str(tmp_path / "db")
    )
    assert built.returncode == 0, built.stderr
    assert (tmp_path / "db" / "index.json").is_file()
    report_path = tmp_path / "report.json"
    done = run_executive(
        "perceive",
        "cell_configs/setup_a.yaml",
        "--seed",
        "0",
        "--db",
        str(tmp_path / "db"),
        "--report",
        str(report_path),
        "--save-images",
        str(tmp_path / "images"),
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "note:" not in done.stderr  # everything came from the database on disk
    report = json.loads(report_path.read_text())
    assert set(report["ms_per_frame"]) == {"top", "side"}
    for obj in report["objects"]:
        assert {"name", "camera", "found", "position_error_mm", "angle_error_deg", "inliers"} <= set(obj)
    assert sorted(p.name for p in (tmp_path / "images").iterdir()) == [
        "setup_a_seed0_side.png",
        "setup_a_seed0_top.png",
    ]


def test_perceive_rejects_a_bad_cell(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("cell_id: x\n")
    done = run_executive("perceive", str(bad))
    assert done.returncode == 2 and "Traceback" not in done.stderr
