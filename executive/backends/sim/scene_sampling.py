"""Drawing a cell's initial scene from its config and a seed (pure NumPy, no simulator).

The same (cell file, seed) gives the same :class:`SceneSample` on any machine: every draw
comes from ``numpy.random.Generator(PCG64)`` streams derived from the seed, one stream per
purpose, so adding a draw to one purpose does not shift the others.

Shelf objects are stood in a row against one side wall and leant towards it: each object is
tilted about the shelf's x axis and slid as close to the wall (or its neighbour) as a small
gap allows, using exact 2D separation of the objects' y-z cross-sections. Physics then
settles them into contact (see :mod:`executive.backends.sim.cell`). A draw whose leaning row
does not fit the shelf is redrawn; after ``_MAX_TILT_DRAWS`` failures :class:`SceneError`
says which range to change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from executive.backends.session import SceneError
from executive.backends.sim.textures import texture_key
from executive.config.catalog import CatalogObject
from executive.config.loading import LoadedCell
from executive.config.schema import ObjectChoice
from models.dynamics.particles import SolidPart
from skills.geometry.rotations import matrix_to_quaternion, rotation_about
from skills.scene import ObjectRole

_MAX_TILT_DRAWS = 200
_DROP_CLEARANCE_M = 0.001  # objects start this far above their support and drop onto it
_STREAM_SIZES, _STREAM_LEAN, _STREAM_ITEM = 0, 1, 2


@dataclass(frozen=True)
class ObjectSpec:
    """What an object is (independent of where it is).

    Attributes:
        name: Scene name: ``shelf_0`` .. ``shelf_3`` or ``item``.
        kind: Catalog key, or ``random_box``.
        role: ``shelf`` or ``item``.
        size_m: Bounding box full extent x, y, z.
        parts: The solid in the object frame (one box for boxes).
        density_kg_m3: Uniform density.
        friction: Sliding friction coefficient.
        rgba: Colour.
        upright_axis: Index of the object axis that is up when stowed upright.
        texture_key: Which surface texture it wears (the perception database's key): the
            catalog key, or per random-box slot its name and nominal (mid-range) size, so a
            slot keeps its texture whatever size a seed draws.
        texture_size_m: The nominal size its texture is drawn for.
    """

    name: str
    kind: str
    role: ObjectRole
    size_m: tuple[float, float, float]
    parts: tuple[SolidPart, ...]
    density_kg_m3: float
    friction: float
    rgba: tuple[float, float, float, float]
    upright_axis: int
    texture_key: str = ""
    texture_size_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def mass_kg(self) -> float:
        """Mass from density and the parts' summed volume, as MuJoCo computes it."""
        volume = sum(part.volume_m3() for part in self.parts)
        return self.density_kg_m3 * volume


@dataclass(frozen=True)
class PlacedObject:
    """An object and its initial pose (before settling)."""

    spec: ObjectSpec
    position_in_world_m: tuple[float, float, float]
    quaternion_wxyz_in_world: tuple[float, float, float, float]
    tilt_deg: float


@dataclass(frozen=True)
class SceneSample:
    """The initial scene of one seed.

    Attributes:
        seed: The seed it was drawn from.
        objects: Shelf objects (nearest the wall first), then the item.
        lean_towards: ``negative_y`` or ``positive_y`` (shelf frame).
    """

    seed: int
    objects: tuple[PlacedObject, ...]
    lean_towards: str

    def structure_key(self) -> tuple:
        """What the MuJoCo model depends on; equal keys mean a pose-only reset suffices."""
        return tuple(
            (
                o.spec.name,
                o.spec.kind,
                o.spec.size_m,
                o.spec.parts,
                o.spec.density_kg_m3,
                o.spec.friction,
                o.spec.rgba,
            )
            for o in self.objects
        )


def _parts_of(entry: CatalogObject) -> tuple[SolidPart, ...]:
    if not entry.parts:
        return (SolidPart(shape="box", center_m=(0.0, 0.0, 0.0), size_m=tuple(entry.size_m)),)
    return tuple(
        SolidPart(
            shape=part.shape,
            center_m=tuple(part.center_m),
            size_m=tuple(part.size_m) if part.size_m else None,
            radius_m=part.radius_m,
            length_m=part.length_m,
            axis=part.axis,
        )
        for part in entry.parts
    )


def _draw_spec(
    choice: ObjectChoice,
    *,
    name: str,
    role: ObjectRole,
    upright_axis: int,
    catalog: dict[str, CatalogObject],
    rng: np.random.Generator,
) -> ObjectSpec:
    # Draw the random values whatever the kind, so the stream stays aligned across kinds.
    unit_size = rng.uniform(0.0, 1.0, size=3)
    unit_density = rng.uniform(0.0, 1.0)
    if choice.catalog is not None:
        entry = catalog[choice.catalog]
        return ObjectSpec(
            name=name,
            kind=choice.catalog,
            role=role,
            size_m=tuple(float(v) for v in entry.size_m),
            parts=_parts_of(entry),
            density_kg_m3=entry.density_kg_m3(),
            friction=entry.friction,
            rgba=tuple(entry.rgba),
            upright_axis=upright_axis,
            texture_key=texture_key(choice.catalog, name, tuple(entry.size_m)),
            texture_size_m=tuple(float(v) for v in entry.size_m),
        )
    box = choice.random_box
    assert box is not None
    low, high = np.array(box.size_m.min), np.array(box.size_m.max)
    size = tuple(float(round(v, 6)) for v in low + unit_size * (high - low))
    density = box.density_kg_m3.min + unit_density * (box.density_kg_m3.max - box.density_kg_m3.min)
    colour = _random_box_colour(name)
    nominal = tuple(float(round(v, 4)) for v in (low + high) / 2)
    return ObjectSpec(
        name=name,
        kind="random_box",
        role=role,
        size_m=size,
        parts=(SolidPart(shape="box", center_m=(0.0, 0.0, 0.0), size_m=size),),
        density_kg_m3=float(round(density, 6)),
        friction=box.friction,
        rgba=colour,
        upright_axis=upright_axis,
        texture_key=texture_key("random_box", name, nominal),
        texture_size_m=nominal,
    )


def _random_box_colour(name: str) -> tuple[float, float, float, float]:
    palette = {
        "shelf_0": (0.80, 0.30, 0.25, 1.0),
        "shelf_1": (0.25, 0.55, 0.80, 1.0),
        "shelf_2": (0.35, 0.70, 0.35, 1.0),
        "shelf_3": (0.75, 0.55, 0.85, 1.0),
        "item": (0.90, 0.70, 0.20, 1.0),
    }
    return palette[name]


def _cross_section(thickness_m: float, height_m: float, tilt_rad: float, center_y_m: float) -> np.ndarray:
    """Corners (4, 2) in the shelf's y-z plane of a rectangle leaning towards -y.

    The rectangle stands on the board (lowest corner at z = clearance) and is rotated about
    the shelf's x axis by ``tilt_rad`` (its top moves towards -y).
    """
    local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.array([thickness_m, height_m]) / 2
    c, s = math.cos(tilt_rad), math.sin(tilt_rad)
    rotated = local @ np.array([[c, s], [-s, c]])  # R_x(tilt) acting on (y, z)
    rotated[:, 1] -= rotated[:, 1].min() - _DROP_CLEARANCE_M
    rotated[:, 0] += center_y_m
    return rotated


def _points_to_edges_distance(points: np.ndarray, polygon: np.ndarray) -> float:
    """Smallest distance from any of ``points`` (P, 2) to any edge of ``polygon`` (N, 2)."""
    starts, ends = polygon, np.roll(polygon, -1, axis=0)
    edges = ends - starts  # (N, 2)
    offsets = points[:, None, :] - starts[None, :, :]  # (P, N, 2)
    t = np.clip((offsets * edges).sum(-1) / np.maximum((edges * edges).sum(-1), 1e-18), 0.0, 1.0)
    nearest = starts[None] + t[..., None] * edges[None]
    return float(np.sqrt(((points[:, None, :] - nearest) ** 2).sum(-1)).min())


def _separated(first: np.ndarray, second: np.ndarray) -> bool:
    """Whether two convex polygons (N, 2) have a separating axis (do not touch)."""
    for polygon in (first, second):
        for index in range(len(polygon)):
            edge = polygon[(index + 1) % len(polygon)] - polygon[index]
            normal = np.array([-edge[1], edge[0]])
            a, b = first @ normal, second @ normal
            if a.max() < b.min() or b.max() < a.min():
                return True
    return False


def _convex_distance(first: np.ndarray, second: np.ndarray) -> float:
    """Distance between two convex polygons (N, 2); 0 when they touch or overlap."""
    if not _separated(first, second):
        return 0.0
    return min(_points_to_edges_distance(first, second), _points_to_edges_distance(second, first))


def _clear_of(
    placed: list[np.ndarray],
    thickness_m: float,
    height_m: float,
    tilt_rad: float,
    centre_y_m: float,
    gap_m: float,
) -> bool:
    """Whether a cross-section at ``centre_y_m`` keeps ``gap_m`` from every placed one."""
    polygon = _cross_section(thickness_m, height_m, tilt_rad, centre_y_m)
    return all(_convex_distance(other, polygon) >= gap_m for other in placed)


def _lean_row(
    specs: list[ObjectSpec], tilts_rad: list[float], width_m: float, gap_m: float
) -> list[float] | None:
    """Centre y (shelf frame, leaning towards -y) of each cross-section, or None if the row
    does not fit between the walls."""
    wall_y = -width_m / 2
    placed: list[np.ndarray] = []
    centres = []
    for spec, tilt in zip(specs, tilts_rad):
        thickness, height = spec.size_m[1], spec.size_m[2]
        probe = _cross_section(thickness, height, tilt, 0.0)
        low = wall_y + gap_m - probe[:, 0].min()  # touching the wall (plus gap)
        if not _clear_of(placed, thickness, height, tilt, low, gap_m):
            high = max(max(p[:, 0].max() for p in placed) + gap_m - probe[:, 0].min(), low)
            for _ in range(32):  # 2^-32 of the bracket: far below a micrometre
                middle = (low + high) / 2
                clear = _clear_of(placed, thickness, height, tilt, middle, gap_m)
                low, high = (low, middle) if clear else (middle, high)
            low = high
        polygon = _cross_section(thickness, height, tilt, low)
        if polygon[:, 0].max() > width_m / 2 - gap_m:
            return None
        placed.append(polygon)
        centres.append(low)
    return centres


def sample_scene(cell: LoadedCell, seed: int) -> SceneSample:
    """Draws the initial scene of ``cell`` for ``seed``.

    Args:
        cell: A validated cell.
        seed: Any integer in [0, 2**32).

    Returns:
        Object specs and their poses before settling.

    Raises:
        SceneError: No leaning row fits the shelf within ``_MAX_TILT_DRAWS`` draws.
    """
    config = cell.config
    streams = [np.random.default_rng([seed, stream]) for stream in range(3)]
    shelf_specs = [
        _draw_spec(
            choice,
            name=f"shelf_{index}",
            role="shelf",
            upright_axis=2,
            catalog=cell.catalog,
            rng=streams[_STREAM_SIZES],
        )
        for index, choice in enumerate(config.shelf_objects.objects)
    ]
    item_axis = "xyz".index(config.table_item.upright_axis)
    item_spec = _draw_spec(
        config.table_item.object,
        name="item",
        role="item",
        upright_axis=item_axis,
        catalog=cell.catalog,
        rng=streams[_STREAM_SIZES],
    )

    lean_rng = streams[_STREAM_LEAN]
    lean = config.shelf_objects.lean_towards
    if lean == "random":
        lean = "negative_y" if lean_rng.uniform() < 0.5 else "positive_y"
    section = config.shelf_objects
    centres = None
    for _ in range(_MAX_TILT_DRAWS):
        tilts = []
        for choice in section.objects:
            tilt_range = choice.tilt_deg or section.tilt_deg
            tilts.append(math.radians(lean_rng.uniform(tilt_range.min, tilt_range.max)))
        centres = _lean_row(shelf_specs, tilts, config.shelf.width_m, section.gap_m)
        if centres is not None:
            break
    if centres is None:
        raise SceneError(
            f"shelf_objects.tilt_deg: seed {seed}: the leaning objects do not fit the "
            f"{config.shelf.width_m} m shelf in {_MAX_TILT_DRAWS} draws; lower the tilt range"
        )

    shelf = config.shelf
    shelf_origin = np.array(shelf.pose.position_in_world_m)
    shelf_rotation = rotation_about("z", math.radians(shelf.pose.yaw_deg))
    mirror = 1.0 if lean == "negative_y" else -1.0
    placed = []
    for spec, tilt, centre_y in zip(shelf_specs, tilts, centres):
        half_depth_room = (shelf.depth_m - spec.size_m[0]) / 2
        offset = lean_rng.uniform(section.depth_offset_m.min, section.depth_offset_m.max)
        centre_x = shelf.depth_m / 2 + float(np.clip(offset, -half_depth_room, half_depth_room))
        thickness, height = spec.size_m[1], spec.size_m[2]
        centre_z = float(_cross_section(thickness, height, tilt, 0.0)[:, 1].mean())
        position_in_shelf = np.array([centre_x, mirror * centre_y, centre_z])
        rotation = shelf_rotation @ rotation_about("x", mirror * tilt)
        placed.append(
            PlacedObject(
                spec=spec,
                position_in_world_m=tuple(
                    float(v) for v in shelf_origin + shelf_rotation @ position_in_shelf
                ),
                quaternion_wxyz_in_world=tuple(float(v) for v in matrix_to_quaternion(rotation)),
                tilt_deg=math.degrees(tilt),
            )
        )

    item_rng = streams[_STREAM_ITEM]
    item_cfg = config.table_item
    table = config.table
    inset = item_rng.uniform(item_cfg.edge_inset_m.min, item_cfg.edge_inset_m.max)
    yaw = math.radians(item_rng.uniform(item_cfg.yaw_deg.min, item_cfg.yaw_deg.max))
    edge_y = table.center_xy_in_world_m[1] + table.size_m[1] / 2
    item_position = (
        float(item_cfg.center_x_in_world_m),
        float(edge_y - inset - item_spec.size_m[1] / 2),
        float(table.top_height_m + item_spec.size_m[2] / 2 + _DROP_CLEARANCE_M),
    )
    placed.append(
        PlacedObject(
            spec=item_spec,
            position_in_world_m=item_position,
            quaternion_wxyz_in_world=tuple(float(v) for v in matrix_to_quaternion(rotation_about("z", yaw))),
            tilt_deg=90.0,
        )
    )
    return SceneSample(seed=seed, objects=tuple(placed), lean_towards=lean)
