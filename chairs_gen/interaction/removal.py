"""Penetration removal, the CHAIRS paper's post-processing.

1. Depth and direction of every body vertex inside the object (object SDF and its gradient).
2. Aggregated onto the skeleton through the transposed skinning weights: each joint moves by the
   largest weight x depth among the vertices it drives, along the weight x depth-weighted mean of
   their directions (one deep vertex near an edge does not steer the whole joint sideways).
3. The target skeleton is the posed skeleton moved by those displacements.
4. Body parameters (translation, root and body rotations as residual 6D rotations) are optimised by
   gradient descent to reach the target skeleton while staying close to the input pose, with a
   penetration term on the body's vertices (a fixed subset per body: its vertices inside or near
   the object plus an even spread) so the result is free of penetration and not only near it,
   and a contact term that keeps the body touching where it touched (the closest of the vertices
   that were inside or within 2 cm stays within `margin` of the surface).
A body without penetration is returned unchanged.

`move_into_contact` is for the other failure, a body floating just off the object: a rigid move
along the surface normal at its nearest vertex, no optimisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from chairs_gen.body.model import BodyModel
from chairs_gen.body.params import BodyParams
from chairs_gen.geometry import rotation_6d_to_matrix
from chairs_gen.objects.articulated import ArticulatedObject


@dataclass(frozen=True)
class RemovalConfig:
    steps: int = 200
    learning_rate: float = 0.003  # small steps: Adam's momentum overshoots the target otherwise
    skeleton_weight: float = 1.0
    penetration_weight: float = 20.0
    contact_weight: float = 20.0
    contact_distance: float = 0.02
    pose_weight: float = 0.02
    margin: float = 0.003  # aim this far outside the surface
    spread_vertices: int = 1500
    near_vertices: int = 2048  # per body, at most: those within `contact_distance`, deepest first


def _penetration(model: BodyModel, params: BodyParams, obj: ArticulatedObject, state):
    out = model(params)
    vertices = out.vertices.detach().requires_grad_(True)
    distance = obj.sdf(vertices, state)
    (direction,) = torch.autograd.grad(distance.sum(), vertices)
    direction = direction / direction.norm(dim=-1, keepdim=True).clamp(min=1e-8)
    return out, distance.detach(), direction


def target_skeleton(joints: torch.Tensor, depth: torch.Tensor, direction: torch.Tensor,
                    lbs_weights: torch.Tensor) -> torch.Tensor:
    """(K, 55, 3): joints moved out of the object (see the module docstring, step 2)."""
    influence = lbs_weights.T[None] * depth[:, None, :]  # (K, J, V)
    amount = influence.amax(-1, keepdim=True)  # (K, J, 1)
    mean_direction = influence @ direction  # (K, J, 3)
    mean_direction = mean_direction / mean_direction.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    return joints + amount * mean_direction


def remove_penetration(params: BodyParams, model: BodyModel, obj: ArticulatedObject, state,
                       config: RemovalConfig = RemovalConfig()) -> BodyParams:
    """Bodies moved out of the object at `state` ((J,) or (K, J)), staying close to the input."""
    params = params.detach()
    out, distance, direction = _penetration(model, params, obj, state)
    depth = (-distance).clamp(min=0)
    if not (depth > 0).any():
        return params
    target = target_skeleton(out.joints, depth, direction, model.lbs_weights)
    # vertices watched during the optimisation, per body: an even spread plus its own vertices
    # nearest the object (the deepest first), so a batch of bodies penetrating in different places
    # does not make every body watch every place
    batch = params.batch_size
    spread = torch.linspace(0, model.num_vertices - 1, config.spread_vertices).long()
    near = (distance < config.contact_distance).sum(1).max().clamp(max=config.near_vertices)
    nearest = distance.topk(int(near), dim=1, largest=False).indices  # (K, M)
    watched = torch.cat([spread.expand(batch, -1), nearest], 1)
    in_contact = distance.gather(1, watched) < config.contact_distance  # (K, W): touching at the start

    d_transl = torch.zeros(batch, 3, requires_grad=True)
    # residual rotations in 6D (smooth at the identity, unlike axis-angle's gradient at zero)
    identity_6d = torch.tensor([1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    d_rot = torch.zeros(batch, 22, 6, requires_grad=True)
    optimiser = torch.optim.Adam([d_transl, d_rot], lr=config.learning_rate)

    def moved() -> BodyParams:
        rot = rotation_6d_to_matrix(identity_6d + d_rot)
        return BodyParams(params.transl + d_transl, params.global_orient @ rot[:, 0], params.body_pose @ rot[:, 1:],
                          params.left_hand_pose, params.right_hand_pose, params.betas)

    for _ in range(config.steps):
        current = moved()
        posed = model(current, vertex_ids=watched)
        now = obj.sdf(posed.vertices, state)
        inside = (config.margin - now).clamp(min=0)
        closest = torch.where(in_contact, now, torch.full_like(now, float("inf"))).amin(-1)
        detached = (closest - 2 * config.margin).clamp(min=0).nan_to_num(posinf=0.0)
        loss = (config.skeleton_weight * (posed.joints[:, :22] - target[:, :22]).square().sum(-1).mean()
                + config.penetration_weight * inside.square().sum(-1).mean()
                + config.contact_weight * detached.square().mean()
                + config.pose_weight * d_rot.square().sum((-1, -2)).mean())
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    return moved().detach()


def move_into_contact(params: BodyParams, model: BodyModel, obj: ArticulatedObject, state,
                      gap: float = 0.005) -> BodyParams:
    """Bodies translated, each rigidly, toward the object until their vertex nearest it lies `gap`
    from its surface: along the SDF's gradient at that vertex (the surface normal of its closest
    point), by its distance less `gap`. A body already within `gap`, or inside, is unchanged; the
    pose is untouched, so what moved can still penetrate elsewhere (score it again)."""
    params = params.detach()
    _, distance, direction = _penetration(model, params, obj, state)
    nearest = distance.argmin(1)  # (K,)
    rows = torch.arange(params.batch_size, device=distance.device)
    approach = (distance[rows, nearest] - gap).clamp(min=0)  # (K,)
    shift = -approach[:, None] * direction[rows, nearest]
    return BodyParams(params.transl + shift, params.global_orient, params.body_pose, params.left_hand_pose,
                      params.right_hand_pose, params.betas)
