"""The CHAIRS paper's prior ablation in one run: the four-loss cVAE (recon + KL + penetration +
contrastive) against the same model without the contrastive term, trained on the same data with
the same seed and steps, scored on held-out objects (AUROC of real vs perturbed pairs).

    python benchmarks/prior_ablation.py --data datasets/chairs-like [--out runs/prior_ablation] [--set train.epochs=4]

Target: AUROC >= 0.9 on the chairs-like test split for the four-loss model, above the ablation.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--out", default="runs/prior_ablation")
    parser.add_argument("--split", default="test")
    parser.add_argument("--set", nargs="*", default=[], metavar="TABLE.KEY=VALUE")
    args = parser.parse_args()

    from chairs_gen.cli import _toml_value
    from chairs_gen.eval.prior import evaluate_prior
    from chairs_gen.train import run_training
    from chairs_gen.train.loop import CHECKPOINT_DIR

    overrides = {k: _toml_value(v) for k, v in (item.split("=", 1) for item in args.set)}
    results = {}
    for name in ("prior", "prior_no_contrastive"):
        run = Path(args.out) / name
        start = time.perf_counter()
        if not (run / CHECKPOINT_DIR / "config.json").exists():
            run_training("prior", ROOT / "training" / f"{name}.toml", data=args.data, out=run, overrides=overrides)
        seconds = time.perf_counter() - start
        results[name] = {**evaluate_prior(run / CHECKPOINT_DIR, args.data, args.split, progress=True), "train_seconds": round(seconds)}
    print("| model | split | pairs | AUROC | score real | score perturbed | train s |")
    print("|---|---|---|---|---|---|---|")
    for name, r in results.items():
        print(f"| {name} | {r['split']} | {r['pairs']} | {r['auroc']:.3f} | {r['score_real']:.3f} | "
              f"{r['score_perturbed']:.3f} | {r['train_seconds']} |")
    (Path(args.out) / "ablation.json").write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
