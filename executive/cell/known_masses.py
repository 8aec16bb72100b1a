"""The masses a planner is told: the scene's known masses with a warehouse's record error.

A scene source reports each object's mass where it knows it (``ObjectState.mass_kg``: the
catalog's mass for a catalog item, the draw's for a random box; None where unknown). A real
warehouse's records are not exact, so the planner's models may be given each known mass times
a factor uniform in ``[1 - f, 1 + f]`` (``model.mass_error_fraction``). The factor is drawn
once per object and scene seed, from the seed and the object's name, so every plan of a run
(each skill, each retry) sees the same wrong mass, as it would from one record, and a rerun of
the seed sees it again. Only the planner sees these masses; the robot, the guards and the
success check keep the scene as perceived.
"""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np

from skills.scene import SceneState


def mass_record_factor(seed: int, name: str, error_fraction: float) -> float:
    """The factor on object ``name``'s mass in the records of scene ``seed``: uniform in
    ``[1 - error_fraction, 1 + error_fraction]``, the same on every call."""
    if not 0.0 <= error_fraction < 1.0:
        raise ValueError(f"mass error fraction must lie in [0, 1) (got {error_fraction})")
    if error_fraction == 0.0:
        return 1.0
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(name.encode())])
    return float(1.0 + error_fraction * rng.uniform(-1.0, 1.0))


def with_recorded_masses(scene: SceneState, seed: int, error_fraction: float) -> SceneState:
    """``scene`` with each known mass replaced by its record (:func:`mass_record_factor`);
    unknown masses (None) and, for ``error_fraction == 0``, the scene itself are returned as they are."""
    if error_fraction == 0.0:
        return scene
    objects = tuple(
        obj
        if obj.mass_kg is None
        else dataclasses.replace(
            obj, mass_kg=obj.mass_kg * mass_record_factor(seed, obj.name, error_fraction)
        )
        for obj in scene.objects
    )
    return dataclasses.replace(scene, objects=objects)
