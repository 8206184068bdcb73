"""Config dataclasses from plain dicts (TOML tables, checkpoint JSON), with one-line errors.

Shared by the training recipes and the models' own configs, so a typo in any table fails the same
way, naming the table and the valid keys.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from chairs_gen.errors import ChairsGenError


def _tuples(value):
    """Lists (TOML/JSON arrays) as tuples, nested ones too."""
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def config_from_dict(cls, values: dict[str, Any] | None, where: str):
    """`cls(**values)`: unknown keys and wrongly typed values are `ChairsGenError`s naming `where`;
    arrays become tuples where the default is a tuple."""
    values = dict(values or {})
    fields = dataclasses.fields(cls)
    names = [f.name for f in fields]
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise ChairsGenError(f"{where}: unknown key(s) {', '.join(unknown)}; valid: {', '.join(names)}")
    defaults = {f.name: f.default if f.default is not dataclasses.MISSING
                else f.default_factory() if f.default_factory is not dataclasses.MISSING else None
                for f in fields}
    for key, value in values.items():
        default = defaults[key]
        if isinstance(default, tuple) and isinstance(value, list):
            values[key] = _tuples(value)
        elif isinstance(default, bool) and not isinstance(value, bool):
            raise ChairsGenError(f"{where}.{key}: expected true/false, got {value!r}")
        elif isinstance(default, (int, float)) and not isinstance(default, bool):
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ChairsGenError(f"{where}.{key}: expected a number, got {value!r}")
            values[key] = type(default)(value) if isinstance(default, float) else value
    return cls(**values)
