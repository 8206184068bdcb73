"""CHAIRS part categories guessed from geometry alone, for objects that name none.

A plain mesh is one rigid part of category `other` (and a URDF link whose name maps to no CHAIRS
category is one too, `categories.category_from_link_name`), and the diffusion model's
object encoder reads each surface point's part category (the training objects are all labelled):
such an object is then unlike anything it was trained on, and most of its candidates sink into the seat
(docs/results.md, 2026-12-25 06:01). `chair_part_labels` labels surface elements (face centres or
points, with normals and areas) in the canonical frame (Z up, +X the way a seated person faces, +Y
their left, floor at z = 0) by where they lie against the seat:

- the seat height is the height that holds the most upward-facing area, seen from above (not the
  top of a base under the seat), between 0.2 and 1.0 m; the seat's footprint is the extent in x
  and y of the upward-facing area at that height, and its underside the highest downward-facing
  area under it (a thin board or a thick cushion), or the pan under that a cushion sits on;
- chair_seat: the slab from the underside to the seat's top, its sides up to 4 cm outside the
  footprint (a rounded edge), but for what faces up hidden under it at the underside (the tops
  of legs, an apron, a base box); over the top within the footprint, its front half (a cushion,
  a sloping seat) and, in the rear half, what is seen from above within 4 cm of the top;
- chair_back: over the seat's top in its rear half where hidden from above or higher than 4 cm
  (a back's bottom standing on the seat faces down there), behind the footprint above the
  underside, and beside it in the rear half higher than the armrests' top (a back wider than the
  seat; all of the rear half where no armrest is seen); chair_head: more than 60 cm over the seat;
- chair_arm_left / chair_arm_right: the rest beside the footprint (+Y is left), above the underside;
- chair_base: everything else (below the seat, legs, a pedestal). A footrest folded under the
  seat's front is not told from a base's front face.

The rules were tuned against the generator's own labels (`benchmarks/part_labels.py` measures
the agreement per family).

Objects without an upward-facing surface in that range (nothing to sit on) stay `other`.
"""

from __future__ import annotations

import numpy as np
import trimesh

from chairs_gen.objects.articulated import Part
from chairs_gen.objects.categories import CATEGORY_INDEX

SEAT_RANGE = (0.2, 1.0)  # m: where a seat's top can be
FACING = 0.8  # |normal z| above which an element faces up (or down)
BIN = 0.02  # m: the height histograms' bins, and the footprint's tolerance
SEAT_ABOVE = 0.04  # m: the seat's slab reaches this far over its height
UNDERSIDE_SHARE = 0.2  # of the seat top's area: the least downward-facing area that is its underside
SEAT_STACK = 0.08  # m: how far under an underside the layer a cushion sits on can be (a seat pan)
HEAD_ABOVE = 0.6  # m over the seat: the back's top is a headrest
CELL = 0.04  # m: the top-down view's cells
LABEL_EDGE = 0.03  # m: the longest edge of a face labelled as a whole
TIE = 1e-6  # m: coordinates this close are the same (rounding after a turn)
FRONT_OFFSET = 0.1  # of the seat's extent: how far off its centre the area above it must be to show a back


def _visible_from_above(centres: np.ndarray) -> np.ndarray:
    """(N,) True where an element is within BIN of the highest of the elements in its CELL x CELL
    column: what a view from above sees (a seat's top, not the base's top under it)."""
    cells = np.floor(centres[:, :2] / CELL).astype(np.int64)
    _, column = np.unique(cells, axis=0, return_inverse=True)
    column = column.reshape(-1)
    highest = np.full(column.max() + 1, -np.inf)
    np.maximum.at(highest, column, centres[:, 2])
    return centres[:, 2] >= highest[column] - BIN


def _area_by_height(z: np.ndarray, areas: np.ndarray) -> tuple[int, np.ndarray]:
    """The index of the lowest BIN-high slab holding any of the elements at heights `z`, and the
    area in each slab from there up."""
    bins = np.floor(z / BIN).astype(int)
    return int(bins.min()), np.bincount(bins - bins.min(), weights=areas)


def _within(values: np.ndarray, low: float, high: float) -> np.ndarray:
    return (values >= low - BIN) & (values <= high + BIN)


