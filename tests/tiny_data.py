"""A tiny prepared dataset written directly in the prepared format (objects from the procedural
library, plausible-looking random seated bodies): for training tests, in a second."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from chairs_gen.data.prepared import object_entry, split_by_object, write_manifest, write_shard
from chairs_gen.objects.procedural import generate_object, write_object

TINY_OBJECTS = (("office_chair", 0, 2), ("stool", 0, 5), ("dining_chair", 0, 0), ("armchair", 0, 1))


def write_tiny_dataset(out: Path, per_object: int = 24, seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    objects = [generate_object(f, s, i) for f, s, i in TINY_OBJECTS]
    splits = split_by_object([o.name for o in objects], seed=1)
    splits[objects[0].name] = splits[objects[1].name] = "train"  # two train objects, one articulated
    entries, shards = [], []
    programs = np.array(["sit_upright", "lean_back"])
    for obj in objects:
        write_object(obj, out / "objects")
        low, high = obj.lower.numpy(), obj.upper.numpy()
        arrays = {
            "transl": rng.normal([0, 0, 0.5], 0.05, (per_object, 3)).astype(np.float32),
            "global_orient": np.tile([1.2092, 1.2092, 1.2092], (per_object, 1)).astype(np.float32)
            + rng.normal(0, 0.05, (per_object, 3)).astype(np.float32),
            "body_pose": rng.normal(0, 0.2, (per_object, 63)).astype(np.float32),
            "betas": rng.normal(0, 1, (per_object, 10)).astype(np.float32),
            "joint_values": (low + (high - low) * rng.random((per_object, obj.num_joints))).astype(np.float32),
            "program": programs[rng.integers(0, 2, per_object)],
        }
        shards.append(write_shard(out, obj.name, splits[obj.name], arrays))
        entries.append(object_entry(obj, splits[obj.name], sorted(set(arrays["program"].tolist()))))
    write_manifest(out, "tiny", entries, shards, body="open", seed=seed, provenance={"test": True})
    return out
