"""Plain meshes (OBJ/PLY/STL/GLB...) as one rigid part, its faces labelled by CHAIRS category
from their geometry (`part_labels`) or all `other`."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import trimesh

from chairs_gen.errors import ObjectLoadError
from chairs_gen.objects.articulated import ArticulatedObject, Part
from chairs_gen.objects.checks import check_mesh, check_units
from chairs_gen.objects.part_labels import labelled_parts, posed_faces, seat_front, seat_surface

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")
AXES = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1), "-x": (-1, 0, 0), "-y": (0, -1, 0), "-z": (0, 0, -1)}
# glTF 2.0 fixes its frame: +Y up, and an asset's front faces +Z (trimesh reads the raw coordinates)
GLTF_SUFFIXES = (".glb", ".gltf")
GLTF_AXES = ("y", "z")


def axes_rotation(up_axis: str = "z", front_axis: str | None = "x", default_front: str = "x") -> np.ndarray:
    """Rotation (4x4) taking the mesh's `up_axis` to +Z and `front_axis` to +X (None or "auto":
    `default_front`, or x or y where that is not perpendicular to up; `facing_turn` then finds
    the front)."""
    if front_axis in (None, "auto"):
        front_axis = next(a for a in (default_front, "x", "y") if a.lstrip("-") != up_axis.lstrip("-"))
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


def axes_name(vector: np.ndarray) -> str:
    """"+x", "-y", ...: the signed axis `vector` is."""
    name = next(k for k, v in AXES.items() if np.allclose(v, vector))
    return name if name.startswith("-") else f"+{name}"


def facing_turn(meshes: list[trimesh.Trimesh], world_t_part: np.ndarray, to_canonical: np.ndarray,
                front_axis: str | None, where: str) -> np.ndarray:
    """The turn (4x4, about +Z) that `front_axis` asks for once an object stands Z up on the floor
    (its parts' `meshes` posed by `world_t_part`, as `part_labels.posed_faces`; `to_canonical`: the
    `axes_rotation` it stands up by). "auto": the turn taking the seat's front
    (`part_labels.seat_front`, away from the back) to +X, none where no back shows it. None: none,
    with a warning where the back shows that the object faces another way. A named axis: none."""
    turn = np.eye(4)
    if front_axis not in (None, "auto"):
        return turn
    front = seat_front(*posed_faces(meshes, world_t_part))
    if front is None or front[0] > 0.5:
        return turn
    if front_axis is None:
        facing = to_canonical[:3, :3].T @ front  # the file's axis
        warnings.warn(f"{where}: its back suggests that it faces {axes_name(facing)}, not "
                      f"{axes_name(to_canonical[0, :3])}; --front-axis auto turns it (or name its front axis)")
        return turn
    turn[:2, :2] = [[front[0], front[1]], [-front[1], front[0]]]  # rows: the front, then Z x the front
    return turn


def seat_centring(meshes: list[trimesh.Trimesh], world_t_part: np.ndarray) -> np.ndarray:
    """The translation (4x4, in x and y) that puts the canonical origin under the centre of the
    seat's footprint (`part_labels.seat_surface`), where every training object has it; the
    identity where no seat is found. Arguments as `facing_turn`'s."""
    shift = np.eye(4)
    seat = seat_surface(*posed_faces(meshes, world_t_part))
    if seat is not None:
        (x0, x1), (y0, y1) = seat[2], seat[3]
        shift[:2, 3] = [-(x0 + x1) / 2, -(y0 + y1) / 2]
    return shift


def load_mesh_object(path: str | os.PathLike, *, up_axis: str | None = None, front_axis: str | None = None,
                     scale: float = 1.0, part_labels: bool = True) -> ArticulatedObject:
    """One rigid part `other`, rotated to Z up / +X front, scaled, put on the floor with the
    origin under the seat's centre (`seat_centring`; no seat: the footprint's centre).
    `up_axis`: None is z, or y for glTF (`GLTF_AXES`, its convention). `front_axis`: an axis,
    "auto" (found from the back, `facing_turn`) or None (x, z for glTF; with a warning where the
    back says otherwise).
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
    default_up, default_front = GLTF_AXES if path.suffix.lower() in GLTF_SUFFIXES else ("z", "x")
    to_canonical = axes_rotation(up_axis or default_up, front_axis, default_front)
    placed = np.diag([scale, scale, scale, 1.0]) @ to_canonical
    mesh.apply_transform(placed)
    check_units(mesh.bounds, str(path))
    low, high = mesh.bounds
    on_floor = np.eye(4)
    on_floor[:3, 3] = [-(low[0] + high[0]) / 2, -(low[1] + high[1]) / 2, -low[2]]
    # the turn and the centring are found on the faces posed so far; the vertices move once, at the end.
    # A quarter turn about the centre of the footprint keeps it centred
    turn = facing_turn([mesh], on_floor[None], to_canonical, front_axis, str(path))
    # the model places bodies relative to the origin, which its training objects all have under the
    # seat: the footprint's centre is 3-5 cm off it for an armchair or a lounge chair, and its
    # candidates passed and covered worse (docs/results.md, 2026-12-25 11:23)
    centring = seat_centring([mesh], (turn @ on_floor)[None])
    mesh.apply_transform(centring @ turn @ on_floor)
    name = path.stem
    parts = [Part(name, "other", mesh)]
    if part_labels:
        parts = labelled_parts(parts, np.eye(4)[None])
    return ArticulatedObject(name, [name], parts, [], source=str(path), root_from_source=centring @ turn @ on_floor @ placed)
