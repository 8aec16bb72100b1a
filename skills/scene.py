"""The scene as skills, planners and verifiers see it: object poses, shelf geometry, gripper.

A :class:`SceneState` is a frozen snapshot; the simulator, a vision pipeline or a real robot
produce it. Quaternions are ``(w, x, y, z)``; positions are metres in the world frame unless
the name says otherwise. The shelf frame has its origin at the centre of the front edge of
the board's top face, x into the shelf, y along its width, z up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from skills.geometry.rotations import quaternion_to_matrix, rotation_about

ObjectRole = Literal["shelf", "item", "fixture"]
"""``shelf``: stood in the shelf at start; ``item``: the flat item to stow; ``fixture``: a
static part of the cell (table top, shelf board and walls)."""


@dataclass(frozen=True)
class ObjectState:
    """One dynamic object.

    Attributes:
        name: Unique name in the scene (also its MuJoCo body prefix in sim).
        role: ``shelf``, ``item`` or ``fixture`` (static).
        size_m: Bounding box full extent along the object's own x, y, z, shape (3,).
        position_in_world_m: Centre of the bounding box, shape (3,).
        quaternion_wxyz_in_world: Orientation, shape (4,).
        upright_axis: Index (0, 1, 2) of the object's own axis that points up when it
            stands upright in the shelf (z for shelf objects, the long axis y for the item).
        catalog_key: What the object is: its catalog key, ``random_box`` for a drawn box,
            "" where unknown (fixtures).
        mass_kg: Its mass, from the catalog or the cell's random draw; None where unknown
            (fixtures, or a source that does not know it).
    """

    name: str
    role: ObjectRole
    size_m: tuple[float, float, float]
    position_in_world_m: tuple[float, float, float]
    quaternion_wxyz_in_world: tuple[float, float, float, float]
    upright_axis: int
    catalog_key: str = ""
    mass_kg: float | None = None

    @property
    def dynamic(self) -> bool:
        """Whether the object moves (fixtures do not)."""
        return self.role != "fixture"

    def rotation_in_world(self) -> np.ndarray:
        """Rotation matrix (3, 3), object frame to world."""
        return quaternion_to_matrix(np.array(self.quaternion_wxyz_in_world))

    def tilt_deg(self) -> float:
        """Angle between the object's upright axis and world vertical, 0-90 deg."""
        axis = self.rotation_in_world()[:, self.upright_axis]
        return math.degrees(math.acos(min(1.0, abs(float(axis[2])))))

    def corners_in_world_m(self) -> np.ndarray:
        """The 8 corners of the bounding box in world frame, shape (8, 3)."""
        half = np.array(self.size_m) / 2
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return np.array(self.position_in_world_m) + (signs * half) @ self.rotation_in_world().T


@dataclass(frozen=True)
class ShelfGeometry:
    """The shelf's inner volume and pose.

    Attributes:
        position_in_world_m: Shelf frame origin (front-centre of the board top), shape (3,).
        yaw_rad: Rotation of the shelf frame about world z.
        width_m: Inner width between the side walls.
        depth_m: Inner depth from the open front to the back.
        inner_height_m: Height above the board that counts as inside (the top is open).
    """

    position_in_world_m: tuple[float, float, float]
    yaw_rad: float
    width_m: float
    depth_m: float
    inner_height_m: float

    def to_shelf_frame(self, points_in_world_m: np.ndarray) -> np.ndarray:
        """Transforms points of shape (..., 3) from world to shelf frame."""
        rotation = rotation_about("z", self.yaw_rad)
        return (np.asarray(points_in_world_m) - np.array(self.position_in_world_m)) @ rotation

    def to_world_frame(self, points_in_shelf_m: np.ndarray) -> np.ndarray:
        """Transforms points of shape (..., 3) from shelf to world frame."""
        rotation = rotation_about("z", self.yaw_rad)
        return np.asarray(points_in_shelf_m) @ rotation.T + np.array(self.position_in_world_m)

    def protrusion_m(self, points_in_world_m: np.ndarray) -> float:
        """How far the worst of ``points`` (N, 3) lies outside the inner volume (0 if inside)."""
        p = self.to_shelf_frame(points_in_world_m)
        half_width = self.width_m / 2
        outside = np.stack(
            [
                -p[:, 0],
                p[:, 0] - self.depth_m,
                np.abs(p[:, 1]) - half_width,
                -p[:, 2],
                p[:, 2] - self.inner_height_m,
            ],
            axis=1,
        )
        return float(max(0.0, outside.max()))


