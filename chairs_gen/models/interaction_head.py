"""`InteractionHead`: p(interaction | object, articulation), so that an interaction left open at
sampling is drawn per sample from what this object affords instead of being dropped.

Dropping the label (the denoiser's "none" index, learned by label dropout) samples the pose
marginal, and the denoiser underweights rare programs there: on the chairs-like test objects one
null-label draw in 32 stands beside the chair where the data has one in 12. Drawing the label
first and the pose conditioned on it is the same distribution factored as p(label | object)
p(pose | label, object), and keeps every program at its weight (docs/results.md, 2026-12-17).

The head reads the object tokens pooled (mean and max over tokens, so nothing depends on their
order) and the articulation state; it is trained with cross-entropy on the labelled rows, on
tokens detached from the encoder: its gradient reaches neither the encoder nor the denoiser.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from chairs_gen.models.denoiser import NO_INTERACTION, Condition

# Adam makes the head's step size independent of its loss weight; a small weight keeps its gradient
# from taking over the global gradient-norm clip, which the diffusion model's steps go through too.
LOSS_WEIGHT = 0.1


class InteractionHead(nn.Module):
    """Logits over the labels 1..num_interactions-1 (index 0, "none", is never predicted)."""

    def __init__(self, object_dim: int, max_joints: int, num_interactions: int, width: int):
        super().__init__()
        self.num_interactions = num_interactions
        self.mlp = nn.Sequential(nn.Linear(2 * object_dim + 2 * max_joints, width), nn.SiLU(),
                                 nn.Linear(width, width), nn.SiLU(), nn.Linear(width, num_interactions - 1))

    def forward(self, condition: Condition) -> Tensor:
        tokens = condition.object_tokens.detach()
        mask = condition.joint_mask.to(tokens.dtype)
        features = torch.cat([tokens.mean(1), tokens.amax(1), condition.joint_values.to(tokens.dtype) * mask, mask], -1)
        return self.mlp(features)

    def loss(self, condition: Condition) -> tuple[Tensor, dict[str, Tensor]]:
        """The weighted cross-entropy against the rows' labels, over the labelled rows only (0 where
        none is), and the unweighted cross-entropy and accuracy as metrics."""
        logits = self(condition)
        labelled = condition.interaction != NO_INTERACTION
        if not bool(labelled.any()):  # keeps every parameter in the graph (DDP needs that)
            zero = logits.sum() * 0.0
            return zero, {"interaction_ce": zero.detach(), "interaction_accuracy": zero.detach()}
        target = condition.interaction[labelled] - 1
        ce = F.cross_entropy(logits[labelled], target)
        accuracy = (logits[labelled].argmax(-1) == target).float().mean()
        return LOSS_WEIGHT * ce, {"interaction_ce": ce.detach(), "interaction_accuracy": accuracy}

    @torch.no_grad()
    def draw(self, condition: Condition, generator: torch.Generator | None = None) -> Tensor:
        """(B,) interaction indices (1..num_interactions-1), one draw per sample, drawn together
        (`systematic_draw`): a batch of candidates for one object holds each label in proportion."""
        probabilities = self(condition).float().softmax(-1).cpu()
        return 1 + systematic_draw(probabilities, generator)


def systematic_draw(probabilities: Tensor, generator: torch.Generator | None = None) -> Tensor:
    """(B,) category indices for (B, K) row probabilities, by systematic sampling (as in a particle
    filter's resampling): row i reads its inverse CDF at (perm(i) + U) / B, one U for the batch.

    Each row's draw still has exactly its own distribution (perm(i) + U is uniform on [0, B)), but
    the rows are drawn together: where they share one distribution, every category appears
    floor(B p) or ceil(B p) times. Independent draws leave a rare program out of a set of samples
    by chance (p = 0.08 over 32 draws: 7 % of the time, and its poses then go uncovered)."""
    count = probabilities.shape[0]
    offset = torch.rand((), generator=generator)
    positions = (torch.randperm(count, generator=generator) + offset) / count
    cdf = probabilities.cumsum(-1)
    cdf = cdf / cdf[:, -1:]  # the last edge exactly 1, whatever the float rounding
    index = torch.searchsorted(cdf, positions[:, None], right=True)[:, 0]
    return index.clamp_max(probabilities.shape[1] - 1)
