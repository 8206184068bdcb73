"""A conservative, differentiable volume proxy of a body: spheres along the bones of the 22-joint
body skeleton, each small enough to stay inside the mesh.

Why: the body-side penetration (body vertices inside the object's SDF) cannot see a thin object
part that passes *through* the body: a 2.5 cm seat slab inside the thighs has vertices above and
below it and few or none inside, while the CHAIRS penetration depth (object inside the body)
counts it. That depth comes from a winding number, which is not differentiable; the spheres are.
An object point inside a sphere is inside the body, and its depth's gradient pushes the bone away
from the point: for a slab cutting a thigh below its axis, up.

`per_bone` spheres sit at evenly spaced fractions of each bone, so a sphere moves with the two
joints it lies between. Each radius is the largest that the rest-pose surface (mean shape) does not
cut (the distance from the centre to the nearest vertex or face centre) times `shrink`, as posed
skin moves and other shapes are thinner; centres outside the mesh get radius 0.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import torch

from chairs_gen.body.model import BodyModel
from chairs_gen.body.params import BodyParams
from chairs_gen.body.skeleton import BODY_JOINTS, SMPLX_PARENTS
from chairs_gen.body.voxels import body_surface_samples

BONES = tuple((SMPLX_PARENTS[child], child) for child in range(1, BODY_JOINTS))


@dataclass
class BodySpheres:
    bones: torch.Tensor  # (S, 2) long: (parent, child) joint indices
    fractions: torch.Tensor  # (K,) positions of the spheres along each bone, 0 = parent
    radii: torch.Tensor  # (S, K) metres

    def centres(self, joints: torch.Tensor) -> torch.Tensor:
        """(B, S * K, 3) sphere centres of posed skeletons `joints` (B, >=22, 3)."""
        start, end = joints[:, self.bones[:, 0]], joints[:, self.bones[:, 1]]  # (B, S, 3)
        fractions = self.fractions.to(joints.dtype)[None, None, :, None]
        return (start[:, :, None] + fractions * (end - start)[:, :, None]).flatten(1, 2)

    def to(self, device=None, dtype=None) -> "BodySpheres":
        return BodySpheres(self.bones.to(device), self.fractions.to(device=device, dtype=dtype),
                           self.radii.to(device=device, dtype=dtype))


@functools.lru_cache(maxsize=8)  # one fit (~0.2 s) per body: the sampler builds a guidance objective per call
def fit_body_spheres(body: BodyModel, per_bone: int = 12, shrink: float = 1.0) -> BodySpheres:
    """The spheres of `body` at its rest pose and mean shape (see the module docstring); shared
    between callers, so treat them as read-only."""
    from chairs_gen.interaction.body_surface import body_surfaces

    dtype, device = body.v_template.dtype, body.v_template.device
    bones = torch.tensor(BONES, dtype=torch.long, device=device)
    fractions = (torch.arange(per_bone, dtype=dtype, device=device) + 0.5) / per_bone
    spheres = BodySpheres(bones, fractions, torch.zeros(len(BONES), per_bone, dtype=dtype, device=device))
    with torch.no_grad():
        rest = body(BodyParams.identity(1, dtype=dtype, device=device))
        surface, _ = body_surface_samples(rest.vertices, body.faces)
        centres = spheres.centres(rest.joints)  # (1, S * K, 3)
        radii = torch.cdist(centres[0], surface[0]).amin(1) * shrink
        inside = body_surfaces(body.faces, device).depth_inside(rest.vertices, centres)[0] > 0
    spheres.radii = torch.where(inside, radii, torch.zeros_like(radii)).view(len(BONES), per_bone)
    return spheres


def sphere_depth(points: torch.Tensor, joints: torch.Tensor, spheres: BodySpheres) -> torch.Tensor:
    """(B, N) depth of points (B, N, 3) inside the spheres of posed skeletons `joints` (B, >=22, 3):
    the largest `radius - distance to the centre` over spheres, 0 outside every sphere."""
    spheres = spheres.to(points.device, points.dtype)
    centres, radii = spheres.centres(joints), spheres.radii.flatten()  # (B, S * K, 3), (S * K,)
    # Pick each point's deepest sphere without autograd, then differentiate through that pair only:
    # the same gradient as an amax over all spheres, without its (B, N, S * K) backward (~5x the cost).
    with torch.no_grad():
        deepest = (radii - torch.cdist(points, centres)).argmax(-1)  # (B, N)
    centre = centres.gather(1, deepest[..., None].expand(-1, -1, 3))
    distance = ((points - centre).square().sum(-1) + 1e-12).sqrt()  # the epsilon keeps a zero distance's gradient finite
    return (radii[deepest] - distance).clamp(min=0)
