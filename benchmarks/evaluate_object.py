"""Where one object's filtered evaluation spends its time: prints a table of the parts.

    python benchmarks/evaluate_object.py [--data datasets/chairs-like] [--object armchair_0_031] [--seed 0]

`chairs_gen.eval.evaluate.evaluate` of the shipped models on one test object (32 samples over its
4 states, the `filtered` variant with the default filter), under cProfile, after a small warm-up
run: the whole run, the diffusion sampling (`PoseDiffusion.sample`: the denoiser's steps), the
scoring of every candidate (`score_samples`) and, of it, the interaction prior's
(`prior_scores`), and the centres selection (`centre_bodies`, which scores its centres again),
each as cumulative seconds; then the object's coverage and precision, so that a faster change
can be checked to give the same numbers. Run it alone: a second process on the two cores
doubles every timing.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

# (file, function) of each part, as cProfile names them
PARTS = [
    ("sampling (the denoiser)", "pose_diffusion.py", "sample"),
    ("scoring", "sampling.py", "score_samples"),
    ("of it: the prior", "sampling.py", "prior_scores"),
    ("centres", "sampling.py", "centre_bodies"),
]


def cumulative_seconds(stats: pstats.Stats, file: str, function: str) -> float:
    """The outermost call's cumulative time (a function's recursive or nested calls count once)."""
    times = [row[3] for (path, _, name), row in stats.stats.items() if path.endswith(file) and name == function]
    return max(times, default=0.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="datasets/chairs-like", help="prepared dataset with a test split")
    parser.add_argument("--object", default="armchair_0_031")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    from chairs_gen.eval.evaluate import evaluate
    from chairs_gen.sampling import default_model_dir

    checkpoint, prior = default_model_dir("diffusion"), default_model_dir("prior")
    # loads and caches (the body, Warp's kernels) outside the measured run
    evaluate(checkpoint, args.data, variants=("filtered",), prior=prior, objects=[args.object], n=2)
    profile = cProfile.Profile()
    start = time.perf_counter()
    profile.enable()
    result = evaluate(checkpoint, args.data, variants=("filtered",), prior=prior, objects=[args.object],
                      seed=args.seed)
    profile.disable()
    total = time.perf_counter() - start
    stats = pstats.Stats(profile)
    row = result["variants"]["filtered"]["objects"][args.object]

    print(f"{args.object}, filtered, seed {args.seed}, {row['samples']} samples")
    print(f"{'part':<28}{'seconds':>10}")
    print("-" * 38)
    print(f"{'total':<28}{total:>10.1f}")
    for label, file, function in PARTS:
        print(f"{label:<28}{cumulative_seconds(stats, file, function):>10.1f}")
    print(f"coverage {row['coverage_m']!r} m, precision {row['precision_m']!r} m")


if __name__ == "__main__":
    main()
