"""Body specs: `open` (default, the anny-derived body), `smplx[:PATH][:GENDER]` (model files)."""

from __future__ import annotations

from chairs_gen.body.model import BodyModel
from chairs_gen.body.smplx_files import GENDERS, load_smplx_model
from chairs_gen.errors import ChairsGenError

DEFAULT_BODY = "open"


def parse_body_spec(spec: str | None) -> tuple[str, str | None, str]:
    """`open` | `smplx` | `smplx:PATH` | `smplx:PATH:GENDER` | `smplx::GENDER` -> (kind, path, gender)."""
    spec = spec or DEFAULT_BODY
    kind, _, rest = spec.partition(":")
    if kind == "open" and not rest:
        return "open", None, "neutral"
    if kind != "smplx":
        raise ChairsGenError(f"unknown body {spec!r}; use 'open' or 'smplx:PATH[:GENDER]'")
    path, gender = rest, "neutral"
    head, sep, tail = rest.rpartition(":")
    if sep and tail in GENDERS:
        path, gender = head, tail
    return "smplx", path or None, gender


def load_body_model(spec: str | None = None) -> BodyModel:
    kind, path, gender = parse_body_spec(spec)
    if kind == "open":
        from chairs_gen.body.open_body import load_open_body

        return load_open_body()
    return load_smplx_model(path, gender)


def model_name_of_spec(spec: str | None) -> str:
    """The `name` of the body a spec loads, without loading it: `open` -> `open`,
    `smplx[:PATH][:GENDER]` -> `smplx-GENDER` (as `BodyModel.name` says)."""
    kind, _, gender = parse_body_spec(spec)
    return "open" if kind == "open" else f"smplx-{gender}"


def spec_of_model_name(name: str | None) -> str | None:
    """A body model's `name` (as manifests and checkpoints record it) back to a spec: `open`
    -> None (the default), `smplx-male` -> `smplx::male` (files from $CHAIRS_GEN_SMPLX_DIR)."""
    if not name or name == "open":
        return None
    if name.startswith("smplx"):
        gender = name.partition("-")[2]
        return f"smplx::{gender}" if gender else "smplx"
    return None
