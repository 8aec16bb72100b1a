"""Metrics against hand computations; rigid-transform recovery on synthetic motions."""

import math

import numpy as np
import pytest
import torch

from models.dynamics.metrics import chamfer_mm, emd_mm, mse_mm2
from models.dynamics.rigid import fit_rigid_transform, rigidify


def test_mse_by_hand():
    true = np.zeros((2, 3))
    predicted = np.array([[0.001, 0.0, 0.0], [0.0, 0.002, 0.0]])  # 1 mm and 2 mm off
    assert mse_mm2(predicted, true) == pytest.approx((1.0 + 4.0) / 6)


def test_emd_uses_the_optimal_matching():
    true = np.array([[0.0, 0, 0], [0.010, 0, 0]])
    predicted = np.array([[0.011, 0, 0], [0.001, 0, 0]])  # swapped order: matching ignores indices
    assert emd_mm(predicted, true) == pytest.approx(1.0)
    assert mse_mm2(predicted, true) > 30  # by index the error is large


def test_chamfer_by_hand():
    true = np.array([[0.0, 0, 0], [0.010, 0, 0]])
    predicted = np.array([[0.0, 0, 0]])
    # predicted -> true: 0 mm; true -> predicted: (0 + 10) / 2 = 5 mm.
    assert chamfer_mm(predicted, true) == pytest.approx(5.0)


def _random_rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_kabsch_recovers_synthetic_rigid_motions():
    rng = np.random.default_rng(0)
    source = torch.tensor(rng.normal(size=(5, 64, 3)) * 0.1)
    rotations = torch.tensor(np.stack([_random_rotation(rng) for _ in range(5)]))
    translations = torch.tensor(rng.normal(size=(5, 3)))
    target = source @ rotations.transpose(-1, -2) + translations[:, None]
    rotation, translation = fit_rigid_transform(source, target)
    torch.testing.assert_close(rotation, rotations, atol=1e-9, rtol=0)
    torch.testing.assert_close(translation, translations, atol=1e-9, rtol=0)
    assert torch.allclose(torch.linalg.det(rotation), torch.ones(5, dtype=torch.float64))


def test_rigidify_removes_non_rigid_noise_and_masks_padding():
    rng = np.random.default_rng(1)
    source = torch.tensor(rng.normal(size=(64, 3)) * 0.1)
    angle = math.radians(20)
    rotation = torch.tensor(
        [[math.cos(angle), -math.sin(angle), 0], [math.sin(angle), math.cos(angle), 0], [0, 0, 1.0]],
        dtype=torch.float64,
    )
    target = source @ rotation.T + torch.tensor([0.01, 0.02, 0.0], dtype=torch.float64)
    noisy = target + torch.tensor(rng.normal(size=(64, 3)) * 1e-3)
    weights = torch.ones(64, dtype=torch.float64)
    weights[-4:] = 0
    noisy[-4:] += 5.0  # garbage on padded particles must not matter
    rigid = rigidify(source, noisy, weights=weights)
    assert (rigid[:-4] - target[:-4]).abs().max() < 1e-3
    mean_only = rigidify(source, target, mode="mean")
    assert torch.allclose(mean_only - source, (mean_only - source)[0].expand(64, 3))  # a pure translation
