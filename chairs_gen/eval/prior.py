"""How well the interaction prior tells real human-object pairs from perturbed ones: the AUROC of
its score `||mu||` (higher = less plausible) over a split's voxel pairs, held-out objects for the
test split. The CHAIRS paper's evaluation of the prior, and its ablation (no contrastive term).

A perturbed object is not always an implausible pair: a backless stool or a long sofa seat moved
by 10-30 cm can still carry the person without penetrating them. `negative_plausibility` scores
every negative like a sample (`interaction.measures`) and applies the plausible-rate criterion
(`eval.metrics.plausible`), so that the AUROC can be read against the negatives that a
plausibility check also tells from real pairs and against those it cannot."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from chairs_gen.errors import ChairsGenError
from chairs_gen.models.prior import InteractionPrior, PriorEnsemble, auroc

# the negatives' seed, one no training run draws with (training perturbs with the run's own seed)
NEGATIVES_SEED = 1234


@torch.no_grad()
def prior_scores(prior: InteractionPrior | PriorEnsemble, pairs, batch_size: int = 32) -> tuple[torch.Tensor, torch.Tensor]:
    """Scores of the real and of the perturbed pair of every item of `pairs` (a VoxelPairs)."""
    real, fake = [], []
    for start in range(0, len(pairs), batch_size):
        items = [pairs[i] for i in range(start, min(start + batch_size, len(pairs)))]
        human = [torch.stack([it["human"][r] for it in items]) for r in range(len(items[0]["human"]))]
        real.append(prior.score(torch.stack([it["object"] for it in items]), human))
        fake.append(prior.score(torch.stack([it["perturbed"] for it in items]), human))
    return torch.cat(real), torch.cat(fake)


@torch.no_grad()
def negative_plausibility(pairs, body, batch_size: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """(real, negative) bool (N,) per item of `pairs` (a VoxelPairs): whether the real pair and
    whether its perturbed pair pass the plausible-rate criterion (both penetrations and the contact
    value under 2 cm). The negative is scored as the body moved by the inverse of the object's
    perturbation against the object at the perturbed state: the same relative placement."""
    from chairs_gen.eval.metrics import plausible
    from chairs_gen.geometry import invert_rigid, transform_points
    from chairs_gen.interaction.measures import score_interactions

    dataset = pairs.dataset
    params = dataset.body_params()
    real_ok = np.zeros(len(dataset), dtype=bool)
    negative_ok = np.zeros(len(dataset), dtype=bool)
    for object_id, indices in dataset.indices_by_object().items():
        obj = dataset.object(object_id)
        for start in range(0, len(indices), batch_size):
            batch = indices[start:start + batch_size]
            rows = torch.tensor(batch)
            vertices = body(params.map(lambda t: t[rows])).vertices
            states = torch.stack([dataset.joint_values(i) for i in batch]).to(obj.dtype)
            transforms, perturbed_states = [], []
            for k, index in enumerate(batch):
                transform, new_state = pairs.perturbation_of(index, obj)
                transforms.append(transform)
                perturbed_states.append(states[k] if new_state is None else new_state.to(obj.dtype))
            moved = transform_points(invert_rigid(torch.stack(transforms).to(vertices.dtype)), vertices)
            real_ok[batch] = plausible(score_interactions(vertices, body.faces, obj, states).as_dict())
            negative_ok[batch] = plausible(score_interactions(moved, body.faces, obj,
                                                              torch.stack(perturbed_states)).as_dict())
    return real_ok, negative_ok


def evaluate_prior(checkpoint: str | os.PathLike, data: str | os.PathLike, split: str = "test",
                   body: str | None = None, seed: int = NEGATIVES_SEED, progress: bool = False,
                   plausible_negatives: bool = False) -> dict:
    """AUROC and mean scores of the prior at `checkpoint` on the `split` of the prepared `data`,
    overall and per object; the negatives are drawn with their own seed (not those seen in
    training). `plausible_negatives` adds the fraction of negatives (and of real pairs) that pass
    the plausible-rate criterion and the AUROC against the others and against them (minutes:
    every pair is scored twice on the full mesh). `progress` shows the voxelising of the pairs."""
    from chairs_gen.body.load import load_body_model
    from chairs_gen.train.checkpoint import load_checkpoint
    from chairs_gen.train.prior_task import voxel_pairs

    prior, config = load_checkpoint(checkpoint, "prior")
    body_spec = body or config["model"].get("body", "open")
    body_model = load_body_model(body_spec)
    pairs = voxel_pairs(Path(data), split, body_model, prior.resolutions, seed, progress)
    if len(pairs) == 0:
        raise ChairsGenError(f"{data}: the {split!r} split is empty")
    real, fake = prior_scores(prior, pairs)
    result = {"split": split, "pairs": len(pairs), "auroc": auroc(real, fake),
              "score_real": float(real.mean()), "score_perturbed": float(fake.mean()), "objects": {}}
    if plausible_negatives:
        real_ok, negative_ok = negative_plausibility(pairs, body_model)
        result.update(_split_by_plausibility(real, fake, real_ok, negative_ok))
    for object_id, indices in sorted(pairs.dataset.indices_by_object().items()):
        row = {"pairs": len(indices), "auroc": auroc(real[indices], fake[indices])}
        if plausible_negatives:
            row.update(_split_by_plausibility(real[indices], fake[indices], real_ok[indices], negative_ok[indices]))
        result["objects"][object_id] = row
    return result


def _split_by_plausibility(real: torch.Tensor, fake: torch.Tensor, real_ok: np.ndarray, negative_ok: np.ndarray) -> dict:
    """The plausible fractions and the AUROC against the implausible / the plausible negatives
    (None where there are none)."""
    plausible = torch.from_numpy(negative_ok)
    return {"real_plausible": float(real_ok.mean()), "negatives_plausible": float(negative_ok.mean()),
            "auroc_implausible_negatives": auroc(real, fake[~plausible]) if (~plausible).any() else None,
            "auroc_plausible_negatives": auroc(real, fake[plausible]) if plausible.any() else None}
