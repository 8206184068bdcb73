"""Interaction prior benchmark: prints a table of median timings on this machine.

    python benchmarks/prior.py [--repeats 5] [--data PREPARED_DIR] [--threads 2]

Targets (2-core CPU): scoring 32 candidates (voxels given) under 300 ms. Also measured: one
training step at batch 16, and VoxelPairs throughput with and without the precomputed cache, on
`--data`'s train split or, by default, 32 seated people on two procedural chairs.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from timing import timed  # benchmarks/timing.py (the script's folder is on sys.path)


def seated_dataset(directory: Path, body, per_object: int = 16):
    """A prepared dataset of people sitting upright on an armchair and an office chair."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from conftest import sitting_params  # the tests' seated pose

    from chairs_gen.data.prepared import PreparedDataset, object_entry, write_manifest, write_shard
    from chairs_gen.objects.procedural import generate_object, write_object

    entries, shards = [], []
    for family in ("armchair", "office_chair"):
        obj = generate_object(family, 0, 0)
        write_object(obj, directory / "objects")
        states = obj.random_states(per_object, torch.Generator().manual_seed(0))
        bodies = [sitting_params(body, obj, states[k], forward=0.04 + 0.1 * k / per_object) for k in range(per_object)]
        arrays = {k: np.concatenate([b.axis_angle()[k] for b in bodies]) for k in ("transl", "global_orient", "body_pose", "betas")}
        arrays.update(joint_values=states.numpy(), program=np.array(["sit_upright"] * per_object))
        shards.append(write_shard(directory, obj.name, "train", arrays))
        entries.append(object_entry(obj, "train", ["sit_upright"]))
    write_manifest(directory, "benchmark", entries, shards, body=body.name, seed=0, provenance={})
    return PreparedDataset(directory, "train")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--data", help="a prepared dataset (its train split); default: a small seated one")
    parser.add_argument("--threads", type=int, default=min(2, os.cpu_count() or 1),
                        help="torch threads (use 1 when other jobs share the cores: spinning threads collide)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from chairs_gen.body import load_body_model
    from chairs_gen.data import PreparedDataset
    from chairs_gen.data.voxel_pairs import VoxelPairs
    from chairs_gen.models.prior import InteractionPrior, PriorConfig, prior_loss

    rows, notes = [], []
    half_width = PriorConfig(resolutions=(64, 32, 16, 8), channels=(32, 64, 128, 256), latent=16, mlp_width=256)
    for name, config in (("default", PriorConfig()), ("paper", PriorConfig.paper()), ("paper grids, half widths", half_width)):
        torch.manual_seed(0)
        model = InteractionPrior(config).eval()
        params = sum(p.numel() for p in model.parameters()) / 1e6
        g = torch.Generator().manual_seed(0)
        grid = lambda b, r, fill: (torch.rand(b, 1, r, r, r, generator=g) < fill).float()
        top = config.resolutions[0]
        objects, humans = grid(32, top, 0.02), [grid(32, r, 0.03) for r in config.resolutions]
        with torch.no_grad():
            fp32 = model.score(objects, humans)
            with torch.autocast("cpu", dtype=torch.bfloat16):
                bf16 = model.score(objects, humans).float()
            rows.append((f"score 32 candidates, {name} ({top}^3, {params:.1f} M params), fp32",
                         timed(lambda: model.score(objects, humans), args.repeats)))

            def score_bf16():
                with torch.autocast("cpu", dtype=torch.bfloat16):
                    model.score(objects, humans)
            rows.append((f"score 32 candidates, {name}, bf16 autocast", timed(score_bf16, args.repeats)))
        # the largest relative change bf16 makes to a score (an untrained model's)
        notes.append(f"{name}: bf16 scores differ from fp32 by at most {((bf16 - fp32).abs() / fp32).max():.1%}")

        if name == "paper grids, half widths":
            continue  # a scoring alternative only
        model.train()
        optimizer = torch.optim.Adam(model.parameters(), lr=1e-4)
        batch = (grid(16, top, 0.02), [grid(16, r, 0.03) for r in config.resolutions], grid(16, top, 0.02))

        def step():
            loss, _ = prior_loss(model, batch[0], batch[1], batch[2], config)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        repeats = args.repeats if name == "default" else 1
        rows.append((f"training step, batch 16, {name}", timed(step, repeats, warmup=1)))

    body = load_body_model()
    with tempfile.TemporaryDirectory() as tmp:
        dataset = PreparedDataset(args.data, "train") if args.data else seated_dataset(Path(tmp) / "data", body)
        for resolutions in ((32, 16, 8, 4), (64, 32, 16, 8)):
            pairs = VoxelPairs(dataset, body, resolutions)
            pairs.compute([0])  # surface samples are drawn once per object
            n = min(len(dataset), 32)
            start = time.perf_counter()
            for i in range(n):
                pairs[i]
            one_by_one = n / (time.perf_counter() - start)
            start = time.perf_counter()
            pairs.precompute(Path(tmp) / f"pairs_{resolutions[0]}.npz")  # batches of 16
            batched = len(dataset) / (time.perf_counter() - start)
            size = (Path(tmp) / f"pairs_{resolutions[0]}.npz").stat().st_size / len(dataset) / 1e3
            start = time.perf_counter()
            for i in range(len(dataset)):
                pairs[i]
            cached = len(dataset) / (time.perf_counter() - start)
            rows.append((f"VoxelPairs {resolutions[0]}^3, uncached, one by one (pairs/s)", one_by_one))
            rows.append((f"VoxelPairs {resolutions[0]}^3, precompute, batches of 16 (pairs/s)", batched))
            rows.append((f"VoxelPairs {resolutions[0]}^3, from the cache (pairs/s)", cached))
            notes.append(f"cache at {resolutions[0]}^3: {size:.1f} kB per pair")

    print(f"torch threads: {torch.get_num_threads()}; load average: {os.getloadavg()[0]:.1f}; "
          f"pairs from {args.data or 'a seated dataset'} ({len(dataset)} samples)")
    width = max(len(name) for name, _ in rows)
    print(f"| {'measurement':<{width}} | {'median ms or rate':>17} |")
    print(f"|{'-' * (width + 2)}|{'-' * 19}|")
    for name, value in rows:
        print(f"| {name:<{width}} | {value:>17.1f} |")
    for note in notes:
        print(note)


if __name__ == "__main__":
    main()
