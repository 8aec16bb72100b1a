"""Reference images of the simulated objects' faces, made by MuJoCo (for the object database).

Each object is put alone in a tiny MuJoCo model with the same geoms and the same cube
texture the cell uses (:mod:`executive.backends.sim.textures`), and each face is rendered
head-on by a pinhole camera; the face's four corners, projected with the perception
package's camera model, are then warped onto a canonical rectangle of
``pixels_per_m`` px per metre of face (the layout :mod:`perception.faces` defines).

NB: rendering here opens its own GL context; :meth:`SimCell.render` re-binds the cell's
context before every frame, so a cell open alongside keeps rendering correctly.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import mujoco
import numpy as np

from executive.backends.sim.scene_sampling import ObjectSpec, sample_scene
from executive.backends.sim.texture_filtering import enable_anisotropic_filtering
from executive.backends.sim.textures import GRID_LAYOUT, GRID_SIZE, texture_file
from executive.config.loading import LoadedCell
from models.dynamics.particles import SolidPart
from perception.camera_model import Intrinsics, PinholeCamera
from perception.faces import FACES, FaceName, face_corners_in_object_m, face_size_m
from perception.object_database import ObjectDatabase, ObjectEntry
from skills.geometry.rotations import matrix_to_quaternion, rotation_about

PIXELS_PER_M = 2000.0  # reference image scale: 2 px per mm of face
RENDER_SIZE_PX = 1000  # square render before warping
CAMERA_DISTANCE_M = 1.0  # from the face, along its normal


def _geoms_xml(spec: ObjectSpec) -> str:
    geoms = []
    for part in spec.parts:
        position = " ".join(f"{v:.6f}" for v in part.center_m)
        if part.shape == "box":
            size = " ".join(f"{v / 2:.6f}" for v in part.size_m)
            geoms.append(f'<geom type="box" size="{size}" pos="{position}" material="surface"/>')
        else:
            turn = {
                "x": rotation_about("y", math.pi / 2),
                "y": rotation_about("x", -math.pi / 2),
                "z": np.eye(3),
            }
            quat = " ".join(f"{v:.6f}" for v in matrix_to_quaternion(turn[part.axis]))
            geoms.append(
                f'<geom type="cylinder" size="{part.radius_m:.6f} {part.length_m / 2:.6f}" '
                f'pos="{position}" quat="{quat}" material="surface"/>'
            )
    return "\n".join(geoms)


def _model_xml(spec: ObjectSpec, faces: list[FaceName]) -> str:
    texture = texture_file(spec.texture_key, tuple(spec.rgba[:3]), spec.texture_size_m)
    cameras = []
    for face in faces:
        axes = FACES[face]
        normal, right, down = (np.array(v, float) for v in (axes.normal, axes.right, axes.down))
        centre = normal * (np.abs(normal) @ np.array(spec.size_m)) / 2
        position = " ".join(f"{v:.6f}" for v in centre + normal * CAMERA_DISTANCE_M)
        xyaxes = " ".join(f"{v:.6f}" for v in np.concatenate([right, -down]))
        width, height = face_size_m(face, spec.size_m)
        fov_y = math.degrees(2 * math.atan(1.15 * max(width, height) / 2 / CAMERA_DISTANCE_M))
        cameras.append(f'<camera name="face{face}" pos="{position}" xyaxes="{xyaxes}" fovy="{fov_y:.6f}"/>')
    return f"""
<mujoco>
  <visual>
    <global offwidth="{RENDER_SIZE_PX}" offheight="{RENDER_SIZE_PX}"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.55 0.55 0.55" specular="0 0 0"/>
  </visual>
  <asset>
    <texture name="surface" type="cube" file="{texture}" gridsize="{GRID_SIZE[0]} {GRID_SIZE[1]}"
             gridlayout="{GRID_LAYOUT}"/>
    <material name="surface" texture="surface" specular="0.1" shininess="0.1"/>
  </asset>
  <worldbody>
    {_geoms_xml(spec)}
    {"".join(cameras)}
  </worldbody>
