"""Rigid transforms of objects from their particles' motion.

The dynamics models predict a motion per particle; each object then moves rigidly by the
least-squares rigid transform (Kabsch, differentiable through the SVD) that best maps its
particles onto their predicted positions, or by the mean translation (the paper's pooling,
which cannot express rotation). Both are batched over objects.
"""

from __future__ import annotations

import torch


def fit_rigid_transform(
    source: torch.Tensor, target: torch.Tensor, weights: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Least-squares rotation and translation with ``target ≈ source @ R^T + t``.

    Args:
        source: Shape (..., P, 3).
        target: Shape (..., P, 3).
        weights: Shape (..., P), non-negative (1 where None); zero weights mask padding.

    Returns:
        rotation (..., 3, 3) and translation (..., 3). Proper rotations (det +1).
    """
    if weights is None:
        weights = torch.ones(source.shape[:-1], dtype=source.dtype, device=source.device)
    w = weights.unsqueeze(-1)
    total = w.sum(-2, keepdim=True).clamp_min(1e-12)
    source_mean = (w * source).sum(-2, keepdim=True) / total
    target_mean = (w * target).sum(-2, keepdim=True) / total
    covariance = ((source - source_mean) * w).transpose(-1, -2) @ (target - target_mean)  # (..., 3, 3)
    u, _, vh = torch.linalg.svd(covariance)
    d = torch.sign(torch.linalg.det(vh.transpose(-1, -2) @ u.transpose(-1, -2)))
    correction = torch.diag_embed(torch.stack([torch.ones_like(d), torch.ones_like(d), d], dim=-1))
    rotation = vh.transpose(-1, -2) @ correction @ u.transpose(-1, -2)
    translation = target_mean.squeeze(-2) - (source_mean @ rotation.transpose(-1, -2)).squeeze(-2)
    return rotation, translation


def apply_rigid_transform(
    points: torch.Tensor, rotation: torch.Tensor, translation: torch.Tensor
) -> torch.Tensor:
    """``points`` (..., P, 3) moved by rotation (..., 3, 3) and translation (..., 3)."""
    return points @ rotation.transpose(-1, -2) + translation.unsqueeze(-2)


def rigidify(
    positions: torch.Tensor,
    predicted: torch.Tensor,
    mode: str = "kabsch",
    weights: torch.Tensor | None = None,
) -> torch.Tensor:
    """Projects per-particle predictions onto rigid motions of each object.

    Args:
        positions: Current particles (..., P, 3) of each object.
        predicted: Predicted next particles (..., P, 3).
        mode: ``kabsch`` (least-squares rigid fit) or ``mean`` (mean translation only).
        weights: Optional (..., P) particle weights.

    Returns:
        Shape (..., P, 3): the particles moved rigidly.
    """
    if mode == "mean":
        w = torch.ones(positions.shape[:-1], dtype=positions.dtype) if weights is None else weights
        shift = ((predicted - positions) * w.unsqueeze(-1)).sum(-2) / w.sum(-1, keepdim=True).clamp_min(1e-12)
        return positions + shift.unsqueeze(-2)
    rotation, translation = fit_rigid_transform(positions, predicted, weights)
    return apply_rigid_transform(positions, rotation, translation)
