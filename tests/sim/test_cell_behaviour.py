"""The simulated cell's behaviour on the main cell: resets, holding still, cameras."""

import gc

import numpy as np
import pytest

from executive.backends.sim.cell import SimCell
from executive.config.loading import load_cell


@pytest.fixture(scope="module")
def main_cell():
    cell = load_cell("cell_configs/shelf_035.yaml")
    sim = SimCell(cell, 0, render=True)
    yield cell, sim
    sim.close()


def test_new_seed_resets_without_rebuilding(main_cell):
    _, sim = main_cell
    model_before = sim.model
    info = sim.reset(11)
    assert not info.rebuilt and sim.model is model_before
    sizes = {o.name: o.size_m for o in sim.state().objects}
    sim.reset(12)
    assert {o.name: o.size_m for o in sim.state().objects} != sizes  # random boxes resized


def test_in_place_resize_matches_a_rebuilt_model(main_cell):
    cell, sim = main_cell
    sim.reset(21)
    fresh = SimCell(cell, 21)
    try:
        for field in (
            "geom_size",
            "geom_rbound",
            "geom_aabb",
            "bvh_aabb",  # regression: a stale one dropped contacts with a grown box
            "body_mass",
            "body_inertia",
            "body_subtreemass",
            "dof_invweight0",
        ):
            np.testing.assert_allclose(
                getattr(sim.model, field), getattr(fresh.model, field), rtol=1e-9, atol=1e-12, err_msg=field
            )
    finally:
        fresh.close()


def test_catalog_cell_keeps_its_model_across_seeds():
    cell = load_cell("cell_configs/setup_c.yaml")
    with SimCell(cell, 0) as sim:
        model = sim.model
        assert not sim.reset(1).rebuilt and sim.model is model


def test_holding_still_disturbs_nothing(main_cell):
    _, sim = main_cell
    sim.reset(3)
    before = sim.state()
    sim.hold(20)
    after = sim.state()
    for a, b in zip(before.objects, after.objects):
        assert np.linalg.norm(np.subtract(a.position_in_world_m, b.position_in_world_m)) < 0.002, a.name
    assert (
        np.linalg.norm(np.subtract(before.gripper.position_in_world_m, after.gripper.position_in_world_m))
        < 0.01
    )


def test_cameras_render_the_scene(main_cell):
    cell, sim = main_cell
    images = {}
    for camera in cell.config.cameras:
        image = sim.render(camera.name)
        width, height = camera.resolution_px
        assert image.shape == (height, width, 3) and image.dtype == np.uint8
        assert image.std() > 10  # not a blank frame
        images[camera.name] = image
    assert not np.array_equal(images["top"], images["side"])
    # The side camera sees the shelf objects: moving to another seed changes its image.
    sim.reset(4)
    assert np.abs(sim.render("side").astype(int) - images["side"].astype(int)).mean() > 1.0
    with pytest.raises(KeyError):
        sim.render("nonexistent")


def test_cameras_still_render_after_a_model_rebuild(main_cell):
    # Regression: robosuite left the old render context to the garbage collector, which
    # then freed the new context's framebuffers; every later frame was the same stale one.
    _, sim = main_cell
    sim.reset(5)
    before = {name: sim.render(name) for name in ("top", "side")}
    assert sim.reset(5, force_rebuild=True).rebuilt
    gc.collect()
    after = {name: sim.render(name) for name in ("top", "side")}
    assert not np.array_equal(after["top"], after["side"])
    for name in ("top", "side"):
        assert np.abs(after[name].astype(int) - before[name].astype(int)).mean() < 2.0, name


def test_set_densities_scales_mass_and_inertia_and_keeps_the_state(main_cell):
    _, sim = main_cell
    sim.reset(31)
    name = sim.scene_sample.objects[0].spec.name
    body = sim.env.object_body_ids[name]
    density = sim.scene_sample.objects[0].spec.density_kg_m3
    mass, inertia, subtree = (
        float(sim.model.body_mass[body]),
        sim.model.body_inertia[body].copy(),
        float(sim.model.body_subtreemass[body]),
    )
    qpos, qvel = sim.data.qpos.copy(), sim.data.qvel.copy()
    sim.set_densities({name: 2.5 * density})
    np.testing.assert_allclose(sim.model.body_mass[body], 2.5 * mass, rtol=1e-12)
    np.testing.assert_allclose(sim.model.body_inertia[body], 2.5 * inertia, rtol=1e-12)
    np.testing.assert_allclose(sim.model.body_subtreemass[body], 2.5 * subtree, rtol=1e-12)  # mj_setConst ran
    assert np.array_equal(sim.data.qpos, qpos) and np.array_equal(sim.data.qvel, qvel)  # the state is kept
    assert sim.scene_sample.objects[0].spec.density_kg_m3 == 2.5 * density
    info = sim.reset(31)  # the seed's own density back, in place
    assert not info.rebuilt
    np.testing.assert_allclose(sim.model.body_mass[body], mass, rtol=1e-9)
    np.testing.assert_allclose(sim.model.body_inertia[body], inertia, rtol=1e-9)


def test_set_densities_refuses_unknown_objects_and_bad_densities(main_cell):
    _, sim = main_cell
    name = sim.scene_sample.objects[0].spec.name
    masses = sim.model.body_mass.copy()
    with pytest.raises(ValueError, match="no object named nothing_here"):
        sim.set_densities({"nothing_here": 100.0})
    for bad in (0.0, -5.0, float("nan")):
        with pytest.raises(ValueError, match=f"{name}: density must be a positive number"):
            sim.set_densities({name: bad})
    assert np.array_equal(sim.model.body_mass, masses)  # nothing changed


def test_a_composite_whose_density_changed_is_rebuilt_not_resized():
    """A lint roller (cylinders) given another density: the next reset rebuilds the model
    (an in-place resize would give its cylinders the bounding box's size)."""
    cell = load_cell("cell_configs/setup_c.yaml")
    with SimCell(cell, 0) as sim, SimCell(cell, 0) as fresh:
        roller = next(p.spec.name for p in sim.scene_sample.objects if len(p.spec.parts) > 1)
        sim.set_densities(
            {
                roller: 3.0
                * next(p.spec.density_kg_m3 for p in sim.scene_sample.objects if p.spec.name == roller)
            }
        )
        assert sim.reset(0).rebuilt
        for field in ("geom_size", "body_mass", "body_inertia"):
            np.testing.assert_allclose(
                getattr(sim.model, field), getattr(fresh.model, field), rtol=1e-9, err_msg=field
            )
