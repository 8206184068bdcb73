"""PointNet++ encoder: sampling and grouping against plain-loop references, and the encoder's
shapes, invariances and gradients."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
import torch

from chairs_gen.errors import ChairsGenError
from chairs_gen.models import (
    PointNet2Config,
    PointNet2Encoder,
    SetAbstraction,
    ball_query,
    farthest_point_sample,
    group_points,
)
from chairs_gen.models import pointnet2
from chairs_gen.objects.categories import CATEGORIES

SMALL = PointNet2Config(n_centres=(64, 16, 8), radii=(0.25, 0.5, 1.0), max_neighbours=(16, 16, 8),
                        widths=((16, 16), (16, 32), (32, 32)), global_widths=(32, 48))


def naive_fps(points: np.ndarray, n: int, start: int) -> list[int]:
    """Farthest point sampling of one cloud, one point at a time."""
    picked = [start]
    min_sq = np.full(len(points), np.inf)
    for _ in range(n - 1):
        min_sq = np.minimum(min_sq, ((points - points[picked[-1]]) ** 2).sum(-1))
        picked.append(int(np.argmax(min_sq)))
    return picked


def naive_ball_query(radius: float, k: int, points: np.ndarray, centres: np.ndarray) -> list[list[int]]:
    """PointNet++'s ball query for one cloud, point by point; an empty ball gets the nearest point."""
    out = []
    for centre in centres:
        sq = ((points - centre) ** 2).sum(-1)
        found = [j for j in range(len(points)) if sq[j] < radius ** 2][:k]
        if not found:
            found = [int(np.argmin(sq))]
        out.append(found + [found[0]] * (k - len(found)))
    return out


def surface_cloud(batch: int, n: int, seed: int, dtype=torch.float32):
    """Points, normals and labels on a few spheres (a stand-in for an object's surface)."""
    gen = torch.Generator().manual_seed(seed)
    normals = torch.randn(batch, n, 3, generator=gen, dtype=torch.float64)
    normals /= normals.norm(dim=-1, keepdim=True)
    labels = torch.randint(len(CATEGORIES), (batch, n), generator=gen)
    sphere_centres = torch.rand(batch, len(CATEGORIES), 3, generator=gen, dtype=torch.float64)
    xyz = 0.3 * normals + sphere_centres.gather(1, labels[..., None].expand(-1, -1, 3))
    return xyz.to(dtype), normals.to(dtype), labels


# ---------------------------------------------------------------------------------- FPS


