"""Config dataclasses from plain dicts (TOML tables, checkpoint JSON), with one-line errors.

Shared by the training recipes and the models' own configs, so a typo in any table fails the same
way, naming the table and the valid keys.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any

from chairs_gen.errors import ChairsGenError


def _tuples(value):
    """Lists (TOML/JSON arrays) as tuples, nested ones too."""
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def _optional_scalar(hint) -> type | None:
    """bool, int or float for a field declared `X | None` with X one of them; else None."""
    members = typing.get_args(hint)
    others = [m for m in members if m is not type(None)]
    if len(members) == 2 and len(others) == 1 and others[0] in (bool, int, float):
        return others[0]
    return None


def config_from_dict(cls, values: dict[str, Any] | None, where: str):
    """`cls(**values)`: unknown keys and wrongly typed values are `ChairsGenError`s naming `where`;
    arrays become tuples where the default is a tuple. A number or flag whose default is None
    (`float | None = None`) is checked by its declared type."""
    values = dict(values or {})
    fields = dataclasses.fields(cls)
    names = [f.name for f in fields]
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise ChairsGenError(f"{where}: unknown key(s) {', '.join(unknown)}; valid: {', '.join(names)}")
    defaults = {f.name: f.default if f.default is not dataclasses.MISSING
                else f.default_factory() if f.default_factory is not dataclasses.MISSING else None
                for f in fields}
    hints = typing.get_type_hints(cls) if any(defaults[k] is None for k in values) else {}
    for key, value in values.items():
        default = defaults[key]
        kind = type(default) if default is not None else _optional_scalar(hints.get(key))
        if value is None and default is None:
            continue
        if isinstance(default, tuple) and isinstance(value, list):
            values[key] = _tuples(value)
        elif kind is bool and not isinstance(value, bool):
            raise ChairsGenError(f"{where}.{key}: expected true/false, got {value!r}")
        elif kind in (int, float):
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ChairsGenError(f"{where}.{key}: expected a number, got {value!r}")
            values[key] = float(value) if kind is float else value
    return cls(**values)
