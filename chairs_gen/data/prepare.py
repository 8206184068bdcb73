"""`prepare_dataset`: convert a real dataset release (CHAIRS, COUCH) into the prepared format,
written to a temporary folder and renamed into place, so a failed conversion leaves nothing."""

from __future__ import annotations

import os
from pathlib import Path

from chairs_gen.body.model import BodyModel
from chairs_gen.errors import ChairsGenError
from chairs_gen.files import atomic_directory

SOURCES = ("chairs", "couch")
# the body each release was fitted with (SMPL-X male for CHAIRS; SMPL-H male for COUCH, whose body
# and hand joints are SMPL-X's)
DEFAULT_BODIES = {"chairs": "smplx::male", "couch": "smplx::male"}


def prepare_dataset(source: str, root: str | os.PathLike, out: str | os.PathLike, body: BodyModel, *,
                    force: bool = False, **options) -> dict:
    if source not in SOURCES:
        raise ChairsGenError(f"unknown dataset {source!r}; choose one of {', '.join(SOURCES)}")
    if not Path(root).is_dir():
        raise ChairsGenError(f"{root}: no such folder")
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not force:
        raise ChairsGenError(f"{out}: exists and is not empty (use --force to replace it)")
    with atomic_directory(out) as tmp:
        if source == "chairs":
            from chairs_gen.data.chairs import prepare_chairs

            manifest = prepare_chairs(root, tmp, body, **options)
        else:
            from chairs_gen.data.couch import prepare_couch

            manifest = prepare_couch(root, tmp, body, **options)
    return manifest
