"""How low coverage at n samples can go on a prepared split, for any sampler: per object, the coverage
of held-out ground-truth poses by n poses chosen or fitted with the object's other poses in hand.

    python benchmarks/coverage_bound.py --data datasets/chairs-like [--split test] [--n 32 64]

Rows (each object's poses split in two halves at random, seed 0; means over objects):
- random: n of one half at random, covering the other half (what `data_coverage` measures, on halves);
- diverse: n of one half by `sampling.covering_selection` (greedy k-medoids), covering the other half;
- fitted centres: those n, refined by Lloyd rounds whose update is each joint's geometric median
  (the centre that minimises its cluster's mean joint distance, not restricted to real poses),
  covering the other half, and (in-sample) the half they were fitted to.
A sampler of the data's own distribution, with a selection that saw its candidates, is not
expected to beat the fitted centres on poses it has not seen.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch


def geometric_median_centres(centres: torch.Tensor, poses: torch.Tensor, rounds: int = 20,
                             weiszfeld_steps: int = 10) -> torch.Tensor:
    """Lloyd rounds over joint sets (K, J, 3): assign each pose to its nearest centre by MPJPE, move
    each centre's joints to their geometric medians over its poses (Weiszfeld's iteration)."""
    from chairs_gen.eval.metrics import pairwise_mpjpe

    centres = centres.clone()
    for _ in range(rounds):
        nearest = pairwise_mpjpe(poses, centres).argmin(1)
        for c in range(len(centres)):
            members = poses[nearest == c]
            if len(members) == 0:
                continue
            median = members.mean(0)
            for _ in range(weiszfeld_steps):
                weights = 1.0 / (members - median).norm(dim=-1).clamp_min(1e-6)  # (M, J)
                median = (weights[..., None] * members).sum(0) / weights.sum(0)[..., None]
            centres[c] = median
    return centres


def bounds(poses: torch.Tensor, n: int, seed: int = 0) -> dict[str, float]:
    from chairs_gen.eval.metrics import coverage
    from chairs_gen.sampling import covering_selection

    order = torch.randperm(len(poses), generator=torch.Generator().manual_seed(seed))
    seen, unseen = poses[order[: len(poses) // 2]], poses[order[len(poses) // 2:]]
    if len(seen) <= n:
        raise SystemExit(f"an object has {len(poses)} poses: too few to choose {n} from half of them")
    chosen = seen[covering_selection(seen, n)]
    fitted = geometric_median_centres(chosen, seen)
    return {"random": coverage(seen[:n], unseen), "diverse": coverage(chosen, unseen),
            "fitted centres": coverage(fitted, unseen), "fitted centres, in-sample": coverage(fitted, seen)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="prepared dataset folder")
    parser.add_argument("--split", default="test")
    parser.add_argument("--n", type=int, nargs="+", default=[32])
    args = parser.parse_args()

    from chairs_gen.body.load import load_body_model, spec_of_model_name
    from chairs_gen.data.prepared import PreparedDataset, read_manifest
    from chairs_gen.eval.evaluate import _ground_truth
    from chairs_gen.eval.metrics import BODY_JOINTS

    body = load_body_model(spec_of_model_name(read_manifest(args.data)["body"]))
    truth = _ground_truth(PreparedDataset(args.data, args.split, num_points=64), body)
    poses = {name: gt["joints"][:, :BODY_JOINTS] for name, gt in truth.items()}
    counts = [len(p) for p in poses.values()]
    print(f"{args.data} {args.split}: {len(poses)} objects, {np.mean(counts):.0f} poses each (halves of "
          f"{np.mean(counts) / 2:.0f}); coverage m of the unseen half unless marked")
    rows = {n: [bounds(p, n) for p in poses.values()] for n in args.n}
    names = list(next(iter(rows.values()))[0])
    print("| n | " + " | ".join(names) + " |")
    print("|---" * (len(names) + 1) + "|")
    for n, per_object in rows.items():
        print(f"| {n} | " + " | ".join(f"{np.mean([r[k] for r in per_object]):.4f}" for k in names) + " |")


if __name__ == "__main__":
    main()
