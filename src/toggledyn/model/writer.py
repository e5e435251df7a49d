"""Writing model files: a parsed model file (the dict ``tomllib`` returns) as TOML text.

:func:`dumps_toml` writes tables as ``[a.b]`` sections, arrays of tables as
``[[a]]`` (the ``[[operations]]`` of a model file), and every other value inline, so
that ``tomllib.loads(dumps_toml(d)) == d`` for the values a model file holds (tables,
arrays, strings, numbers and booleans).  Comments of the original file are not kept.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from typing import Any

_BARE = re.compile(r"^[A-Za-z0-9_\-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k, ensure_ascii=False)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_key(str(k))} = {_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as TOML")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def _emit(table: Mapping[str, Any], prefix: list[str], out: list[str]) -> None:
    subtables = []
    for k, v in table.items():
        if isinstance(v, Mapping) or _is_table_array(v):
            subtables.append((k, v))
        else:
            out.append(f"{_key(str(k))} = {_value(v)}")
    for k, v in subtables:
        path = [*prefix, _key(str(k))]
        if isinstance(v, Mapping):
            scalars = any(not isinstance(x, Mapping) and not _is_table_array(x)
                          for x in v.values())
            if scalars or not v:
                out.append("")
                out.append(f"[{'.'.join(path)}]")
            _emit(v, path, out)
        else:
            for item in v:
                out.append("")
                out.append(f"[[{'.'.join(path)}]]")
                _emit(item, path, out)


def dumps_toml(data: Mapping[str, Any], header: str = "") -> str:
    """``data`` (a parsed model file) as TOML text, after the comment lines ``header``."""
    out: list[str] = [f"# {line}".rstrip() for line in header.splitlines()]
    _emit(data, [], out)
    return "\n".join(out).lstrip("\n") + "\n"
