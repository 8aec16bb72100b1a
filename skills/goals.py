"""Goals from a demonstration: keyframes, and how they map onto a different scene.

A demonstration holds, for each skill of one successful stow, the **keyframe** at its end:
every object's pose in the shelf frame (see :mod:`skills.scene`). A planner needs, for the
scene it actually faces, a goal pose per object in the world frame. The same demonstration
serves other shelf widths and object counts by this rule (:func:`goals_for`):

1. **Matching.** The item matches the item. Shelf objects are ranked by the distance of
   their centre from the wall they lean towards (rank 0 is against it) and match by rank.
   Scene objects beyond the demo's count get a **stay** goal (stay inside the shelf and
   upright: a penalty, no target pose); demo objects beyond the scene's count are dropped.
   If the demo leaned the other way, its keyframes are mirrored across the shelf's centre
   plane first.
2. **Shelf objects** keep the demo object's orientation in the shelf frame and its depth
   (shifted just enough to fit between the open front and the back wall, or centred in
   depth if the object is deeper than the shelf).
   Across the width they keep their place *in the stack*: the goal's distance from the lean
   wall is the scene's own stack (the thicknesses of the lower-ranked scene objects, plus
   half its own) plus the demo object's slack (how far its centre was from where a tight
   stack of the demo's objects would put it). Height: resting on the board in that
   orientation.
3. **The item in the shelf** keeps the demo's orientation and depth; across the width it
   keeps the demo's gap between its near face and the stack's free edge (computed from the
   shelf objects' goal poses of the same keyframe), clipped so it stays inside the free
   space; it rests on the board.
4. **The item on the table** (the push keyframe): the scene item's start pose moved by the
   demo item's displacement during that skill (shelf frame), i.e. the same overhang. The
   table does not mirror with the lean direction, so neither does this displacement.
5. Objects the skill should not move (the shelf objects during push, the item during sweep)
   get their current pose as the goal.

Which of these rules a skill's goal follows is declared by its primitive
(:mod:`skills.registry`): ``keeps_shelf_objects`` (rule 5 for the shelf objects, else rule
2) and ``item_goal``: ``keep`` (rule 5), ``shift`` (rule 4) or ``place`` (rule 3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from skills.geometry.rotations import matrix_to_quaternion, quaternion_to_matrix, rotation_about
from skills.registry import primitive
from skills.scene import ObjectState, SceneState, ShelfGeometry, lean_sign_of

_MIRROR = np.diag([1.0, -1.0, 1.0])


@dataclass(frozen=True)
class KeyframeObject:
    """One object of a keyframe, in the shelf frame.

    Attributes:
        name: Object name in the demonstrated cell.
        role: ``shelf`` or ``item``.
        size_m: Bounding-box extent along the object's own x, y, z, (3,).
        upright_axis: The object's own axis that points up when it stands.
        position_in_shelf_m: Centre, (3,).
        quaternion_wxyz_in_shelf: Orientation, (4,).
    """

    name: str
    role: Literal["shelf", "item"]
    size_m: tuple[float, float, float]
    upright_axis: int
    position_in_shelf_m: tuple[float, float, float]
    quaternion_wxyz_in_shelf: tuple[float, float, float, float]

    def rotation_in_shelf(self) -> np.ndarray:
        """Rotation matrix (3, 3), object to shelf frame."""
        return quaternion_to_matrix(np.array(self.quaternion_wxyz_in_shelf))

    def mirrored(self) -> KeyframeObject:
        """This object reflected across the shelf's x-z plane (y -> -y)."""
        x, y, z = self.position_in_shelf_m
        rotation = _MIRROR @ self.rotation_in_shelf() @ _MIRROR
        return KeyframeObject(
            self.name,
            self.role,
            self.size_m,
            self.upright_axis,
            (x, -y, z),
            tuple(float(v) for v in matrix_to_quaternion(rotation)),
        )


