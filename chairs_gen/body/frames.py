"""SMPL-X's native frame (Y up, facing +Z, left +X) and the canonical frame (Z up, facing +X, left +Y)."""

from __future__ import annotations

import torch

from chairs_gen.body.params import BodyParams

# columns: where native X (left), Y (up), Z (forward) go in the canonical frame
NATIVE_TO_CANONICAL = torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def to_canonical(params: BodyParams, rest_pelvis: torch.Tensor) -> BodyParams:
    """Bodies given in the native frame, turned into the canonical frame about its origin, every
    vertex where the turn takes it. The root rotation pivots at the body's rest pelvis J0
    (`BodyModel.rest_joints(betas)[:, 0]`, (B, 3) or (3,)), not at the origin, so the translation
    becomes R (transl + J0) - J0."""
    r = NATIVE_TO_CANONICAL.to(params.transl)
    j0 = rest_pelvis.to(params.transl)
    return BodyParams((params.transl + j0) @ r.T - j0, r @ params.global_orient, params.body_pose,
                      params.left_hand_pose, params.right_hand_pose, params.betas)
