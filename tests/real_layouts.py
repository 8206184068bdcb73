"""Tiny datasets written in the exact on-disk layouts of the CHAIRS and COUCH releases, with the
truth they were made from, so the converters can be checked against it."""

from __future__ import annotations

import pickle
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

PART_LIST = ("chair_head", "chair_back", "chair_arm_left", "chair_arm_right", "chair_seat", "chair_base", "footrest")
SEAT_HALF_THICKNESS = 0.03
PELVIS_ABOVE_SEAT = 0.10


def _matrix(rotation=np.eye(3), translation=(0, 0, 0)) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = translation
    return m


@dataclass
class ChairsTruth:
    """What the fixture was made from: per object id, the back recline and lift of each row."""

    recline: dict[int, np.ndarray] = field(default_factory=dict)
    lift: dict[int, np.ndarray] = field(default_factory=dict)
    seat_height_rest: float = 0.45  # seat centre above the floor at lift 0
    rows: dict[int, np.ndarray] = field(default_factory=dict)


def _box(extents, centre) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=extents, transform=_matrix(translation=centre))


def write_chairs_release(root: Path, body_rest_pelvis, seed: int = 0, meta_style: str = "official") -> ChairsTruth:
    """A CHAIRS release with two objects in CHAIRS's object axes taken as Y up, facing -Z (so the
    converter must find a genuine rotation), in the DATA_FOLDER/AHOI_ROOT layout.

    Object 7: seat (root), back reclining about the part x axis at its bottom edge, base sliding
    along y (the lift), a fixed left armrest. Object 12: rigid seat + back + base. Each row seats a
    person 10 cm above the seat top, upright and facing the front, in a random world frame.
    `body_rest_pelvis(betas) -> (K,3)` is the body model's rest pelvis joint (SMPL-X J0)."""
    rng = np.random.default_rng(seed)
    ahoi, data = root / "AHOI_ROOT", root / "DATA_FOLDER"
    shift = {  # init_shift: part-frame origins in the object frame
        7: {4: (0, 0.45, 0), 1: (0, 0.48, 0.22), 5: (0, 0.21, 0), 2: (-0.25, 0.6, 0)},
        12: {4: (0, 0.45, 0), 1: (0, 0.48, 0.22), 5: (0, 0.21, 0)},
    }
    meshes = {  # part-local meshes
        4: _box((0.45, 2 * SEAT_HALF_THICKNESS, 0.45), (0, 0, 0)),
        1: _box((0.45, 0.5, 0.05), (0, 0.25, 0)),  # bottom edge at the part origin (the pivot)
        5: _box((0.4, 0.42, 0.4), (0, 0, 0)),
        2: _box((0.05, 0.2, 0.4), (0, 0, 0)),
    }
    transforms = {7: {1: (1, 0, 0, 0, 0), 5: (0, 2, 0, 0, 0)}, 12: {}}
    meta = {}
    for object_id, parts in shift.items():
        init_shift, part_transform = np.zeros((7, 3)), np.zeros((7, 5))
        for p, s in parts.items():
            init_shift[p] = s
            mesh_path = ahoi / "Meshes_wt" / str(object_id) / f"{PART_LIST[p]}.obj"
            mesh_path.parent.mkdir(parents=True, exist_ok=True)
            meshes[p].export(mesh_path)
        for p, row in transforms[object_id].items():
            part_transform[p] = row
        if meta_style == "official":
            meta[object_id] = {"init_shift": init_shift, "part_transform": part_transform}
        else:  # the third-party indexing: str ids, init_shift by part name
            meta[str(object_id)] = {"init_shift": {PART_LIST[p]: init_shift[p] for p in parts},
                                    "part_transform": part_transform}
    (ahoi / "Metas").mkdir(parents=True, exist_ok=True)
    with open(ahoi / "Metas" / "object_meta.pkl", "wb") as f:
        pickle.dump(meta, f)

    truth = ChairsTruth()
    columns = {k: [] for k in ("human_betas", "human_pose", "human_orient", "human_transl", "object_id",
                               "object_location", "object_rotation", "object_root_location",
                               "object_root_rotation", "img_name")}
    body_in_seat = np.diag([-1.0, 1.0, -1.0])  # SMPL-X faces +Z; the chair's front is -Z
    row = 0
    for object_id, count in ((7, 6), (12, 3)):
        recline = rng.uniform(0.0, 0.5, count) if object_id == 7 else np.zeros(count)
        lift = rng.uniform(-0.08, 0.0, count) if object_id == 7 else np.zeros(count)
        truth.recline[object_id], truth.lift[object_id] = recline, lift
        truth.rows[object_id] = np.arange(row, row + count)
        row += count
        for i in range(count):
            betas = rng.normal(size=10)
            world_t_seat = _matrix(Rotation.random(random_state=rng).as_matrix(), rng.uniform(-2, 2, 3))
            orient = world_t_seat[:3, :3] @ body_in_seat
            pelvis = world_t_seat[:3, :3] @ np.array([0, SEAT_HALF_THICKNESS + PELVIS_ABOVE_SEAT, 0]) + world_t_seat[:3, 3]
            pelvis_rest = np.asarray(body_rest_pelvis(betas[None]))[0]
            world_t_pelvis = _matrix(orient @ np.diag([-1.0, 1.0, -1.0]), pelvis)  # P = [R|J0] Ry(pi)
            pelvis_t_seat = np.linalg.inv(world_t_pelvis) @ world_t_seat
            location, rotation = np.full((7, 3), np.nan), np.full((7, 3), np.nan)
            for p, s in shift[object_id].items():
                seat_t_part = _matrix(translation=np.subtract(s, shift[object_id][4]))
                if object_id == 7 and p == 1:
                    seat_t_part = seat_t_part @ _matrix(Rotation.from_rotvec([recline[i], 0, 0]).as_matrix())
                if object_id == 7 and p == 5:
                    seat_t_part = _matrix(translation=(0, lift[i], 0)) @ seat_t_part
                pose = pelvis_t_seat @ seat_t_part
                location[p] = pose[:3, 3]
                rotation[p] = Rotation.from_matrix(pose[:3, :3]).as_euler("xyz")
            root = pelvis_t_seat @ _matrix(translation=-np.asarray(shift[object_id][4]))
            columns["human_betas"].append(betas)
            columns["human_pose"].append(rng.normal(scale=0.2, size=63))
            columns["human_orient"].append(Rotation.from_matrix(orient).as_rotvec())
            columns["human_transl"].append(pelvis - pelvis_rest)
            columns["object_id"].append(object_id)
            columns["object_location"].append(location)
            columns["object_rotation"].append(rotation)
            columns["object_root_location"].append(root[:3, 3])
            columns["object_root_rotation"].append(Rotation.from_matrix(root[:3, :3]).as_euler("xyz"))
            columns["img_name"].append(f"{row:04d}/1/rgb_{row:04d}_1_{5 * i:04d}.jpg")
    data.mkdir(parents=True, exist_ok=True)
    for name, values in columns.items():
        if name == "img_name":
            np.save(data / f"{name}.npy", np.array(values, dtype=object), allow_pickle=True)
        elif name == "object_id":
            np.save(data / f"{name}.npy", np.array(values, dtype=np.int64))
        else:
            np.save(data / f"{name}.npy", np.array(values, dtype=np.float64))
    return truth


