"""``executive perceive`` and ``executive perception build-db``: the vision pipeline on a cell.

``perceive`` settles the cell's scene for a seed, renders both cameras, runs
:class:`perception.pipeline.PosePipeline` and compares each estimate with the simulator's
ground truth (position error: distance between centres; angle error: angle of the rotation
between the estimated and the true orientation, so it includes the degrees of freedom the
cell's geometry fixes). ``build-db`` renders the reference images of every object the cell
can hold and writes the object database.
"""

from __future__ import annotations

import logging
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from executive.backends.session import CellSession
from executive.cell.open import load_or_build_database, open_cell, reference_database
from executive.cell.report import write_bytes_atomically, write_json_atomically
from executive.cell.vision import contrast_threshold, object_views, rotation_error_deg
from executive.config.geometry import cell_geometry
from executive.config.loading import LoadedCell
from perception.annotation import annotate_frame
from perception.object_database import DatabaseError, DatabaseNotFoundError, ObjectDatabase
from perception.pipeline import FrameResult, PosePipeline

DEFAULT_DATABASE = Path("build/perception_db")
logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class PerceptionReport:
    """What ``perceive`` measured on one scene.

    Attributes:
        report: The JSON-ready report (``objects``, ``ms_per_frame``, ...).
        frames: Per camera name, the frame and its result (for drawing).
    """

    report: dict[str, Any]
    frames: dict[str, tuple[np.ndarray, FrameResult]]


def perceive_scene(session: CellSession, database: ObjectDatabase) -> PerceptionReport:
    """Reads every camera of an opened cell and estimates the object poses against its truth.

    Args:
        session: A cell opened with ``render=True`` on a backend with ground truth.
        database: Reference images of the scene's objects.
    """
    config = session.cell.config
    pipeline = PosePipeline(database, cell_geometry(config))
    truth = {obj.name: obj for obj in session.ground_truth().objects}
    views = object_views(
        [(e.name, e.texture_key, e.role, e.size_m, e.upright_axis) for e in session.manifest]
    )
    objects, ms_per_frame, frames = [], {}, {}
    for camera_config in config.cameras:
        if camera_config.name not in views:
            continue
        camera = session.cameras[camera_config.name]
        image = camera.capture()
        result = pipeline.perceive(
            camera.name,
            camera.model,
            image,
            views[camera.name],
            contrast_threshold=contrast_threshold(camera.name),
        )
        frames[camera.name] = (image, result)
        ms_per_frame[camera.name] = round(result.duration_ms, 2)
        for detection in result.detections:
            true = truth[detection.name]
            entry: dict[str, Any] = {
                "name": detection.name,
                "camera": detection.camera,
                "found": detection.found,
                "inliers": detection.inliers,
                "matches": detection.matches,
                "position_error_mm": None,
                "angle_error_deg": None,
                "reason": detection.reason,
                "true_position_m": [round(v, 5) for v in true.position_in_world_m],
                "true_quaternion_wxyz": [round(v, 5) for v in true.quaternion_wxyz_in_world],
            }
            if detection.state is not None:
                estimate = detection.state
                entry["position_error_mm"] = round(
                    1000
                    * float(
                        np.linalg.norm(np.subtract(estimate.position_in_world_m, true.position_in_world_m))
                    ),
                    2,
                )
                entry["angle_error_deg"] = round(
                    rotation_error_deg(estimate.quaternion_wxyz_in_world, true.quaternion_wxyz_in_world), 3
                )
                entry["estimated_position_m"] = [round(v, 5) for v in estimate.position_in_world_m]
                entry["estimated_quaternion_wxyz"] = [round(v, 5) for v in estimate.quaternion_wxyz_in_world]
            objects.append(entry)
    report = {
        "cell": config.cell_id,
        "seed": session.seed,
        "objects": objects,
        "ms_per_frame": ms_per_frame,
        "resolution_px": {c.name: list(c.resolution_px) for c in config.cameras},
    }
    return PerceptionReport(report, frames)