@pytest.mark.parametrize("start", [0, 17])
def test_fps_matches_a_point_by_point_reference(start):
    xyz = torch.rand(3, 300, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    indices = farthest_point_sample(xyz, 40, start=start)
    assert indices.shape == (3, 40) and indices.dtype == torch.long
    for b in range(3):
        assert indices[b].tolist() == naive_fps(xyz[b].numpy(), 40, start)


def test_fps_random_start_is_reproducible_and_per_cloud():
    xyz = torch.rand(4, 200, 3, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    a = farthest_point_sample(xyz, 30, generator=torch.Generator().manual_seed(5))
    b = farthest_point_sample(xyz, 30, generator=torch.Generator().manual_seed(5))
    assert torch.equal(a, b)
    for i in range(4):
        assert a[i].tolist() == naive_fps(xyz[i].numpy(), 30, int(a[i, 0]))
        assert len(set(a[i].tolist())) == 30
    starts = torch.tensor([3, 0, 199, 50])
    assert torch.equal(farthest_point_sample(xyz, 30, start=starts)[:, 0], starts)


def test_fps_first_picks_cover_separated_clusters():
    gen = torch.Generator().manual_seed(2)
    cluster_centres = torch.tensor([[0, 0, 0], [3, 0, 0], [0, 3, 0], [0, 0, 3], [3, 3, 3], [-3, 0, 0.]])
    members = torch.arange(6).repeat_interleave(80)[torch.randperm(480, generator=gen)]
    xyz = cluster_centres[members] + 0.2 * torch.rand(480, 3, generator=gen)
    for start in (0, 100, 479):
        picks = farthest_point_sample(xyz[None], 6, start=start)[0]
        assert set(members[picks].tolist()) == set(range(6))


def test_fps_picks_are_spread_out():
    gen = torch.Generator().manual_seed(3)
    xyz = torch.rand(2000, 3, generator=gen)

    def min_pairwise(points):
        d = torch.cdist(points, points)
        return d[~torch.eye(len(points), dtype=torch.bool)].min()

    fps = min_pairwise(xyz[farthest_point_sample(xyz[None], 64)[0]])
    random = max(min_pairwise(xyz[torch.randperm(2000, generator=gen)[:64]]) for _ in range(20))
    assert fps > random


def test_fps_of_fps_picks_is_their_prefix():
    # The encoder relies on it: every level's centres are a prefix of one FPS order.
    xyz, _, _ = surface_cloud(3, 1000, seed=4)
    order = farthest_point_sample(xyz, 128)
    subset = group_points(xyz, order)
    assert torch.equal(farthest_point_sample(subset, 32), torch.arange(32).expand(3, -1))


def test_fps_rejects_too_many_samples():
    with pytest.raises(ChairsGenError, match="cannot pick 11 of 10"):
        farthest_point_sample(torch.rand(1, 10, 3), 11)


# ---------------------------------------------------------------------------------- ball query, grouping


@pytest.mark.parametrize("radius, k, dtype", [(0.2, 8, torch.float64), (0.35, 64, torch.float64),
                                              (0.1, 4, torch.float32), (2.0, 16, torch.float32)])
def test_ball_query_matches_a_point_by_point_reference(radius, k, dtype):
    gen = torch.Generator().manual_seed(int(radius * 100) + k)
    xyz = torch.rand(2, 150, 3, generator=gen, dtype=dtype)
    centres = group_points(xyz, torch.randint(150, (2, 40), generator=gen))
    indices = ball_query(radius, k, xyz, centres)
    assert indices.shape == (2, 40, k) and indices.dtype == torch.long
    for b in range(2):
        assert indices[b].tolist() == naive_ball_query(radius, k, xyz[b].numpy(), centres[b].numpy())


def test_ball_query_centres_off_the_cloud_and_empty_balls():
    gen = torch.Generator().manual_seed(6)
    xyz = torch.rand(2, 100, 3, generator=gen, dtype=torch.float64)
    centres = torch.cat([torch.rand(2, 10, 3, generator=gen, dtype=torch.float64),
                         torch.full((2, 2, 3), 4.0, dtype=torch.float64)], 1)  # far away: empty balls
    indices = ball_query(0.15, 6, xyz, centres)
    for b in range(2):
        assert indices[b].tolist() == naive_ball_query(0.15, 6, xyz[b].numpy(), centres[b].numpy())


def test_ball_query_slices_give_the_same_answer(monkeypatch):
    xyz, _, _ = surface_cloud(3, 400, seed=7)
    centres = group_points(xyz, farthest_point_sample(xyz, 50))
    whole = ball_query(0.3, 20, xyz, centres)
    monkeypatch.setattr(pointnet2, "BALL_QUERY_CHUNK", 3 * 400 * 7)  # slices of 7 centres, the last one short
    assert torch.equal(ball_query(0.3, 20, xyz, centres), whole)


def test_group_points_picks_each_clouds_rows():
    features = torch.randn(3, 20, 5)
    indices = torch.randint(20, (3, 4, 6))
    grouped = group_points(features, indices)
    assert grouped.shape == (3, 4, 6, 5)
    for b, m, j in itertools.product(range(3), range(4), range(6)):
        assert torch.equal(grouped[b, m, j], features[b, indices[b, m, j]])
    assert torch.equal(group_points(features, indices[:, :, 0]), grouped[:, :, 0])


def test_set_abstraction_is_the_max_of_its_mlp_over_each_ball():
    xyz, normals, _ = surface_cloud(2, 300, seed=8, dtype=torch.float64)
    level = SetAbstraction(20, 0.3, 12, in_features=3, widths=(8, 16)).double().eval()
    centres, out = level(xyz, normals)
    assert centres.shape == (2, 20, 3) and out.shape == (2, 20, 16)
    for b in range(2):
        order = naive_fps(xyz[b].numpy(), 20, 0)
        assert torch.equal(centres[b], xyz[b, order])
        for m, ball in enumerate(naive_ball_query(0.3, 12, xyz[b].numpy(), centres[b].numpy())):
            grouped = torch.cat([(xyz[b, ball] - centres[b, m]) / 0.3, normals[b, ball]], -1)
            torch.testing.assert_close(out[b, m], level.mlp(grouped).max(0).values)


# ---------------------------------------------------------------------------------- encoder


@pytest.mark.parametrize("multi_scale", [False, True])
def test_encoder_output_shapes_with_the_default_sizes(multi_scale):
    config = PointNet2Config(multi_scale=multi_scale)
    xyz, normals, labels = surface_cloud(2, 2048, seed=9)
    out = PointNet2Encoder(config)(xyz, normals, labels)
    assert out.centres.shape == (2, 64, 3)
    assert out.tokens.shape == (2, 64, config.token_dim) == (2, 64, 256)
    assert out.global_feature.shape == (2, config.global_dim)
    assert all(t.dtype == torch.float32 and torch.isfinite(t).all() for t in out)
    # The centres are input points, in FPS order.
    assert torch.equal(out.centres, group_points(xyz, farthest_point_sample(xyz, 64)))


def test_precomputed_fps_order_gives_the_same_output():
    torch.manual_seed(0)
    encoder = PointNet2Encoder(SMALL).eval()
    xyz, normals, labels = surface_cloud(2, 300, seed=10)
    default = encoder(xyz, normals, labels)
    longer = farthest_point_sample(xyz, 100)  # a loader may store more than the first level needs
    for a, b in zip(default, encoder(xyz, normals, labels, fps_indices=longer)):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    random_start = encoder.sample_indices(xyz, generator=torch.Generator().manual_seed(1))
    assert random_start.shape == (2, 64)
    out = encoder(xyz, normals, labels, fps_indices=random_start)
    assert torch.equal(out.centres, group_points(xyz, random_start[:, :8]))
    with pytest.raises(ChairsGenError, match="fps_indices"):
        encoder(xyz, normals, labels, fps_indices=longer[:, :10])


def test_encoder_is_invariant_to_point_order():
    # Balls hold every point within their radius (K is at least the number of points), so the
    # grouped sets do not depend on order; the FPS start is the same point, moved to index 0.
    config = PointNet2Config(n_centres=(64, 16, 8), radii=(0.25, 0.5, 1.0), max_neighbours=(256, 64, 16),
                             widths=((16, 16), (16, 32), (32, 32)), global_widths=(32, 48))
    torch.manual_seed(0)
    encoder = PointNet2Encoder(config).eval()
    xyz, normals, labels = surface_cloud(2, 256, seed=11)
    gen = torch.Generator().manual_seed(12)
    start = torch.tensor([5, 200])
    perms = []
    for b in range(2):
        rest = torch.randperm(256, generator=gen)
        perms.append(torch.cat([start[b:b + 1], rest[rest != start[b]]]))
    perm = torch.stack(perms)
    fps = farthest_point_sample(xyz, 64, start=start)
    out = encoder(xyz, normals, labels, fps_indices=fps)
    shuffled = encoder(group_points(xyz, perm), group_points(normals, perm), labels.gather(1, perm))
    torch.testing.assert_close(shuffled.centres, out.centres, rtol=0, atol=0)
    torch.testing.assert_close(shuffled.tokens, out.tokens, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(shuffled.global_feature, out.global_feature, rtol=1e-5, atol=1e-6)


def test_translation_moves_centres_keeps_tokens_changes_the_global_feature():
    # Coordinates on a 2^-10 grid and a shift on it, so the shifted differences are exact and the
    # same neighbourhoods are found: what differs is only what the model does with positions.
    gen = torch.Generator().manual_seed(13)
    xyz = torch.randint(-512, 512, (2, 300, 3), generator=gen) / 1024
    _, normals, labels = surface_cloud(2, 300, seed=13)
    shift = torch.tensor([[0.25, -0.125, 0.5], [0, 0, 0]])[:, None]  # the first cloud only
    torch.manual_seed(0)
    encoder = PointNet2Encoder(SMALL)
    for train in (True, False):
        encoder.train(train)
        out, moved = encoder(xyz, normals, labels), encoder(xyz + shift, normals, labels)
        torch.testing.assert_close(moved.centres, out.centres + shift, rtol=0, atol=0)
        torch.testing.assert_close(moved.tokens, out.tokens, rtol=1e-6, atol=1e-6)
        assert (moved.global_feature[0] - out.global_feature[0]).abs().max() > 1e-2
        if not train:
            torch.testing.assert_close(moved.global_feature[1], out.global_feature[1])


def test_batch_norm_in_training_hides_a_shift_of_the_whole_batch():
    # Documented behaviour: batch statistics remove what all clouds share, a common shift included.
    gen = torch.Generator().manual_seed(13)
    xyz = torch.randint(-512, 512, (2, 300, 3), generator=gen) / 1024
    _, normals, labels = surface_cloud(2, 300, seed=13)
    torch.manual_seed(0)
    encoder = PointNet2Encoder(SMALL)
    out, moved = encoder(xyz, normals, labels), encoder(xyz + torch.tensor([0.25, -0.125, 0.5]), normals, labels)
    torch.testing.assert_close(moved.global_feature, out.global_feature)


@pytest.mark.parametrize("norm, multi_scale", [("batch", False), ("layer", True)])
def test_gradients_reach_every_parameter(norm, multi_scale):
    torch.manual_seed(0)
    config = dataclasses.replace(SMALL, norm=norm, multi_scale=multi_scale)
    encoder = PointNet2Encoder(config)
    xyz, normals, labels = surface_cloud(3, 300, seed=14)
    out = encoder(xyz, normals, labels)
    # A random projection: the sum of batch-normalised values would give zero gradients upstream.
    loss = (out.tokens * torch.randn_like(out.tokens)).sum() + (out.global_feature * torch.randn_like(out.global_feature)).sum()
    loss.backward()
    for name, p in encoder.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0, name


def test_batch_of_one_float32_int32_and_float64_inputs():
    torch.manual_seed(0)
    encoder = PointNet2Encoder(SMALL)
    xyz, normals, labels = surface_cloud(1, 300, seed=15)
    out = encoder(xyz, normals, labels.int())
    assert out.tokens.shape == (1, 8, 32) and out.global_feature.shape == (1, 48)
    assert all(torch.isfinite(t).all() for t in out)
    encoder.eval()
    a = encoder(xyz, normals, labels)
    b = encoder(xyz.double(), normals.double(), labels)  # cast to the model's float32
    assert b.tokens.dtype == torch.float32
    torch.testing.assert_close(a.tokens, b.tokens)
    torch.testing.assert_close(a.global_feature, b.global_feature)


def test_without_normals():
    config = dataclasses.replace(SMALL, use_normals=False)
    xyz, _, labels = surface_cloud(2, 300, seed=16)
    out = PointNet2Encoder(config)(xyz, None, labels)
    assert out.tokens.shape == (2, 8, 32)


def test_bad_configs_and_inputs_are_one_line_errors():
    with pytest.raises(ChairsGenError, match="one entry per level"):
        PointNet2Config(n_centres=(512, 128))
    with pytest.raises(ChairsGenError, match="must not increase"):
        PointNet2Config(n_centres=(64, 128, 32))
    with pytest.raises(ChairsGenError, match="divide by 2"):
        PointNet2Config(multi_scale=True, widths=((33, 32, 64), (64, 64, 128), (128, 128, 256)))
    with pytest.raises(ChairsGenError, match="unknown norm"):
        PointNet2Config(norm="group")
    xyz, normals, labels = surface_cloud(1, 40, seed=17)
    with pytest.raises(ChairsGenError, match="at least 64 points"):
        PointNet2Encoder(SMALL)(xyz, normals, labels)
    xyz, normals, labels = surface_cloud(1, 100, seed=17)
    with pytest.raises(ChairsGenError, match="normals are required"):
        PointNet2Encoder(SMALL)(xyz, None, labels)
