"""`ArticulatedObject`: parts, joints, batched differentiable FK, surface points, SDF, posed meshes.

Frames. FK (pytorch-kinematics) gives every link in the root link's frame. The object then stands
on the floor of the canonical frame (Z up, +X the way a seated person faces, floor at z = 0): its
*ground link* (the part lowest at the default state, e.g. the legs or the star base, or a link the
object names, e.g. a rocking chair's rocker axis) stays where it is at the default state, so
lifting the seat raises it and rocking tilts it, while
the root keeps the heading and horizontal position of its rest placement (a swivel turns the base
under the seat, not the seat: the seated person keeps facing +X).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from typing import Iterator, Mapping, Sequence

import numpy as np
import pytorch_kinematics as pk
import torch
import trimesh

from chairs_gen.errors import ChairsGenWarning, StateError
from chairs_gen.geometry import heading_angle, invert_rigid, remove_heading, rotation_z, transform_points
from chairs_gen.objects.categories import CATEGORIES, CATEGORY_INDEX
from chairs_gen.objects.sdf_grid import (
    DEFAULT_MARGIN, DEFAULT_VOXEL_SIZE, SdfGrid, cached_sdf_grid, lookup_part_sdf,
)

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
# Integer codes for `joint_types` tensors in samples (0 is padding).
JOINT_TYPE_CODES = {"fixed": 0, "revolute": 1, "continuous": 2, "prismatic": 3}


@dataclass
class Joint:
    """A URDF-style joint. `origin` is parent_T_child at zero value; limits in rad or m."""

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray = field(default_factory=lambda: np.eye(4))
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    lower: float = 0.0
    upper: float = 0.0

    def __post_init__(self):
        if self.type not in JOINT_TYPES:
            raise ValueError(f"joint {self.name}: unsupported type {self.type!r}")
        self.origin = np.asarray(self.origin, dtype=np.float64)
        axis = np.asarray(self.axis, dtype=np.float64)
        self.axis = axis / np.linalg.norm(axis)
        if self.type == "continuous":
            self.lower, self.upper = -math.pi, math.pi

    @property
    def movable(self) -> bool:
        return self.type != "fixed"


@dataclass
class Part:
    """A link with geometry: one mesh in the link frame and its CHAIRS category. `face_labels`
    (F,): a CHAIRS category index per face, for a part whose faces are of several categories (a
    plain mesh's, `part_labels.chair_part_labels`); None: every face is of `category`."""

    name: str
    category: str
    mesh: trimesh.Trimesh
    face_labels: np.ndarray | None = None

    def __post_init__(self):
        if self.face_labels is not None and len(self.face_labels) != len(self.mesh.faces):
            raise ValueError(f"part {self.name}: {len(self.face_labels)} face labels for {len(self.mesh.faces)} faces")

    @property
    def watertight(self) -> bool:
        return bool(self.mesh.is_watertight)


def _label_shares(part: Part) -> dict:
    """{"labels": {category: share of the part's area}} for a part with face labels, else {}."""
    if part.face_labels is None:
        return {}
    areas = part.mesh.area_faces
    shares = np.bincount(part.face_labels, weights=areas, minlength=len(CATEGORIES)) / areas.sum()
    return {"labels": {name: round(float(share), 4) for name, share in zip(CATEGORIES, shares) if share > 0}}


@dataclass
class SurfaceSample:
    """Surface points of a posed object: `points`/`normals` (B, N, 3), `labels`/`part_index` (N,)."""

    points: torch.Tensor
    normals: torch.Tensor
    labels: torch.Tensor
    part_index: torch.Tensor


def _build_chain(root: str, joints: Sequence[Joint], dtype, device) -> pk.Chain:
    """A pytorch-kinematics chain from joints given as matrices (no URDF round trip)."""

    def frame(link: str, joint: pk.Joint) -> pk.Frame:
        children = [
            frame(j.child, pk.Joint(
                j.name,
                offset=pk.Transform3d(matrix=torch.tensor(j.origin, dtype=dtype)),
                joint_type={"continuous": "revolute"}.get(j.type, j.type),
                axis=tuple(j.axis),
                limits=(j.lower, j.upper),
                dtype=dtype,
            ))
            for j in joints if j.parent == link
        ]
        node = pk.Frame(link, link=pk.Link(link), joint=joint)
        node.children = children  # pk.Frame drops a `children` argument; set it afterwards
        return node

    return pk.Chain(frame(root, pk.Joint()), dtype=dtype, device=device)


class ArticulatedObject:
    """An articulated, sittable object in the canonical frame.

    `links` lists every link (parts and dummy links); `parts` are the links with geometry. States
    are (B, J) tensors over `joint_names` (movable joints, in the order given).
    """

    def __init__(
        self,
        name: str,
        links: Sequence[str],
        parts: Sequence[Part],
        joints: Sequence[Joint],
        *,
        root_placement: np.ndarray | None = None,  # world_T_root at the default state; None: on the floor
        ground_link: str | None = None,  # held still on the floor; None: the lowest part
        family: str | None = None,
        metadata: dict | None = None,
        source: str | None = None,
        # the root link's frame from the source file's coordinates (a mesh's; a URDF root link's): the
        # loader's axes turn, scale and shift (4x4, a similarity); None: the same
        root_from_source: np.ndarray | None = None,
        sdf_voxel_size: float = DEFAULT_VOXEL_SIZE,
        dtype: torch.dtype = torch.float32,
        device: str | torch.device = "cpu",
    ):
        self.name = name
        self.links = list(links)
        self.parts = list(parts)
        self.joints = list(joints)
        self.family = family
        self.metadata = dict(metadata or {})
        self.source = source
        self.root_from_source = np.eye(4) if root_from_source is None else np.asarray(root_from_source, np.float64)
        self.sdf_voxel_size = sdf_voxel_size
        self.dtype = dtype
        self.device = torch.device(device)
        children = {j.child for j in self.joints}
        self.root = next(link for link in self.links if link not in children)
        self.movable_joints = [j for j in self.joints if j.movable]
        self.joint_names = [j.name for j in self.movable_joints]
        self.chain = _build_chain(self.root, self.joints, dtype, self.device)
        # our joint order -> pytorch-kinematics' joint order
        pk_names = self.chain.get_joint_parameter_names()
        self._to_pk_order = torch.tensor([self.joint_names.index(n) for n in pk_names], dtype=torch.long)
        frame_index = self.chain.get_frame_indices(*self.links).reshape(-1).tolist()
        self._frame_index = dict(zip(self.links, frame_index))
        self._part_frames = torch.tensor([self._frame_index[p.name] for p in self.parts], dtype=torch.long)
        self.lower = torch.tensor([j.lower for j in self.movable_joints], dtype=dtype, device=self.device)
        self.upper = torch.tensor([j.upper for j in self.movable_joints], dtype=dtype, device=self.device)
        self.default_state = torch.clamp(torch.zeros_like(self.lower), self.lower, self.upper)
        lowest_part, lowest = self._find_lowest_part()
        self.ground_link = ground_link or self.parts[lowest_part].name
        if self.ground_link not in self._frame_index:
            raise ValueError(f"{name}: ground link {self.ground_link!r} is not a link")
        if root_placement is None:  # stand on the floor: lowest point at z = 0 in the default state
            root_placement = np.eye(4)
            root_placement[2, 3] = -lowest
        self._root_placement = torch.tensor(root_placement, dtype=dtype, device=self.device)
        self._ground_rest = self._root_placement @ self._root_frame_link(self.default_state[None], self.ground_link)[0]
        self._sdf_grids: list[SdfGrid] | None = None
        self._surface_cache: dict[tuple[int, int], tuple[torch.Tensor, ...]] = {}

    # ----------------------------------------------------------------- kinematics
    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def part_names(self) -> list[str]:
        return [p.name for p in self.parts]

    @property
    def part_categories(self) -> list[str]:
        return [p.category for p in self.parts]

    @property
    def joint_type_codes(self) -> torch.Tensor:
        return torch.tensor([JOINT_TYPE_CODES[j.type] for j in self.movable_joints], dtype=torch.long)

    def _fk(self, states: torch.Tensor) -> torch.Tensor:
        """root_T_frame (F, B, 4, 4) for every chain frame, straight from pytorch-kinematics."""
        th = states[:, self._to_pk_order] if self.num_joints else states.new_zeros(states.shape[0], 0)
        return self.chain.forward_kinematics_tensor(th)

    def _root_frame_transforms(self, states: torch.Tensor) -> torch.Tensor:
        """root_T_part (B, P, 4, 4)."""
        return self._fk(states)[self._part_frames].transpose(0, 1)

    def _root_frame_link(self, states: torch.Tensor, link: str) -> torch.Tensor:
        """root_T_link (B, 4, 4)."""
        return self._fk(states)[self._frame_index[link]]

    def _find_lowest_part(self) -> tuple[int, float]:
        """The part lowest at the default state (it rests on the floor) and its lowest z, root frame."""
        transforms = self._root_frame_transforms(self.default_state[None])[0]
        lowest = []
        for i, part in enumerate(self.parts):
            vertices = torch.tensor(part.mesh.vertices, dtype=self.dtype, device=self.device)
            lowest.append(transform_points(transforms[i], vertices)[:, 2].min())
        lowest = torch.stack(lowest)
        return int(lowest.argmin()), float(lowest.min())

    def root_placement(self, root_t_ground: torch.Tensor) -> torch.Tensor:
        """world_T_root (B, 4, 4) keeping the ground link at its default-state placement.

        Of the pose that holds the ground link still, only the height and the tilt are kept; the
        heading and horizontal position stay those of the rest placement.
        """
        held = self._ground_rest @ invert_rigid(root_t_ground)
        placement = rotation_z(heading_angle(self._root_placement)) @ remove_heading(held)
        translation = torch.cat(
            [self._root_placement[:2, 3].expand(held.shape[0], 2), held[:, 2:3, 3]], dim=-1
        )
        placement = placement.clone()
        placement[:, :3, 3] = translation
        return placement

    def part_transforms(self, states: torch.Tensor) -> torch.Tensor:
        """world_T_part (B, P, 4, 4) in the canonical frame; differentiable in `states` (B, J)."""
        frames = self._fk(self.as_states(states))
        placement = self.root_placement(frames[self._frame_index[self.ground_link]])
        return placement[:, None] @ frames[self._part_frames].transpose(0, 1)

    @property
    def rest_placement(self) -> np.ndarray:
        """world_T_root (4, 4) at the default state."""
        return self._root_placement.detach().cpu().double().numpy()

    def canonical_from_source(self, state=None) -> np.ndarray:
        """(4, 4): the source file's coordinates (a mesh's; a URDF root link's) to the canonical frame
        at `state` (default: the default state). Its inverse takes bodies into the file's frame."""
        states = self.default_state[None] if state is None else self.as_states(state)[:1]
        frames = self._fk(states)
        world_t_root = self.root_placement(frames[self._frame_index[self.ground_link]])[0]
        return world_t_root.detach().cpu().double().numpy() @ self.root_from_source

    def as_states(self, states) -> torch.Tensor:
        """(B, J) state tensor from a (J,) or (B, J) tensor/array (no clamping)."""
        states = torch.as_tensor(states, dtype=self.dtype, device=self.device)
        if states.ndim == 1:
            states = states[None]
        if states.ndim != 2 or states.shape[1] != self.num_joints:
            raise StateError(
                f"{self.name}: a state has {self.num_joints} values ({', '.join(self.joint_names) or 'no joints'}), "
                f"got shape {tuple(states.shape)}"
            )
        return states

    def state(self, values: Mapping[str, float] | None = None, *, warn: bool = True) -> torch.Tensor:
        """(J,) state from `{joint name: value}`, unnamed joints at default; clamped to limits.

        Unknown names raise `StateError` listing the valid ones; out-of-limit values are clamped
        with a warning; continuous joints are wrapped to (-pi, pi].
        """
        state = self.default_state.clone()
        for name, value in (values or {}).items():
            i = self.joint_index(name)
            joint = self.movable_joints[i]
            value = float(value)
            if not math.isfinite(value):
                raise StateError(f"{self.name}: joint {name!r} value must be finite, got {value}")
            if joint.type == "continuous":
                value = math.atan2(math.sin(value), math.cos(value))
            elif not joint.lower <= value <= joint.upper:
                clamped = min(max(value, joint.lower), joint.upper)
                if warn and abs(clamped - value) > 1e-6:  # not for float32 round-off
                    warnings.warn(
                        f"{self.name}: joint {name!r} value {value:g} is outside [{joint.lower:g}, {joint.upper:g}]; "
                        f"clamped to {clamped:g}",
                        ChairsGenWarning,
                        stacklevel=2,
                    )
                value = clamped
            state[i] = value
        return state

    def joint_index(self, name: str) -> int:
        """Position of movable joint `name` in states; `StateError` listing valid names if unknown."""
        if name not in self.joint_names:
            valid = ", ".join(self.joint_names) if self.joint_names else "none (the object is rigid)"
            raise StateError(f"{self.name}: unknown joint {name!r}; valid joints: {valid}")
        return self.joint_names.index(name)

    def state_dict(self, state: torch.Tensor) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.joint_names, self.as_states(state)[0])}

    def random_states(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """(n, J) states uniform within the limits."""
        u = torch.rand(n, self.num_joints, generator=generator, dtype=self.dtype).to(self.device)
        return self.lower + u * (self.upper - self.lower)

    # ----------------------------------------------------------------- surface points
    def part_frame_surface_points(self, n: int, seed: int) -> tuple[torch.Tensor, ...]:
        """Area-weighted samples over all parts, in part frames, drawn once per (n, seed):
        points (N, 3), normals (N, 3), labels (N,), part_index (N,)."""
        key = (n, seed)
        if key not in self._surface_cache:
            rng = np.random.default_rng(seed)
            meshes = [p.mesh for p in self.parts]
            areas = np.concatenate([m.area_faces for m in meshes])
            part_of_face = np.concatenate([np.full(len(m.faces), i) for i, m in enumerate(meshes)])
            face_offset = np.cumsum([0] + [len(m.faces) for m in meshes])
            faces = rng.choice(len(areas), size=n, p=areas / areas.sum())
            part_index = part_of_face[faces]
            # uniform barycentric coordinates by the square-root trick
            r1, r2 = np.sqrt(rng.random(n)), rng.random(n)
            bary = np.stack([1 - r1, r1 * (1 - r2), r1 * r2], -1)
            points = np.empty((n, 3))
            normals = np.empty((n, 3))
            labels = np.empty(n, dtype=np.int64)
            for i, (part, mesh) in enumerate(zip(self.parts, meshes)):
                sel = part_index == i
                local_faces = faces[sel] - face_offset[i]
                triangles = mesh.triangles[local_faces]
                points[sel] = np.einsum("nk,nkc->nc", bary[sel], triangles)
                normals[sel] = mesh.face_normals[local_faces]
                labels[sel] = (CATEGORY_INDEX[part.category] if part.face_labels is None
                               else part.face_labels[local_faces])
            self._surface_cache[key] = (
                torch.tensor(points, dtype=self.dtype, device=self.device),
                torch.tensor(normals, dtype=self.dtype, device=self.device),
                torch.tensor(labels, dtype=torch.long, device=self.device),
                torch.tensor(part_index, dtype=torch.long, device=self.device),
            )
        return self._surface_cache[key]

    def surface_points(self, states, n: int = 2048, seed: int = 0) -> SurfaceSample:
        """Area-weighted surface points, outward normals and part labels at each of B states.

        The same surface locations are used at every state (sampled once in part frames), so points
        correspond across states.
        """
        local_points, local_normals, labels, part_index = self.part_frame_surface_points(n, seed)
        transforms = self.part_transforms(states)[:, part_index]  # (B, N, 4, 4)
        rotation = transforms[..., :3, :3]
        points = (rotation @ local_points[None, :, :, None]).squeeze(-1) + transforms[..., :3, 3]
        normals = (rotation @ local_normals[None, :, :, None]).squeeze(-1)
        return SurfaceSample(points, normals, labels, part_index)

    # ----------------------------------------------------------------- signed distance
    @property
    def sdf_grids(self) -> list[SdfGrid]:
        """Per-part SDF grids in part frames (built once, cached on disk by mesh content)."""
        if self._sdf_grids is None:
            self._sdf_grids = [
                cached_sdf_grid(p.mesh.vertices, p.mesh.faces, self.sdf_voxel_size, DEFAULT_MARGIN)
                .to(device=self.device, dtype=self.dtype)
                for p in self.parts
            ]
        return self._sdf_grids

    @cached_property
    def _grid_frames(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(P, 3) first grid point and (P, 3) grid spacing of each part's SDF grid."""
        lower = torch.stack([g.lower for g in self.sdf_grids])
        counts = torch.tensor([g.shape_xyz for g in self.sdf_grids], dtype=lower.dtype, device=lower.device)
        return lower, (torch.stack([g.upper for g in self.sdf_grids]) - lower) / (counts - 1)

    def _sdf_per_part(self, points: torch.Tensor, states) -> Iterator[torch.Tensor]:
        """Signed distance (B, N) of `points` (B, N, 3) to each part in turn.

        One part at a time keeps the working set in cache; the world -> grid-index map of each part
        is one affine transform: index = (R^T (p - t) - lower) / voxel.
        """
        if points.ndim == 2:
            points = points[None]
        grids = self.sdf_grids
        lower, voxel = self._grid_frames
        part_t_world = invert_rigid(self.part_transforms(states))  # (B', P, 4, 4)
        linear = part_t_world[..., :3, :3].transpose(-1, -2) / voxel[:, None, :]  # (B', P, 3, 3), row-vector form
        offset = (part_t_world[..., :3, 3] - lower) / voxel  # (B', P, 3)
        batch = max(points.shape[0], part_t_world.shape[0])
        points = points.expand(batch, -1, -1)
        linear, offset = linear.expand(batch, -1, -1, -1), offset.expand(batch, -1, -1)
        for i, grid in enumerate(grids):
            yield lookup_part_sdf(grid, torch.baddbmm(offset[:, i, None], points, linear[:, i]))

    def part_sdf(self, points: torch.Tensor, states) -> torch.Tensor:
        """Signed distance of `points` (B, N, 3) to each part: (B, N, P)."""
        return torch.stack(list(self._sdf_per_part(points, states)), -1)

    def sdf(self, points: torch.Tensor, states) -> torch.Tensor:
        """Signed distance (negative inside) of `points` (B, N, 3) at states (B, J): (B, N).

        Differentiable in both points and joint values; a single state or a single point set
        broadcasts over the batch.
        """
        result = None
        for distance in self._sdf_per_part(points, states):
            result = distance if result is None else torch.minimum(result, distance)
        return result

    # ----------------------------------------------------------------- meshes and info
    def posed_meshes(self, state=None) -> list[trimesh.Trimesh]:
        """Each part's mesh at one state, in the canonical frame (metadata: name, category)."""
        state = self.default_state if state is None else state
        transforms = self.part_transforms(state)[0].detach().cpu().double().numpy()
        meshes = []
        for part, transform in zip(self.parts, transforms):
            mesh = part.mesh.copy()
            mesh.apply_transform(transform)
            mesh.metadata.update(name=part.name, category=part.category)
            meshes.append(mesh)
        return meshes

    def posed_mesh(self, state=None) -> trimesh.Trimesh:
        """All parts at one state as one mesh."""
        return trimesh.util.concatenate(self.posed_meshes(state))

    def bounds(self, state=None) -> np.ndarray:
        """Axis-aligned bounding box (2, 3) at one state."""
        return self.posed_mesh(state).bounds

    def seat_height(self, state=None) -> float | None:
        """Height of the sitting surface: the topmost hit of a vertical ray through the root origin
        on the seat parts (or on the whole object if it has no seat part); None if it misses."""
        height = float(self.seat_heights(self.default_state if state is None else state)[0])
        return None if math.isnan(height) else height

    def seat_heights(self, states) -> torch.Tensor:
        """`seat_height` at each of the states (B, J): (B,), NaN where the ray misses.

        The downward ray is moved into each seat part's own frame, so every part's mesh (and its
        cached ray intersector) serves all states at once.
        """
        world_t_part = self.part_transforms(self.as_states(states)).detach().cpu().double()  # (B, P, 4, 4)
        part_t_world = invert_rigid(world_t_part).numpy()
        transforms = world_t_part.numpy()
        seats = [i for i, c in enumerate(self.part_categories) if c == "chair_seat"] or list(range(len(self.parts)))
        origin = np.append(self._root_placement[:2, 3].cpu().numpy(), 0.0)  # the root keeps its rest x, y
        # above every seat part at every state: its origin's height plus its farthest vertex
        origin[2] = max(transforms[:, i, 2, 3].max() + np.linalg.norm(self.parts[i].mesh.vertices, axis=1).max()
                        for i in seats) + 1.0
        heights = np.full(len(transforms), -np.inf)
        for i in seats:
            origins = part_t_world[:, i, :3, :3] @ origin + part_t_world[:, i, :3, 3]
            directions = part_t_world[:, i, :3, :3] @ np.array([0.0, 0.0, -1.0])
            hits, rays, _ = self.parts[i].mesh.ray.intersects_location(origins, directions)
            if len(hits):
                z = np.einsum("nj,nj->n", transforms[rays, i, 2, :3], hits) + transforms[rays, i, 2, 3]
                np.maximum.at(heights, rays, z)
        heights[np.isinf(heights)] = np.nan
        return torch.as_tensor(heights, dtype=self.dtype)

    def info(self, state=None) -> dict:
        """Parts, joints, bounding box, seat height and family at one state (JSON-ready)."""
        state = self.default_state if state is None else self.as_states(state)[0]
        bounds = self.bounds(state)
        joints = []
        for joint in self.joints:
            entry = {
                "name": joint.name,
                "type": joint.type,
                "parent": joint.parent,
                "child": joint.child,
                "axis": [round(float(a), 6) for a in joint.axis],
            }
            if joint.movable:
                entry.update(lower=joint.lower, upper=joint.upper,
                             value=float(state[self.joint_names.index(joint.name)]))
            joints.append(entry)
        return {
            "name": self.name,
            "family": self.family,
            "source": self.source,
            "canonical_from_source": [[round(float(v), 9) for v in row] for row in self.canonical_from_source(state)],
            "parts": [
                {"name": p.name, "category": p.category, "vertices": len(p.mesh.vertices),
                 "faces": len(p.mesh.faces), "watertight": p.watertight, **_label_shares(p)}
                for p in self.parts
            ],
            "joints": joints,
            "ground_link": self.ground_link,
            "bbox": bounds.round(6).tolist(),
            "seat_height": self.seat_height(state),
        }
