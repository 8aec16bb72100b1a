"""SIFT keypoints, ratio-test matching and the RANSAC homography of a planar face."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

RATIO_TEST = 0.75  # Lowe's ratio: best match distance must be below this times the second best
RANSAC_REPROJECTION_PX = 3.0  # RANSAC inlier threshold, px in the camera image


@dataclass(frozen=True)
class Features:
    """Keypoints of one image.

    Attributes:
        points_px: Keypoint positions ``(u, v)``, shape (N, 2).
        descriptors: SIFT descriptors, shape (N, 128) float32 (N may be 0).
    """

    points_px: np.ndarray
    descriptors: np.ndarray

    def __len__(self) -> int:
        return len(self.points_px)


@dataclass(frozen=True)
class HomographyFit:
    """A face found in a camera image.

    Attributes:
        homography: Reference pixels -> camera pixels, shape (3, 3).
        reference_px: Matched reference points, shape (M, 2).
        image_px: Their camera image points, shape (M, 2).
        inliers: Shape (M,), RANSAC inlier flags.
    """

    homography: np.ndarray
    reference_px: np.ndarray
    image_px: np.ndarray
    inliers: np.ndarray

    @property
    def inlier_count(self) -> int:
        """How many matches agree with the homography (the pipeline's confidence)."""
        return int(self.inliers.sum())


_SIFT = None


def _sift() -> cv2.SIFT:
    global _SIFT
    if _SIFT is None:
        _SIFT = cv2.SIFT_create()
    return _SIFT


def detect(image_rgb: np.ndarray) -> Features:
    """SIFT keypoints and descriptors of an RGB image (H, W, 3) uint8."""
    gray = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2GRAY) if image_rgb.ndim == 3 else image_rgb
    keypoints, descriptors = _sift().detectAndCompute(gray, None)
    if descriptors is None:
        return Features(np.zeros((0, 2)), np.zeros((0, 128), np.float32))
    return Features(np.array([k.pt for k in keypoints], float), descriptors)


def ratio_matches(reference: Features, image: Features, ratio: float = RATIO_TEST) -> np.ndarray:
    """Index pairs ``(reference index, image index)``, shape (M, 2), that pass the ratio test."""
    if len(reference) < 2 or len(image) < 2:
        return np.zeros((0, 2), int)
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    pairs = matcher.knnMatch(reference.descriptors, image.descriptors, k=2)
    kept = [
        (best.queryIdx, best.trainIdx) for best, second in pairs if best.distance < ratio * second.distance
    ]
    return np.array(kept, int).reshape(-1, 2)


def fit_homography(
    reference_px: np.ndarray,
    image_px: np.ndarray,
    *,
    threshold_px: float = RANSAC_REPROJECTION_PX,
    seed: int = 0,
) -> HomographyFit | None:
    """RANSAC homography mapping ``reference_px`` (M, 2) onto ``image_px`` (M, 2).

    Args:
        reference_px: Points in the reference image.
        image_px: Corresponding points in the camera image.
        threshold_px: Inlier threshold in the camera image, px.
        seed: Seeds OpenCV's RNG so RANSAC gives the same answer on every run.

    Returns:
        The fit, or None with fewer than 4 matches or when RANSAC finds no model.
    """
    if len(reference_px) < 4:
        return None
    cv2.setRNGSeed(seed)
    homography, mask = cv2.findHomography(
        reference_px.astype(np.float32),
        image_px.astype(np.float32),
        cv2.RANSAC,
        threshold_px,
        maxIters=2000,
        confidence=0.999,
    )
    if homography is None or mask is None:
        return None
    return HomographyFit(homography, reference_px, image_px, mask.ravel().astype(bool))


def apply_homography(homography: np.ndarray, points_px: np.ndarray) -> np.ndarray:
    """Maps points (N, 2) through a 3 x 3 homography; NaN where the point maps to infinity."""
    points = np.concatenate([np.asarray(points_px, float), np.ones((len(points_px), 1))], axis=1)
    mapped = points @ np.asarray(homography, float).T
    with np.errstate(divide="ignore", invalid="ignore"):
        result = mapped[:, :2] / mapped[:, 2:3]
    result[~(np.abs(mapped[:, 2]) > 1e-12)] = np.nan
    return result
