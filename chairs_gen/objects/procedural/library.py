"""The procedural library: deterministic generation by seed, and writing objects to disk."""

from __future__ import annotations

import itertools
import os
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from chairs_gen.errors import ChairsGenError
from chairs_gen.files import atomic_directory, write_json
from chairs_gen.objects.articulated import ArticulatedObject
from chairs_gen.objects.load import OBJECT_METADATA, OBJECT_URDF
from chairs_gen.objects.procedural.builder import ObjectBuilder
from chairs_gen.objects.procedural.families import FAMILIES
from chairs_gen.objects.urdf import write_urdf

FORMAT_VERSION = 1


def generate_object(family: str, seed: int, index: int = 0) -> ArticulatedObject:
    """One object of `family`; the same (family, seed, index) always gives the same object."""
    if family not in FAMILIES:
        raise ChairsGenError(f"unknown family {family!r}; families: {', '.join(FAMILIES)}")
    builder = ObjectBuilder(f"{family}_{seed}_{index:03d}", family, seed)
    FAMILIES[family](builder, np.random.default_rng([seed, index, sorted(FAMILIES).index(family)]))
    return builder.build()


def generate_objects(n: int | None, seed: int = 0, families: Sequence[str] | None = None,
                     start: int = 0) -> Iterator[ArticulatedObject]:
    """`n` objects (None: without end) cycling through `families` (default: all), object `i` seeded
    by (seed, i), for i from `start` on."""
    families = list(families or FAMILIES)
    for name in families:
        if name not in FAMILIES:
            raise ChairsGenError(f"unknown family {name!r}; families: {', '.join(FAMILIES)}")
    for i in itertools.count(start) if n is None else range(start, start + n):
        yield generate_object(families[i % len(families)], seed, i)


def object_metadata(obj: ArticulatedObject) -> dict:
    return {
        "format_version": FORMAT_VERSION,
        **obj.metadata,
        "joints": [{"name": j.name, "type": j.type, "lower": j.lower, "upper": j.upper}
                   for j in obj.movable_joints],
        "parts": {p.name: p.category for p in obj.parts},
    }


def write_object(obj: ArticulatedObject, directory: str | os.PathLike) -> Path:
    """`directory/<object_id>/object.urdf` + `meshes/*.obj` + `object.json`, written atomically."""
    target = Path(directory) / obj.name
    with atomic_directory(target) as tmp:
        write_urdf(obj, tmp, OBJECT_URDF)
        write_json(tmp / OBJECT_METADATA, object_metadata(obj))
    return target