@dataclass(frozen=True)
class GripperState:
    """The end effector.

    Attributes:
        position_in_world_m: Grip site position, shape (3,).
        quaternion_wxyz_in_world: Grip site orientation, shape (4,).
        fingerpad_distance_m: Distance between the two finger pads' centres.
    """

    position_in_world_m: tuple[float, float, float]
    quaternion_wxyz_in_world: tuple[float, float, float, float]
    fingerpad_distance_m: float


@dataclass(frozen=True)
class SceneState:
    """A snapshot of the cell.

    Attributes:
        objects: Every dynamic object (shelf objects first, the item last).
        fixtures: The static boxes of the cell (table top, shelf board and walls).
        shelf: The shelf's geometry.
        gripper: The end effector, or None where unknown (e.g. vision without a robot).
        time_s: Simulated or wall time the snapshot was taken at.
    """

    objects: tuple[ObjectState, ...]
    fixtures: tuple[ObjectState, ...]
    shelf: ShelfGeometry
    gripper: GripperState | None
    time_s: float

    def object(self, name: str) -> ObjectState:
        """Returns the object called ``name``; raises KeyError if absent."""
        for candidate in self.objects:
            if candidate.name == name:
                return candidate
        raise KeyError(name)


LEAN_GAP_TIE_M = 0.01  # side gaps closer than this: the objects' roll decides


def lean_sign_of(scene: SceneState, previous: float | None = None) -> float:
    """+1 when the shelf objects stand or lean at the shelf's -y wall (free space on +y), else -1.

    Decided by where the free space is: the larger of the two gaps between the shelf
    objects' corners and the side walls. Only when the gaps are within
    :data:`LEAN_GAP_TIE_M` of each other does the objects' mean roll (which wall their tops
    lean towards) decide. The roll alone flips for a stack swept upright, whose last few
    degrees can lean either way, and would put the free space where the objects are.

    ``previous``: a side decided earlier. On a tie it is kept rather than re-read from the
    roll (thin, nearly upright objects in the middle of a roomy shelf); only clear gaps
    change it. A run's ``CellSkills`` goes further and never re-reads the side after its
    first decision (:meth:`executive.cell.skills.CellSkills.context`).
    """
    shelf = scene.shelf
    shelf_objects = [obj for obj in scene.objects if obj.role == "shelf"]
    if not shelf_objects:
        return 1.0
    half_width = shelf.width_m / 2
    corners = np.concatenate([shelf.to_shelf_frame(obj.corners_in_world_m()) for obj in shelf_objects])
    gap_positive = half_width - float(corners[:, 1].max())
    gap_negative = float(corners[:, 1].min()) + half_width
    if abs(gap_positive - gap_negative) >= LEAN_GAP_TIE_M:
        return 1.0 if gap_positive > gap_negative else -1.0
    if previous is not None:
        return float(previous)
    inverse = rotation_about("z", shelf.yaw_rad).T
    rolls = []
    for obj in shelf_objects:
        up = (inverse @ obj.rotation_in_world())[:, obj.upright_axis]
        rolls.append(up[1] if up[2] >= 0 else -up[1])  # > 0: the top leans towards +y
    return 1.0 if float(np.mean(rolls)) <= 0 else -1.0
