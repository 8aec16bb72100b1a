"""Annotated frames like the paper's SIFT figure: reference thumbnails, match lines, faces."""

from __future__ import annotations

import cv2
import numpy as np

from perception.object_database import ObjectDatabase
from perception.pipeline import FrameResult

_FOUND_RGB = (40, 220, 40)
_MISSING_RGB = (230, 40, 40)
_SCALE = 2  # frames are drawn at twice their size so thin faces stay readable


def annotate_frame(image_rgb: np.ndarray, frame: FrameResult, database: ObjectDatabase) -> np.ndarray:
    """The frame with, per object, its reference face (upper-left strip), green lines from
    reference keypoints to their RANSAC-inlier matches, and the face outline.

    Args:
        image_rgb: The camera frame, RGB uint8 (H, W, 3).
        frame: The pipeline's result for it.
        database: Where the reference images come from.

    Returns:
        RGB uint8 image: the reference strip above the frame, both scaled by 2.
    """
    height, width = image_rgb.shape[:2]
    scene = cv2.resize(image_rgb, (width * _SCALE, height * _SCALE), interpolation=cv2.INTER_NEAREST)
    strip_height = height * _SCALE // 3
    thumbnails, offsets, scales = [], [], []
    x = 0
    for detection in frame.detections:
        reference = database.entry(detection.key).faces[detection.face]
        scale = strip_height / reference.shape[0]
        thumbnail = cv2.resize(reference, (max(1, int(reference.shape[1] * scale)), strip_height))
        thumbnails.append(thumbnail)
        offsets.append(x)
        scales.append(scale)
        x += thumbnail.shape[1] + 6
    strip = np.full((strip_height, max(x, scene.shape[1]), 3), 255, np.uint8)
    for thumbnail, offset in zip(thumbnails, offsets):
        strip[:, offset : offset + thumbnail.shape[1]] = thumbnail
    canvas_width = max(strip.shape[1], scene.shape[1])
    canvas = np.full((strip_height + scene.shape[0], canvas_width, 3), 255, np.uint8)
    canvas[:strip_height, : strip.shape[1]] = strip
    canvas[strip_height:, : scene.shape[1]] = scene
    for detection, offset, scale in zip(frame.detections, offsets, scales):
        colour = _FOUND_RGB if detection.found else _MISSING_RGB
        if detection.fit is not None:
            inliers = detection.fit.inliers
            for (ru, rv), (iu, iv) in zip(
                detection.fit.reference_px[inliers], detection.fit.image_px[inliers]
            ):
                start = (int(offset + ru * scale), int(rv * scale))
                end = (int(iu * _SCALE), int(strip_height + iv * _SCALE))
                cv2.line(canvas, start, end, _FOUND_RGB, 1, cv2.LINE_AA)
        if detection.corners_px is not None and np.all(np.isfinite(detection.corners_px)):
            outline = (detection.corners_px * _SCALE + [0, strip_height]).astype(np.int32)
            cv2.polylines(canvas, [outline], True, colour, 2, cv2.LINE_AA)
        label = f"{detection.name} {'ok' if detection.found else 'NOT FOUND'} ({detection.inliers})"
        cv2.putText(
            canvas,
            label,
            (offset + 2, strip_height - 6),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            colour,
            1,
            cv2.LINE_AA,
        )
    return canvas
