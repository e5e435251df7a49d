"""Writing model files: a parsed model file (the dict ``tomllib`` returns) as TOML text.

:func:`dumps_toml` writes it with ``tomli_w`` (tables as ``[a.b]`` sections, arrays of
tables as ``[[a]]``), so that ``tomllib.loads(dumps_toml(d)) == d`` for every value a
model file holds.  Comments of the original file are not kept; ``header`` becomes
comment lines at the top.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import tomli_w


def dumps_toml(data: Mapping[str, Any], header: str = "") -> str:
    """``data`` (a parsed model file) as TOML text, after the comment lines ``header``."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    body = tomli_w.dumps(dict(data))
    return ("\n".join(lines) + "\n\n" if lines else "") + body
