"""How well the interaction prior tells real human-object pairs from perturbed ones: the AUROC of
its score `||mu||` (higher = less plausible) over a split's voxel pairs, held-out objects for the
test split. The CHAIRS paper's evaluation of the prior, and its ablation (no contrastive term)."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from chairs_gen.errors import ChairsGenError
from chairs_gen.models.prior import InteractionPrior, auroc

# the negatives' seed, one no training run draws with (training perturbs with the run's own seed)
NEGATIVES_SEED = 1234


@torch.no_grad()
def prior_scores(prior: InteractionPrior, pairs, batch_size: int = 32) -> tuple[torch.Tensor, torch.Tensor]:
    """Scores of the real and of the perturbed pair of every item of `pairs` (a VoxelPairs)."""
    real, fake = [], []
    for start in range(0, len(pairs), batch_size):
        items = [pairs[i] for i in range(start, min(start + batch_size, len(pairs)))]
        human = [torch.stack([it["human"][r] for it in items]) for r in range(len(items[0]["human"]))]
        real.append(prior.score(torch.stack([it["object"] for it in items]), human))
        fake.append(prior.score(torch.stack([it["perturbed"] for it in items]), human))
    return torch.cat(real), torch.cat(fake)


def evaluate_prior(checkpoint: str | os.PathLike, data: str | os.PathLike, split: str = "test",
                   body: str | None = None, seed: int = NEGATIVES_SEED, progress: bool = False) -> dict:
    """AUROC and mean scores of the prior at `checkpoint` on the `split` of the prepared `data`;
    the negatives are drawn with their own seed (not those seen in training). `progress` shows
    the voxelising of the split's pairs."""
    from chairs_gen.body.load import load_body_model
    from chairs_gen.train.checkpoint import load_model, read_config
    from chairs_gen.train.prior_task import voxel_pairs

    kind, prior = load_model(checkpoint)
    if kind != "prior":
        raise ChairsGenError(f"{checkpoint}: a {kind} checkpoint, not an interaction prior")
    body_spec = body or read_config(checkpoint)["model"].get("body", "open")
    pairs = voxel_pairs(Path(data), split, load_body_model(body_spec), prior.config.resolutions, seed, progress)
    if len(pairs) == 0:
        raise ChairsGenError(f"{data}: the {split!r} split is empty")
    real, fake = prior_scores(prior, pairs)
    return {"split": split, "pairs": len(pairs), "auroc": auroc(real, fake),
            "score_real": float(real.mean()), "score_perturbed": float(fake.mean())}