@dataclass(frozen=True)
class Keyframe:
    """The scene at the end of one skill (or at the start, ``after_skill="start"``).

    Attributes:
        after_skill: ``start``, ``sweep``, ``push`` or ``transport``.
        objects: Shelf objects first, then the item.
    """

    after_skill: str
    objects: tuple[KeyframeObject, ...]

    def mirrored(self) -> Keyframe:
        """The keyframe reflected across the shelf's centre plane."""
        return Keyframe(self.after_skill, tuple(obj.mirrored() for obj in self.objects))


@dataclass(frozen=True)
class Demonstration:
    """One successful stow: the start and one keyframe per skill.

    Attributes:
        cell_id: The cell it was recorded in.
        seed: That cell's seed.
        shelf_width_m: Its shelf's inner width.
        lean_sign: +1 if its objects leaned towards the shelf's -y wall, else -1.
        skills: The skills in order.
        parameters: Per skill, the physical parameters that were executed.
        start: The scene before the first skill.
        keyframes: One per skill, in order.
    """

    cell_id: str
    seed: int
    shelf_width_m: float
    lean_sign: float
    skills: tuple[str, ...]
    parameters: dict[str, dict[str, float]]
    start: Keyframe
    keyframes: tuple[Keyframe, ...]

    def keyframe(self, skill: str) -> Keyframe:
        """The keyframe at the end of ``skill``."""
        return self.keyframes[self.skills.index(skill)]

    def before(self, skill: str) -> Keyframe:
        """The keyframe the demonstrated ``skill`` started from."""
        index = self.skills.index(skill)
        return self.start if index == 0 else self.keyframes[index - 1]


@dataclass(frozen=True)
class ObjectGoal:
    """What one scene object should do during a skill.

    Attributes:
        name: Scene object name.
        kind: ``pose`` (reach the pose) or ``stay`` (stay inside the shelf, upright).
        matched: The demo object it was matched with (None for ``stay``/current-pose goals).
        position_in_world_m: Goal centre (``pose`` only), (3,).
        quaternion_wxyz_in_world: Goal orientation (``pose`` only), (4,).
    """

    name: str
    kind: Literal["pose", "stay"]
    matched: str | None
    position_in_world_m: tuple[float, float, float] | None = None
    quaternion_wxyz_in_world: tuple[float, float, float, float] | None = None


@dataclass(frozen=True)
class SkillGoal:
    """The goal of one skill in one scene, one entry per scene object (scene order)."""

    skill: str
    objects: tuple[ObjectGoal, ...]

    def of(self, name: str) -> ObjectGoal:
        """The goal of the named scene object."""
        return next(goal for goal in self.objects if goal.name == name)


def keyframe_from_scene(scene: SceneState, after_skill: str) -> Keyframe:
    """The keyframe of a (simulated or perceived) scene."""
    inverse = rotation_about("z", scene.shelf.yaw_rad).T
    objects = []
    for obj in scene.objects:
        rotation = inverse @ obj.rotation_in_world()
        objects.append(
            KeyframeObject(
                name=obj.name,
                role=obj.role,  # type: ignore[arg-type]
                size_m=tuple(float(v) for v in obj.size_m),
                upright_axis=obj.upright_axis,
                position_in_shelf_m=tuple(
                    float(v) for v in scene.shelf.to_shelf_frame(np.array(obj.position_in_world_m))
                ),
                quaternion_wxyz_in_shelf=tuple(float(v) for v in matrix_to_quaternion(rotation)),
            )
        )
    return Keyframe(after_skill, tuple(objects))


# -- the mapping ---------------------------------------------------------------------------


def _wall_distance_m(y_in_shelf_m: float, width_m: float, lean_sign: float) -> float:
    return y_in_shelf_m + width_m / 2 if lean_sign > 0 else width_m / 2 - y_in_shelf_m


def _ranked(objects, width_m: float, lean_sign: float, y_of) -> list:
    return sorted(objects, key=lambda obj: _wall_distance_m(y_of(obj), width_m, lean_sign))


