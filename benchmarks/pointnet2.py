"""PointNet++ encoder benchmark: prints a table of median timings on this machine.

    python benchmarks/pointnet2.py [--repeats 5] [--threads 2] [--no-naive]

Inputs are surface points of a procedural office chair at 32 random states. Targets (2-core CPU):
farthest point sampling 32 x 8192 -> 1024 in about 0.5 s (a per-cloud loop takes ~2.8 s).
"""

from __future__ import annotations

import argparse
import os

import torch

from timing import timed  # benchmarks/timing.py (the script's folder is on sys.path)


def naive_fps(xyz: torch.Tensor, n_samples: int) -> torch.Tensor:
    """The reference: one cloud at a time, one pick at a time."""
    indices = torch.empty(xyz.shape[0], n_samples, dtype=torch.long)
    for b, points in enumerate(xyz):
        min_sq_dist = torch.full((points.shape[0],), float("inf"))
        current = 0
        for i in range(n_samples):
            indices[b, i] = current
            min_sq_dist = torch.minimum(min_sq_dist, ((points - points[current]) ** 2).sum(-1))
            current = int(min_sq_dist.argmax())
    return indices


def dense_ball_query(radius: float, k: int, xyz: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
    """The straightforward vectorised reference: the whole distance matrix, then the K smallest
    indices of the points inside."""
    sq_dist = ((centres[:, :, None] - xyz[:, None]) ** 2).sum(-1)  # (B, M, N)
    order = torch.arange(xyz.shape[1]).expand_as(sq_dist)
    inside = torch.where(sq_dist < radius ** 2, order, xyz.shape[1])
    found = inside.topk(k, dim=-1, largest=False).values
    return torch.where(found == xyz.shape[1], found[..., :1], found)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--no-naive", action="store_true", help="skip the slow per-cloud FPS reference")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from chairs_gen.models import PointNet2Config, PointNet2Encoder, ball_query, farthest_point_sample, group_points
    from chairs_gen.objects.procedural import generate_object

    chair = generate_object("office_chair", seed=0, index=2)
    states = chair.random_states(32, torch.Generator().manual_seed(0))
    dense = chair.surface_points(states, 8192, seed=0).points.float()
    surface = chair.surface_points(states, 2048, seed=1)
    xyz, normals = surface.points.float(), surface.normals.float()
    labels = surface.labels.expand(32, -1)

    config = PointNet2Config()
    radius, k = config.radii[0], config.max_neighbours[0]
    fps = farthest_point_sample(xyz, config.n_centres[0])
    centres = group_points(xyz, fps)
    assert torch.equal(ball_query(radius, k, xyz, centres), dense_ball_query(radius, k, xyz, centres))

    rows = [
        ("FPS 32 x 8192 -> 1024, vectorised", timed(lambda: farthest_point_sample(dense, 1024), args.repeats)),
    ]
    if not args.no_naive:
        assert torch.equal(naive_fps(dense[:2], 1024), farthest_point_sample(dense[:2], 1024))
        rows.append(("FPS 32 x 8192 -> 1024, per-cloud loop (reference)",
                     timed(lambda: naive_fps(dense, 1024), 1, warmup=0)))
    rows += [
        ("FPS 32 x 2048 -> 512 (the encoder's first level)",
         timed(lambda: farthest_point_sample(xyz, 512), args.repeats)),
        (f"ball query 32 x 2048 -> 512 x {k}, r {radius} m",
         timed(lambda: ball_query(radius, k, xyz, centres), args.repeats)),
        ("  dense distance matrix + topk (reference)",
         timed(lambda: dense_ball_query(radius, k, xyz, centres), args.repeats)),
    ]
    in_ball = (torch.cdist(centres[:4], xyz[:4]) < radius).sum(-1).float().mean()
    print(f"object: {chair.name}; points within {radius} m of a first-level centre: {in_ball:.1f} on average")

    for name, multi_scale in (("single-scale", False), ("multi-scale", True)):
        torch.manual_seed(0)
        encoder = PointNet2Encoder(PointNet2Config(multi_scale=multi_scale))

        def forward_backward():
            out = encoder(xyz, normals, labels, fps)
            (out.tokens.square().mean() + out.global_feature.square().mean()).backward()

        with torch.no_grad():
            if not multi_scale:
                rows.append((f"encoder forward, 32 x 2048, {name}, FPS included",
                             timed(lambda: encoder(xyz, normals, labels), args.repeats)))
            rows.append((f"encoder forward, 32 x 2048, {name}, FPS precomputed",
                         timed(lambda: encoder(xyz, normals, labels, fps), args.repeats)))
        rows.append((f"encoder forward+backward, 32 x 2048, {name}, FPS precomputed",
                     timed(forward_backward, args.repeats)))

    n_params = sum(p.numel() for p in PointNet2Encoder(config).parameters())
    print(f"encoder: {n_params:,} parameters, tokens {config.n_centres[-1]} x {config.token_dim}, "
          f"global {config.global_dim}; torch threads: {torch.get_num_threads()}")
    print(f"| {'measurement':<64} | {'median ms':>9} |")
    print(f"|{'-' * 66}|{'-' * 11}|")
    for name, ms in rows:
        print(f"| {name:<64} | {ms:>9.1f} |")


if __name__ == "__main__":
    main()
