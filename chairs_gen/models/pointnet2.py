"""PointNet++ object encoder (Qi et al. 2017) in pure PyTorch: sampling, grouping, set abstraction.

The object's surface points (xyz, normals, CHAIRS part labels) become a few tokens for the
denoiser's cross-attention (`centres`, `tokens`) and one `global_feature`.

Sampling is nested: farthest point sampling (FPS) started at the same point picks, on its own first
n picks, exactly those n points again in the same order (each of them was the farthest point of
the whole cloud, so it is also the farthest within the subset). So every level's centres are a
prefix of one FPS order of the input, and only that order is computed (or passed in precomputed by
a loader, per object and state). Exact up to ties in distance.

Frames: nothing is centred. Inputs are in the canonical frame, where absolute position is
information (the seat height, where the backrest is). Grouped coordinates are relative to their
centre, so `tokens` do not change when the whole input is translated, `centres` move with it, and
`global_feature` (whose last level sees the centres' absolute coordinates, as PointNet++'s
group-all level does) does change. (In training, batch norm's batch statistics remove whatever
all clouds of a batch share, so a shift of the whole batch is not seen; a shift of one cloud is.)

Norm: batch norm, over the global batch when DDP runs several processes (`GlobalBatchNorm`).
Layer norm is an option, but with it the tokens came out nearly constant and the denoiser ignored
the object (layer norm + ReLU + max pool leave a large common offset); see docs/results.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Sequence

import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch import nn

from chairs_gen.errors import ChairsGenError
from chairs_gen.objects.categories import CATEGORIES

NORMS = ("batch", "layer")

# Ball query works through the (centres x points) distance matrix in slices of about this many
# entries (16 MB in float32), so memory stays bounded for large clouds and the slice stays in cache.
BALL_QUERY_CHUNK = 2 ** 22


# ---------------------------------------------------------------------------------- sampling, grouping


@torch.no_grad()
def farthest_point_sample(xyz: torch.Tensor, n_samples: int, start: torch.Tensor | int | None = None,
                          generator: torch.Generator | None = None) -> torch.Tensor:
    """Indices (B, n_samples) of farthest point sampling of `xyz` (B, N, 3).

    Starts at `start` (an index, or one per cloud (B,)); by default at point 0, or at a random point
    per cloud when a `generator` is given. Deterministic given the start: each pick is the point
    farthest from those picked so far, ties going to the lowest index.
    """
    batch, n_points, _ = xyz.shape
    if not 0 < n_samples <= n_points:
        raise ChairsGenError(f"farthest point sampling: cannot pick {n_samples} of {n_points} points")
    if start is None and generator is not None:
        start = torch.randint(n_points, (batch,), generator=generator, device=generator.device)
    elif start is None:
        start = 0
    current = torch.as_tensor(start, dtype=torch.long).to(xyz.device).expand(batch).reshape(batch, 1)

    # Coordinates as (B, 3, N) so each step streams three contiguous rows; every step is a handful
    # of whole-batch ops writing into buffers allocated once.
    points = xyz.transpose(1, 2).contiguous()
    diff = torch.empty_like(points)
    min_sq_dist = torch.full((batch, n_points), float("inf"), dtype=xyz.dtype, device=xyz.device)
    indices = torch.empty(batch, n_samples, dtype=torch.long, device=xyz.device)
    for i in range(n_samples):
        indices[:, i] = current[:, 0]
        picked = points.gather(2, current[:, None].expand(batch, 3, 1))  # (B, 3, 1)
        torch.sub(points, picked, out=diff)
        torch.minimum(min_sq_dist, diff.square_().sum(1), out=min_sq_dist)
        current = min_sq_dist.argmax(1, keepdim=True)
    return indices


@torch.no_grad()
def ball_query(radius: float, max_neighbours: int, xyz: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
    """Indices (B, M, K) of up to K = `max_neighbours` points of `xyz` (B, N, 3) within `radius` of
    each of `centres` (B, M, 3).

    PointNet++'s rule: the first K points (in index order) whose squared distance is below
    radius^2; a ball with fewer repeats its first point. A centre that is one of the points always
    finds itself; a centre with no point in its ball (possible only for centres that are not
    points of `xyz`) gets its nearest point.
    """
    batch, n_points, _ = xyz.shape
    n_centres = centres.shape[1]
    k = max_neighbours
    sq_radius = radius * radius
    # Candidates come from the expansion |c - x|^2 = |c|^2 - 2 c.x + |x|^2, which costs one
    # multiply-add per coordinate and (centre, point) pair instead of a subtract, a square and an add:
    # x is in c's ball iff c.x - |x|^2 / 2 > (|c|^2 - r^2) / 2. Rounding makes that test inexact, so
    # it keeps a margin above its error bound (about 20 eps (|x|^2 + r^2)), and the few candidates
    # are then checked with the direct distance, the same numbers a plain loop computes.
    points = xyz.transpose(1, 2).contiguous()  # (B, 3, N)
    sq_norm, centre_sq_norm = points.square().sum(1), centres.square().sum(-1)  # (B, N), (B, M)
    half_sq_norm, thresholds = 0.5 * sq_norm, 0.5 * (centre_sq_norm - sq_radius)
    max_sq_norm = max(float(sq_norm.max()), float(centre_sq_norm.max()))
    margin = 32 * torch.finfo(xyz.dtype).eps * (2 * max_sq_norm + sq_radius)
    slot = torch.arange(k, device=xyz.device)

    indices = torch.empty(batch, n_centres, k, dtype=torch.long, device=xyz.device)
    step = max(1, BALL_QUERY_CHUNK // (batch * n_points))
    for begin in range(0, n_centres, step):
        chunk = centres[:, begin:begin + step]  # (B, m, 3)
        m = chunk.shape[1]
        score = (chunk[:, :, 0, None] * points[:, None, 0]).sub_(half_sq_norm[:, None])  # (B, m, N)
        score.addcmul_(chunk[:, :, 1, None], points[:, None, 1]).addcmul_(chunk[:, :, 2, None], points[:, None, 2])
        b, c, n = (score > thresholds[:, begin:begin + m, None] - margin).nonzero(as_tuple=True)
        inside = ((xyz[b, n] - chunk[b, c]) ** 2).sum(-1) < sq_radius
        b, c, n = b[inside], c[inside], n[inside]

        # nonzero lists entries row by row, in index order within a row: an entry's rank in its
        # ball is its position minus the position of its row's first entry.
        row = b * m + c
        counts = torch.bincount(row, minlength=batch * m)
        rank = torch.arange(row.numel(), device=xyz.device) - (counts.cumsum(0) - counts)[row]
        kept = rank < k
        found = torch.zeros(batch * m, k, dtype=torch.long, device=xyz.device)
        found[row[kept], rank[kept]] = n[kept]
        found = torch.where(slot < counts[:, None], found, found[:, :1])
        empty = counts == 0
        if empty.any():
            found[empty] = score.reshape(batch * m, n_points)[empty].argmax(-1, keepdim=True)
        indices[:, begin:begin + m] = found.view(batch, m, k)
    return indices


def group_points(features: torch.Tensor, indices: torch.Tensor) -> torch.Tensor:
    """`features` (B, N, C) at `indices` (B, ...) of the same cloud: (B, ..., C)."""
    batch_index = torch.arange(features.shape[0], device=features.device).view(-1, *[1] * (indices.dim() - 1))
    return features[batch_index, indices]


# ---------------------------------------------------------------------------------- layers


class _SumOverProcesses(torch.autograd.Function):
    """all_reduce(SUM) with its gradient: the gradient of a sum over processes is the sum over
    processes of each one's gradient."""

    @staticmethod
    def forward(ctx, tensor: torch.Tensor) -> torch.Tensor:
        tensor = tensor.clone()
        dist.all_reduce(tensor)
        return tensor

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        return _SumOverProcesses.apply(grad.contiguous())


