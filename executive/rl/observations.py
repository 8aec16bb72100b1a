"""The observation vector of the RL environments: object slots, gripper and phase, shelf frame.

Every pose is in the shelf frame (origin at the front-centre of the board's top face, x into
the shelf, y across it, z up; :class:`skills.scene.ShelfGeometry`). A rotation is given by
the first two columns of its rotation matrix (object axes x and y in the shelf frame; a
continuous encoding, unlike a quaternion's sign), so 6 numbers.

Layout (float32), in this order:

- :data:`OBJECT_SLOTS` object slots of :data:`SLOT_FEATURES` numbers each: slots
  0..``MAX_SHELF_OBJECTS - 1`` hold the shelf objects in scene order (``shelf_0``,
  ``shelf_1``, ...; the slots a cell with fewer objects leaves empty are all zeros), the last
  slot holds the item. Per slot: ``position_in_shelf_m`` (3), ``rotation_in_shelf`` (6),
  ``size_m`` (3, the box's extent along its own x, y, z), ``present`` (1: 1.0 for an object,
  0.0 for an empty slot), then the episode's final goal (:mod:`executive.rl.final_goal`):
  ``goal_position_in_shelf_m`` (3), ``goal_rotation_in_shelf`` (6), ``has_goal_pose`` (1:
  0.0 where the object has no goal pose, and then the goal numbers are 0).
- The gripper (:data:`GRIPPER_FEATURES`): the grip site's ``position_in_shelf_m`` (3) and
  ``rotation_in_shelf`` (6), and ``fingerpad_distance_m`` (1, the opening).
- The phase, which each environment defines (:attr:`ObservationLayout.phase_names`).

:meth:`ObservationLayout.names` names every entry (``slot4.position_in_shelf_m.x``, ...).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from executive.config.schema import MAX_SHELF_OBJECTS
from skills.geometry.rotations import quaternion_to_matrix, rotation_about
from skills.goals import SkillGoal
from skills.scene import SceneState

OBJECT_SLOTS = MAX_SHELF_OBJECTS + 1  # every shelf object a cell may hold, then the item
ITEM_SLOT = OBJECT_SLOTS - 1
_XYZ = ("x", "y", "z")
_ROTATION = tuple(f"{column}{row}" for column in ("x_axis_", "y_axis_") for row in _XYZ)
SLOT_FIELDS = (
    [f"position_in_shelf_m.{axis}" for axis in _XYZ]
    + [f"rotation_in_shelf.{entry}" for entry in _ROTATION]
    + [f"size_m.{axis}" for axis in _XYZ]
    + ["present"]
    + [f"goal_position_in_shelf_m.{axis}" for axis in _XYZ]
    + [f"goal_rotation_in_shelf.{entry}" for entry in _ROTATION]
    + ["has_goal_pose"]
)
SLOT_FEATURES = len(SLOT_FIELDS)  # 23
GRIPPER_FIELDS = (
    [f"gripper.position_in_shelf_m.{axis}" for axis in _XYZ]
    + [f"gripper.rotation_in_shelf.{entry}" for entry in _ROTATION]
    + ["gripper.fingerpad_distance_m"]
)
GRIPPER_FEATURES = len(GRIPPER_FIELDS)  # 10


def _rotation_columns(rotation_in_shelf: np.ndarray) -> np.ndarray:
    """The first two columns (6,) of a (3, 3) rotation, column x then column y."""
    return np.concatenate([rotation_in_shelf[:, 0], rotation_in_shelf[:, 1]])


@dataclass(frozen=True)
class ObservationLayout:
    """The observation of one environment.

    Attributes:
        phase_names: The names of the phase entries at the end of the vector.
    """

    phase_names: tuple[str, ...]

    @property
    def size(self) -> int:
        """Length of the vector."""
        return OBJECT_SLOTS * SLOT_FEATURES + GRIPPER_FEATURES + len(self.phase_names)

    def names(self) -> tuple[str, ...]:
        """One name per entry, in order."""
        slots = [f"slot{slot}.{field}" for slot in range(OBJECT_SLOTS) for field in SLOT_FIELDS]
        return tuple(slots + GRIPPER_FIELDS + list(self.phase_names))

    def encode(self, scene: SceneState, goal: SkillGoal, phase: np.ndarray) -> np.ndarray:
        """The observation of ``scene`` with its episode's ``goal``.

        Args:
            scene: The scene now (shelf objects first, the item last; a gripper state).
            goal: The episode's final goal, one entry per scene object.
            phase: (len(phase_names),) the phase entries.

        Returns:
            (size,) float32, a new array.

        Raises:
            ValueError: More shelf objects than slots, no item, or no gripper state.
        """
        shelf_yaw = rotation_about("z", scene.shelf.yaw_rad)
        slots = np.zeros((OBJECT_SLOTS, SLOT_FEATURES))
        shelf_objects = [obj for obj in scene.objects if obj.role == "shelf"]
        items = [obj for obj in scene.objects if obj.role == "item"]
        if len(shelf_objects) > MAX_SHELF_OBJECTS or len(items) != 1 or scene.gripper is None:
            raise ValueError(
                f"an observation holds up to {MAX_SHELF_OBJECTS} shelf objects, one item and the "
                f"gripper (got {len(shelf_objects)} shelf objects, {len(items)} items)"
            )
        placed = list(enumerate(shelf_objects)) + [(ITEM_SLOT, items[0])]
        for slot, obj in placed:
            target = goal.of(obj.name)
            row = slots[slot]
            row[0:3] = scene.shelf.to_shelf_frame(np.array(obj.position_in_world_m))
            row[3:9] = _rotation_columns(shelf_yaw.T @ obj.rotation_in_world())
            row[9:12] = obj.size_m
            row[12] = 1.0
            if target.kind == "pose":
                row[13:16] = scene.shelf.to_shelf_frame(np.array(target.position_in_world_m))
                rotation = quaternion_to_matrix(np.array(target.quaternion_wxyz_in_world))
                row[16:22] = _rotation_columns(shelf_yaw.T @ rotation)
                row[22] = 1.0
        gripper = scene.gripper
        gripper_rotation = quaternion_to_matrix(np.array(gripper.quaternion_wxyz_in_world))
        gripper_row = np.concatenate(
            [
                scene.shelf.to_shelf_frame(np.array(gripper.position_in_world_m)),
                _rotation_columns(shelf_yaw.T @ gripper_rotation),
                [gripper.fingerpad_distance_m],
            ]
        )
        phase = np.asarray(phase, np.float64).reshape(-1)
        if len(phase) != len(self.phase_names):
            raise ValueError(f"expected {len(self.phase_names)} phase entries (got {len(phase)})")
        return np.concatenate([slots.reshape(-1), gripper_row, phase]).astype(np.float32)