def _corners(size_m, rotation: np.ndarray, position: np.ndarray) -> np.ndarray:
    half = np.array(size_m) / 2
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return position + (signs * half) @ rotation.T


def _resting_z_m(size_m, rotation_in_shelf: np.ndarray) -> float:
    """Centre height that puts the lowest corner on the board (z = 0 in the shelf frame)."""
    return float(-_corners(size_m, rotation_in_shelf, np.zeros(3))[:, 2].min())


def _fit_depth_m(x_m: float, size_m, rotation_in_shelf: np.ndarray, depth_m: float) -> float:
    """``x_m`` shifted so the box lies within [0, depth_m] along the shelf's depth."""
    xs = _corners(size_m, rotation_in_shelf, np.zeros(3))[:, 0]
    low, high = -xs.min(), depth_m - xs.max()  # allowed range of the centre
    return (low + high) / 2 if low > high else float(np.clip(x_m, low, high))


def _thickness_m(obj) -> float:
    return float(obj.size_m[1])  # shelf objects stand with their own y across the shelf


def _to_world(shelf: ShelfGeometry, position_in_shelf: np.ndarray, rotation_in_shelf: np.ndarray):
    rotation = rotation_about("z", shelf.yaw_rad) @ rotation_in_shelf
    position = shelf.to_world_frame(position_in_shelf)
    return (
        tuple(float(v) for v in position),
        tuple(float(v) for v in matrix_to_quaternion(rotation)),
    )


def _current(obj: ObjectState) -> ObjectGoal:
    return ObjectGoal(obj.name, "pose", None, obj.position_in_world_m, obj.quaternion_wxyz_in_world)


