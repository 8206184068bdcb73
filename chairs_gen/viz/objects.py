"""Logging articulated objects to rerun.

Each part's mesh is logged once, static, in its own frame under `<entity>/<part>`; its pose is a
`Transform3D` on that entity, so a sweep over a joint's range only logs transforms per step.
"""

from __future__ import annotations

import json
import os

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import torch
import trimesh

from chairs_gen.objects.articulated import ArticulatedObject, Part
from chairs_gen.objects.categories import CATEGORIES
from chairs_gen.viz.recording import recording

# One colour per CHAIRS category (RGB, 0-255), distinct on a dark background.
CATEGORY_COLORS = {
    "chair_head": (231, 111, 81),
    "chair_back": (244, 162, 97),
    "chair_arm_left": (42, 157, 143),
    "chair_arm_right": (38, 120, 178),
    "chair_seat": (233, 196, 106),
    "chair_base": (140, 140, 150),
    "footrest": (168, 98, 196),
    "other": (200, 200, 200),
}
SURFACE_POINTS = 2048


def _log_transforms(rec: rr.RecordingStream, entity: str, obj: ArticulatedObject, state: torch.Tensor,
                    static: bool = False) -> None:
    transforms = obj.part_transforms(state)[0].detach().cpu().numpy()
    for part, transform in zip(obj.parts, transforms):
        rec.log(f"{entity}/{part.name}", rr.Transform3D(translation=transform[:3, 3], mat3x3=transform[:3, :3]),
                static=static)


def _category_meshes(part: Part) -> list[tuple[str, trimesh.Trimesh]]:
    """(category, mesh) pieces to draw a part as: the part itself, or its faces split by their
    labels where it has them (a plain mesh's)."""
    if part.face_labels is None:
        return [(part.category, part.mesh)]
    return [(CATEGORIES[label], part.mesh.submesh([np.nonzero(part.face_labels == label)[0]], append=True))
            for label in np.unique(part.face_labels)]


def log_object(rec: rr.RecordingStream, obj: ArticulatedObject, state=None, entity: str = "object",
               points: bool = True) -> None:
    """Log `obj` at `state` (default state if None): part meshes by category, surface points."""
    state = obj.default_state if state is None else obj.as_states(state)[0]
    for part in obj.parts:
        pieces = _category_meshes(part)
        for category, mesh in pieces:
            rec.log(
                f"{entity}/{part.name}/mesh" + (f"/{category}" if len(pieces) > 1 else ""),
                rr.Mesh3D(vertex_positions=mesh.vertices.astype(np.float32),
                          triangle_indices=mesh.faces.astype(np.uint32),
                          vertex_normals=mesh.vertex_normals.astype(np.float32),
                          albedo_factor=CATEGORY_COLORS[category]),
                static=True,
            )
    _log_transforms(rec, entity, obj, state, static=True)
    if points:  # in part frames, under each part, so they follow the part's transform
        local, _, labels, part_index = obj.part_frame_surface_points(SURFACE_POINTS, seed=0)
        colors = np.array([CATEGORY_COLORS[name] for name in CATEGORIES], dtype=np.uint8)[labels.cpu().numpy()]
        for i, part in enumerate(obj.parts):
            sel = (part_index == i).cpu().numpy()
            rec.log(f"{entity}/{part.name}/points", rr.Points3D(local[sel].cpu().numpy(), colors=colors[sel], radii=0.004),
                    static=True)
    rec.log(f"{entity}_info", rr.TextDocument("```json\n" + json.dumps(obj.info(state), indent=2) + "\n```",
                                              media_type=rr.MediaType.MARKDOWN), static=True)


def log_object_sweep(rec: rr.RecordingStream, obj: ArticulatedObject, joint: str, state=None, steps: int = 30,
                     entity: str = "object") -> None:
    """Move `joint` through its range (others at `state`) over the `sweep` timeline."""
    i = obj.joint_index(joint)
    base = obj.default_state if state is None else obj.as_states(state)[0]
    for step, value in enumerate(np.linspace(float(obj.lower[i]), float(obj.upper[i]), steps)):
        rec.set_time("sweep", sequence=step)
        swept = base.clone()
        swept[i] = float(value)
        _log_transforms(rec, entity, obj, swept)
        rec.log(f"joints/{joint}", rr.Scalars(float(value)))


def object_blueprint(sweep: bool) -> rrb.Blueprint:
    views = [rrb.Spatial3DView(origin="/", name="object", contents=["/object/**"])]
    side = [rrb.TextDocumentView(origin="/object_info", name="info")]
    if sweep:
        side.append(rrb.TimeSeriesView(origin="/joints", name="joint value"))
    return rrb.Blueprint(rrb.Horizontal(*views, rrb.Vertical(*side), column_shares=[3, 1]), collapse_panels=False)


def write_object_recording(path: str | os.PathLike, obj: ArticulatedObject, state=None,
                           sweep: str | None = None, steps: int = 30) -> None:
    """An `.rrd` with `obj` (and optionally a sweep of one joint), written atomically."""
    if sweep is not None:
        obj.joint_index(sweep)  # an unknown joint fails before anything is written
    with recording(path, object_blueprint(sweep is not None)) as rec:
        log_object(rec, obj, state)
        if sweep is not None:
            log_object_sweep(rec, obj, sweep, state, steps)
