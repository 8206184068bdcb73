"""How well choices from a model's candidates can cover a split's poses, up to one that sees them.

    python benchmarks/selection_bound.py --data datasets/chairs-like [--checkpoint DIR] [--prior DIR] \\
        [--split test] [--n 32] [--oversample K] [--seed 0]

Each object is drawn as `chairs-gen evaluate` draws it (`eval.evaluate.object_draws`: the same
states and seeds), one round of `--oversample` candidates per kept sample, unfiltered, and each
draw's candidates are kept by:
- best: the best ranked of those that pass the filter's thresholds (`--selection best`, one round);
- diverse (the filter's, one round): `sampling.covering_selection` of those that pass, covering all
  drawn (each counting by `sampling.candidate_weights`), as `sample_interactions` chooses with
  `--selection diverse`;
- centres (the default, one round): those medoids replaced by their clusters' centres where
  these pass (`sampling.centre_bodies`);
- diverse, no filter: the same, choosing from all;
- oracle, of those that pass / of all: the greedy choice that covers the object's ground-truth poses
  themselves (`covering_selection(..., targets=)`), which no sampler can make: a bound on what any
  selection from these candidates reaches.
Prints coverage, precision and APD (means over objects, weighted by samples kept, as `evaluate`
averages them) per choice. With the oracles far below the diverse filter, a better selection could
still gain; with the oracle of those that pass near it, the candidates (the model) limit coverage.

Then, per interaction program of the ground truth (the program that made each test pose): the mean
distance (MPJPE) from its poses to the nearest kept by the default (centres) and to the nearest of
all the candidates that pass (the pool), and the worst-covered (object, program) pairs: a program
the pool itself misses is one the model does not draw, which no selection can mend (a centre is a
new body, so it can come nearer than any candidate).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHOICES = ("best, of those that pass", "diverse (the filter's, one round)", "diverse, no filter",
           "oracle, of those that pass", "oracle, of all")
CENTRES = "centres (the default, one round)"


def choose(joints, scores, dropped, count: int, truth) -> dict[str, list[int]]:
    """Each of `CHOICES`' `count` indices into one draw's candidates (joints (K, 22, 3)), of which
    `dropped` (K,) failed the filter."""
    import numpy as np

    from chairs_gen.sampling import SampleSettings, candidate_weights, covering_selection, kept_candidates

    passed = [i for i in range(len(joints)) if not dropped[i]]
    weights = candidate_weights(scores, SampleSettings().prior_weight)  # as the filter weighs them
    return {CHOICES[0]: kept_candidates(joints, scores, dropped, count, "best"),
            CHOICES[1]: kept_candidates(joints, scores, dropped, count, "diverse", weights),
            CHOICES[2]: kept_candidates(joints, scores, np.zeros(len(joints), dtype=bool), count, "diverse", weights),
            CHOICES[3]: covering_selection(joints, count, choices=passed, targets=truth) if passed else [],
            CHOICES[4]: covering_selection(joints, count, targets=truth)}


def main() -> None:
    from chairs_gen.cli import _positive_int

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="prepared dataset folder")
    parser.add_argument("--checkpoint", default=str(ROOT / "chairs_gen" / "assets" / "models" / "diffusion"))
    parser.add_argument("--prior", default=str(ROOT / "chairs_gen" / "assets" / "models" / "prior"),
                        help="the prior whose score ranks the candidates, as the filter ranks them")
    parser.add_argument("--split", default="test")
    parser.add_argument("--n", type=_positive_int, default=32, help="samples per object")
    parser.add_argument("--oversample", type=float, default=None,
                        help="candidates per kept sample (default: the filter's)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    import numpy as np
    import torch
    from tqdm import tqdm

    from chairs_gen.data.prepared import PreparedDataset
    from chairs_gen.eval.evaluate import ground_truth_by_object, object_draws
    from chairs_gen.eval.metrics import BODY_JOINTS, apd, coverage, pairwise_mpjpe, precision
    from chairs_gen.sampling import (SampleSettings, centre_bodies, drop_reasons, dropped_mask, load_sampling_models,
                                     sample_interactions)

    if args.oversample is None:
        args.oversample = SampleSettings().oversample
    models = load_sampling_models(args.checkpoint, args.prior)
    dataset = PreparedDataset(args.data, args.split, num_points=models.num_points)
    truth = ground_truth_by_object(dataset, models.body)
    draws = [(object_id, *draw) for object_id in sorted(truth)
             for draw in object_draws(object_id, truth[object_id]["states"], args.n, args.seed)]
    kept = {object_id: {name: [] for name in (*CHOICES, CENTRES)} for object_id in truth}
    pool = {object_id: [] for object_id in truth}  # the joints of every candidate that passes
    filter_settings = SampleSettings()
    for object_id, pick, count, seed in tqdm(draws, desc="draws", unit="draw"):
        gt = truth[object_id]
        settings = SampleSettings(n=math.ceil(count * args.oversample), seed=seed, filter=False)
        candidates = sample_interactions(models.model, models.body, dataset.object(object_id), gt["states"][pick],
                                         settings, num_points=models.num_points, prior=models.prior)
        with torch.no_grad():
            joints = models.body(candidates.params).joints[:, :BODY_JOINTS]
        dropped = dropped_mask(drop_reasons(candidates.scores, filter_settings), len(joints))
        chosen = choose(joints, candidates.scores, dropped, count, gt["joints"][:, :BODY_JOINTS])
        for name, indices in chosen.items():
            kept[object_id][name].append(joints[indices])
        pool[object_id].append(joints[torch.as_tensor(~dropped)])
        medoids = chosen[CHOICES[1]]
        centre_joints = joints[medoids]  # empty when nothing passed, as the other choices' are
        if medoids:
            centres, _, _ = centre_bodies(candidates.params, candidates.scores, joints, medoids, models.body,
                                          dataset.object(object_id), gt["states"][pick], filter_settings, models.prior)
            with torch.no_grad():
                centre_joints = models.body(centres).joints[:, :BODY_JOINTS]
        kept[object_id][CENTRES].append(centre_joints)

    print(f"{args.data} {args.split}: {len(truth)} objects, n = {args.n}, {args.oversample:g} candidates per kept "
          f"sample (one round), seed {args.seed}; means over objects weighted by samples kept")
    print("| choice | kept | coverage m | precision m | APD / the data's |")
    print("|---|---|---|---|---|")
    for name in (*CHOICES[:2], CENTRES, *CHOICES[2:]):
        rows = []
        for object_id, by_choice in kept.items():
            samples = torch.cat(by_choice[name])
            if len(samples):
                ground = truth[object_id]["joints"][:, :BODY_JOINTS]
                rows.append((len(samples), coverage(samples, ground), precision(samples, ground),
                             apd(samples) / apd(ground)))
        weights = np.array([r[0] for r in rows], dtype=float)
        mean = [float(np.average([r[k] for r in rows], weights=weights)) for k in (1, 2, 3)]
        print(f"| {name} | {int(weights.sum())} | {mean[0]:.4f} | {mean[1]:.4f} | {mean[2]:.2f}x |")

    # per program: the distance from each test pose to the nearest kept (centres) and to the pool
    by_program: dict[str, list[float]] = {}  # program -> [poses, summed kept distance, summed pool distance]
    pairs = []  # (kept distance, pool distance, poses, object, program)
    for object_id, by_choice in kept.items():
        samples, passed = torch.cat(by_choice[CENTRES]), torch.cat(pool[object_id])
        if not len(samples):
            continue
        ground = truth[object_id]["joints"][:, :BODY_JOINTS]
        to_kept = pairwise_mpjpe(ground, samples).min(1).values
        to_pool = pairwise_mpjpe(ground, passed).min(1).values
        programs = dataset.shards[object_id]["program"]  # the object's test poses, in the same row order
        for program in sorted(set(programs.tolist())):
            rows = torch.as_tensor(programs == program)
            totals = by_program.setdefault(program, [0, 0.0, 0.0])
            totals[0] += int(rows.sum())
            totals[1] += float(to_kept[rows].sum())
            totals[2] += float(to_pool[rows].sum())
            pairs.append((float(to_kept[rows].mean()), float(to_pool[rows].mean()), int(rows.sum()), object_id,
                          program))
    summed = sum(totals[1] for totals in by_program.values())
    print("\n| program | test poses | to the nearest kept (centres) cm | to the nearest that passes cm "
          "| share of the coverage sum |")
    print("|---|---|---|---|---|")
    for program, (count, to_kept_sum, to_pool_sum) in sorted(by_program.items(), key=lambda item: -item[1][1]):
        print(f"| {program} | {count} | {100 * to_kept_sum / count:.1f} | {100 * to_pool_sum / count:.1f} | "
              f"{100 * to_kept_sum / summed:.1f} % |")
    print("\nworst covered (object, program) with 5 or more test poses:")
    print("| object | program | test poses | to the nearest kept cm | to the nearest that passes cm |")
    print("|---|---|---|---|---|")
    worst = [pair for pair in sorted(pairs, reverse=True) if pair[2] >= 5][:8]
    for to_kept_mean, to_pool_mean, count, object_id, program in worst:
        print(f"| {object_id} | {program} | {count} | {100 * to_kept_mean:.1f} | {100 * to_pool_mean:.1f} |")


if __name__ == "__main__":
    main()