</mujoco>"""


def render_reference_entry(spec: ObjectSpec, faces: tuple[FaceName, ...] = tuple(FACES)) -> ObjectEntry:
    """Renders the object's faces head-on and warps each to a canonical reference image.

    Args:
        spec: The object (its parts, size, colour and texture key).
        faces: Which faces to render.

    Returns:
        A database entry keyed by the object's texture key, at ``spec.size_m``.
    """
    model = mujoco.MjModel.from_xml_string(_model_xml(spec, list(faces)))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    images, reliefs = {}, {}
    # A single box is its own cuboid: every face is flat. Anything else (a roller, a jug)
    # gets a relief per face: how far behind the bounding face its surface lies.
    with_relief = not (len(spec.parts) == 1 and spec.parts[0].shape == "box")
    with mujoco.Renderer(model, RENDER_SIZE_PX, RENDER_SIZE_PX) as renderer:
        renderer._gl_context.make_current()
        enable_anisotropic_filtering(model, renderer._mjr_context)
        for face in faces:
            camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, f"face{face}")
            renderer.update_scene(data, camera=camera_id)
            rendered = renderer.render()
            depth_m = None
            if with_relief:
                renderer.enable_depth_rendering()
                depth_m = renderer.render().copy()
                renderer.disable_depth_rendering()
            axes = FACES[face]
            rotation = np.stack(
                [np.array(axes.right, float), np.array(axes.down, float), -np.array(axes.normal, float)],
                axis=1,
            )
            pinhole = PinholeCamera(
                Intrinsics.from_fov(RENDER_SIZE_PX, RENDER_SIZE_PX, float(model.cam_fovy[camera_id])),
                (0.0, 0.0, 0.0, 0.0, 0.0),
                rotation,
                data.cam_xpos[camera_id].copy(),
            )
            corners_px = pinhole.project(face_corners_in_object_m(face, spec.size_m))
            width_m, height_m = face_size_m(face, spec.size_m)
            width_px = max(8, int(round(width_m * PIXELS_PER_M)))
            height_px = max(8, int(round(height_m * PIXELS_PER_M)))
            target = np.array(
                [
                    [-0.5, -0.5],
                    [width_px - 0.5, -0.5],
                    [width_px - 0.5, height_px - 0.5],
                    [-0.5, height_px - 0.5],
                ]
            )
            warp = cv2.getPerspectiveTransform(corners_px.astype(np.float32), target.astype(np.float32))
            images[face] = cv2.warpPerspective(rendered, warp, (width_px, height_px), flags=cv2.INTER_AREA)
            if depth_m is not None:
                # Depth along the optical axis (the face's inward normal) minus the camera's
                # distance to the face plane; the same warp maps each ray's surface point
                # onto the plane point it passes through. No surface along a ray: NaN.
                thickness_m = float(np.abs(np.array(axes.normal)) @ np.array(spec.size_m))
                relief = depth_m.astype(np.float32) - CAMERA_DISTANCE_M
                relief[~(relief < thickness_m)] = np.nan
                reliefs[face] = cv2.warpPerspective(
                    relief, warp, (width_px, height_px), flags=cv2.INTER_NEAREST, borderValue=float("nan")
                )
    return ObjectEntry(
        spec.texture_key,
        tuple(spec.size_m),
        images,
        PIXELS_PER_M,
        reliefs,
        CAMERA_DISTANCE_M if reliefs else 0.0,
    )


def build_reference_database(
    cell: LoadedCell, seed: int | None = None, *, source: str = ""
) -> ObjectDatabase:
    """Reference images of every object the cell's scenes hold.

    Catalog objects are rendered at their catalog size; a random box slot (one texture per
    slot, whatever size a seed draws) at the nominal size its texture was drawn for, so its
    reference shows the pattern undistorted (the middle of what the seeds draw).

    Args:
        cell: The validated cell.
        seed: Scene seed whose sample supplies the random boxes' nominal sizes.
        source: Recorded in the database (e.g. the command line that made it).
    """
    sample = sample_scene(cell, cell.config.seed if seed is None else seed)
    entries = {}
    for placed in sample.objects:
        spec = placed.spec
        if spec.kind == "random_box":
            nominal = spec.texture_size_m
            spec = replace(
                spec,
                size_m=nominal,
                parts=(SolidPart(shape="box", center_m=(0.0, 0.0, 0.0), size_m=nominal),),
            )
        entry = render_reference_entry(spec)
        entries[entry.key] = entry
    return ObjectDatabase(entries, source)
