"""The CHAIRS release (Jiang et al., ICCV 2023) read in its exact layout and converted to the
prepared format. `docs/real_data_layouts.md` records what the official code says about each file.

    <root>/AHOI_ROOT/Meshes_wt/<id>/<part>.obj   one mesh per present part, part-local coordinates
    <root>/AHOI_ROOT/Metas/object_meta.pkl       per object: init_shift (7,3), part_transform (7,5)
    <root>/DATA_FOLDER/<name>.npy                one row per image sample (human_*, object_*, img_name)

(`<root>` may also be the folder above: `data/`, `Data/` or `AHOI_Data/` are looked into.)

Conversion, per object:
- Joints come from `part_transform[p]`: column 0 the revolute axis index + 1 (0: none), column 1
  the prismatic axis index + 1, columns 2:5 the pivot in the part frame. A part's vertex v maps
  into its parent q's frame as `(s_p - s_q) + tau * e_prism + R_axis(theta) (v - pivot) + pivot`.
- Joint values are recovered per sample from the part poses: `parent_T_part` is the same in the
  pelvis frame and in the world, so `inv(T_q) T_p` gives theta (rotation about the axis) and tau
  (slide along the axis). Joint limits are the range the data visits.
- CHAIRS's object axes are found from the geometry (up: base -> seat; front: back -> seat), so the
  URDF is written in the canonical frame (Z up, +X the way a seated person faces).
- The human: SMPL-X (male, 10 betas, flat hands). The object's seat is posed in the pelvis frame
  `P = [R(orient) | pelvis] Ry(pi)` by `[R_xyz(rot) | loc]`; the canonical frame is where the
  prepared object puts its seat at the recovered state, so `canonical_T_world` follows, and the
  SMPL-X parameters are re-expressed in it (the root rotation pivots at the shape's pelvis J0).
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import trimesh
from scipy.spatial.transform import Rotation

from chairs_gen.body.model import BodyModel
from chairs_gen.data.prepared import object_entry, split_by_object, write_manifest, write_shard
from chairs_gen.errors import ChairsGenError, ChairsGenWarning
from chairs_gen.files import UnsafePickleError, load_npy, load_restricted_pickle
from chairs_gen.objects.articulated import ArticulatedObject, Joint, Part
from chairs_gen.objects.procedural import write_object
from chairs_gen.objects.load import load_object
from chairs_gen.objects.mesh import AXES

PART_LIST = ("chair_head", "chair_back", "chair_arm_left", "chair_arm_right", "chair_seat", "chair_base", "footrest")
SEAT, BACK, BASE = 4, 1, 5
PARENT = {4: None, 1: 4, 2: 4, 3: 4, 5: 4, 6: 4, 0: 1}  # ahoi_utils.PARENT_DICT
# DATA_FOLDER arrays read, with the trailing shape of one row
SAMPLE_ARRAYS = {
    "human_betas": (10,), "human_pose": (63,), "human_orient": (3,), "human_transl": (3,),
    "object_id": (), "object_location": (7, 3), "object_rotation": (7, 3),
}
OPTIONAL_ARRAYS = {"img_name": ()}
REVOLUTE_PAD, PRISMATIC_PAD = math.radians(2.0), 0.005  # joint limits: the visited range plus this
ROTATE_Y_PI = np.diag([-1.0, 1.0, -1.0])


class ChairsFormatError(ChairsGenError):
    """The CHAIRS folder does not have the release's layout or content."""


@dataclass
class ChairsRelease:
    ahoi_root: Path
    data_folder: Path


@dataclass
class ChairsObjectMeta:
    init_shift: np.ndarray  # (7, 3) part-frame origins in the object frame; all zero: absent part
    part_transform: np.ndarray  # (7, 5)

    @property
    def present(self) -> list[int]:
        return [p for p in range(7) if np.any(self.init_shift[p] != 0)]


def locate_release(root: str | os.PathLike) -> ChairsRelease:
    root = Path(root)
    for base in (root, root / "data", root / "Data", root / "AHOI_Data"):
        if (base / "AHOI_ROOT").is_dir() and (base / "DATA_FOLDER").is_dir():
            return ChairsRelease(base / "AHOI_ROOT", base / "DATA_FOLDER")
    raise ChairsFormatError(f"{root}: not a CHAIRS release (expected AHOI_ROOT/ and DATA_FOLDER/ in it)")


