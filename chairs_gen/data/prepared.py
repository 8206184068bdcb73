"""The prepared-dataset format, and a PyTorch dataset that reads it.

    DIR/manifest.json        format version, recipe, seed, body model, counts per split,
                             objects (id, family, split, articulated), shards, provenance
    DIR/objects/<id>/        object.urdf + meshes/ + object.json (as `objects generate` writes)
    DIR/shards/<id>.npz      one shard per object (or per object and split), no pickle: SMPL-X
                             keys (transl, global_orient, body_pose, betas, optional
                             left/right_hand_pose; axis-angle, canonical frame), joint_values (K, J),
                             program (K,) unicode (the interaction), optional source (K,) unicode

A sample is the design's dict: object surface `points`/`normals`/`part_labels` at the sample's
articulation state, padded `joint_values`/`joint_mask`/`joint_types`, the `body` parameters (a
dict of tensors with the BodyParams fields), and provenance (`object_id`, `dataset`, `interaction`).
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset, default_collate

from chairs_gen.body.params import BodyParams
from chairs_gen.errors import ChairsGenError
from chairs_gen import __version__
from chairs_gen.files import load_npz, read_versioned_json, save_npz, write_json
from chairs_gen.objects import load_object

FORMAT_VERSION = 1
SPLITS = ("train", "val", "test")
MAX_JOINTS = 12  # padding width: CHAIRS objects have up to 6 moving parts with 2 joints each


def split_by_object(object_ids: list[str], seed: int, fractions=(0.7, 0.1)) -> dict[str, str]:
    """A seeded 70/10/20 train/val/test split by object (as the CHAIRS paper splits)."""
    order = np.random.default_rng(seed).permutation(len(object_ids))
    n_train, n_val = round(fractions[0] * len(object_ids)), round(fractions[1] * len(object_ids))
    return {object_ids[i]: "train" if r < n_train else "val" if r < n_train + n_val else "test"
            for r, i in enumerate(order)}


def object_entry(obj, split: str, programs: list[str]) -> dict:
    """The manifest's record of one object."""
    return {"id": obj.name, "family": obj.family, "split": split, "articulated": obj.num_joints > 0,
            "joints": obj.joint_names, "programs": sorted(programs)}


def shard_path(directory: str | os.PathLike, shard_id: str) -> Path:
    """Where a prepared dataset keeps one shard: `DIR/shards/<id>.npz`."""
    return Path(directory) / "shards" / f"{shard_id}.npz"


def write_shard(directory: str | os.PathLike, shard_id: str, split: str, arrays: dict[str, np.ndarray]) -> dict:
    """Write `shards/<shard_id>.npz` atomically (the id is the object's, or, where an object has one
    shard per split, that shard's); returns the manifest's shard record."""
    if len(arrays["joint_values"]) > 0 and arrays["joint_values"].shape[1] > MAX_JOINTS:
        raise ChairsGenError(f"{shard_id}: {arrays['joint_values'].shape[1]} joints; at most {MAX_JOINTS} are supported")
    save_npz(shard_path(directory, shard_id), **arrays)
    return shard_entry(shard_id, split, len(arrays["transl"]))


def shard_entry(object_id: str, split: str, count: int) -> dict:
    """The manifest's record of one shard; its "file" is relative to the dataset folder, "/"-separated."""
    return {"file": shard_path("", object_id).as_posix(), "object_id": object_id, "split": split, "count": count}


def write_manifest(directory: str | os.PathLike, dataset: str, objects: list[dict], shards: list[dict], *,
                   body: str, seed: int, provenance: dict, **fields) -> dict:
    """Write `manifest.json` (last, so a folder with a manifest is complete); returns it."""
    counts = {s: sum(x["count"] for x in shards if x["split"] == s) for s in SPLITS}
    manifest = {"format_version": FORMAT_VERSION, "recipe": dataset, "seed": seed, "body": body, **fields,
                "counts": counts, "objects": objects, "shards": shards,
                "provenance": {"generator": f"chairs_gen {__version__}", **provenance}}
    write_json(Path(directory) / "manifest.json", manifest)
    return manifest


def read_manifest(directory: str | os.PathLike) -> dict:
    return read_versioned_json(Path(directory) / "manifest.json", FORMAT_VERSION,
                               f"{directory}: not a prepared dataset (no manifest.json)",
                               required=("body", "counts", "objects", "shards"))


