"""The object catalog (``cell_configs/catalog/objects.yaml``): the paper's real objects.

Parsed by strict pydantic models like the cell file. Each object's ``size_m`` is its
bounding box in the pose it is used in (see the YAML's header); composite objects list
their parts, which must lie inside that box.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from executive.config.schema import PositiveFloat, PositiveVector3, StrictModel, Vector3

CATALOG_VERSION = 1
_PART_TOLERANCE_M = 1e-4


class CatalogPart(StrictModel):
    """One primitive of a composite object, in the object's frame (centre of its box)."""

    shape: Literal["box", "cylinder"]
    center_m: Vector3
    size_m: PositiveVector3 | None = None  # box: full extent x, y, z, m
    radius_m: PositiveFloat | None = None  # cylinder radius, m
    length_m: PositiveFloat | None = None  # cylinder length along its axis, m
    axis: Literal["x", "y", "z"] | None = None  # cylinder axis in the object frame

    @model_validator(mode="after")
    def _fields_for_shape(self) -> CatalogPart:
        cylinder_fields = (self.radius_m, self.length_m, self.axis)
        if self.shape == "box" and (self.size_m is None or any(v is not None for v in cylinder_fields)):
            raise ValueError("a box part takes size_m only")
        if self.shape == "cylinder" and (
            self.size_m is not None or None in (self.radius_m, self.length_m, self.axis)
        ):
            raise ValueError("a cylinder part takes radius_m, length_m and axis")
        return self

    def extent_m(self) -> tuple[float, float, float]:
        """Full extent of the part's bounding box along x, y, z (m)."""
        if self.shape == "box":
            assert self.size_m is not None
            return self.size_m
        diameter = 2 * float(self.radius_m or 0.0)
        return tuple(float(self.length_m or 0.0) if axis == self.axis else diameter for axis in "xyz")  # type: ignore[return-value]

    def volume_m3(self) -> float:
        """Volume of the part (m^3)."""
        if self.shape == "box":
            assert self.size_m is not None
            return math.prod(self.size_m)
        return math.pi * float(self.radius_m) ** 2 * float(self.length_m)


class CatalogObject(StrictModel):
    """A real object of the paper's appendix table."""

    display_name: str
    role: Literal["shelf", "table"]  # the pose size_m describes: standing in a shelf or flat on a table
    size_m: PositiveVector3  # bounding box x, y, z, m
    mass_kg: Annotated[float, Field(gt=0, le=10)]  # estimated mass, kg
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)
    deformable: bool = False  # plush toys; rejected in cells until deformables are simulated
    friction: Annotated[float, Field(gt=0, le=5)] = 0.8
    parts: list[CatalogPart] | None = None  # composite shape; None means a box of size_m

    @model_validator(mode="after")
    def _parts_inside_box(self) -> CatalogObject:
        for index, part in enumerate(self.parts or []):
            for axis, center, extent, box in zip("xyz", part.center_m, part.extent_m(), self.size_m):
                if abs(center) + extent / 2 > box / 2 + _PART_TOLERANCE_M:
                    raise ValueError(f"part {index} sticks out of the {box} m bounding box along {axis}")
        return self

    def volume_m3(self) -> float:
        """Summed volume of the parts (or the box), m^3; MuJoCo sums geom masses the same way."""
        if not self.parts:
            return math.prod(self.size_m)
        return sum(part.volume_m3() for part in self.parts)

    def density_kg_m3(self) -> float:
        """Uniform density that gives :attr:`mass_kg` (kg/m^3)."""
        return self.mass_kg / self.volume_m3()


class Catalog(StrictModel):
    """The whole catalog file."""

    version: Literal[1]
    objects: dict[Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")], CatalogObject]

    @field_validator("version", mode="before")
    @classmethod
    def _not_a_boolean(cls, value: object) -> object:
        # NB: Literal[1] accepts True (True == 1), even in strict mode.
        if isinstance(value, bool):
            raise ValueError(f"version must be the number {CATALOG_VERSION} (got {value!r})")
        return value
