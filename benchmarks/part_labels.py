"""Part labels from geometry against the generator's own: prints a table of agreement per family.

    python benchmarks/part_labels.py [--seeds 10] [--first-seed 10] [--points 4096]

`part_labels.chair_part_labels` labels surface points of each procedural family's objects (at the
default state, from their positions and normals only); the generator's part categories are the
reference. Per family: the share of points whose label agrees (mean and worst object), the seat's
recall (the share of the seat's points labelled seat) and the commonest disagreement. The rules
were tuned on seeds 0-4; the default seeds 10-19 were not looked at while tuning.
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="objects per family")
    parser.add_argument("--first-seed", type=int, default=10)
    parser.add_argument("--points", type=int, default=4096)
    args = parser.parse_args()

    from chairs_gen.objects.categories import CATEGORIES, CATEGORY_INDEX
    from chairs_gen.objects.part_labels import chair_part_labels
    from chairs_gen.objects.procedural import FAMILIES, generate_object

    seat = CATEGORY_INDEX["chair_seat"]
    rows, everything = [], []
    for family in FAMILIES:
        agreement, seat_recall, confusions = [], [], Counter()
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            obj = generate_object(family, seed=seed)
            sample = obj.surface_points(obj.default_state[None], n=args.points)
            truth = sample.labels.numpy()
            guess = chair_part_labels(sample.points[0].numpy(), sample.normals[0].numpy(), np.ones(len(truth)))
            agreement.append((guess == truth).mean())
            seat_recall.append((guess[truth == seat] == seat).mean())
            confusions.update((CATEGORIES[t], CATEGORIES[g]) for t, g in zip(truth, guess) if t != g)
        everything += agreement
        (true, guessed), count = confusions.most_common(1)[0] if confusions else (("-", "-"), 0)
        rows.append((family, np.mean(agreement), np.min(agreement), np.mean(seat_recall),
                     f"{true} as {guessed} ({count / (args.seeds * args.points):.1%})"))
    seeds = f"seeds {args.first_seed}-{args.first_seed + args.seeds - 1}, {args.points} points each"
    print(f"| family ({seeds}) | agreement | worst object | seat recall | commonest disagreement (share of points) |")
    print("|---|---|---|---|---|")
    for family, mean, worst, recall, confusion in rows:
        print(f"| {family} | {mean:.1%} | {worst:.1%} | {recall:.1%} | {confusion} |")
    print(f"| all | {np.mean(everything):.1%} | {np.min(everything):.1%} | | |")


if __name__ == "__main__":
    main()