class PreparedDataset(Dataset):
    """Samples of one split of a prepared dataset (objects loaded once, surface points sampled
    once per object in part frames and moved to each sample's state)."""

    def __init__(self, directory: str | os.PathLike, split: str = "train", num_points: int = 2048, seed: int = 0,
                 tokenizer=None, surface_cache_size: int = 4096):
        if split not in SPLITS:
            raise ChairsGenError(f"unknown split {split!r}; choose one of {', '.join(SPLITS)}")
        self.directory = Path(directory)
        self.manifest = read_manifest(directory)
        self.split, self.num_points, self.seed = split, num_points, seed
        self.tokenizer = tokenizer  # a fitted BodyTokenizer adds `tokens` to every sample
        # surface points per (object, state): many samples share a state (rigid objects, repeats)
        self.surface = lru_cache(maxsize=surface_cache_size)(self._surface)
        self.rows: list[tuple[str, int]] = []
        self.shards: dict[str, dict[str, np.ndarray]] = {}
        for shard in self.manifest["shards"]:
            if shard["split"] != split:
                continue
            data = load_npz(self.directory / shard["file"])
            self.shards[shard["object_id"]] = data
            self.rows += [(shard["object_id"], i) for i in range(len(data["transl"]))]

    def __len__(self) -> int:
        return len(self.rows)

    def indices_by_object(self) -> dict[str, list[int]]:
        """The split's sample indices grouped by object id, in row order."""
        groups: dict[str, list[int]] = {}
        for index, (object_id, _) in enumerate(self.rows):
            groups.setdefault(object_id, []).append(index)
        return groups

    def joint_values(self, index: int) -> torch.Tensor:
        """The articulation state of sample `index` ((J,) as stored), without building the sample."""
        object_id, row = self.rows[index]
        return torch.as_tensor(self.shards[object_id]["joint_values"][row], dtype=torch.float32)

    @lru_cache(maxsize=None)
    def object(self, object_id: str):
        return load_object(self.directory / "objects" / object_id)

    def _surface(self, object_id: str, state: tuple[float, ...]):
        surface = self.object(object_id).surface_points(torch.tensor(state), self.num_points, seed=self.seed)
        return surface.points[0], surface.normals[0], surface.labels

    def body_params(self) -> BodyParams:
        """Every sample's body, in row order (for fitting the tokenizer's statistics)."""
        keys = ("transl", "global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "betas")
        arrays = {k: [] for k in keys}
        for object_id, row in self.rows:
            data = self.shards[object_id]
            for k in keys:
                arrays[k].append(data[k][row] if k in data else np.zeros(45 if "hand" in k else 3, np.float32))
        stacked = {k: np.stack(v) for k, v in arrays.items()}
        return BodyParams.from_axis_angle(stacked["transl"], stacked["global_orient"], stacked["body_pose"],
                                          stacked["left_hand_pose"], stacked["right_hand_pose"], betas=stacked["betas"])

    def __getitem__(self, index: int) -> dict:
        object_id, row = self.rows[index]
        data = self.shards[object_id]
        obj = self.object(object_id)
        state = self.joint_values(index)
        points, normals, labels = self.surface(object_id, tuple(data["joint_values"][row].tolist()))
        j = obj.num_joints
        joint_values = torch.zeros(MAX_JOINTS)
        joint_values[:j] = state
        joint_types = torch.zeros(MAX_JOINTS, dtype=torch.long)
        joint_types[:j] = obj.joint_type_codes
        one = lambda key: data[key][row:row + 1] if key in data else None
        body = BodyParams.from_axis_angle(one("transl"), one("global_orient"), one("body_pose"),
                                          one("left_hand_pose"), one("right_hand_pose"), betas=one("betas"))
        sample = {
            "points": points,
            "normals": normals,
            "part_labels": labels,
            "joint_values": joint_values,
            "joint_mask": torch.arange(MAX_JOINTS) < j,
            "joint_types": joint_types,
            "body": {name: getattr(body, name)[0] for name in ("transl", "global_orient", "body_pose",
                                                              "left_hand_pose", "right_hand_pose", "betas")},
            "object_id": object_id,
            "dataset": self.manifest["recipe"],
            "interaction": str(data["program"][row]),
        }
        if self.tokenizer is not None:
            sample["tokens"] = self.tokenizer.encode(body)[0]
        return sample


def collate_samples(samples: list[dict]) -> dict:
    """The default collate: tensors stacked (the `body` dict field by field), strings as lists."""
    return default_collate(samples)
