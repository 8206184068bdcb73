"""Atomic file writes and the on-disk cache location.

Nothing is ever half-written: every writer goes to a temporary sibling and is renamed into place.
"""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Iterator

import numpy as np

from chairs_gen.errors import ChairsGenError


def cache_dir(*parts: str) -> Path:
    """`$CHAIRS_GEN_CACHE_DIR` (default `~/.cache/chairs_gen`) joined with `parts`, created."""
    root = Path(os.environ.get("CHAIRS_GEN_CACHE_DIR", Path.home() / ".cache" / "chairs_gen"))
    path = root.joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path


def check_output_file(path: str | os.PathLike | None) -> None:
    """Fail before any work where `path` (None: none asked for) cannot become a file: it is a folder,
    or a folder on its way is a file."""
    if path is None:
        return
    path = Path(path)
    if path.is_dir():
        raise ChairsGenError(f"{path}: is a folder; give a file name")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ChairsGenError(f"{path}: {parent} is a file, not a folder")
            break


def check_output_folder(path: str | os.PathLike | None) -> None:
    """Fail before any work where `path` (None: none asked for) is a file, not a folder."""
    if path is not None and Path(path).exists() and not Path(path).is_dir():
        raise ChairsGenError(f"{path}: is a file; a folder goes here")


def _read_umask() -> int:
    mask = os.umask(0)  # the only way to read it is to set it: done once, at import, before any thread runs
    os.umask(mask)
    return mask


_UMASK = _read_umask()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to `path`; rename it onto `path` only if the block succeeds."""
    path = Path(path)
    check_output_file(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        # mkstemp's file is private (0600); the finished one gets a new file's usual mode
        if tmp.exists():
            tmp.chmod(0o666 & ~_UMASK)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary directory next to `path`; it replaces `path` only if the block succeeds."""
    path = Path(path)
    check_output_folder(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        yield tmp
        # mkdtemp's folder is private (0700); the finished one gets a new folder's usual mode
        tmp.chmod(0o777 & ~_UMASK)
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def read_versioned_json(path: str | os.PathLike, version: int, missing: str,
                        error: type[ChairsGenError] = ChairsGenError, required: tuple[str, ...] = ()) -> dict:
    """A JSON file with a `format_version` entry: `missing` is the message when the file is absent;
    malformed JSON, another version and a `required` key missing are errors too (of class `error`,
    a ChairsGenError)."""
    path = Path(path)
    if not path.is_file():
        raise error(missing)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise error(f"{path}: malformed JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("format_version") != version:
        found = data.get("format_version") if isinstance(data, dict) else None
        raise error(f"{path}: format version {found}, expected {version}")
    absent = [key for key in required if key not in data]
    if absent:
        raise error(f"{path}: incomplete, without {', '.join(absent)}")
    return data


def write_json(path: str | os.PathLike, data) -> None:
    write_text(path, json.dumps(data, indent=2) + "\n")


def save_npz(path: str | os.PathLike, **arrays: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)


def load_npz(path: str | os.PathLike, error: type[ChairsGenError] = ChairsGenError) -> dict[str, np.ndarray]:
    """Load an `.npz` without ever unpickling; a missing, damaged or pickled file is an `error`."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise error(f"{path}: not a readable .npz without pickled objects ({exc})") from None


# --------------------------------------------------------------------------- restricted unpickling
# Pickles in dataset releases (CHAIRS's object_meta.pkl, object-dtype .npy files) are read by an
# unpickler that can build only numpy arrays, dtypes and scalars plus builtin containers: a pickle
# that names any other callable is refused before anything runs.
_ALLOWED_GLOBALS = {
    ("numpy", "ndarray"), ("numpy", "dtype"),
    ("numpy.core.multiarray", "_reconstruct"), ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "scalar"),
    ("builtins", "set"), ("builtins", "frozenset"), ("builtins", "complex"), ("builtins", "slice"),
    ("collections", "OrderedDict"),
}


class UnsafePickleError(ValueError):
    """A pickle that asks for something other than arrays and builtin containers."""


class _RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        if (module, name) in _ALLOWED_GLOBALS:
            return super().find_class(module, name)
        raise UnsafePickleError(f"refused to unpickle {module}.{name} (only numpy arrays and builtin containers are read)")


def load_restricted_pickle(path: str | os.PathLike):
    """Unpickle `path` allowing only numpy arrays/dtypes/scalars and builtin containers."""
    with open(path, "rb") as f:
        return _RestrictedUnpickler(f, encoding="latin1").load()


def load_npy(path: str | os.PathLike):
    """Load an `.npy`; object arrays (pickled payload) go through the restricted unpickler. A 0-d
    object array (a saved dict) is returned as its item, as `np.load(...).item()` would."""
    with open(path, "rb") as f:
        version = np.lib.format.read_magic(f)
        read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        _, _, dtype = read_header(f)
        if not dtype.hasobject:
            f.seek(0)
            return np.load(f, allow_pickle=False)
        array = _RestrictedUnpickler(f, encoding="latin1").load()
    if not isinstance(array, np.ndarray):
        raise UnsafePickleError(f"{path}: the object array's payload is a {type(array).__name__}, not an array")
    return array.item() if array.shape == () else array
