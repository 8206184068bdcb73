"""The COUCH release (Zhang et al., ECCV 2022) read in its layout and converted to the prepared
format. `docs/real_data_layouts.md` records what the official code says about each file.

    <root>/objects/<chair>.ply                      chair scans (Y up); chair1|chair2|chair3|sofa
                                                    (the official aliases chairblack, chairwood too)
    <root>/**/<session>_<subject>_<chair>_<action><nn>[_<tag>]_full.npz   MoCap: pose (T,156) SMPL-H
                                                    axis-angle (or (T,72) SMPL), trans (T,3), R, t
    <root>/betas/<subject>.pkl                      {'beta': (10,)}
    <root>/split.json                               optional: {"train": [seq...], "test": [seq...]}

plus the per-capture scan alignment (`angle`, axis-angle of scan -> chair frame) that the official
code keeps in `visualize_utils.py` as `all_objects_static_params[session][subject][chair]`: given
with `--alignment` as that Python file (read with `ast`, never executed) or as JSON of the same
nesting, or stored in the npz as `angle`.

Conversion: the scan is centred on its bounding-box centre (as the official code does); a body
point maps into the MoCap frame by `v = R_chair (v_scan - centre) + t_chair`, `R_chair = R[0]
Rodrigues(angle)`, `t_chair = t[0]`, so the bodies are moved into the scan's frame. Then
everything is turned Y up -> Z up, and about the vertical so the subjects' mean facing direction
is +X (over the frames where they sit: `seated_heading`), and put on the floor with the origin under the seat's centre (`mesh.seat_centring`, the
canonical frame's rule; the back leaves the footprint's centre behind it). SMPL-H's 21 body joints and 2 x 15 hand joints are SMPL-X's; its
`trans` is the pelvis position (the official layer centres on joint 0), so SMPL-X's `transl` is
the pelvis minus the body model's rest pelvis for the subject's betas.
"""

from __future__ import annotations

import ast
import json
import math
import os
import re
import warnings
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import trimesh
from scipy.spatial.transform import Rotation

from chairs_gen.body.model import BodyModel
from chairs_gen.data.prepared import object_entry, write_manifest, write_shard
from chairs_gen.errors import ChairsGenError, ChairsGenWarning
from chairs_gen.files import UnsafePickleError, load_restricted_pickle
from chairs_gen.objects.articulated import ArticulatedObject, Part
from chairs_gen.objects.mesh import seat_centring
from chairs_gen.objects.procedural import write_object

SEQUENCE = re.compile(r"^(?P<session>session\d+)_(?P<subject>subject\d+)_(?P<chair>chair\d|sofa)_(?P<action>[a-z]+)\d*(?P<rest>.*)$")
SCAN_ALIASES = {"chair1": ("chair1", "chairblack"), "chair2": ("chair2", "chairwood"), "chair3": ("chair3",),
                "sofa": ("sofa",)}
Y_UP_TO_Z_UP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # scan (x, y up, z) -> (z, x, y)


class CouchFormatError(ChairsGenError):
    """The COUCH folder does not have the release's layout or content."""


def _sequence_name(path: Path) -> str:
    return path.name.removesuffix(".npz").removesuffix("_full")


def find_sequences(root: Path) -> list[Path]:
    """MoCap npz files named by the COUCH convention; mirrored copies (`_m`) are skipped."""
    found = []
    for path in sorted(root.rglob("*.npz")):
        match = SEQUENCE.match(_sequence_name(path))
        if match and not re.search(r"(^|_)m($|_)", match["rest"].strip("_")):
            found.append(path)
    return found


def read_alignment(path: Path | None) -> dict:
    """{session: {subject: {chair: {'angle': [3 floats]}}}} from JSON or the official Python file."""
    if path is None:
        return {}
    if not path.is_file():
        raise CouchFormatError(f"{path}: no such alignment file")
    if path.suffix == ".json":
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise CouchFormatError(f"{path}: malformed JSON ({exc})") from None
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "all_objects_static_params" for t in node.targets):
            return _literal(node.value, path)
    raise CouchFormatError(f"{path}: no all_objects_static_params assignment")


def _literal(node: ast.AST, path: Path):
    """Literals, dicts and lists, and `np.array([...], dtype=...)` calls (as plain lists)."""
    if isinstance(node, ast.Dict):
        return {_literal(k, path): _literal(v, path) for k, v in zip(node.keys, node.values)}
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_literal(e, path) for e in node.elts]
    if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "array" and node.args:
        return _literal(node.args[0], path)
    try:
        return ast.literal_eval(node)
    except ValueError:
        raise CouchFormatError(f"{path}: line {node.lineno}: not a literal") from None


