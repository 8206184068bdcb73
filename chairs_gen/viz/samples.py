"""Logging sampled (or ground-truth) interactions to rerun.

Layout: one grid cell per sample under `/samples/<i>` (the object at the sample's state + the
body), side by side on a grid, or all overlaid on one object. Bodies are coloured by plausibility
(green: penetration, both ways, and contact within 2 cm; amber: one of them over; red: both), scores are
logged as `AnyValues` on each sample (readable in the selection panel), as scalars over the
`sample` timeline (plotted, and a dataframe view's rows, sortable by any column) and as a markdown table. With a trajectory, the bodies are
also logged per denoising step on the `denoising_step` timeline. The object's point cloud is logged
under `point_cloud/<root>`, hidden by the blueprint (the eye icon in its blueprint panel shows it).
"""

from __future__ import annotations

import math
import os

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import torch

from chairs_gen.body.model import BodyModel
from chairs_gen.body.params import BodyParams
from chairs_gen.objects.articulated import ArticulatedObject
from chairs_gen.objects.categories import CATEGORIES
from chairs_gen.viz.objects import CATEGORY_COLORS, SURFACE_POINTS, log_object
from chairs_gen.viz.recording import recording

PLAUSIBLE, ONE_OVER, BOTH_OVER = (90, 200, 120), (240, 180, 60), (220, 80, 70)
# every set's object point cloud (the surface points a model is conditioned on) lives under this one
# entity, hidden by the blueprint until it is toggled on in the viewer's blueprint panel
POINT_CLOUD = "point_cloud"
THRESHOLD = 0.02  # m: the plausible rate's penetration and contact limits


def plausibility_colors(scores: dict[str, np.ndarray], count: int) -> list[tuple[int, int, int]]:
    """Per sample: PLAUSIBLE, ONE_OVER (penetration or contact over THRESHOLD) or BOTH_OVER. The
    penetration is both ways where the scores have the body's side, as the plausible rate counts it."""
    if "penetration_depth" not in scores or "contact_value" not in scores:
        return [(120, 170, 230)] * count
    penetration = np.maximum(scores["penetration_depth"], scores.get("body_penetration_max", 0.0))
    over = (penetration > THRESHOLD).astype(int) + (scores["contact_value"] > THRESHOLD).astype(int)
    return [(PLAUSIBLE, ONE_OVER, BOTH_OVER)[int(k)] for k in over]


