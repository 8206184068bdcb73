"""Learned models. The package re-exports the PointNet++ object encoder (`models.pointnet2`)."""

from chairs_gen.models.pointnet2 import (
    GroupAll,
    MultiScaleSetAbstraction,
    PointNet2Config,
    PointNet2Encoder,
    PointNet2Output,
    SetAbstraction,
    SharedMLP,
    ball_query,
    farthest_point_sample,
    group_points,
)

__all__ = [
    "GroupAll",
    "MultiScaleSetAbstraction",
    "PointNet2Config",
    "PointNet2Encoder",
    "PointNet2Output",
    "SetAbstraction",
    "SharedMLP",
    "ball_query",
    "farthest_point_sample",
    "group_points",
]