def _table(report: dict[str, Any]) -> str:
    rows = [
        f"  {'object':<8} {'camera':<6} {'found':>5} {'inliers':>7} {'pos err mm':>10} {'angle err deg':>13}"
    ]
    for obj in report["objects"]:
        position = "-" if obj["position_error_mm"] is None else f"{obj['position_error_mm']:.1f}"
        angle = "-" if obj["angle_error_deg"] is None else f"{obj['angle_error_deg']:.2f}"
        line = f"  {obj['name']:<8} {obj['camera']:<6} {('yes' if obj['found'] else 'NO'):>5} {obj['inliers']:>7} {position:>10} {angle:>13}"
        rows.append(line + (f"  ({obj['reason']})" if obj["reason"] else ""))
    timing = ", ".join(f"{name} {ms:.1f} ms/frame" for name, ms in report["ms_per_frame"].items())
    rows.append(f"  {timing}")
    return "\n".join(rows)


def command_perceive(
    cell: LoadedCell,
    seed: int | None,
    save_images: Path | None,
    json_path: Path | None,
    database_folder: Path | None,
) -> int:
    """Runs ``executive perceive``; returns the exit code (0 all found, 1 some not found)."""
    if cell.config.backend.kind != "sim":
        print(
            f"error: {cell.path}: backend.kind: perceive needs the sim backend (got {cell.config.backend.kind!r})",
            file=sys.stderr,
        )
        return 2
    try:
        database, note = load_or_build_database(cell, database_folder)
    except DatabaseError as error:
        print(f"error: --db: {error}", file=sys.stderr)
        return 2
    if note:
        logger.warning("%s", note)
    with open_cell(cell, seed, render=True) as session:
        result = perceive_scene(session, database)
    report = result.report
    found = sum(obj["found"] for obj in report["objects"])
    print(f"{report['cell']} seed {report['seed']}: {found}/{len(report['objects'])} objects found")
    print(_table(report))
    if save_images is not None:
        save_images.mkdir(parents=True, exist_ok=True)
        for name, (image, frame) in result.frames.items():
            drawn = annotate_frame(image, frame, database)
            path = save_images / f"{report['cell']}_seed{report['seed']}_{name}.png"
            encoded, png = cv2.imencode(".png", cv2.cvtColor(drawn, cv2.COLOR_RGB2BGR))
            if not encoded:
                raise RuntimeError(f"{path}: OpenCV could not encode the image as PNG")
            write_bytes_atomically(path, png.tobytes())
            print(f"  image written to {path}")
    if json_path is not None:
        write_json_atomically(json_path, report, indent=1)
        print(f"  report written to {json_path}")
    return 0 if found == len(report["objects"]) else 1


def command_build_database(cell: LoadedCell, out: Path, command_line: str) -> int:
    """Runs ``executive perception build-db``: renders and writes the references."""
    if cell.config.backend.kind != "sim":
        print(
            f"error: {cell.path}: backend.kind: build-db renders with the sim backend (got {cell.config.backend.kind!r})",
            file=sys.stderr,
        )
        return 2
    try:
        stored = ObjectDatabase.load(out)
    except DatabaseNotFoundError:
        stored = None
    except DatabaseError as error:  # the user's files: never written over
        print(f"error: --out: {error}; move it away or give another --out", file=sys.stderr)
        return 2
    built = reference_database(cell, source=command_line)
    database = built if stored is None else stored.merged(built)
    database.save(out)
    for key, entry in sorted(built.entries.items()):
        faces = ", ".join(
            f"{face} {image.shape[1]}x{image.shape[0]}" for face, image in sorted(entry.faces.items())
        )
        print(f"  {key:<22} {faces}")
    print(f"{len(built.entries)} objects written to {out} ({len(database.entries)} in the database)")
    return 0
