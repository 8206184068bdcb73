"""Occupancy voxels of posed bodies and objects in the paper's frame: a 2 m cube centred on the
pelvis, turned to the root's heading, at several resolutions (default 64, 32, 16, 8).

Occupancy means "the voxel's centre is inside", computed by surface rasterisation + fill: voxels
holding a surface sample (body vertices and face centres, or dense object surface points; spacing
~1 cm, well under a 64^3 voxel's 3.1 cm) form the boundary layer; enclosed voxels are filled
(background not connected to the grid's border) and are inside; a boundary voxel is inside when its centre is
behind the oriented surface sample nearest to it. It agrees with an exact inside test of the voxel
centres on > 99 % of voxels (tests).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy import ndimage

from chairs_gen.geometry import invert_rigid, rotation_z, transform_points

CUBE_SIZE = 2.0
RESOLUTIONS = (64, 32, 16, 8)
FORWARD_NATIVE = (0.0, 0.0, 1.0)  # SMPL-X bodies face +Z in their native frame


def body_frame(pelvis: torch.Tensor, global_orient: torch.Tensor) -> torch.Tensor:
    """world_T_grid (B, 4, 4): origin at the pelvis, +X along the root's heading, Z up."""
    forward = global_orient @ global_orient.new_tensor(FORWARD_NATIVE)
    frame = rotation_z(torch.atan2(forward[:, 1], forward[:, 0]))
    frame = frame.clone()
    frame[:, :3, 3] = pelvis
    return frame


def voxel_centres(frame: torch.Tensor, resolution: int, size: float = CUBE_SIZE) -> torch.Tensor:
    """(B, R^3, 3) world coordinates of the voxel centres, in (x, y, z) index order."""
    axis = (torch.arange(resolution, dtype=frame.dtype, device=frame.device) + 0.5) * (size / resolution) - size / 2
    x, y, z = torch.meshgrid(axis, axis, axis, indexing="ij")
    local = torch.stack([x, y, z], -1).reshape(-1, 3)
    return transform_points(frame, local.expand(frame.shape[0], -1, -1))


def surface_occupancy(points: torch.Tensor, normals: torch.Tensor, frame: torch.Tensor, resolution: int,
                      size: float = CUBE_SIZE) -> torch.Tensor:
    """(B, R, R, R) bool occupancy from oriented surface samples `points`/`normals` (B, N, 3)."""
    batch, n = points.shape[:2]
    to_grid = invert_rigid(frame)
    local = transform_points(to_grid, points)
    local_normals = normals @ to_grid[:, :3, :3].transpose(-1, -2)
    cell = size / resolution
    index = torch.floor((local + size / 2) / cell).long()
    keep = ((index >= 0) & (index < resolution)).all(-1)
    flat = ((torch.arange(batch, device=points.device)[:, None] * resolution + index[..., 0]) * resolution
            + index[..., 1]) * resolution + index[..., 2]
    flat, local, local_normals, index = flat[keep], local[keep], local_normals[keep], index[keep]
    total = batch * resolution ** 3
    surface = torch.zeros(total, dtype=torch.bool, device=points.device)
    surface[flat] = True
    # per boundary voxel: is its centre behind the nearest sample's surface?
    offset = (index.to(local.dtype) + 0.5) * cell - size / 2 - local
    distance = offset.norm(dim=-1)
    nearest = torch.full((total,), float("inf"), dtype=local.dtype, device=points.device)
    nearest.scatter_reduce_(0, flat, distance, reduce="amin")
    is_nearest = distance <= nearest[flat]
    behind = torch.zeros(total, dtype=torch.bool, device=points.device)
    behind[flat[is_nearest]] = (offset[is_nearest] * local_normals[is_nearest]).sum(-1) < 0
    shape = (batch, resolution, resolution, resolution)
    surface, behind = surface.reshape(shape), behind.reshape(shape)
    filled = torch.from_numpy(np.stack([fill_enclosed(g) for g in surface.cpu().numpy()])).to(points.device)
    return (filled & ~surface) | (surface & behind)


def object_occupancy(points: torch.Tensor, normals: torch.Tensor, frame: torch.Tensor, resolution: int) -> torch.Tensor:
    """(B, R, R, R) occupancy of one object surface, `points`/`normals` (N, 3) or (1, N, 3), in each
    of the B grids `frame` (B, 4, 4)."""
    shape = (frame.shape[0], -1, 3)
    return surface_occupancy(points.expand(*shape), normals.expand(*shape), frame, resolution)


def fill_enclosed(surface: np.ndarray) -> np.ndarray:
    """`scipy.ndimage.binary_fill_holes` (6-connected background) in one labelling pass: the
    background components that touch the grid's border are outside, everything else is filled.
    2-3x faster than fill_holes' iterated dilation at 64^3."""
    labels, count = ndimage.label(~surface)
    border = np.concatenate([labels[[0, -1]].ravel(), labels[:, [0, -1]].ravel(), labels[:, :, [0, -1]].ravel()])
    outside = np.zeros(count + 1, dtype=bool)
    outside[border] = True
    outside[0] = False  # label 0 is the surface itself
    return ~outside[labels]


def body_surface_samples(vertices: torch.Tensor, faces: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Vertices and face centres (B, V + F, 3) with their normals: dense enough for 64^3."""
    triangles = vertices[:, faces]  # (B, F, 3, 3)
    face_normals = torch.cross(triangles[:, :, 1] - triangles[:, :, 0], triangles[:, :, 2] - triangles[:, :, 0], dim=-1)
    # summed over the flattened batch: index_add_ along dim 0 is ~4x faster than along dim 1
    batch, count = vertices.shape[:2]
    corner = (faces.reshape(1, -1) + count * torch.arange(batch, device=faces.device)[:, None]).reshape(-1)
    vertex_normals = vertices.new_zeros(batch * count, 3).index_add_(
        0, corner, face_normals.repeat_interleave(3, 1).reshape(-1, 3)).view(batch, count, 3)
    unit = lambda v: v / v.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    return (torch.cat([vertices, triangles.mean(-2)], 1), torch.cat([unit(vertex_normals), unit(face_normals)], 1))


@dataclass
class Voxels:
    """Body and object occupancy per resolution, in the same per-sample grids."""

    frame: torch.Tensor  # (B, 4, 4) world_T_grid
    body: dict[int, torch.Tensor]  # resolution -> (B, R, R, R) bool
    object: dict[int, torch.Tensor]

    @property
    def voxel_volume(self) -> dict[int, float]:
        return {r: (CUBE_SIZE / r) ** 3 for r in self.body}


def voxelize(body_vertices: torch.Tensor, faces: torch.Tensor, pelvis: torch.Tensor, global_orient: torch.Tensor,
             object_surface=None, resolutions=RESOLUTIONS) -> Voxels:
    """Body (and object, given its `SurfaceSample` or (points, normals)) occupancy in each body's
    pelvis/heading frame."""
    frame = body_frame(pelvis, global_orient)
    points, normals = body_surface_samples(body_vertices, faces)
    body = {r: surface_occupancy(points, normals, frame, r) for r in resolutions}
    objects = {}
    if object_surface is not None:
        object_points, object_normals = (object_surface if isinstance(object_surface, tuple)
                                         else (object_surface.points, object_surface.normals))
        objects = {r: object_occupancy(object_points, object_normals, frame, r) for r in resolutions}
    return Voxels(frame, body, objects)
