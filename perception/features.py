"""SIFT keypoints, ratio-test matching and the RANSAC homography of a planar face."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

RATIO_TEST = 0.75  # Lowe's ratio: best match distance must be below this times the second best
RANSAC_REPROJECTION_PX = 3.0  # RANSAC inlier threshold, px in the camera image
# SIFT's contrast threshold (OpenCV's, divided by its 3 layers per octave inside): extrema
# of the difference of Gaussians weaker than this are dropped. 0.04 is OpenCV's default.
DEFAULT_CONTRAST_THRESHOLD = 0.04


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


_SIFT: dict[float, cv2.SIFT] = {}  # one detector per contrast threshold


def _sift(contrast_threshold: float) -> cv2.SIFT:
    if contrast_threshold not in _SIFT:
        _SIFT[contrast_threshold] = cv2.SIFT_create(contrastThreshold=contrast_threshold)
    return _SIFT[contrast_threshold]


def detect(image_rgb: np.ndarray, contrast_threshold: float = DEFAULT_CONTRAST_THRESHOLD) -> Features:
    """SIFT keypoints and descriptors of an RGB image (H, W, 3) uint8 (or gray (H, W)).

    Args:
        image_rgb: The image.
        contrast_threshold: SIFT's contrast threshold (see ``DEFAULT_CONTRAST_THRESHOLD``);
            lower keeps weaker keypoints (more of them on a dim, low-contrast face).
    """
    if contrast_threshold <= 0:
        raise ValueError(f"contrast_threshold must be positive, got {contrast_threshold}")
    gray = cv2.cvtColor(image_rgb, cv2.COLOR_RGB2GRAY) if image_rgb.ndim == 3 else image_rgb
    keypoints, descriptors = _sift(contrast_threshold).detectAndCompute(gray, None)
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


def fit_pose_ransac(
    object_points_m: np.ndarray,
    image_px: np.ndarray,
    camera_matrix: np.ndarray,
    distortion: np.ndarray,
    *,
    threshold_px: float = RANSAC_REPROJECTION_PX,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """RANSAC perspective-n-point pose of 3D points (M, 3) seen at ``image_px`` (M, 2).

    For objects whose surface is not one plane (a roller, a jug), where a homography does
    not hold. The pose is refined on the inliers.

    Args:
        object_points_m: Points in the object frame, m.
        image_px: Where they appear in the camera image, px.
        camera_matrix: K (3, 3).
        distortion: OpenCV distortion coefficients (5,).
        threshold_px: Inlier threshold in the camera image, px.
        seed: Seeds OpenCV's RNG so RANSAC gives the same answer on every run.

    Returns:
        ``(rotation_object_to_camera (3, 3), translation_m (3,), inliers (M,) bool)``, or
        None with fewer than 6 points or when RANSAC finds no pose.
    """
    if len(object_points_m) < 6:
        return None
    cv2.setRNGSeed(seed)
    objects = np.ascontiguousarray(object_points_m, np.float64).reshape(-1, 1, 3)
    images = np.ascontiguousarray(image_px, np.float64).reshape(-1, 1, 2)
    ok, rvec, tvec, indices = cv2.solvePnPRansac(
        objects,
        images,
        camera_matrix,
        distortion,
        iterationsCount=2000,
        reprojectionError=threshold_px,
        confidence=0.999,
        flags=cv2.SOLVEPNP_EPNP,
    )
    if not ok or indices is None or len(indices) < 6:
        return None
    inliers = np.zeros(len(object_points_m), bool)
    inliers[indices.ravel()] = True
    rvec, tvec = cv2.solvePnPRefineLM(
        objects[inliers], images[inliers], camera_matrix, distortion, rvec, tvec
    )
    projected, _ = cv2.projectPoints(objects, rvec, tvec, camera_matrix, distortion)
    inliers = np.linalg.norm(projected.reshape(-1, 2) - images.reshape(-1, 2), axis=1) <= threshold_px
    rotation, _ = cv2.Rodrigues(rvec)
    return rotation, tvec.ravel(), inliers