def _seat_underside(z: np.ndarray, areas: np.ndarray, top_area: float, default: float) -> float:
    """The seat's underside among downward-facing elements under its top (heights `z`, `areas`):
    the highest BIN-high slab holding UNDERSIDE_SHARE of the top's area (a board, a cushion's
    bottom), then each slab under it within SEAT_STACK holding half that share (the pan a cushion
    sits on), at the area-weighted height of its elements; `default` where no slab is large enough."""
    lowest, totals = _area_by_height(z, areas)
    bins = np.floor(z / BIN).astype(int) - lowest
    large = np.nonzero(totals >= UNDERSIDE_SHARE * top_area)[0]
    if not len(large):
        return default
    layer = int(large.max())
    stacked = np.nonzero(totals >= UNDERSIDE_SHARE / 2 * top_area)[0]
    while True:
        below = stacked[(stacked < layer) & (stacked >= layer - round(SEAT_STACK / BIN))]
        if not len(below):
            break
        layer = int(below.max())
    return float(np.average(z[bins == layer], weights=areas[bins == layer]))


def seat_surface(centres: np.ndarray, normals: np.ndarray, areas: np.ndarray):
    """(height, underside, (x0, x1), (y0, y1)) of the seat, or None without an upward-facing
    surface between `SEAT_RANGE`'s heights. Arrays: (N, 3), (N, 3), (N,)."""
    z = centres[:, 2]
    up = (normals[:, 2] > FACING) & (z > SEAT_RANGE[0]) & (z < SEAT_RANGE[1])
    if not up.any():
        return None
    seen = np.nonzero(up)[0][_visible_from_above(centres[up])]
    lowest, totals = _area_by_height(z[seen], areas[seen])
    top = up & (np.abs(z - (lowest + totals.argmax() + 0.5) * BIN) <= BIN)
    height = float(np.average(z[top], weights=areas[top]))
    (x0, y0), (x1, y1) = centres[top, :2].min(0), centres[top, :2].max(0)
    down = (_within(centres[:, 0], x0, x1) & _within(centres[:, 1], y0, y1)
            & (normals[:, 2] < -FACING) & (z < height - BIN))
    underside = height - 2 * BIN  # no underside seen (an open seat surface): a thin board
    if down.any():
        underside = _seat_underside(z[down], areas[down], areas[top].sum(), underside)
    return height, underside, (float(x0), float(x1)), (float(y0), float(y1))


def seat_front(centres: np.ndarray, normals: np.ndarray, areas: np.ndarray) -> np.ndarray | None:
    """(3,) the horizontal axis (+-X or +-Y) a seated person faces: away from the area above the
    seat (a back; arms on both sides cancel out), or None with no seat, or nothing above it
    farther from the seat's centre than FRONT_OFFSET of the seat's extent that way (a stool).
    Arrays as `seat_surface`'s."""
    centres, areas = np.asarray(centres, float), np.asarray(areas, float)
    seat = seat_surface(centres, np.asarray(normals, float), areas)
    if seat is None:
        return None
    height, _, (x0, x1), (y0, y1) = seat
    above = centres[:, 2] > height + SEAT_ABOVE
    if not areas[above].sum() > 0:
        return None
    offset = np.average(centres[above, :2], weights=areas[above], axis=0) - [(x0 + x1) / 2, (y0 + y1) / 2]
    relative = offset / np.maximum([x1 - x0, y1 - y0], BIN)  # a sofa's back is off by a share of its depth
    axis = int(np.argmax(np.abs(relative)))
    if abs(relative[axis]) < FRONT_OFFSET:
        return None
    front = np.zeros(3)
    front[axis] = -np.sign(offset[axis])
    return front


