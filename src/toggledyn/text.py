"""Making user strings and numbers safe where they leave the package.

Names in model and study files are the user's: they become file names (plots, study
outputs), plot titles (matplotlib reads ``$...$`` as mathtext), terminal output and
error messages.  The helpers here make each of these safe:

* :func:`safe_filename` — one path component, no separators, no ``..``, no control
  characters, bounded length;
* :func:`escape_mathtext` — a title matplotlib draws literally;
* :func:`for_terminal` — control characters shown as escapes (``\\x1b``), so that a
  name cannot move the cursor, clear the screen or ring the bell;
* :func:`shorten` — a long value cut to about 80 characters for an error message;
* :func:`json_ready` / :func:`dumps_json` — strict JSON (RFC 8259): non-finite numbers
  (NaN, ±inf) become ``null``, numpy scalars and arrays plain numbers and lists.
"""

from __future__ import annotations

import json
import math
import re
import unicodedata
from collections.abc import Mapping
from typing import Any

#: Characters echoed from a user value in an error message before it is cut.
ECHO_LIMIT = 80

_UNSAFE_FILE = re.compile(r"[^A-Za-z0-9._+\-=@,]+")


def shorten(text: object, limit: int = ECHO_LIMIT) -> str:
    """``text`` as a string of at most ``limit`` characters (cut in the middle of a
    long value with ``…`` and the number of characters left out)."""
    s = str(text)
    if len(s) <= limit:
        return s
    head = max(1, limit - 24)
    return f"{s[:head]}… ({len(s) - head} more characters)"


def for_terminal(text: object, keep_newlines: bool = True) -> str:
    """``text`` with control and other non-printing characters written as escapes
    (``\\x1b``, ``\\u202e``): safe to print to a terminal.  Newlines and tabs are kept
    when ``keep_newlines``."""
    s = str(text)
    out = []
    for ch in s:
        if (keep_newlines and ch in "\n\t") or ch.isprintable():
            out.append(ch)
        else:
            cp = ord(ch)
            out.append(f"\\x{cp:02x}" if cp < 0x100 else f"\\u{cp:04x}" if cp < 0x10000
                       else f"\\U{cp:08x}")
    return "".join(out)


def echo(value: object, limit: int = ECHO_LIMIT) -> str:
    """A user value quoted for an error message: terminal-safe and at most about
    ``limit`` characters, in single quotes."""
    return "'" + shorten(for_terminal(value, keep_newlines=False), limit) + "'"


def safe_filename(name: object, fallback: str = "untitled", max_len: int = 100) -> str:
    """``name`` as one safe file-name component.

    Letters, digits and ``._+-=@,`` are kept (accents are folded to ASCII); every other
    run of characters, path separators included, separates parts joined by ``_``; the
    leading dots of each part are removed (no hidden files, no ``..``); the result is at
    most ``max_len`` characters.  An empty result is ``fallback``.
    """
    s = unicodedata.normalize("NFKD", str(name)).encode("ascii", "ignore").decode("ascii")
    parts = [p.lstrip(".") for p in _UNSAFE_FILE.split(s)]
    s = "_".join(p for p in parts if p)[:max_len].rstrip("._")
    return s or fallback


#: Characters of a plot title or label (a longer one is cut: unreadable, and slow to lay out)
TITLE_LIMIT = 160


def escape_mathtext(text: object, limit: int = TITLE_LIMIT) -> str:
    """``text`` for a matplotlib title or label drawn literally: every ``$`` escaped
    (``\\$``), so that mathtext does not parse (and fail on) a user's name; control
    characters escaped as for the terminal; at most about ``limit`` characters."""
    return shorten(for_terminal(text, keep_newlines=True), limit).replace("$", r"\$")


def json_ready(o: Any) -> Any:
    """``o`` with every value JSON can hold strictly: NaN and ±inf as None (``null``),
    numpy scalars and arrays as numbers and lists, tuples and sets as lists, other
    objects as their ``str``."""
    if isinstance(o, bool) or o is None or isinstance(o, str | int):
        return o
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, Mapping):
        return {str(k): json_ready(v) for k, v in o.items()}
    if isinstance(o, list | tuple | set | frozenset):
        return [json_ready(v) for v in o]
    tolist = getattr(o, "tolist", None)  # numpy arrays and scalars
    if callable(tolist):
        return json_ready(tolist())
    as_dict = getattr(o, "as_dict", None)
    if callable(as_dict):
        return json_ready(as_dict())
    return str(o)


def dumps_json(o: Any, indent: int | None = 2) -> str:
    """``o`` as strict JSON text (see :func:`json_ready`; ``allow_nan=False``, so a
    non-finite number can never reach the output as ``NaN`` or ``Infinity``)."""
    return json.dumps(json_ready(o), indent=indent, allow_nan=False)