def grid_offsets(count: int, spacing: float) -> np.ndarray:
    """(count, 3) cell offsets on a near-square grid in the XY plane, rows along +Y."""
    columns = max(1, math.ceil(math.sqrt(count)))
    return np.array([[(i % columns) * spacing, (i // columns) * spacing, 0.0] for i in range(count)])


def score_table(scores: dict[str, np.ndarray], labels: list[str] | None = None) -> str:
    """A markdown table of the samples' scores, with their interaction labels where given."""
    names = list(scores)
    columns = (["interaction"] if labels else []) + names
    lines = ["| sample | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    count = len(next(iter(scores.values()))) if scores else len(labels or [])
    for i in range(count):
        cells = ([labels[i]] if labels else []) + [f"{float(scores[k][i]):.4f}" for k in names]
        lines.append(f"| {i} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def log_samples(rec: rr.RecordingStream, obj: ArticulatedObject, states: torch.Tensor, body: BodyModel,
                params: BodyParams, scores: dict[str, np.ndarray] | None = None, *, overlay: bool = False,
                spacing: float = 2.0, points: bool = True, trajectory: list[BodyParams] | None = None,
                title: str = "samples", root: str = "samples", origin=(0.0, 0.0, 0.0), table: bool = True,
                labels: list[str] | None = None) -> None:
    """Log `params` (K bodies) with `obj` at `states` ((J,) shared or (K, J) per sample) under
    `root`, their scores under `scores/<root>` and, with `table`, a score table as the recording's
    one `score_table` document (the blueprint's text view shows a single document: several sets
    in one recording log their own summary there instead). `labels`: each sample's interaction.
    `points`: the object's surface points at each sample's state, under POINT_CLOUD."""
    scores = scores or {}
    count = params.batch_size
    states = obj.as_states(states)
    if states.shape[0] == 1:
        states = states.expand(count, -1)
    offsets = (np.zeros((count, 3)) if overlay else grid_offsets(count, spacing)) + np.asarray(origin)
    colors = plausibility_colors(scores, count)
    with torch.no_grad():
        out = body(params)
    faces = body.faces.cpu().numpy().astype(np.uint32)
    shared_object = overlay  # overlaid: one object (at the first sample's state)
    if shared_object:
        log_object(rec, obj, states[0], entity=f"{root}/object", points=False)
    if points:
        _log_point_cloud(rec, obj, states[:1] if shared_object else states, offsets[:1] if shared_object else offsets,
                         f"{POINT_CLOUD}/{root}")
    for i in range(count):
        cell = f"{root}/{i}"
        rec.log(cell, rr.Transform3D(translation=offsets[i].astype(np.float32)), static=True)
        if not shared_object:
            log_object(rec, obj, states[i], entity=f"{cell}/object", points=False)
        rec.log(f"{cell}/body", rr.Mesh3D(vertex_positions=out.vertices[i].cpu().numpy().astype(np.float32),
                                          triangle_indices=faces, albedo_factor=colors[i]), static=True)
        values = {k: float(v[i]) for k, v in scores.items()}
        if labels:
            values["interaction"] = labels[i]
        if values:
            rec.log(f"{cell}/body", rr.AnyValues(**values), static=True)
    for i in range(count):  # scores over the sample timeline: plotted and sortable
        rec.set_time("sample", sequence=i)
        for name, values in scores.items():
            rec.log(f"scores/{root}/{name}", rr.Scalars(float(values[i])))
    rec.reset_time()
    if (scores or labels) and table:
        rec.log("score_table", rr.TextDocument(f"## {title}\n\n" + score_table(scores, labels),
                                               media_type=rr.MediaType.MARKDOWN), static=True)
    for step, step_params in enumerate(trajectory or []):
        rec.set_time("denoising_step", sequence=step)
        with torch.no_grad():
            vertices = body(step_params).vertices.cpu().numpy()
        for i in range(count):
            rec.log(f"{root}/{i}/denoising", rr.Mesh3D(vertex_positions=vertices[i].astype(np.float32),
                                                        triangle_indices=faces, albedo_factor=(150, 150, 230)))
    rec.reset_time()


def _log_point_cloud(rec: rr.RecordingStream, obj: ArticulatedObject, states: torch.Tensor, offsets: np.ndarray,
                     entity: str) -> None:
    """The object's surface points at each state, placed at its cell's offset, coloured by part category."""
    surface = obj.surface_points(states, n=SURFACE_POINTS, seed=0)
    colors = np.array([CATEGORY_COLORS[name] for name in CATEGORIES], dtype=np.uint8)[surface.labels.cpu().numpy()]
    positions = surface.points.detach().cpu().numpy() + offsets[:, None, :]
    rec.log(entity, rr.Points3D(positions.reshape(-1, 3).astype(np.float32), colors=np.tile(colors, (len(states), 1)),
                                radii=0.004), static=True)


def samples_blueprint(with_scores: bool, root: str = "samples") -> rrb.Blueprint:
    main = rrb.Spatial3DView(origin="/", name="samples", contents=[f"/{root}/**", f"/{POINT_CLOUD}/**"],
                             overrides={f"/{POINT_CLOUD}": rrb.EntityBehavior(visible=False)})
    if not with_scores:
        return rrb.Blueprint(main, collapse_panels=True)
    # the scores as a table with a row per sample, sortable by any column (click its header), beside
    # the markdown table that names each sample's interaction
    sortable = rrb.DataframeView(origin="/scores", name="scores (sortable)",
                                 query=rrb.archetypes.DataframeQuery(timeline="sample", apply_latest_at=True))
    side = rrb.Vertical(rrb.TimeSeriesView(origin="/scores", name="scores by sample"),
                        rrb.Tabs(rrb.TextDocumentView(origin="/score_table", name="score table"), sortable))
    return rrb.Blueprint(rrb.Horizontal(main, side, column_shares=[3, 1]), collapse_panels=False)


def write_samples_recording(path: str | os.PathLike, obj: ArticulatedObject, states, body: BodyModel,
                            params: BodyParams, scores: dict[str, np.ndarray] | None = None, **options) -> None:
    with recording(path, samples_blueprint(bool(scores) or bool(options.get("labels")))) as rec:
        log_samples(rec, obj, states, body, params, scores, **options)