def _scan_path(root: Path, chair: str) -> Path:
    for name in SCAN_ALIASES[chair]:
        path = root / "objects" / f"{name}.ply"
        if path.exists():
            return path
    raise CouchFormatError(f"{root}/objects: no scan for {chair} (looked for {', '.join(n + '.ply' for n in SCAN_ALIASES[chair])})")


def _betas(root: Path, subject: str) -> np.ndarray:
    path = root / "betas" / f"{subject}.pkl"
    if not path.exists():
        raise CouchFormatError(f"{root}: missing betas/{subject}.pkl")
    try:
        data = load_restricted_pickle(path)
    except UnsafePickleError as exc:
        raise CouchFormatError(f"{path}: {exc}") from None
    if not isinstance(data, dict) or "beta" not in data:
        raise CouchFormatError(f"{path}: expected a dict with key 'beta'")
    beta = np.asarray(data["beta"], dtype=np.float64).reshape(-1)
    if beta.size < 10 or not np.all(np.isfinite(beta)):
        raise CouchFormatError(f"{path}: 'beta' must hold at least 10 finite values")
    return beta[:10]


def _read_sequence(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except ValueError as exc:  # object arrays would need pickle: refused
        raise CouchFormatError(f"{path}: unreadable without unpickling ({exc})") from None
    for key in ("pose", "trans", "R", "t"):
        if key not in arrays:
            raise CouchFormatError(f"{path}: missing '{key}'")
    pose, trans = arrays["pose"], arrays["trans"]
    if pose.ndim != 2 or pose.shape[1] not in (72, 156):
        raise CouchFormatError(f"{path}: pose has shape {pose.shape}, expected (T,156) or (T,72)")
    if trans.shape != (len(pose), 3):
        raise CouchFormatError(f"{path}: trans has shape {trans.shape}, expected ({len(pose)}, 3)")
    arrays["R"] = np.asarray(arrays["R"], dtype=np.float64).reshape(-1, 3, 3)[0]
    arrays["t"] = np.asarray(arrays["t"], dtype=np.float64).reshape(-1, 3)[0]
    if not all(np.all(np.isfinite(arrays[k])) for k in ("pose", "trans", "R", "t")):
        raise CouchFormatError(f"{path}: non-finite values")
    return arrays


def _heading(rotation: np.ndarray) -> np.ndarray:
    """Yaw (K,) of SMPL's facing direction (+Z of the root) in a Y-up frame, about +Y from +Z."""
    forward = rotation[:, :, 2]
    return np.arctan2(forward[:, 0], forward[:, 2])


SEATED_WITHIN = 0.15  # m: frames whose pelvis is this near the lowest of a chair's frames are seated


def seated_heading(root: np.ndarray, pelvis_height: np.ndarray) -> float:
    """The mean facing direction (yaw about +Y, from +Z) of the subjects seated on a chair: over
    the frames whose pelvis is within SEATED_WITHIN of the lowest (a subject walking up to the
    chair faces it, the opposite way, and would pull a mean over every frame off the seat's front).
    `root` (K, 3, 3) root rotations, `pelvis_height` (K,), Y-up scan frame."""
    seated = pelvis_height <= pelvis_height.min() + SEATED_WITHIN
    heading = _heading(root[seated])
    return math.atan2(np.sin(heading).mean(), np.cos(heading).mean())


def prepare_couch(root: str | os.PathLike, out: str | os.PathLike, body: BodyModel, *, alignment: str | None = None,
                  stride: int = 5, seed: int = 0, progress: Callable[[str], None] | None = None) -> dict:
    """Convert a COUCH release into a prepared dataset at `out`; returns the manifest."""
    root = Path(root)
    if not (root / "objects").is_dir():
        raise CouchFormatError(f"{root}: not a COUCH release (no objects/ folder)")
    sequences = find_sequences(root)
    if not sequences:
        raise CouchFormatError(f"{root}: no MoCap sequences (<session>_<subject>_<chair>_<action>NN*.npz)")
    aligned = read_alignment(Path(alignment) if alignment else None)
    split_of = {}
    if (root / "split.json").exists():
        try:
            for split, names in json.loads((root / "split.json").read_text()).items():
                split_of.update({n: split for n in names})
        except (json.JSONDecodeError, AttributeError, TypeError) as exc:
            raise CouchFormatError(f"{root}/split.json: expected {{split: [sequence names]}} ({exc})") from None
    # per chair: bodies in the centred scan frame (pelvis, root rotation, rest of the pose)
    per_chair: dict[str, dict[str, list]] = {}
    for path in sequences:
        name = _sequence_name(path)
        parts = SEQUENCE.match(name)
        arrays = _read_sequence(path)
        if "angle" in arrays:
            angle = np.asarray(arrays["angle"], dtype=np.float64).reshape(3)
        else:
            try:
                angle = np.asarray(aligned[parts["session"]][parts["subject"]][parts["chair"]]["angle"], dtype=np.float64)
            except (KeyError, TypeError):
                raise CouchFormatError(f"{path.name}: no scan alignment for {parts['session']}/{parts['subject']}/"
                                       f"{parts['chair']}; give --alignment (see datasets/couch/README.md)") from None
        chair_rotation = arrays["R"] @ Rotation.from_rotvec(angle).as_matrix()
        frames = np.arange(0, len(arrays["pose"]), stride)
        pose = arrays["pose"][frames].astype(np.float64)
        root_rotation = chair_rotation.T @ Rotation.from_rotvec(pose[:, :3]).as_matrix()
        pelvis = (arrays["trans"][frames] - arrays["t"]) @ chair_rotation  # = R^T (x - t), row-wise
        entry = per_chair.setdefault(parts["chair"], {k: [] for k in ("pelvis", "root", "pose", "betas", "action",
                                                                      "source", "split")})
        entry["pelvis"].append(pelvis)
        entry["root"].append(root_rotation)
        entry["pose"].append(pose)
        entry["betas"].append(np.repeat(_betas(root, parts["subject"])[None], len(frames), 0))
        entry["action"] += [parts["action"]] * len(frames)
        entry["source"] += [f"{name}:{i}" for i in frames]
        entry["split"] += [split_of.get(name, "train")] * len(frames)
    objects_dir = Path(out) / "objects"
    entries, shards = [], []
    for chair in sorted(per_chair):
        data = {k: np.concatenate(v) if k in ("pelvis", "root", "pose", "betas") else np.array(v)
                for k, v in per_chair[chair].items()}
        scan = trimesh.load(_scan_path(root, chair), force="mesh", process=False)
        centre = 0.5 * (scan.vertices.max(0) + scan.vertices.min(0))
        # turn Y up -> Z up, then about the vertical so that the seated subjects face +X
        mean_heading = seated_heading(data["root"], data["pelvis"][:, 1])
        yaw = Rotation.from_rotvec([0.0, -mean_heading, 0.0]).as_matrix()
        to_canonical = Y_UP_TO_Z_UP @ yaw
        vertices = (np.asarray(scan.vertices) - centre) @ to_canonical.T
        low, high = vertices.min(0), vertices.max(0)
        offset = np.array([-(low[0] + high[0]) / 2, -(low[1] + high[1]) / 2, -low[2]])
        # the canonical origin is under the seat's centre (where the back leaves the footprint's
        # centre off it); the scan and its bodies move together
        offset += seat_centring([trimesh.Trimesh(vertices + offset, scan.faces, process=False)], np.eye(4)[None])[:3, 3]
        name = f"couch_{chair}"
        obj = ArticulatedObject(name, [name], [Part(name, "other", trimesh.Trimesh(vertices + offset, scan.faces,
                                                                                   process=False))], [],
                                family="couch", metadata={"object_id": name, "family": "couch", "dataset": "couch"})
        write_object(obj, objects_dir)
        betas = data["betas"]
        with torch.no_grad():
            pelvis_rest = body.rest_joints(torch.as_tensor(betas, dtype=torch.float32))[:, 0].double().numpy()
        pelvis = data["pelvis"] @ to_canonical.T + offset
        pose = data["pose"]
        hands = pose[:, 66:156] if pose.shape[1] == 156 else np.zeros((len(pose), 90))
        if pose.shape[1] == 72:
            warnings.warn(f"{chair}: SMPL poses without hands; hands are flat", ChairsGenWarning, stacklevel=2)
        arrays = {
            "transl": (pelvis - pelvis_rest).astype(np.float32),
            "global_orient": Rotation.from_matrix(to_canonical @ data["root"]).as_rotvec().astype(np.float32),
            "body_pose": pose[:, 3:66].astype(np.float32),
            "left_hand_pose": hands[:, :45].astype(np.float32),
            "right_hand_pose": hands[:, 45:].astype(np.float32),
            "betas": betas.astype(np.float32),
            "joint_values": np.zeros((len(pose), 0), dtype=np.float32),
            "program": data["action"],
            "source": data["source"],
        }
        splits = sorted(set(data["split"].tolist()))
        for split in splits:  # one shard per (object, split): COUCH splits by sequence
            rows = data["split"] == split
            shard_id = name if len(splits) == 1 else f"{name}_{split}"
            shard = write_shard(out, shard_id, split, {k: v[rows] for k, v in arrays.items()})
            shards.append({**shard, "object_id": name})
        entries.append(object_entry(obj, splits[0] if len(splits) == 1 else "+".join(splits),
                                    sorted(set(data["action"].tolist()))))
        if progress:
            progress(name)
    provenance = {"source": "COUCH (Zhang et al., ECCV 2022)", "root": str(root.resolve()), "stride": stride,
                  "sequences": len(sequences), "body": body.name}
    return write_manifest(out, "couch", entries, shards, body=body.name, seed=seed, provenance=provenance)