@dataclass
class CouchTruth:
    seat_top: float  # seat top above the floor (the scan's lowest point)
    seat_depth: float
    pelvis_above_seat: float
    frames: dict[str, int]  # sequence -> frames kept at the stride used


def _couch_chair_scan(front_yaw: float, origin) -> trimesh.Trimesh:
    """A chair scan in a Y-up frame facing `front_yaw` (about +Y, from +Z), off-centre at `origin`:
    seat 0.5 deep and 0.5 wide with its top at 0.45, a back behind it, legs under it."""
    parts = [_box((0.5, 0.05, 0.5), (0, 0.425, 0)),  # seat (x wide, z deep; faces +Z here)
             _box((0.5, 0.5, 0.05), (0, 0.7, -0.275))]  # back, behind (-Z)
    parts += [_box((0.04, 0.4, 0.04), (sx * 0.22, 0.2, sz * 0.22)) for sx in (-1, 1) for sz in (-1, 1)]
    mesh = trimesh.util.concatenate(parts)
    mesh.apply_transform(_matrix(Rotation.from_rotvec([0, front_yaw, 0]).as_matrix(), origin))
    return mesh


def write_couch_release(root: Path, body_rest_pelvis, seed: int = 0, stride: int = 2) -> CouchTruth:
    """A COUCH release: scans `objects/chairblack.ply` (chair1, by the official alias) and
    `objects/sofa.ply`, `betas/<subject>.pkl`, MoCap npz files (SMPL-H 156 and SMPL 72 poses; a
    mirrored `_m` copy that must be skipped), the scan alignment as JSON, and split.json. Every
    frame seats the subject 10 cm above the seat, upright, facing the chair's front (+-10 degrees,
    symmetric, so the mean is exactly the front)."""
    rng = np.random.default_rng(seed)
    front_yaw, origin = 1.1, np.array([0.3, 0.0, -0.2])
    scan = _couch_chair_scan(front_yaw, origin)
    centre = 0.5 * (scan.vertices.max(0) + scan.vertices.min(0))
    (root / "objects").mkdir(parents=True, exist_ok=True)
    scan.export(root / "objects" / "chairblack.ply")
    scan.export(root / "objects" / "sofa.ply")
    (root / "betas").mkdir()
    for subject in ("subject1", "subject2"):
        with open(root / "betas" / f"{subject}.pkl", "wb") as f:
            pickle.dump({"beta": rng.normal(size=10).astype(np.float32)}, f)
    alignment, frames = {}, {}
    sequences = [("session1_subject1_chair1_sit01", 156, "json"), ("session2_subject2_sofa_lie02", 72, "npz"),
                 ("session1_subject1_chair1_sit01_m", 156, "json")]
    for name, width, where in sequences:
        session, subject, chair = name.split("_")[:3]
        count = 8
        yaw_noise = np.where((np.arange(count) // stride) % 2, 0.17, -0.17)  # symmetric in the kept frames
        root_scan = Rotation.from_rotvec(np.outer(front_yaw + yaw_noise, [0, 1, 0])).as_matrix()
        pelvis_scan = np.tile(Rotation.from_rotvec([0, front_yaw, 0]).apply([0, 0.45 + PELVIS_ABOVE_SEAT, 0]) + origin,
                              (count, 1))
        chair_to_mocap = Rotation.from_rotvec([0, rng.uniform(-3, 3), 0]).as_matrix()  # MoCap is Y up too
        t = rng.uniform(-1, 1, 3)
        angle = Rotation.random(random_state=rng).as_rotvec() * 0.3
        r_chair = chair_to_mocap @ Rotation.from_rotvec(angle).as_matrix()
        root_mocap = r_chair @ root_scan
        trans = (pelvis_scan - centre) @ r_chair.T + t
        pose = rng.normal(scale=0.1, size=(count, width))
        pose[:, :3] = Rotation.from_matrix(root_mocap).as_rotvec()
        arrays = {"pose": pose, "trans": trans, "R": np.repeat(chair_to_mocap[None], count, 0), "t": t}
        if where == "npz":
            arrays["angle"] = angle
        elif not name.endswith("_m"):  # the mirrored copy shares the capture's alignment key
            alignment.setdefault(session, {}).setdefault(subject, {})[chair] = {"angle": angle.tolist(),
                                                                              "trans": [0.0, 0.7, 2.3]}
        folder = root / "mocap" / f"{subject}_npz"
        folder.mkdir(parents=True, exist_ok=True)
        np.savez(folder / f"{name}_full.npz", **arrays)
        frames[name] = len(range(0, count, stride))
    (root / "alignment.json").write_text(__import__("json").dumps(alignment))
    (root / "split.json").write_text(__import__("json").dumps({"train": ["session1_subject1_chair1_sit01"],
                                                               "test": ["session2_subject2_sofa_lie02"]}))
    del body_rest_pelvis  # COUCH stores the pelvis position itself; the converter needs the body, the truth not
    return CouchTruth(seat_top=0.45, seat_depth=0.5, pelvis_above_seat=PELVIS_ABOVE_SEAT, frames=frames)
