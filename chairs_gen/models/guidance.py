"""The physics objective for SceneDiffuser-style guidance: penetration and contact of the bodies
that the current sample decodes to, against the articulated object at its state.

`InteractionObjective(...)(x) -> (B,)` = w_penetration * summed depth of body vertices inside the
object (a sum, as SceneDiffuser's collision term: a mean would vanish for a thin seat) + w_contact * distance from the body to the object (a soft minimum over the contact
vertices), computed through the tokenizer, the body model (on a fixed vertex subset, as the design
notes: the full mesh is for scoring) and the object's per-part SDF. Wrapped by
`diffusion.PhysicsGuidance`, its clipped gradient moves each step's mean.
"""

from __future__ import annotations

import torch
from torch import Tensor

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
                 w_penetration: float = 1.0, w_contact: float = 1.0):
        self.body, self.tokenizer, self.obj = body, tokenizer, obj
        self.states = states
        self.w_penetration, self.w_contact = w_penetration, w_contact
        self.vertex_ids, self.contact_mask = guidance_vertices(body)

    def terms(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Per-sample (penetration: depths of the subset vertices inside the object, summed; contact), metres."""
        params = self.tokenizer.decode(x.float())
        vertices = self.body(params, vertex_ids=self.vertex_ids.to(x.device)).vertices
        states = self.states.to(x.device).expand(x.shape[0], -1) if self.states.ndim == 2 else self.states
        sdf = self.obj.sdf(vertices, states)  # (B, V), negative inside
        penetration = (-sdf).clamp(min=0).sum(1)
        distance = sdf[:, self.contact_mask.to(x.device)].clamp(min=0)
        contact = -SOFT_MIN_TEMPERATURE * torch.logsumexp(-distance / SOFT_MIN_TEMPERATURE, dim=1)
        return penetration, contact.clamp(min=0)

    def __call__(self, x: Tensor) -> Tensor:
        penetration, contact = self.terms(x)
        return self.w_penetration * penetration + self.w_contact * contact
