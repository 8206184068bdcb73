"""Metrics of sampled interactions, as defined for the CHAIRS / SceneDiffuser evaluations.

Per sample (from `interaction.measures`): CHAIRS penetration depth (the object's surface inside
the body, max depth, m), body-side penetration (body vertices inside the object, max, m), contact
value (shortest body-object distance clipped to [0, 0.2] m), non-collision score (fraction of body
vertices outside the object), contact score (any body vertex within 2 cm), interaction prior
score (||mu||). Per set of samples of one object:

- plausible rate: the fraction with both penetrations < 2 cm and contact value < 2 cm;
- APD (diversity): the mean over all pairs of samples of the mean distance between corresponding
  body joints (the 22 SMPL-X body joints, m), next to the same number for the object's test data;
- coverage: for each ground-truth pose of the object, the MPJPE (mean per-joint position error
  over the 22 body joints, canonical frame, m) to its closest sample, averaged over ground truth;
- precision: for each sample, the MPJPE to its closest ground-truth pose, averaged over samples.

Coverage depends on the number of samples: next to it stands the coverage the object's own data
reaches with as many of its poses (drawn at random, measured against the rest), the best a
sampler of the data's distribution can expect from that many draws.
"""

from __future__ import annotations

import numpy as np
import torch

from chairs_gen.body.skeleton import BODY_JOINTS

PLAUSIBLE = 0.02  # m


def pairwise_mpjpe(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(K, L) mean per-joint distance between joint sets a (K, 22, 3) and b (L, 22, 3)."""
    return (a[:, None] - b[None]).norm(dim=-1).mean(-1)


def apd(joints: torch.Tensor) -> float:
    """Average pairwise distance of K joint sets (K, 22, 3); 0 for fewer than two."""
    k = joints.shape[0]
    if k < 2:
        return 0.0
    distances = pairwise_mpjpe(joints, joints)
    return float(distances.sum() / (k * (k - 1)))


def coverage(samples: torch.Tensor, ground_truth: torch.Tensor) -> float:
    return float(pairwise_mpjpe(ground_truth, samples).min(1).values.mean())


def data_coverage(ground_truth: torch.Tensor, n: int, draws: int = 8, seed: int = 0) -> float:
    """The coverage of the other ground-truth poses by `n` of them drawn at random, averaged over
    `draws` draws (the data must hold more than `n` poses)."""
    count = len(ground_truth)
    if not 0 < n < count:
        raise ValueError(f"data_coverage: {n} of {count} poses leaves none to cover")
    generator = torch.Generator().manual_seed(seed)
    values = []
    for _ in range(draws):
        order = torch.randperm(count, generator=generator)
        values.append(coverage(ground_truth[order[:n]], ground_truth[order[n:]]))
    return float(np.mean(values))


def precision(samples: torch.Tensor, ground_truth: torch.Tensor) -> float:
    return float(pairwise_mpjpe(samples, ground_truth).min(1).values.mean())


def plausible(scores: dict[str, np.ndarray]) -> np.ndarray:
    return ((scores["penetration_depth"] < PLAUSIBLE) & (scores["body_penetration_max"] < PLAUSIBLE)
            & (scores["contact_value"] < PLAUSIBLE))


def summarise(scores: dict[str, np.ndarray], joints: torch.Tensor, ground_truth: torch.Tensor) -> dict[str, float]:
    """The metrics of one set of samples (scores per sample, their joints) against ground truth."""
    out = {
        "samples": int(len(joints)),
        "penetration_depth_mm": float(np.mean(scores["penetration_depth"]) * 1000),
        "body_penetration_mm": float(np.mean(scores["body_penetration_max"]) * 1000),
        "contact_value_mm": float(np.mean(scores["contact_value"]) * 1000),
        "non_collision": float(np.mean(scores["non_collision"])),
        "contact_score": float(np.mean(scores["contact"])),
        "plausible_rate": float(np.mean(plausible(scores))),
        "apd_m": apd(joints[:, :BODY_JOINTS]),
        "data_apd_m": apd(ground_truth[:, :BODY_JOINTS]),
        "coverage_m": coverage(joints[:, :BODY_JOINTS], ground_truth[:, :BODY_JOINTS]),
        "precision_m": precision(joints[:, :BODY_JOINTS], ground_truth[:, :BODY_JOINTS]),
    }
    if len(ground_truth) > len(joints):
        out["data_coverage_m"] = data_coverage(ground_truth[:, :BODY_JOINTS], len(joints))
    if "prior_score" in scores:
        out["prior_score"] = float(np.mean(scores["prior_score"]))
    return out


def weighted_mean(rows: list[dict[str, float]]) -> dict[str, float]:
    """Per-object rows averaged, weighted by their sample counts; a metric some rows lack (the data's
    coverage where an object has too few poses) is averaged over the rows that have it."""
    keys = dict.fromkeys(k for r in rows for k in r if k != "samples")
    out = {"samples": sum(r["samples"] for r in rows)}
    for k in keys:
        having = [r for r in rows if k in r]
        out[k] = sum(r[k] * r["samples"] for r in having) / sum(r["samples"] for r in having)
    return out