def chair_part_labels(centres: np.ndarray, normals: np.ndarray, areas: np.ndarray) -> np.ndarray:
    """(N,) CHAIRS category indices (`categories.CATEGORY_INDEX`) of N surface elements (their
    centres and normals (N, 3) in the canonical frame, areas (N,)); see the module docstring."""
    centres, normals = np.asarray(centres, float), np.asarray(normals, float)
    seat = seat_surface(centres, normals, np.asarray(areas, float))
    if seat is None:
        return np.full(len(centres), CATEGORY_INDEX["other"], dtype=np.int64)
    labels = np.full(len(centres), CATEGORY_INDEX["chair_base"], dtype=np.int64)
    height, underside, (x0, x1), (y0, y1) = seat
    x, y, z = centres.T
    visible = _visible_from_above(centres)
    rear, left = x < (x0 + x1) / 2, y > (y0 + y1) / 2
    over_underside, over_top, above = z >= underside - BIN / 2, z > height + BIN / 2, z > height + SEAT_ABOVE
    # the slab's sides reach past the top's footprint by a rounded edge; beside and behind it,
    # within the slab, are the seat's own side faces (an arm's inner face there is the same plane)
    in_slab = over_underside & ~over_top & _within(x, x0 - BIN, x1 + BIN) & _within(y, y0 - BIN, y1 + BIN)
    # faces up, hidden under the seat, at its underside: the top of a leg, an apron, a base box
    under_seat = (normals[:, 2] > FACING) & ~visible & (z < underside + BIN)
    labels[in_slab & ~under_seat] = CATEGORY_INDEX["chair_seat"]
    # faces down at the seat's top in its rear half: the bottom of a back standing on it
    labels[in_slab & rear & (normals[:, 2] < -FACING) & (z > height - BIN / 2)] = CATEGORY_INDEX["chair_back"]
    # over the seat's top: the back in the rear half (where hidden from above, e.g. the back's
    # own bottom on the seat, or higher than the slab), else the seat (a cushion, a sloping
    # seat); in the front half strictly within the seat's width, where beside it an arm's inner
    # face rises
    strictly_within = (y >= y0 - TIE) & (y <= y1 + TIE)
    over_seat = over_top & _within(x, x0, x1) & np.where(rear, _within(y, y0, y1), strictly_within)
    back = rear & (above | ~visible)
    labels[over_seat & back] = CATEGORY_INDEX["chair_back"]
    labels[over_seat & ~back] = CATEGORY_INDEX["chair_seat"]
    labels[(x < x0 - BIN) & over_underside & ~in_slab] = CATEGORY_INDEX["chair_back"]
    # beside the seat: arms, but over an armrest's top in the rear half a back wider than the
    # seat (and where no armrest shows, all of the rear half)
    beside = (x >= x0 - BIN) & over_underside & ~in_slab & ~over_seat & ~strictly_within
    armrest = beside & ~rear & above & visible & (normals[:, 2] > FACING)
    arm_top = z[armrest].max() if armrest.any() else -np.inf
    labels[beside & left] = CATEGORY_INDEX["chair_arm_left"]
    labels[beside & ~left] = CATEGORY_INDEX["chair_arm_right"]
    labels[beside & rear & (z > arm_top + BIN) & over_top] = CATEGORY_INDEX["chair_back"]
    labels[(labels == CATEGORY_INDEX["chair_back"]) & (z > height + HEAD_ABOVE)] = CATEGORY_INDEX["chair_head"]
    return labels


def posed_faces(meshes: list[trimesh.Trimesh], world_t_part: np.ndarray) -> tuple[np.ndarray, ...]:
    """The faces of `meshes` posed by `world_t_part` (P, 4, 4): centres (F, 3), normals (F, 3), areas (F,)."""
    rotations, translations = world_t_part[:, :3, :3], world_t_part[:, :3, 3]
    centres = np.concatenate([m.triangles_center @ r.T + t for m, r, t in zip(meshes, rotations, translations)])
    normals = np.concatenate([m.face_normals @ r.T for m, r in zip(meshes, rotations)])
    return centres, normals, np.concatenate([m.area_faces for m in meshes])


def labelled_parts(parts: list[Part], world_t_part: np.ndarray, relabel: list[bool] | None = None) -> list[Part]:
    """`parts` with `face_labels` from `chair_part_labels` over all of them together, posed by
    `world_t_part` (P, 4, 4; the canonical frame at the default state). `relabel` (P,): which parts
    get the labels (default all); the others keep their category, their faces still counted where
    the seat is looked for. A relabelled face found on nothing to sit on keeps its part's category.
    Each relabelled mesh is first split to edges of at most LABEL_EDGE
    (`trimesh.remesh.subdivide_to_size`, the surface unchanged), so that one label per face is
    enough (a box's side can span seat and back)."""
    relabel = [True] * len(parts) if relabel is None else list(relabel)
    meshes = [trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(p.mesh.vertices, p.mesh.faces, max_edge=LABEL_EDGE),
                              process=False) if chosen else p.mesh for p, chosen in zip(parts, relabel)]
    labels = chair_part_labels(*posed_faces(meshes, world_t_part))
    ends = np.cumsum([len(m.faces) for m in meshes])[:-1]
    out = []
    for part, mesh, chosen, face_labels in zip(parts, meshes, relabel, np.split(labels, ends)):
        if chosen:
            face_labels = np.where(face_labels == CATEGORY_INDEX["other"], CATEGORY_INDEX[part.category], face_labels)
            part = Part(part.name, part.category, mesh, face_labels)
        out.append(part)
    return out
