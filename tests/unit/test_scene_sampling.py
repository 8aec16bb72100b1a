"""Initial scenes drawn from cell files: reproducible, inside the shelf, never overlapping."""

import glob
import math

import numpy as np
import pytest

from executive.backends.sim import scene_sampling
from executive.backends.sim.scene_sampling import SceneError, sample_scene
from executive.config.loading import load_cell, parse_data

CELL_FILES = sorted(glob.glob("cell_configs/*.yaml"))


def _cross_sections(cell, sample):
    shelf = cell.config.shelf
    origin = np.array(shelf.pose.position_in_world_m)
    sections = []
    for placed in sample.objects[:-1]:
        y_in_shelf = placed.position_in_world_m[1] - origin[1]  # shelf yaw is 0 in the cell files
        mirror = 1.0 if sample.lean_towards == "negative_y" else -1.0
        polygon = scene_sampling._cross_section(
            placed.spec.size_m[1], placed.spec.size_m[2], math.radians(placed.tilt_deg), mirror * y_in_shelf
        )
        polygon[:, 0] *= mirror
        sections.append(polygon)
    return sections


@pytest.mark.parametrize("path", CELL_FILES)
def test_same_seed_same_scene(path):
    cell = load_cell(path)
    assert sample_scene(cell, 7) == sample_scene(cell, 7)
    # Tilts are drawn for every cell, so another seed gives another scene.
    assert sample_scene(cell, 7) != sample_scene(cell, 8)


@pytest.mark.parametrize("path", CELL_FILES)
def test_objects_within_ranges_and_shelf(path):
    cell = load_cell(path)
    config = cell.config
    for seed in range(5):
        sample = sample_scene(cell, seed)
        assert [o.spec.name for o in sample.objects] == [
            f"shelf_{i}" for i in range(len(config.shelf_objects.objects))
        ] + ["item"]
        sections = _cross_sections(cell, sample)
        half_width = config.shelf.width_m / 2
        for choice, placed, section in zip(config.shelf_objects.objects, sample.objects, sections):
            tilt = choice.tilt_deg or config.shelf_objects.tilt_deg
            assert tilt.min - 1e-9 <= placed.tilt_deg <= tilt.max + 1e-9
            if choice.random_box is not None:
                low, high = np.array(choice.random_box.size_m.min), np.array(choice.random_box.size_m.max)
                assert np.all(low - 1e-6 <= placed.spec.size_m) and np.all(placed.spec.size_m <= high + 1e-6)
                density = choice.random_box.density_kg_m3
                assert density.min <= placed.spec.density_kg_m3 <= density.max
            # Between the walls and on (just above) the board.
            assert section[:, 0].min() >= -half_width - 1e-9 and section[:, 0].max() <= half_width + 1e-9
            assert section[:, 1].min() == pytest.approx(scene_sampling._DROP_CLEARANCE_M)
        for first in range(len(sections)):
            for second in range(first + 1, len(sections)):
                distance = scene_sampling._convex_distance(sections[first], sections[second])
                assert distance >= config.shelf_objects.gap_m * 0.999


def test_each_object_leans_on_its_neighbour():
    cell = load_cell("cell_configs/shelf_035.yaml")
    sample = sample_scene(cell, 3)
    sections = _cross_sections(cell, sample)
    gap = cell.config.shelf_objects.gap_m
    # Nearest the wall: touches the wall (plus the gap); the others touch their neighbour.
    assert sections[0][:, 0].min() == pytest.approx(-cell.config.shelf.width_m / 2 + gap, abs=1e-6)
    for previous, current in zip(sections, sections[1:]):
        assert scene_sampling._convex_distance(previous, current) == pytest.approx(gap, abs=1e-5)


def test_item_lies_flat_at_the_table_edge():
    cell = load_cell("cell_configs/setup_a.yaml")
    config = cell.config
    edge_y = config.table.center_xy_in_world_m[1] + config.table.size_m[1] / 2
    for seed in range(5):
        item = sample_scene(cell, seed).objects[-1]
        assert item.spec.kind == "amazon_box" and item.spec.size_m == (0.21, 0.288, 0.045)
        end_face_y = item.position_in_world_m[1] + item.spec.size_m[1] / 2
        assert (
            config.table_item.edge_inset_m.min - 1e-9
            <= edge_y - end_face_y
            <= config.table_item.edge_inset_m.max + 1e-9
        )
        assert item.position_in_world_m[2] == pytest.approx(config.table.top_height_m + 0.045 / 2, abs=0.002)


def test_lean_direction_mirrors_the_row():
    cell = load_cell("cell_configs/shelf_035.yaml")
    data = cell.config.model_dump(mode="json")
    data["shelf_objects"]["lean_towards"] = "positive_y"
    mirrored_config = parse_data(type(cell.config), data)
    mirrored = type(cell)(config=mirrored_config, catalog=cell.catalog, path=cell.path)
    left, right = sample_scene(cell, 4), sample_scene(mirrored, 4)
    shelf_y = cell.config.shelf.pose.position_in_world_m[1]
    for a, b in zip(left.objects[:-1], right.objects[:-1]):
        assert a.position_in_world_m[1] - shelf_y == pytest.approx(-(b.position_in_world_m[1] - shelf_y))


def test_impossible_tilt_is_a_clear_error(tmp_path):
    import shutil

    import yaml

    data = yaml.safe_load(open("cell_configs/shelf_018.yaml"))
    data["shelf_objects"]["tilt_deg"] = {"min": 55, "max": 60}
    (tmp_path / "catalog").mkdir()
    shutil.copy("cell_configs/catalog/objects.yaml", tmp_path / "catalog" / "objects.yaml")
    shutil.copytree("cell_configs/demos", tmp_path / "demos", dirs_exist_ok=True)
    (tmp_path / "steep.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(SceneError, match=r"shelf_objects.tilt_deg: seed 0: .*lower the tilt range"):
        sample_scene(load_cell(tmp_path / "steep.yaml"), 0)
