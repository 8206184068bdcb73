"""The physics objective for SceneDiffuser-style guidance: penetration and contact of the bodies
that the current sample decodes to, against the articulated object at its state.

`InteractionObjective(...)(x) -> (B,)` =
  w_penetration * summed depth of body vertices inside the object (a sum, as SceneDiffuser's
      collision term: a mean would vanish for a thin seat)
+ w_object_inside * summed depth of the object's surface points inside the body's bone spheres
      (`body/spheres.py`): the first term cannot see a thin part that the body has sunk through (a
      2.5 cm seat slab between the thigh's vertices), which the CHAIRS penetration depth counts
+ w_contact * distance from the body to the object (a soft minimum over the contact vertices),
computed through the tokenizer, the body model (on a fixed vertex subset, as the design notes: the
full mesh is for scoring) and the object's per-part SDF. Wrapped by `diffusion.PhysicsGuidance`,
its clipped gradient moves each step's mean.

w_object_inside = 10 (with 12 spheres per bone touching the rest-pose surface) was the best of a
sweep on the chairs-like test objects: guided plausible rate 0.66 without the term, 0.86 with it
(`docs/results.md`).
"""

from __future__ import annotations

import torch
from torch import Tensor

from chairs_gen.body.spheres import fit_body_spheres, sphere_depth
from chairs_gen.body.model import BodyModel
from chairs_gen.body.tokens import BodyTokenizer
from chairs_gen.objects.articulated import ArticulatedObject

CONTACT_GROUPS = ("gluteus", "back", "thighs", "left_hand", "right_hand", "feet")
SPREAD_VERTICES = 600
SOFT_MIN_TEMPERATURE = 0.01  # metres: the soft minimum's sharpness


def guidance_vertices(body: BodyModel, spread: int = SPREAD_VERTICES, per_group: int = 48) -> tuple[Tensor, Tensor]:
    """(vertex ids, is-contact mask): evenly spread vertices plus a sample of each contact group."""
    generator = torch.Generator().manual_seed(0)
    groups = [body.vertex_groups[g] for g in CONTACT_GROUPS if g in body.vertex_groups]
    contact = torch.cat([g[torch.randperm(len(g), generator=generator)[:per_group]] for g in groups])
    spread_ids = torch.linspace(0, body.num_vertices - 1, spread).long()
    ids = torch.unique(torch.cat([spread_ids, contact.cpu()]))
    return ids, torch.isin(ids, contact.cpu())


class InteractionObjective:
    def __init__(self, body: BodyModel, tokenizer: BodyTokenizer, obj: ArticulatedObject, states: Tensor,
                 w_penetration: float = 1.0, w_contact: float = 1.0, w_object_inside: float = 10.0,
                 object_points: int = 1024):
        self.body, self.tokenizer, self.obj = body, tokenizer, obj
        self.states = states
        self.w_penetration, self.w_contact, self.w_object_inside = w_penetration, w_contact, w_object_inside
        self.vertex_ids, self.contact_mask = guidance_vertices(body)
        self.spheres, self.object_points = None, None
        if w_object_inside > 0:  # the body's spheres and the object's surface at its state(s)
            self.spheres = fit_body_spheres(body)
            self.object_points = obj.surface_points(obj.as_states(states), object_points, seed=0).points

    def terms(self, x: Tensor) -> dict[str, Tensor]:
        """Per-sample terms (B,), metres: `penetration` (depths of the subset vertices inside the
        object, summed), `object_inside` (depths of the object's surface points inside the body's
        bone spheres, summed; 0 when its weight is 0) and `contact`."""
        params = self.tokenizer.decode(x.float())
        out = self.body(params, vertex_ids=self.vertex_ids.to(x.device))
        vertices = out.vertices
        states = self.states.to(x.device).expand(x.shape[0], -1) if self.states.ndim == 2 else self.states
        sdf = self.obj.sdf(vertices, states)  # (B, V), negative inside
        distance = sdf[:, self.contact_mask.to(x.device)].clamp(min=0)
        contact = -SOFT_MIN_TEMPERATURE * torch.logsumexp(-distance / SOFT_MIN_TEMPERATURE, dim=1)
        object_inside = torch.zeros_like(contact)
        if self.spheres is not None:
            points = self.object_points.to(device=x.device, dtype=vertices.dtype).expand(x.shape[0], -1, -1)
            object_inside = sphere_depth(points, out.joints, self.spheres).sum(1)
        return {"penetration": (-sdf).clamp(min=0).sum(1), "object_inside": object_inside,
                "contact": contact.clamp(min=0)}

    def __call__(self, x: Tensor) -> Tensor:
        terms = self.terms(x)
        return (self.w_penetration * terms["penetration"] + self.w_object_inside * terms["object_inside"]
                + self.w_contact * terms["contact"])
