"""Plain meshes (OBJ/PLY/STL/GLB...) as one rigid part, its faces labelled by CHAIRS category
from their geometry (`part_labels`) or all `other`."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import trimesh

from chairs_gen.errors import ObjectLoadError
from chairs_gen.objects.articulated import ArticulatedObject, Part
from chairs_gen.objects.checks import check_mesh, check_units
from chairs_gen.objects.part_labels import labelled_parts

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")
AXES = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1), "-x": (-1, 0, 0), "-y": (0, -1, 0), "-z": (0, 0, -1)}


def axes_rotation(up_axis: str = "z", front_axis: str = "x") -> np.ndarray:
    """Rotation (4x4) taking the mesh's `up_axis` to +Z and `front_axis` to +X."""
    for axis in (up_axis, front_axis):
        if axis not in AXES:
            raise ObjectLoadError(f"unknown axis {axis!r}; choose one of {', '.join(AXES)}")
    up, front = np.array(AXES[up_axis], float), np.array(AXES[front_axis], float)
    if abs(up @ front) > 0.5:
        raise ObjectLoadError(f"up axis {up_axis} and front axis {front_axis} must be perpendicular")
    left = np.cross(up, front)
    rotation = np.eye(4)
    rotation[:3, :3] = np.stack([front, left, up])  # rows: new x, y, z in mesh coordinates
    return rotation


def load_mesh_object(path: str | os.PathLike, *, up_axis: str = "z", front_axis: str = "x",
                     scale: float = 1.0, part_labels: bool = True) -> ArticulatedObject:
    """One rigid part `other`, rotated to Z up / +X front, scaled, centred and put on the floor.
    `part_labels`: each face's CHAIRS category guessed from where it lies against the seat
    (`part_labels.labelled_parts`), which the diffusion model's object encoder reads (its
    training objects are all labelled); False: every face `other`."""
    path = Path(path)
    if not path.is_file():
        raise ObjectLoadError(f"{path}: no such file")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise ObjectLoadError(f"{path}: cannot read mesh ({exc})") from None
    if not isinstance(mesh, trimesh.Trimesh):
        raise ObjectLoadError(f"{path}: the file holds no triangle mesh")
    check_mesh(mesh, str(path))
    mesh.apply_transform(axes_rotation(up_axis, front_axis))
    mesh.apply_scale(scale)
    check_units(mesh.bounds, str(path))
    low, high = mesh.bounds
    mesh.apply_translation([-(low[0] + high[0]) / 2, -(low[1] + high[1]) / 2, -low[2]])
    name = path.stem
    parts = [Part(name, "other", mesh)]
    if part_labels:
        parts = labelled_parts(parts, np.eye(4)[None])
    return ArticulatedObject(name, [name], parts, [], source=str(path))