def goals_for(
    demonstration: Demonstration, skill: str, scene: SceneState, lean_sign: float | None = None
) -> SkillGoal:
    """The goal of ``skill`` in ``scene`` (the module docstring states the rule).

    Args:
        demonstration: The demonstration (any shelf width and object count).
        skill: One of the demonstration's skills.
        scene: The scene the skill starts from.
        lean_sign: The side the run already decided (the decision's context); None decides
            it from ``scene`` alone (:func:`skills.scene.lean_sign_of`).

    Raises:
        KeyError: The demonstration has no keyframe for ``skill``.
    """
    if skill not in demonstration.skills:
        raise KeyError(
            f"the demonstration has no {skill!r} keyframe (it has {', '.join(demonstration.skills)})"
        )
    traits = primitive(skill)
    shelf = scene.shelf
    lean_sign = lean_sign_of(scene) if lean_sign is None else float(lean_sign)
    keyframe, before = demonstration.keyframe(skill), demonstration.before(skill)
    if lean_sign != demonstration.lean_sign:
        keyframe, before = keyframe.mirrored(), before.mirrored()
    demo_width = demonstration.shelf_width_m

    scene_shelf = [obj for obj in scene.objects if obj.role == "shelf"]
    scene_item = next(obj for obj in scene.objects if obj.role == "item")
    demo_shelf = [obj for obj in keyframe.objects if obj.role == "shelf"]
    demo_item = next(obj for obj in keyframe.objects if obj.role == "item")
    # Ranks come from where the objects stood when the skill began (both in the demo and
    # in the scene): a keyframe's objects may have moved, their identity has not.
    demo_start = {obj.name: obj for obj in before.objects}
    demo_ranked = _ranked(
        demo_shelf, demo_width, lean_sign, lambda obj: demo_start[obj.name].position_in_shelf_m[1]
    )
    scene_ranked = _ranked(
        scene_shelf,
        shelf.width_m,
        lean_sign,
        lambda obj: shelf.to_shelf_frame(np.array(obj.position_in_world_m))[1],
    )

    goals: dict[str, ObjectGoal] = {}
    wall_y = -shelf.width_m / 2 if lean_sign > 0 else shelf.width_m / 2
    demo_stack, scene_stack = 0.0, 0.0
    stack_edge_y = wall_y
    for rank, obj in enumerate(scene_ranked):
        if traits.keeps_shelf_objects:  # e.g. push must leave every shelf object where it is
            goals[obj.name] = _current(obj)
            continue
        if rank >= len(demo_ranked):
            goals[obj.name] = ObjectGoal(obj.name, "stay", None)
            continue
        demo = demo_ranked[rank]
        slack = (
            _wall_distance_m(demo.position_in_shelf_m[1], demo_width, lean_sign)
            - demo_stack
            - _thickness_m(demo) / 2
        )
        distance = scene_stack + _thickness_m(obj) / 2 + slack
        rotation = demo.rotation_in_shelf()
        x = _fit_depth_m(demo.position_in_shelf_m[0], obj.size_m, rotation, shelf.depth_m)
        position = np.array([x, wall_y + lean_sign * distance, _resting_z_m(obj.size_m, rotation)])
        world = _to_world(shelf, position, rotation)
        goals[obj.name] = ObjectGoal(obj.name, "pose", demo.name, *world)
        corners = _corners(obj.size_m, rotation, position)[:, 1]
        edge = corners.max() if lean_sign > 0 else corners.min()
        stack_edge_y = max(stack_edge_y, edge) if lean_sign > 0 else min(stack_edge_y, edge)
        demo_stack += _thickness_m(demo)
        scene_stack += _thickness_m(obj)

    if traits.item_goal == "keep":
        goals[scene_item.name] = _current(scene_item)
    elif traits.item_goal == "shift":
        demo_before = next(obj for obj in demonstration.before(skill).objects if obj.role == "item")
        demo_after = next(obj for obj in demonstration.keyframe(skill).objects if obj.role == "item")
        shift = np.array(demo_after.position_in_shelf_m) - np.array(demo_before.position_in_shelf_m)
        turn = demo_after.rotation_in_shelf() @ demo_before.rotation_in_shelf().T
        inverse = rotation_about("z", shelf.yaw_rad).T
        start_position = shelf.to_shelf_frame(np.array(scene_item.position_in_world_m))
        start_rotation = inverse @ scene_item.rotation_in_world()
        world = _to_world(shelf, start_position + shift, turn @ start_rotation)
        goals[scene_item.name] = ObjectGoal(scene_item.name, "pose", demo_item.name, *world)
    else:  # "place" (transport): the item into the free space, the demo's gap from the stack
        demo_edge = -demo_width / 2 if lean_sign > 0 else demo_width / 2
        for obj in demo_shelf:
            ys = _corners(obj.size_m, obj.rotation_in_shelf(), np.array(obj.position_in_shelf_m))[:, 1]
            demo_edge = max(demo_edge, ys.max()) if lean_sign > 0 else min(demo_edge, ys.min())
        rotation = demo_item.rotation_in_shelf()
        demo_ys = _corners(demo_item.size_m, rotation, np.array(demo_item.position_in_shelf_m))[:, 1]
        demo_near = demo_ys.min() if lean_sign > 0 else demo_ys.max()
        gap = lean_sign * (demo_near - demo_edge)
        local_ys = _corners(scene_item.size_m, rotation, np.zeros(3))[:, 1]
        near_offset = local_ys.min() if lean_sign > 0 else local_ys.max()  # near face from the centre
        far_offset = local_ys.max() if lean_sign > 0 else local_ys.min()
        centre_y = stack_edge_y + lean_sign * gap - near_offset
        free_wall_y = -wall_y
        if lean_sign * (centre_y + far_offset - free_wall_y) > 0:  # past the free wall: clip
            centre_y = free_wall_y - far_offset
        x = _fit_depth_m(demo_item.position_in_shelf_m[0], scene_item.size_m, rotation, shelf.depth_m)
        position = np.array([x, centre_y, _resting_z_m(scene_item.size_m, rotation)])
        world = _to_world(shelf, position, rotation)
        goals[scene_item.name] = ObjectGoal(scene_item.name, "pose", demo_item.name, *world)
    return SkillGoal(skill, tuple(goals[obj.name] for obj in scene.objects))