def _load(path: Path):
    try:
        return load_npy(path) if path.suffix == ".npy" else load_restricted_pickle(path)
    except UnsafePickleError as exc:
        raise ChairsFormatError(f"{path}: {exc}") from None
    except (OSError, ValueError, EOFError) as exc:
        raise ChairsFormatError(f"{path}: unreadable ({exc})") from None


def read_samples(data_folder: Path) -> dict[str, np.ndarray]:
    """The per-sample arrays, checked for presence, row count and shape."""
    arrays = {}
    for name, shape in {**SAMPLE_ARRAYS, **OPTIONAL_ARRAYS}.items():
        path = data_folder / f"{name}.npy"
        if not path.exists():
            if name in OPTIONAL_ARRAYS:
                continue
            raise ChairsFormatError(f"{data_folder}: missing {name}.npy")
        array = _load(path)
        if not isinstance(array, np.ndarray):
            raise ChairsFormatError(f"{path}: expected an array, found a {type(array).__name__}")
        if array.ndim == 2 and shape == () and array.shape[1] == 1:
            array = array[:, 0]
        if array.shape[1:] != shape:
            raise ChairsFormatError(f"{path}: rows of shape {array.shape[1:]}, expected {shape}")
        arrays[name] = array
    counts = {name: len(a) for name, a in arrays.items()}
    if len(set(counts.values())) != 1:
        raise ChairsFormatError(f"{data_folder}: arrays disagree on the number of rows: {counts}")
    return arrays


def read_object_meta(ahoi_root: Path) -> dict[int, ChairsObjectMeta]:
    """`Metas/object_meta.pkl`, keyed by int id; accepts both indexings seen in the wild (int or str
    ids; init_shift as a (7,3) array or a dict by part name)."""
    path = ahoi_root / "Metas" / "object_meta.pkl"
    if not path.exists():
        raise ChairsFormatError(f"{ahoi_root}: missing Metas/object_meta.pkl")
    raw = _load(path)
    if not isinstance(raw, dict):
        raise ChairsFormatError(f"{path}: expected a dict keyed by object id, found a {type(raw).__name__}")
    metas = {}
    for key, entry in raw.items():
        try:
            object_id = int(key)
            shift, transform = entry["init_shift"], entry["part_transform"]
            if isinstance(shift, dict):
                shift = [shift.get(name, np.zeros(3)) for name in PART_LIST]
            if isinstance(transform, dict):
                transform = [transform.get(name, np.zeros(5)) for name in PART_LIST]
            shift = np.asarray(shift, dtype=np.float64).reshape(7, 3)
            transform = np.asarray(transform, dtype=np.float64).reshape(7, 5)
        except (KeyError, TypeError, ValueError) as exc:
            raise ChairsFormatError(f"{path}: object {key!r}: expected init_shift (7,3) and part_transform (7,5) ({exc})") from None
        if not np.all(np.isfinite(shift)) or not np.all(np.isfinite(transform)):
            raise ChairsFormatError(f"{path}: object {key!r}: non-finite values")
        if not set(np.unique(transform[:, :2])) <= {0, 1, 2, 3}:
            raise ChairsFormatError(f"{path}: object {key!r}: axis codes must be 0 (none) or 1..3 (x, y, z)")
        metas[object_id] = ChairsObjectMeta(shift, transform)
    return metas


def read_part_meshes(ahoi_root: Path, object_id: int, parts: list[int]) -> dict[int, trimesh.Trimesh]:
    folder = ahoi_root / "Meshes_wt" / str(object_id)
    meshes = {}
    for p in parts:
        path = folder / f"{PART_LIST[p]}.obj"
        if not path.exists():
            raise ChairsFormatError(f"{folder}: missing {PART_LIST[p]}.obj (the meta lists this part)")
        mesh = trimesh.load(path, force="mesh", process=False)
        if len(mesh.faces) == 0:
            raise ChairsFormatError(f"{path}: no faces")
        meshes[p] = mesh
    return meshes


# ----------------------------------------------------------------------------- joints
def euler_xyz(angles: np.ndarray) -> np.ndarray:
    """scipy's extrinsic 'xyz' Euler angles (radians) -> rotation matrices, as the release uses."""
    return Rotation.from_euler("xyz", angles.reshape(-1, 3)).as_matrix().reshape(*angles.shape[:-1], 3, 3)


def pose_matrices(rotation: np.ndarray, location: np.ndarray) -> np.ndarray:
    """[R_xyz(rotation) | location] as (..., 4, 4)."""
    m = np.zeros(rotation.shape[:-1] + (4, 4))
    m[..., :3, :3] = euler_xyz(rotation)
    m[..., :3, 3] = location
    m[..., 3, 3] = 1.0
    return m


def axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    rotvec = np.zeros(np.shape(angle) + (3,))
    rotvec[..., axis] = angle
    return Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix().reshape(*np.shape(angle), 3, 3)


def recover_joint_values(parent_t_part: np.ndarray, offset: np.ndarray, transform_row: np.ndarray):
    """theta (K,), tau (K,) and the residual (K,) in metres of rebuilding `parent_t_part` (K,4,4)
    from them; `offset` is init_shift[p] - init_shift[parent]."""
    rot_code, slide_code, pivot = int(transform_row[0]), int(transform_row[1]), transform_row[2:5]
    rotation, translation = parent_t_part[:, :3, :3], parent_t_part[:, :3, 3]
    k = len(parent_t_part)
    theta, tau = np.zeros(k), np.zeros(k)
    if rot_code:
        a = rot_code - 1
        b, c = (a + 1) % 3, (a + 2) % 3  # right-handed: rotation about a turns b towards c
        theta = np.arctan2(rotation[:, c, b] - rotation[:, b, c], rotation[:, b, b] + rotation[:, c, c])
    rebuilt_rotation = axis_rotation(rot_code - 1, theta) if rot_code else np.broadcast_to(np.eye(3), (k, 3, 3))
    base = offset + pivot - rebuilt_rotation @ pivot
    if slide_code:
        tau = (translation - base)[:, slide_code - 1]
    rebuilt = base.copy()
    if slide_code:
        rebuilt[:, slide_code - 1] += tau
    # the residual: how far the rebuilt transform moves a part-frame point 30 cm out, at worst
    residual = np.linalg.norm(translation - rebuilt, axis=-1) + 0.3 * np.linalg.norm(rotation - rebuilt_rotation, axis=(1, 2))
    return theta, tau, residual


# ----------------------------------------------------------------------------- axes
def _snap(vector: np.ndarray) -> np.ndarray:
    i = int(np.argmax(np.abs(vector)))
    out = np.zeros(3)
    out[i] = np.sign(vector[i])
    return out


def axis_vector(name: str) -> np.ndarray:
    if name not in AXES:
        raise ChairsGenError(f"axis {name!r}: use one of {', '.join(AXES)}")
    return np.array(AXES[name], dtype=np.float64)


def object_axes(centroids: dict[int, np.ndarray], up: str | None = None, front: str | None = None) -> np.ndarray:
    """canonical_R_chairs (3,3): rows are where canonical X (front), Y (left), Z (up) lie in CHAIRS's
    object axes. Up runs base -> seat, front runs back -> seat (horizontally), unless given."""
    if up is not None:
        up_axis = axis_vector(up)
    elif BASE in centroids:
        up_axis = _snap(centroids[SEAT] - centroids[BASE])
    else:
        up_axis = np.array([0.0, 1.0, 0.0])  # the SMPL-X-native convention, when no base says otherwise
    if front is not None:
        front_axis = axis_vector(front)
    elif BACK in centroids:
        d = centroids[SEAT] - centroids[BACK]
        front_axis = _snap(d - up_axis * (d @ up_axis))
    else:
        raise ChairsFormatError("an object without a back needs --front-axis")
    if abs(front_axis @ up_axis) > 0.5:
        raise ChairsFormatError(f"front axis {front_axis} is not perpendicular to up axis {up_axis}")
    return np.stack([front_axis, np.cross(up_axis, front_axis), up_axis])


