"""Rotation conversions, all from `pytorch_kinematics.transforms` (pytorch3d conventions)."""

from __future__ import annotations

import math

import torch
from pytorch_kinematics.transforms import (  # noqa: F401  (re-exported)
    axis_angle_to_quaternion,
    matrix_to_quaternion,
    matrix_to_rotation_6d,
    quaternion_to_axis_angle,
    quaternion_to_matrix,
    rotation_6d_to_matrix,
)


def axis_angle_to_matrix(axis_angle: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle -> (..., 3, 3); pytorch_kinematics has no direct function for it."""
    return quaternion_to_matrix(axis_angle_to_quaternion(axis_angle))


def matrix_to_axis_angle(matrix: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 3) axis-angle with the angle in [0, pi].

    pytorch_kinematics' own version does not fix the quaternion's sign, so it may return the
    equivalent rotation by 2*pi - angle (e.g. 4.37 rad about +x for 1.9 rad about -x):
    the same rotation, but not the representation joint limits and SMPL-X files expect."""
    axis_angle = quaternion_to_axis_angle(matrix_to_quaternion(matrix))
    angle = axis_angle.norm(dim=-1, keepdim=True)
    wrapped = axis_angle * (1 - 2 * math.pi / angle.clamp(min=1e-12))
    return torch.where(angle > math.pi, wrapped, axis_angle)


def nearest_rotation(matrix: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> the rotation nearest each matrix in the Frobenius norm (orthogonal
    Procrustes: U diag(1, 1, det(U V^T)) V^T of its SVD). Applied to a weighted sum of rotations it
    gives their chordal L2 mean (Hartley et al. 2013, "Rotation averaging"), which for rotations
    within a few tens of degrees of each other is close to the geodesic (Karcher) mean."""
    u, _, vt = torch.linalg.svd(matrix)
    sign = torch.ones(matrix.shape[:-1], dtype=matrix.dtype, device=matrix.device)
    sign[..., -1] = torch.det(u @ vt)
    return u @ torch.diag_embed(sign) @ vt