class GlobalBatchNorm(nn.BatchNorm1d):
    """Batch norm whose training statistics are those of the global batch when several processes
    train (DDP): per-channel sums are all-reduced, differentiably, so two processes normalise and
    differentiate exactly as one process does on their union. torch's SyncBatchNorm does the same
    but only on GPUs; this one also runs on gloo. One process, or eval mode: plain BatchNorm1d."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not (self.training and dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1):
            return super().forward(x)
        # Statistics in float32 whatever autocast made x. Two passes (mean, then the mean squared
        # deviation) keep the variance as accurate as BatchNorm1d's own, so the one- and
        # two-process results agree to float rounding.
        dtype, x = x.dtype, x.float()
        count_and_sum = _SumOverProcesses.apply(torch.cat([x.new_full((1,), x.shape[0]), x.sum(0)]))
        count = count_and_sum[0]
        mean = count_and_sum[1:] / count
        var = _SumOverProcesses.apply((x - mean).square().sum(0)) / count
        if self.track_running_stats:
            with torch.no_grad():
                self.num_batches_tracked += 1
                momentum = (1.0 / float(self.num_batches_tracked)) if self.momentum is None else self.momentum
                self.running_mean.lerp_(mean.detach(), momentum)
                self.running_var.lerp_(var.detach() * count / (count - 1).clamp(min=1), momentum)
        x = (x - mean) * torch.rsqrt(var + self.eps)
        return (x * self.weight + self.bias if self.affine else x).to(dtype)


class SharedMLP(nn.Module):
    """The same Linear -> norm -> ReLU stack applied to every point (channels last)."""

    def __init__(self, in_features: int, widths: Sequence[int], norm: str = "batch"):
        super().__init__()
        if norm not in NORMS:
            raise ChairsGenError(f"unknown norm {norm!r}; choose one of {', '.join(NORMS)}")
        self.norm = norm
        layers = []
        for width in widths:
            # No bias: the norm that follows has its own shift.
            layers += [nn.Linear(in_features, width, bias=False),
                       GlobalBatchNorm(width) if norm == "batch" else nn.LayerNorm(width),
                       nn.ReLU(inplace=True)]
            in_features = width
        self.layers = nn.ModuleList(layers)
        self.out_features = in_features

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shape = x.shape[:-1]
        x = x.reshape(-1, x.shape[-1])  # BatchNorm1d normalises each channel over all rows
        for layer in self.layers:
            x = layer(x)
        return x.view(*shape, self.out_features)


class SetAbstraction(nn.Module):
    """One single-scale PointNet++ level: FPS centres, ball groups, shared MLP, max pool.

    Each group is its points' coordinates relative to the centre, divided by the radius (so every
    level sees values of order 1), followed by their features.
    """

    def __init__(self, n_centres: int, radius: float, max_neighbours: int, in_features: int,
                 widths: Sequence[int], norm: str = "batch"):
        super().__init__()
        self.n_centres, self.radius, self.max_neighbours = n_centres, radius, max_neighbours
        self.mlp = SharedMLP(3 + in_features, widths, norm)
        self.out_features = self.mlp.out_features

    def forward(self, xyz: torch.Tensor, features: torch.Tensor | None,
                centre_indices: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """xyz (B, N, 3), features (B, N, C) or None -> centres (B, M, 3), features (B, M, C_out).
        `centre_indices` (B, M) into xyz picks the centres; by default FPS from point 0."""
        if centre_indices is None:
            centre_indices = farthest_point_sample(xyz, self.n_centres)
        centres = group_points(xyz, centre_indices)
        neighbours = ball_query(self.radius, self.max_neighbours, xyz, centres)  # (B, M, K)
        grouped = (group_points(xyz, neighbours) - centres[:, :, None]) / self.radius
        if features is not None:
            grouped = torch.cat([grouped, group_points(features, neighbours)], -1)
        return centres, self.mlp(grouped).max(2).values  # max, not amax: its backward is much cheaper


class MultiScaleSetAbstraction(nn.Module):
    """A PointNet++ multi-scale-grouping level: one single-scale branch per (radius, K, widths), on
    the same centres, their outputs concatenated."""

    def __init__(self, n_centres: int, scales: Sequence[tuple[float, int, Sequence[int]]], in_features: int,
                 norm: str = "batch"):
        super().__init__()
        self.n_centres = n_centres
        self.branches = nn.ModuleList(SetAbstraction(n_centres, radius, k, in_features, widths, norm)
                                      for radius, k, widths in scales)
        self.out_features = sum(branch.out_features for branch in self.branches)

    def forward(self, xyz: torch.Tensor, features: torch.Tensor | None,
                centre_indices: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        if centre_indices is None:
            centre_indices = farthest_point_sample(xyz, self.n_centres)
        outputs = [branch(xyz, features, centre_indices) for branch in self.branches]
        return outputs[0][0], torch.cat([out for _, out in outputs], -1)


class GroupAll(nn.Module):
    """PointNet++'s group-all level: one group of every point, absolute coordinates + features,
    shared MLP, max pool -> (B, C_out)."""

    def __init__(self, in_features: int, widths: Sequence[int], norm: str = "batch"):
        super().__init__()
        self.mlp = SharedMLP(3 + in_features, widths, norm)
        self.out_features = self.mlp.out_features

    def forward(self, xyz: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        return self.mlp(torch.cat([xyz, features], -1)).max(1).values


# ---------------------------------------------------------------------------------- encoder


@dataclass(frozen=True)
class PointNet2Config:
    """Sized to learn in minutes on two CPU cores: 2048 points -> 512 -> 128 -> 64 tokens of 256."""

    num_part_categories: int = len(CATEGORIES)
    use_normals: bool = True
    n_centres: tuple[int, ...] = (512, 128, 64)
    radii: tuple[float, ...] = (0.1, 0.2, 0.4)  # metres; a chair is about 0.5 x 0.5 x 1 m
    # On chairs, balls of these radii hold ~60 points; taking the first 16 (surface samples come in
    # random order) halves the cost of PointNet++'s usual 32.
    max_neighbours: tuple[int, ...] = (16, 16, 16)
    widths: tuple[tuple[int, ...], ...] = ((32, 32, 64), (64, 64, 128), (128, 128, 256))
    # Multi-scale grouping: each level runs one branch per factor, with radius and K scaled by it
    # and the level's widths shared out evenly, so the output sizes stay those of single scale.
    multi_scale: bool = False
    scale_factors: tuple[float, ...] = (0.5, 1.0)
    global_widths: tuple[int, ...] = (256, 512)
    norm: str = "batch"

    def __post_init__(self):
        n_levels = len(self.n_centres)
        if not n_levels or any(len(v) != n_levels for v in (self.radii, self.max_neighbours, self.widths)):
            raise ChairsGenError("PointNet2Config: n_centres, radii, max_neighbours and widths need one entry per level")
        if any(a < b for a, b in zip(self.n_centres, self.n_centres[1:])):
            raise ChairsGenError(f"PointNet2Config: n_centres must not increase, got {self.n_centres}")
        if self.norm not in NORMS:
            raise ChairsGenError(f"PointNet2Config: unknown norm {self.norm!r}; choose one of {', '.join(NORMS)}")
        if self.multi_scale and any(w % len(self.scale_factors) for ws in self.widths for w in ws):
            raise ChairsGenError(f"PointNet2Config: with multi_scale every width must divide by "
                                 f"{len(self.scale_factors)} (the number of scale_factors)")

    @property
    def in_features(self) -> int:
        return (3 if self.use_normals else 0) + self.num_part_categories

    @property
    def token_dim(self) -> int:
        return self.widths[-1][-1]

    @property
    def global_dim(self) -> int:
        return self.global_widths[-1]

    def scales(self, level: int) -> list[tuple[float, int, tuple[int, ...]]]:
        """(radius, max_neighbours, widths) of each branch of `level`."""
        radius, k, widths = self.radii[level], self.max_neighbours[level], self.widths[level]
        if not self.multi_scale:
            return [(radius, k, widths)]
        n = len(self.scale_factors)
        return [(radius * f, max(1, round(k * f)), tuple(w // n for w in widths)) for f in self.scale_factors]


class PointNet2Output(NamedTuple):
    centres: torch.Tensor  # (B, M, 3) the last level's centres, canonical frame
    tokens: torch.Tensor  # (B, M, token_dim) one feature per centre, for cross-attention
    global_feature: torch.Tensor  # (B, global_dim)


class PointNet2Encoder(nn.Module):
    """Object surface points -> centres, tokens and a global feature (see the module docstring)."""

    def __init__(self, config: PointNet2Config = PointNet2Config()):
        super().__init__()
        self.config = config
        levels, in_features = [], config.in_features
        for level, n_centres in enumerate(config.n_centres):
            levels.append(MultiScaleSetAbstraction(n_centres, config.scales(level), in_features, config.norm))
            in_features = levels[-1].out_features
        self.levels = nn.ModuleList(levels)
        self.global_level = GroupAll(in_features, config.global_widths, config.norm)

    def sample_indices(self, xyz: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """The FPS order (B, n_centres[0]) that `forward` uses: from point 0, or from a random point
        per cloud with a `generator`. Loaders may compute it once per (object, state)."""
        return farthest_point_sample(xyz, self.config.n_centres[0], generator=generator)

    def forward(self, xyz: torch.Tensor, normals: torch.Tensor | None, labels: torch.Tensor,
                fps_indices: torch.Tensor | None = None) -> PointNet2Output:
        """xyz, normals (B, N, 3), part labels (B, N) int; `fps_indices` (B, >= n_centres[0]) a
        precomputed FPS order of each cloud (`sample_indices`), else computed from point 0.
        Inputs are cast to the parameters' dtype (float32 unless the module was converted)."""
        config = self.config
        dtype = next(self.parameters()).dtype
        if config.use_normals and normals is None:
            raise ChairsGenError("PointNet2Encoder: normals are required (config.use_normals is set)")
        if xyz.shape[1] < config.n_centres[0]:
            raise ChairsGenError(f"PointNet2Encoder needs at least {config.n_centres[0]} points, got {xyz.shape[1]}")
        if fps_indices is None:
            fps_indices = self.sample_indices(xyz)
        elif fps_indices.shape[1] < config.n_centres[0]:
            raise ChairsGenError(f"fps_indices holds {fps_indices.shape[1]} points per cloud; "
                                 f"the first level needs {config.n_centres[0]}")
        xyz = xyz.to(dtype)
        features = [F.one_hot(labels.long(), config.num_part_categories).to(dtype)]
        if config.use_normals:
            features.insert(0, normals.to(dtype))
        features = torch.cat(features, -1)

        fps_indices = fps_indices.to(xyz.device)
        for i, level in enumerate(self.levels):
            # Level 0 takes its centres from the input in FPS order; each later level takes the first
            # n of the previous level's centres (their own FPS order, see the module docstring).
            if i == 0:
                centre_indices = fps_indices[:, :level.n_centres]
            else:
                centre_indices = torch.arange(level.n_centres, device=xyz.device).expand(xyz.shape[0], -1)
            xyz, features = level(xyz, features, centre_indices)
        return PointNet2Output(xyz, features, self.global_level(xyz, features))
