"""Posing a body model: linear blend skinning from `smplx.lbs`'s building blocks.

`smplx.lbs.lbs` is the reference; this composes the same steps (`blend_shapes`,
`batch_rigid_transform`, weighted transforms) so that (a) the pose-corrective blend shapes are
optional (the open body has none, and a zero (486, 3V) matmul would dominate the cost) and (b) only
a subset of vertices can be skinned (iterative optimisation runs on contact vertex subsets): one
subset for the whole batch, or one per body (each body's own penetrating vertices).
Joints are linear in shape: J(beta) = J_template + J_shapedirs . beta, precomputed once.
"""

from __future__ import annotations

import torch
from smplx.lbs import batch_rigid_transform, blend_shapes


def rest_joints(
    betas: torch.Tensor,  # (B, K)
    joint_template: torch.Tensor,  # (J, 3)
    joint_shapedirs: torch.Tensor,  # (J, 3, K)
) -> torch.Tensor:
    """The unposed joints (B, J, 3) of each shape: J(beta) = J_template + J_shapedirs . beta."""
    return joint_template + blend_shapes(betas, joint_shapedirs)


def pose_body(
    betas: torch.Tensor,  # (B, K)
    rotations: torch.Tensor,  # (B, J, 3, 3) local joint rotations, root first
    v_template: torch.Tensor,  # (V, 3)
    shapedirs: torch.Tensor,  # (V, 3, K)
    joint_template: torch.Tensor,  # (J, 3)
    joint_shapedirs: torch.Tensor,  # (J, 3, K)
    parents: torch.Tensor,  # (J,)
    lbs_weights: torch.Tensor,  # (V, J)
    posedirs: torch.Tensor | None = None,  # ((J-1)*9, 3V) or None
    vertex_ids: torch.Tensor | None = None,  # (M,) for the whole batch, (B, M) per body, None: all
) -> tuple[torch.Tensor, torch.Tensor]:
    """Posed vertices (B, V or M, 3) and joints (B, J, 3), before the global translation."""
    batch = betas.shape[0]
    joints_rest = rest_joints(betas, joint_template, joint_shapedirs)
    per_body = None
    if vertex_ids is not None and vertex_ids.dim() == 2:  # shape the union once, then each body's own
        vertex_ids, per_body = vertex_ids.unique(return_inverse=True)
    if vertex_ids is not None:
        v_template, shapedirs, lbs_weights = v_template[vertex_ids], shapedirs[vertex_ids], lbs_weights[vertex_ids]
        if posedirs is not None:
            posedirs = posedirs.reshape(posedirs.shape[0], -1, 3)[:, vertex_ids].reshape(posedirs.shape[0], -1)
    v_shaped = v_template + blend_shapes(betas, shapedirs)
    if posedirs is not None:
        eye = torch.eye(3, dtype=rotations.dtype, device=rotations.device)
        pose_feature = (rotations[:, 1:] - eye).reshape(batch, -1)
        v_shaped = v_shaped + (pose_feature @ posedirs).reshape(batch, -1, 3)
    if per_body is not None:  # (B, M, ...): the weights matmul below broadcasts over them
        v_shaped = v_shaped.gather(1, per_body[..., None].expand(-1, -1, 3))
        lbs_weights = lbs_weights[per_body]
    joints, transforms = batch_rigid_transform(rotations, joints_rest, parents, dtype=rotations.dtype)
    per_vertex = (lbs_weights @ transforms.reshape(batch, -1, 16)).reshape(batch, -1, 4, 4)
    vertices = (per_vertex[..., :3, :3] @ v_shaped[..., None]).squeeze(-1) + per_vertex[..., :3, 3]
    return vertices, joints


def pose_joints(
    betas: torch.Tensor,  # (B, K)
    rotations: torch.Tensor,  # (B, J, 3, 3) local joint rotations, root first
    joint_template: torch.Tensor,  # (J, 3)
    joint_shapedirs: torch.Tensor,  # (J, 3, K)
    parents: torch.Tensor,  # (J,)
) -> torch.Tensor:
    """Posed joints (B, J, 3) alone, before the global translation: `pose_body`'s joints without
    skinning a vertex (the first J joints of a skeleton whose parents come before their children)."""
    joints_rest = rest_joints(betas, joint_template, joint_shapedirs)
    return batch_rigid_transform(rotations, joints_rest, parents, dtype=rotations.dtype)[0]