# ----------------------------------------------------------------------------- objects
def _translation(xyz: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = xyz
    return m


def _rotation4(rotation: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation
    return m


def _limits(values: np.ndarray, pad: float) -> tuple[float, float]:
    return float(values.min() - pad), float(values.max() + pad)


def build_object(name: str, meta: ChairsObjectMeta, meshes: dict[int, trimesh.Trimesh], axes: np.ndarray,
                 values: dict[tuple[int, str], np.ndarray]) -> ArticulatedObject:
    """The CHAIRS object as an ArticulatedObject in canonical axes: the seat is the root; each
    other part hangs off its parent by its prismatic joint, then its revolute joint (about the
    pivot), or a fixed joint. `values[(part, 'revolute'|'prismatic')]` are the visited values."""
    present = sorted(meshes)
    links, parts, joints = [], [], []
    for p in sorted(present, key=lambda p: (p != SEAT, p != BACK, p)):  # parents first
        name_p = PART_LIST[p]
        rot_code, slide_code = int(meta.part_transform[p, 0]), int(meta.part_transform[p, 1])
        pivot = meta.part_transform[p, 2:5] if rot_code and p != SEAT else np.zeros(3)
        vertices = (np.asarray(meshes[p].vertices) - pivot) @ axes.T
        links.append(name_p)
        parts.append(Part(name_p, name_p, trimesh.Trimesh(vertices, np.asarray(meshes[p].faces), process=False)))
        if p == SEAT:
            continue
        parent = PARENT[p] if PARENT[p] in present else SEAT
        offset = axes @ (meta.init_shift[p] - meta.init_shift[parent] + pivot)
        # the parent's link frame sits at its own pivot: express the offset from there
        if int(meta.part_transform[parent, 0]) and parent != SEAT:
            offset = offset - axes @ meta.part_transform[parent, 2:5]
        chain = []
        if slide_code:
            chain.append(("prismatic", axes @ np.eye(3)[slide_code - 1], values[(p, "prismatic")], PRISMATIC_PAD))
        if rot_code:
            chain.append(("revolute", axes @ np.eye(3)[rot_code - 1], values[(p, "revolute")], REVOLUTE_PAD))
        if not chain:
            joints.append(Joint(f"{name_p}_fixed", "fixed", PART_LIST[parent], name_p, _translation(offset)))
            continue
        link_above = PART_LIST[parent]
        for i, (kind, axis, visited, pad) in enumerate(chain):
            child = name_p if i == len(chain) - 1 else f"{name_p}_slider"
            if child != name_p:
                links.append(child)
            joints.append(Joint(f"{name_p}_{kind}", kind, link_above, child,
                                _translation(offset) if i == 0 else np.eye(4), axis, *_limits(visited, pad)))
            link_above = child
    ground = PART_LIST[BASE] if BASE in present else None
    metadata = {"object_id": name, "family": "chairs", "dataset": "chairs", "ground_link": ground,
                "chairs_axes": axes.tolist()}
    return ArticulatedObject(name, links, parts, joints, family="chairs", metadata=metadata, ground_link=ground)


# ----------------------------------------------------------------------------- humans
def to_canonical_body(body: BodyModel, arrays: dict[str, np.ndarray], rows: np.ndarray, seat_pose: np.ndarray,
                      canonical_t_seat: np.ndarray) -> dict[str, np.ndarray]:
    """SMPL-X parameters of `rows` re-expressed in the canonical frame. `seat_pose` (K,4,4) is
    the seat part's [R_xyz|loc] in the pelvis frame; `canonical_t_seat` (K,4,4) where the prepared
    object puts CHAIRS's seat frame."""
    betas = arrays["human_betas"][rows].astype(np.float64)
    orient = Rotation.from_rotvec(arrays["human_orient"][rows].astype(np.float64)).as_matrix()
    transl = arrays["human_transl"][rows].astype(np.float64)
    with torch.no_grad():
        pelvis_rest = body.rest_joints(torch.as_tensor(betas, dtype=torch.float32))[:, 0].double().numpy()
    world_t_pelvis = np.zeros((len(rows), 4, 4))
    world_t_pelvis[:, :3, :3] = orient @ ROTATE_Y_PI
    world_t_pelvis[:, :3, 3] = pelvis_rest + transl
    world_t_pelvis[:, 3, 3] = 1.0
    world_t_seat = world_t_pelvis @ seat_pose
    canonical_t_world = canonical_t_seat @ np.linalg.inv(world_t_seat)
    r, t = canonical_t_world[:, :3, :3], canonical_t_world[:, :3, 3]
    new_orient = r @ orient
    new_transl = np.einsum("kij,kj->ki", r, pelvis_rest + transl) + t - pelvis_rest
    return {
        "transl": new_transl.astype(np.float32),
        "global_orient": Rotation.from_matrix(new_orient).as_rotvec().astype(np.float32),
        "body_pose": arrays["human_pose"][rows].astype(np.float32),
        "betas": betas.astype(np.float32),
    }


# ----------------------------------------------------------------------------- conversion
def _bad_rows(arrays: dict[str, np.ndarray], rows: np.ndarray, meta: ChairsObjectMeta) -> np.ndarray:
    human = np.concatenate([arrays[k][rows].reshape(len(rows), -1) for k in
                            ("human_betas", "human_pose", "human_orient", "human_transl")], 1)
    present = meta.present
    parts = np.concatenate([arrays["object_location"][rows][:, present].reshape(len(rows), -1),
                            arrays["object_rotation"][rows][:, present].reshape(len(rows), -1)], 1)
    return ~(np.all(np.isfinite(human), 1) & np.all(np.isfinite(parts), 1))


def part_centroids(meta: ChairsObjectMeta, meshes: dict[int, trimesh.Trimesh]) -> dict[int, np.ndarray]:
    """Each present part's vertex centroid in CHAIRS's object frame (what `object_axes` reads)."""
    return {p: np.asarray(meshes[p].vertices).mean(0) + meta.init_shift[p] for p in meta.present}


def visited_joint_values(arrays: dict[str, np.ndarray], rows: np.ndarray, meta: ChairsObjectMeta, object_id: int,
                         max_residual: float = 0.01) -> tuple[dict[int, np.ndarray], dict[tuple[int, str], np.ndarray]]:
    """(each present part's pose per row (R, 4, 4), the joint values the rows visit, keyed by
    (part, 'revolute'|'prismatic')): recovered from the part poses (`recover_joint_values`); a
    part that moves in ways its part_transform does not allow is an error."""
    poses = pose_matrices(arrays["object_rotation"][rows][:, meta.present].astype(np.float64),
                          arrays["object_location"][rows][:, meta.present].astype(np.float64))
    pose_of = {p: poses[:, i] for i, p in enumerate(meta.present)}
    values = {}
    for p in meta.present:
        if p == SEAT:
            continue
        parent = PARENT[p] if PARENT[p] in meta.present else SEAT
        rel = np.linalg.inv(pose_of[parent]) @ pose_of[p]
        theta, tau, residual = recover_joint_values(rel, meta.init_shift[p] - meta.init_shift[parent],
                                                    meta.part_transform[p])
        if residual.max() > max_residual:
            worst = int(residual.argmax())
            raise ChairsFormatError(f"object {object_id}: {PART_LIST[p]} moves in ways its part_transform does not "
                                    f"allow ({residual[worst] * 1000:.0f} mm off at row {int(rows[worst])})")
        values[(p, "revolute")], values[(p, "prismatic")] = theta, tau
    return pose_of, values


def chairs_object_folder(path: str | os.PathLike) -> tuple[Path, int] | None:
    """(AHOI_ROOT, object id) where `path` is one object's folder of a CHAIRS release
    (`AHOI_ROOT/Meshes_wt/<id>`), else None."""
    path = Path(path)
    if path.is_dir() and path.parent.name == "Meshes_wt" and path.name.isdigit():
        return path.parent.parent, int(path.name)
    return None


def load_chairs_object(path: str | os.PathLike, *, up_axis: str | None = None, front_axis: str | None = None,
                       max_residual: float = 0.01) -> ArticulatedObject:
    """One object of a CHAIRS release from its folder (`AHOI_ROOT/Meshes_wt/<id>`), as `data prepare
    chairs` builds it: its parts from `Metas/object_meta.pkl`, in canonical axes, with its joints'
    ranges the ones the release's `DATA_FOLDER` (beside AHOI_ROOT) visits; without it (or without
    rows of this object) the joints keep only their padding about 0, with a warning."""
    found = chairs_object_folder(path)
    if found is None:
        raise ChairsFormatError(f"{path}: not a CHAIRS object folder (AHOI_ROOT/Meshes_wt/<id>)")
    ahoi_root, object_id = found
    meta = read_object_meta(ahoi_root).get(object_id)
    if meta is None:
        raise ChairsFormatError(f"{path}: object {object_id} is not in {ahoi_root}/Metas/object_meta.pkl")
    if SEAT not in meta.present:
        raise ChairsFormatError(f"object {object_id}: object_meta.pkl has no seat (chair_seat init_shift is zero)")
    meshes = read_part_meshes(ahoi_root, object_id, meta.present)
    data_folder = ahoi_root.parent / "DATA_FOLDER"
    rows = np.zeros(0, dtype=np.int64)
    if data_folder.is_dir():
        arrays = read_samples(data_folder)
        rows = np.flatnonzero(arrays["object_id"].astype(np.int64) == object_id)
        rows = rows[~_bad_rows(arrays, rows, meta)]
    if len(rows):
        _, values = visited_joint_values(arrays, rows, meta, object_id, max_residual)
    else:
        warnings.warn(f"{path}: no rows of object {object_id} in {data_folder}: its joints' ranges are unknown, and "
                      f"each keeps only its padding about 0 ({math.degrees(REVOLUTE_PAD):.0f} deg, "
                      f"{PRISMATIC_PAD * 100:.0f} cm)", ChairsGenWarning)
        values = {(p, kind): np.zeros(1) for p in meta.present for kind in ("revolute", "prismatic")}
    obj = build_object(f"chairs_{object_id:03d}", meta, meshes, object_axes(part_centroids(meta, meshes), up_axis,
                                                                             front_axis), values)
    obj.source = str(path)
    return obj


def prepare_chairs(root: str | os.PathLike, out: str | os.PathLike, body: BodyModel, *, seed: int = 0,
                   skip_bad_rows: bool = False, up_axis: str | None = None, front_axis: str | None = None,
                   max_residual: float = 0.01, progress: Callable[[str], None] | None = None) -> dict:
    """Convert a CHAIRS release into a prepared dataset at `out`; returns the manifest."""
    release = locate_release(root)
    arrays = read_samples(release.data_folder)
    metas = read_object_meta(release.ahoi_root)
    try:
        object_ids = arrays["object_id"].astype(np.int64)
    except (TypeError, ValueError):
        raise ChairsFormatError(f"{release.data_folder}/object_id.npy: ids must be integers") from None
    unknown = sorted(set(object_ids.tolist()) - set(metas))
    if unknown:
        raise ChairsFormatError(f"object ids {unknown[:5]} are used by samples but missing from object_meta.pkl")
    names = {i: f"chairs_{i:03d}" for i in sorted(set(object_ids.tolist()))}
    splits = split_by_object(list(names.values()), seed)
    objects_dir = Path(out) / "objects"
    entries, shards = [], []
    skipped = 0
    for object_id, name in names.items():
        meta = metas[object_id]
        if SEAT not in meta.present:
            raise ChairsFormatError(f"object {object_id}: object_meta.pkl has no seat (chair_seat init_shift is zero)")
        rows = np.flatnonzero(object_ids == object_id)
        bad = _bad_rows(arrays, rows, meta)
        if bad.any():
            if not skip_bad_rows:
                raise ChairsFormatError(f"object {object_id}: {int(bad.sum())} rows with NaN/inf values (first: row "
                                        f"{int(rows[bad][0])}); use --skip-bad-rows to drop them")
            skipped += int(bad.sum())
            rows = rows[~bad]
            if not len(rows):
                continue
        meshes = read_part_meshes(release.ahoi_root, object_id, meta.present)
        pose_of, values = visited_joint_values(arrays, rows, meta, object_id, max_residual)
        axes = object_axes(part_centroids(meta, meshes), up_axis, front_axis)
        obj = build_object(name, meta, meshes, axes, values)
        if not (objects_dir / name / "object.urdf").exists():
            write_object(obj, objects_dir)
        obj = load_object(objects_dir / name)  # what users will load
        # joint values in the object's joint order (names are '<part>_<kind>')
        state = np.stack([values[(PART_LIST.index(j.rsplit("_", 1)[0]), j.rsplit("_", 1)[1])]
                          for j in obj.joint_names], 1) if obj.num_joints else np.zeros((len(rows), 0))
        state = torch.as_tensor(state, dtype=torch.float32)
        seat_link = obj.part_names.index(PART_LIST[SEAT])
        with torch.no_grad():
            canonical_t_seat_link = obj.part_transforms(state)[:, seat_link].double().numpy()
        # the seat link's coordinates are CHAIRS's seat-frame coordinates turned by `axes`
        canonical_t_seat = canonical_t_seat_link @ _rotation4(axes)
        shard = to_canonical_body(body, arrays, rows, pose_of[SEAT], canonical_t_seat)
        shard["joint_values"] = state.numpy()
        shard["program"] = np.array(["unlabeled"] * len(rows))
        if "img_name" in arrays:
            shard["source"] = np.array([str(s) for s in arrays["img_name"][rows]])
        shards.append(write_shard(out, name, splits[name], shard))
        entries.append(object_entry(obj, splits[name], ["unlabeled"]))
        if progress:
            progress(name)
    if not shards:
        raise ChairsFormatError(f"{root}: no usable samples")
    provenance = {"source": "CHAIRS (Jiang et al., ICCV 2023)", "root": str(Path(root).resolve()),
                  "rows": int(len(object_ids)), "skipped_rows": skipped, "body": body.name}
    return write_manifest(out, "chairs", entries, shards, body=body.name, seed=seed, provenance=provenance)

