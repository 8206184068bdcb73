"""How low coverage at n samples can go on a prepared split when the n poses are chosen well.

Per object, n poses chosen or fitted with some of the object's ground-truth poses in hand cover
poses held out.

    python benchmarks/coverage_bound.py --data datasets/chairs-like [--split test] [--n 32] [--held-out 50]

Each object's poses are shuffled (seed 0); the last --held-out are never seen and are what is covered.
From the first m (m = 50, 100, ... and the most every object has beside the held-out: "seen") come,
for each n:
- random: the first n of them (shuffled, so n at random: a sampler of the data's own distribution,
  no selection; the same n for every m);
- diverse: n of them by `sampling.covering_selection` (greedy k-medoids: the diverse filter's choice);
- fitted centres: those n, refined by Lloyd rounds whose update is each joint's geometric median
  (the centre that minimises its cluster's mean joint distance; not restricted to real poses),
  and, in-sample, how well they cover the m they were fitted to.
The more poses the choice has seen, the lower its coverage of unseen ones: the trend over m says
what a near-perfect model, which can draw as many candidates as it likes, may reach at n.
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
            median = centres[c]  # the rounds refine one centre on; Weiszfeld converges from any start
            for _ in range(weiszfeld_steps):
                weights = 1.0 / (members - median).norm(dim=-1).clamp_min(1e-6)  # (M, J)
                median = (weights[..., None] * members).sum(0) / weights.sum(0)[..., None]
            centres[c] = median
    return centres


def bounds(seen: torch.Tensor, unseen: torch.Tensor, n: int) -> dict[str, float]:
    from chairs_gen.eval.metrics import coverage
    from chairs_gen.sampling import covering_selection

    chosen = seen[covering_selection(seen, n)]
    fitted = geometric_median_centres(chosen, seen)
    return {"random": coverage(seen[:n], unseen), "diverse": coverage(chosen, unseen),
            "fitted centres": coverage(fitted, unseen), "fitted centres, in-sample": coverage(fitted, seen)}


def main() -> None:
    from chairs_gen.cli import _positive_int

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="prepared dataset folder")
    parser.add_argument("--split", default="test")
    parser.add_argument("--n", type=_positive_int, nargs="+", default=[32])
    parser.add_argument("--held-out", type=_positive_int, default=50, help="poses per object never seen, and covered")
    args = parser.parse_args()

    from chairs_gen.body.load import load_body_model, spec_of_model_name
    from chairs_gen.data.prepared import PreparedDataset, read_manifest
    from chairs_gen.eval.evaluate import ground_truth_by_object
    from chairs_gen.eval.metrics import BODY_JOINTS

    body = load_body_model(spec_of_model_name(read_manifest(args.data)["body"]))
    truth = ground_truth_by_object(PreparedDataset(args.data, args.split, num_points=64), body)
    poses = []
    for gt in truth.values():
        joints = gt["joints"][:, :BODY_JOINTS]
        poses.append(joints[torch.randperm(len(joints), generator=torch.Generator().manual_seed(0))])
    fewest = min(len(p) for p in poses)
    if fewest - args.held_out <= max(args.n):
        raise SystemExit(f"an object has {fewest} poses: too few to hold {args.held_out} out and choose {max(args.n)}")
    most = fewest - args.held_out  # every object has this many to choose from
    sizes = [m for m in range(50, most, 50) if m > max(args.n)] + [most]
    print(f"{args.data} {args.split}: {len(poses)} objects (at least {fewest} poses each); coverage m of the "
          f"{args.held_out} held out unless marked; means over objects")
    names = ["random", "diverse", "fitted centres", "fitted centres, in-sample"]
    print("| n | seen m | " + " | ".join(names) + " |")
    print("|---" * (len(names) + 2) + "|")
    for n in args.n:
        for m in sizes:
            rows = [bounds(p[:m], p[len(p) - args.held_out:], n) for p in poses]
            print(f"| {n} | {m} | " + " | ".join(f"{np.mean([r[k] for r in rows]):.4f}" for k in names) + " |")


if __name__ == "__main__":
    main()
