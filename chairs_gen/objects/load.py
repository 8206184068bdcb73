"""`load_object`: one entry point for every object source (URDF, object folder, plain mesh)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from chairs_gen.errors import ObjectLoadError
from chairs_gen.objects.articulated import ArticulatedObject
from chairs_gen.objects.mesh import MESH_SUFFIXES, load_mesh_object
from chairs_gen.objects.urdf import load_urdf

OBJECT_URDF = "object.urdf"
OBJECT_METADATA = "object.json"
PARTNET_MOBILITY_URDF = "mobility.urdf"  # a PartNet-Mobility object's folder (beside mobility_vhacd.urdf, ...)


def load_object(path: str | os.PathLike, *, up_axis: str | None = None, front_axis: str | None = None,
                scale: float = 1.0, part_labels: bool = True) -> ArticulatedObject:
    """Load a URDF, an object folder (`object.urdf` + `object.json`; a PartNet-Mobility folder's
    `mobility.urdf`; or its one URDF) or a plain mesh.

    `up_axis` and `front_axis` (the object's axes that point up and the way a seated person faces;
    a URDF's root link's; None: z and x, y and z for glTF; `front_axis` "auto": found from the
    back; without it a warning where the back shows another front) and `scale` apply to
    everything. `part_labels`: objects that name no seat (a plain mesh; a URDF whose link names
    and `semantics.txt` name none) get their unnamed faces' categories from the geometry
    (`part_labels.labelled_parts`).
    """
    path = Path(path)
    if path.is_dir():
        named = [path / n for n in (OBJECT_URDF, PARTNET_MOBILITY_URDF) if (path / n).is_file()]
        urdfs = named[:1] or sorted(path.glob("*.urdf"))
        if len(urdfs) != 1:
            found = f": {', '.join(u.name for u in urdfs)}; give one" if urdfs else ""
            raise ObjectLoadError(f"{path}: expected one URDF in the folder, found {len(urdfs)}{found}")
        path = urdfs[0]
    if not path.exists():
        raise ObjectLoadError(f"{path}: no such file or folder")
    suffix = path.suffix.lower()
    if suffix == ".urdf":
        metadata_path = path.parent / OBJECT_METADATA
        metadata = {}
        if metadata_path.exists():
            try:
                metadata = json.loads(metadata_path.read_text())
            except json.JSONDecodeError as exc:
                raise ObjectLoadError(f"{metadata_path}: malformed JSON ({exc})") from None
        return load_urdf(path, scale=scale, family=metadata.get("family"), metadata=metadata,
                         name=metadata.get("object_id"), ground_link=metadata.get("ground_link"),
                         part_labels=part_labels, up_axis=up_axis, front_axis=front_axis,
                         # object.json: an object this project wrote (generated or prepared), already in
                         # the canonical frame, where a dataset's bodies are stored
                         seat_origin=not metadata_path.exists())
    if suffix in MESH_SUFFIXES:
        return load_mesh_object(path, up_axis=up_axis, front_axis=front_axis, scale=scale,
                                part_labels=part_labels)
    raise ObjectLoadError(f"{path}: unsupported object file; give a URDF, an object folder or a mesh ({', '.join(MESH_SUFFIXES)})")
