"""Prediction-error metrics of Table 1 (definitions as in the authors' code).

All take particles of one scene, shape (N, 3) in metres, with known correspondence for MSE;
they return millimetre-based figures: MSE in mm^2 (mean over particles and coordinates),
EMD and Chamfer distance in mm.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree


def mse_mm2(predicted_m: np.ndarray, true_m: np.ndarray) -> float:
    """Mean over particles and coordinates of the squared error, by particle index (mm^2)."""
    return float(np.mean(((np.asarray(predicted_m) - np.asarray(true_m)) * 1000.0) ** 2))


def emd_mm(predicted_m: np.ndarray, true_m: np.ndarray) -> float:
    """Earth mover's distance: exact optimal matching on L2 cost, mean matched distance (mm)."""
    predicted, true = np.asarray(predicted_m), np.asarray(true_m)
    cost = np.linalg.norm(predicted[:, None, :] - true[None, :, :], axis=-1)
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].mean() * 1000.0)


def chamfer_mm(predicted_m: np.ndarray, true_m: np.ndarray) -> float:
    """Chamfer distance: mean nearest-neighbour distance each way, the two summed (mm)."""
    predicted, true = np.asarray(predicted_m), np.asarray(true_m)
    forward = cKDTree(true).query(predicted)[0].mean()
    backward = cKDTree(predicted).query(true)[0].mean()
    return float((forward + backward) * 1000.0)
