"""The shelf_035 demonstration's goals mapped onto other widths and object counts."""

import numpy as np
import pytest

from executive.backends.sim.cell import SimCell
from executive.config.demonstrations import DEMOS_DIR, load_demonstration
from executive.config.loading import load_cell
from skills.geometry.rotations import quaternion_to_matrix
from skills.goals import goals_for
from skills.scene import ObjectState

CELLS = ["shelf_035", "shelf_018", "setup_a", "setup_b", "setup_c", "setup_d", "setup_e", "setup_f"]
DEMO = load_demonstration(DEMOS_DIR / "shelf_035_sweep_push_transport.yaml")


def _at_goal(obj: ObjectState, goal) -> ObjectState:
    return ObjectState(
        obj.name,
        obj.role,
        obj.size_m,
        goal.position_in_world_m,
        goal.quaternion_wxyz_in_world,
        obj.upright_axis,
    )


@pytest.fixture(scope="module", params=CELLS)
def scene(request):
    sim = SimCell(load_cell(f"cell_configs/{request.param}.yaml"), 0)
    yield sim.state()
    sim.close()


def test_every_object_gets_one_goal_and_counts_follow_the_rule(scene):
    shelf_objects = [obj for obj in scene.objects if obj.role == "shelf"]
    for skill in DEMO.skills:
        goal = goals_for(DEMO, skill, scene)
        assert [g.name for g in goal.objects] == [obj.name for obj in scene.objects]
        matched = [g for g in goal.objects if g.matched is not None and g.name != "item"]
        stays = [g for g in goal.objects if g.kind == "stay"]
        if skill == "push":
            assert not stays  # nothing but the item should move
        else:
            assert len(matched) == min(3, len(shelf_objects))
            assert len(stays) == max(0, len(shelf_objects) - 3)


def test_stowed_goals_are_inside_upright_and_do_not_overlap(scene):
    goal = goals_for(DEMO, "transport", scene)
    intervals = []
    for obj in scene.objects:
        target = goal.of(obj.name)
        if target.kind != "pose":
            continue
        placed = _at_goal(obj, target)
        assert scene.shelf.protrusion_m(placed.corners_in_world_m()) < 0.002, obj.name
        assert placed.tilt_deg() < 2.0, obj.name
        ys = scene.shelf.to_shelf_frame(placed.corners_in_world_m())[:, 1]
        intervals.append((ys.min(), ys.max()))
    intervals.sort()
    for (_, high), (low, _) in zip(intervals, intervals[1:]):
        assert low >= high - 0.003  # side by side across the width, not inside each other


def test_push_goal_keeps_the_demo_overhang(scene):
    before = next(obj for obj in DEMO.start.objects if obj.role == "item")
    after = next(obj for obj in DEMO.keyframe("push").objects if obj.role == "item")
    demo_shift = np.array(after.position_in_shelf_m) - np.array(before.position_in_shelf_m)
    item = next(obj for obj in scene.objects if obj.role == "item")
    target = goals_for(DEMO, "push", scene).of(item.name)
    shift = scene.shelf.to_shelf_frame(np.array(target.position_in_world_m)) - scene.shelf.to_shelf_frame(
        np.array(item.position_in_world_m)
    )
    np.testing.assert_allclose(shift, demo_shift, atol=1e-5)  # the table never mirrors
    turn = quaternion_to_matrix(np.array(target.quaternion_wxyz_in_world)) @ item.rotation_in_world().T
    assert np.degrees(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1, 1))) < 5.0


def test_mirrored_scene_mirrors_the_goals(scene):
    from dataclasses import replace

    flipped = replace(
        DEMO,
        lean_sign=-DEMO.lean_sign,
        start=DEMO.start.mirrored(),
        keyframes=tuple(k.mirrored() for k in DEMO.keyframes),
    )
    original = goals_for(DEMO, "transport", scene)
    again = goals_for(flipped, "transport", scene)  # mirrored twice: the same goals
    for first, second in zip(original.objects, again.objects):
        if first.kind == "pose":
            np.testing.assert_allclose(first.position_in_world_m, second.position_in_world_m, atol=1e-9)
