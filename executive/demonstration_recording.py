"""Recording a demonstration: skills executed with given parameters, their keyframes kept.

``executive demo record`` runs here; the file format is :mod:`executive.config.demonstrations`.
"""

from __future__ import annotations

from skills.goals import Demonstration


class RecordingError(Exception):
    """The demonstration could not be recorded (a skill failed, the stow did not succeed)."""


def record_demonstration(
    cell, seed: int, parameters: dict[str, dict[str, float]], *, progress=print
) -> Demonstration:
    """Executes the skills with the given parameters in the simulator and keeps the keyframes.

    Args:
        cell: A loaded, supported cell (:class:`executive.config.loading.LoadedCell`).
        seed: Scene seed.
        parameters: Per skill (in execution order), validated physical parameters.
        progress: Called with one line per executed skill.

    Raises:
        RecordingError: A skill did not succeed or the final success check failed; only a
            successful stow becomes a demonstration. With a sweep (a skill that
            ``stands_shelf_objects_up``) that is the cell's success check; without one (the
            2-skill set leaves the shelf objects leaning) it is the item's part of it: inside
            the shelf and upright.
    """
    from executive.cell.open import open_cell
    from executive.cell.skills import CellSkills
    from executive.success_check import check_success
    from skills.execution import ExecutionState
    from skills.goals import keyframe_from_scene, lean_sign_of
    from skills.registry import primitive

    session = open_cell(cell, seed)
    truth = session.ground_truth  # a demonstration records the true scene
    try:
        skills = CellSkills(cell, session.robot, truth)
        start_scene = truth()
        start = keyframe_from_scene(start_scene, "start")
        keyframes = []
        for skill, values in parameters.items():
            outcome = skills.execute(skill, values)
            progress(f"{skill}: {outcome.state.value} {outcome.checks}")
            if outcome.state is not ExecutionState.SUCCEEDED:
                raise RecordingError(f"{skill} did not succeed ({outcome.reason}); nothing was written")
            keyframes.append(keyframe_from_scene(truth(), skill))
        final = truth()
        verdict = check_success(
            final,
            max_tilt_deg=cell.config.success.max_tilt_deg,
            in_shelf_margin_m=cell.config.success.in_shelf_margin_m,
        )
        whole_cell = any(primitive(skill).stands_shelf_objects_up for skill in parameters)
        judged = [v for v in verdict.objects if whole_cell or final.object(v.name).role == "item"]
        if not all(v.success for v in judged):
            failing = ", ".join(
                f"{v.name} (protrusion {v.protrusion_m * 1000:.0f} mm, tilt {v.tilt_deg:.1f} deg)"
                for v in judged
                if not v.success
            )
            raise RecordingError(
                f"the stow did not pass the cell's success check: {failing}; nothing was written"
            )
    finally:
        session.close()
    return Demonstration(
        cell_id=cell.config.cell_id,
        seed=seed,
        shelf_width_m=float(start_scene.shelf.width_m),
        lean_sign=lean_sign_of(start_scene),
        skills=tuple(parameters),
        parameters={
            skill: {k: round(float(v), 6) for k, v in values.items()} for skill, values in parameters.items()
        },
        start=start,
        keyframes=tuple(keyframes),
    )
