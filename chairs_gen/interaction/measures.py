"""Plausibility measures of bodies against an articulated object, batched.

- `penetration_depth` (CHAIRS paper): the maximum depth of the object's surface inside the human
  body: object surface points inside each body (generalized winding number above 1/2) and their
  distance to its surface (a closest-point query), on a refit Warp BVH per body (`body_surface.py`).
- `body_penetration_max/mean`: depth of body vertices inside the object (object SDF); mean over the
  penetrating vertices (0 when none).
- `penetration_volume`: voxels occupied by both body and object at 64^3 (m^3), optional.
- `contact_value` (CHAIRS paper): shortest human-object distance, clipped to [0, 0.2] m.
- `non_collision` (PSI/PLACE): fraction of body vertices outside the object.
- `contact` (PSI/PLACE): 1 if any body vertex is within 2 cm of the object or inside it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch

from chairs_gen.interaction.body_surface import body_surfaces
from chairs_gen.objects.articulated import ArticulatedObject

CONTACT_THRESHOLD = 0.02
CONTACT_CLIP = 0.2
OBJECT_POINTS = 2048


@dataclass
class InteractionScores:
    penetration_depth: torch.Tensor
    body_penetration_max: torch.Tensor
    body_penetration_mean: torch.Tensor
    contact_value: torch.Tensor
    non_collision: torch.Tensor
    contact: torch.Tensor
    penetration_volume: torch.Tensor | None = None

    def as_dict(self) -> dict[str, np.ndarray]:
        return {k: v.detach().cpu().numpy() for k, v in asdict(self).items() if v is not None}


SEPARATED = 0.01  # body vertices all this far outside the object: the surfaces do not cross


def object_in_body_depth(object_points: torch.Tensor, body_vertices: torch.Tensor, faces: torch.Tensor,
                         body_to_object: torch.Tensor | None = None) -> torch.Tensor:
    """(K,) CHAIRS penetration depth: max depth of object points (K, N, 3) inside each body.

    Each point's depth inside its body comes from `BodySurfaces` (a refit BVH per body,
    generalized winding number); points outside a body's bounding box are skipped there. With
    `body_to_object` (K,), the smallest object SDF over each body's vertices, bodies whose every
    vertex is more than 1 cm outside the object are skipped: object and body surfaces cannot cross
    there (vertices are ~1 cm apart), so no object point is inside.
    """
    depth = torch.zeros(body_vertices.shape[0], dtype=body_vertices.dtype, device=body_vertices.device)
    near = torch.ones_like(depth, dtype=torch.bool) if body_to_object is None else body_to_object <= SEPARATED
    if not near.any():
        return depth
    points = object_points.expand(body_vertices.shape[0], -1, -1)[near]
    inside = body_surfaces(faces, body_vertices.device).depth_inside(body_vertices[near], points)
    depth[near] = inside.amax(1).to(depth.dtype)
    return depth


def score_interactions(body_vertices: torch.Tensor, faces: torch.Tensor, obj: ArticulatedObject, states,
                       object_points: torch.Tensor | None = None, voxels=None) -> InteractionScores:
    """Scores of K bodies (K, V, 3) against `obj` at `states` ((J,) shared or (K, J) per body).

    `object_points` (K or 1, N, 3) are the object's surface points at those states (sampled here if
    None); `voxels` (a `Voxels` with body and object occupancy) adds the penetrating volume.
    """
    with torch.no_grad():
        states = obj.as_states(states)
        distance = obj.sdf(body_vertices, states)  # (K, V)
        depth = (-distance).clamp(min=0)
        inside = distance < 0
        mean_depth = (depth * inside).sum(1) / inside.sum(1).clamp(min=1)
        if object_points is None:
            object_points = obj.surface_points(states, OBJECT_POINTS, seed=0).points
        object_points = object_points.expand(body_vertices.shape[0], -1, -1)
        volume = None
        if voxels is not None and voxels.object:
            resolution = max(voxels.body)
            both = voxels.body[resolution] & voxels.object[resolution]
            volume = both.flatten(1).sum(1).to(body_vertices.dtype) * voxels.voxel_volume[resolution]
        return InteractionScores(
            penetration_depth=object_in_body_depth(object_points, body_vertices, faces,
                                                   body_to_object=distance.amin(1)),
            body_penetration_max=depth.amax(1),
            body_penetration_mean=mean_depth,
            contact_value=distance.amin(1).clamp(0, CONTACT_CLIP),
            non_collision=(~inside).to(body_vertices.dtype).mean(1),
            contact=(distance < CONTACT_THRESHOLD).any(1).to(body_vertices.dtype),
            penetration_volume=volume,
        )
