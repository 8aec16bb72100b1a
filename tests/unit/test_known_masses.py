"""The masses a planner is told: a warehouse's record error, fixed per object and scene seed."""

import dataclasses

import pytest

from executive.cell.known_masses import mass_record_factor, with_recorded_masses
from executive.cell.services import CellServices
from executive.config.loading import load_cell
from executive.tree.records import PlanBudget, SkillRequest
from skills.scene import ObjectState, SceneState, ShelfGeometry


def _scene(masses_kg: dict[str, float | None]) -> SceneState:
    objects = tuple(
        ObjectState(
            name, "shelf", (0.16, 0.04, 0.28), (0.1, 0.0, 0.95), (1.0, 0.0, 0.0, 0.0), 2, "random_box", mass
        )
        for name, mass in masses_kg.items()
    )
    shelf = ShelfGeometry(
        position_in_world_m=(0.0, -0.05, 0.81), yaw_rad=0.0, width_m=0.3, depth_m=0.25, inner_height_m=0.4
    )
    return SceneState(objects=objects, fixtures=(), shelf=shelf, gripper=None, time_s=0.0)


def test_a_record_factor_is_fixed_per_seed_and_name_and_spreads_over_its_range():
    assert mass_record_factor(7, "shelf_0", 0.2) == mass_record_factor(7, "shelf_0", 0.2)
    factors = [mass_record_factor(seed, "shelf_0", 0.2) for seed in range(400)]
    assert all(0.8 <= f <= 1.2 for f in factors)
    assert min(factors) < 0.82 and max(factors) > 1.18  # uniform over the range, not a constant
    assert mass_record_factor(7, "shelf_0", 0.2) != mass_record_factor(7, "shelf_1", 0.2)
    assert mass_record_factor(7, "shelf_0", 0.0) == 1.0
    with pytest.raises(ValueError, match=r"mass error fraction must lie in \[0, 1\) \(got 1.5\)"):
        mass_record_factor(7, "shelf_0", 1.5)


def test_known_masses_get_their_record_and_unknown_ones_stay_unknown():
    scene = _scene({"shelf_0": 0.5, "shelf_1": None, "item": 0.3})
    told = with_recorded_masses(scene, 1000, 0.2)
    assert told.objects[1].mass_kg is None
    assert told.objects[0].mass_kg == pytest.approx(0.5 * mass_record_factor(1000, "shelf_0", 0.2))
    assert told.objects[2].mass_kg == pytest.approx(0.3 * mass_record_factor(1000, "item", 0.2))
    assert told.objects[0].mass_kg != 0.5
    assert [o.position_in_world_m for o in told.objects] == [o.position_in_world_m for o in scene.objects]
    assert scene.objects[0].mass_kg == 0.5  # the perceived scene is not changed
    assert with_recorded_masses(scene, 1000, 0.0) is scene


class _RecordingPlanner:
    """Records the scene it is asked to plan on, then stops the plan."""

    def __init__(self):
        self.scenes = []

    def plan(self, skill, scene, **kwargs):
        self.scenes.append(scene)
        raise StopIteration


@pytest.mark.parametrize("fraction", [0.0, 0.2])
def test_the_planner_is_told_the_recorded_masses_of_the_runs_seed(fraction):
    cell = load_cell("cell_configs/shelf_035.yaml")
    model = cell.config.model.model_copy(update={"mass_error_fraction": fraction})
    cell = dataclasses.replace(cell, config=cell.config.model_copy(update={"model": model}))
    scene = _scene({"shelf_0": 0.5, "item": 0.3})
    planner = _RecordingPlanner()
    services = CellServices(cell, robot=None, perceive=lambda: scene, planner=planner, seed=1003)
    step = next(step for step in cell.config.skills if step.skill == "push")
    request = SkillRequest(
        skill="push",
        source="planner",
        bounds=tuple((name, float(low), float(high)) for name, (low, high) in step.bounds.items()),
        budget=PlanBudget(optimizer="random_shooting", samples=8, iterations=1, time_limit_s=1.0),
        max_duration_s=step.max_duration_s,
    )
    for _ in range(2):  # every plan of the run sees the same records
        with pytest.raises(StopIteration):
            services.plan(request, scene, seed=5)
    told = [s.objects[0].mass_kg for s in planner.scenes]
    assert told[0] == told[1] == pytest.approx(0.5 * mass_record_factor(1003, "shelf_0", fraction))
    assert (told[0] == 0.5) is (fraction == 0.0)
