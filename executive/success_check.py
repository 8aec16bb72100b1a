"""The cell's success check, as the paper defines it.

Success: every dynamic object lies inside the shelf's inner volume (its bounding-box
corners may protrude at most ``in_shelf_margin_m``) and stands within ``max_tilt_deg`` of
upright. A pure function of a :class:`~skills.scene.SceneState`, reported per object.
"""

from __future__ import annotations

from dataclasses import dataclass

from skills.scene import SceneState


@dataclass(frozen=True)
class ObjectVerdict:
    """The success check for one object.

    Attributes:
        name: The object's name.
        in_shelf: All 8 bounding-box corners within the inner volume plus the margin.
        protrusion_m: How far the worst corner lies outside the inner volume (0 inside).
        tilt_deg: Angle of the object's upright axis from vertical.
        upright: ``tilt_deg <= max_tilt_deg``.
        position_in_world_m: Centre of the object, shape (3,).
    """

    name: str
    in_shelf: bool
    protrusion_m: float
    tilt_deg: float
    upright: bool
    position_in_world_m: tuple[float, float, float]

    @property
    def success(self) -> bool:
        """Inside and upright."""
        return self.in_shelf and self.upright


@dataclass(frozen=True)
class SuccessReport:
    """The success check over the whole scene."""

    success: bool
    objects: tuple[ObjectVerdict, ...]


def check_success(scene: SceneState, *, max_tilt_deg: float, in_shelf_margin_m: float) -> SuccessReport:
    """Applies the success check to every object of ``scene``.

    Args:
        scene: The snapshot to judge.
        max_tilt_deg: Largest allowed tilt from upright, degrees.
        in_shelf_margin_m: How far a corner may stick out of the inner volume, metres.

    Returns:
        The overall verdict (False for a scene without objects) and one per object.
    """
    verdicts = []
    for obj in scene.objects:
        protrusion_m = scene.shelf.protrusion_m(obj.corners_in_world_m())
        tilt_deg = obj.tilt_deg()
        verdicts.append(
            ObjectVerdict(
                name=obj.name,
                in_shelf=protrusion_m <= in_shelf_margin_m,
                protrusion_m=protrusion_m,
                tilt_deg=tilt_deg,
                upright=tilt_deg <= max_tilt_deg,
                position_in_world_m=tuple(float(v) for v in obj.position_in_world_m),
            )
        )
    return SuccessReport(success=bool(verdicts) and all(v.success for v in verdicts), objects=tuple(verdicts))
