"""Fuzz the input files: malformed model, study and measured-curve files, tried as a
hostile new user would, each with a per-case timeout.

Run:  python benchmarks/fuzz_inputs.py [--n 10000] [--seed 1] [--timeout 20] [--jobs 1]
                                        [--cli-every 50] [--show 3]

Each case takes a bundled model or study (or a valid measured curve written here),
applies one mutation of a known kind and tries the result through the public API:
``toggledyn.load_model`` then a short simulation (2 ms) where loading succeeds,
``toggledyn.design.load_study``, or ``toggledyn.measured.load_curve`` followed by a
comparison with a simulated run.  Every ``--cli-every``-th model case is also run through
the command line (``toggledyn run FILE --t-end 0.002 --json``) in a subprocess.

Each case is classified as

* ``clean``     a package error (:class:`toggledyn.errors.ToggledynError`);
* ``traceback`` any other exception (or a traceback printed by the CLI);
* ``hang``      no answer within ``--timeout`` seconds (the worker is killed);
* ``nonsense``  success with NaN or inf in the results (or CLI exit 0 with bad JSON);
* ``misread``   success although the mutation kind is one whose correct answer is an
  error (a decimal comma, two numbers, a unit on a pure number, ...);
* ``accepted``  success of a mutation that may legitimately be valid.

The table gives the counts per mutation kind, and the share of clean errors whose
message names both the element and the field the mutation hit (for mutations that
target one field).  The exit status is 1 if any case is a traceback, hang, nonsense or
misread.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import math
import multiprocessing as mp
import os
import random
import re
import subprocess
import sys
import tempfile
import time
import tomllib
from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

# ============================================================================ TOML writing
_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else _string(k)


def _string(s: str) -> str:
    out = ['"']
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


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
        return _string(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def _is_aot(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def dumps(doc: dict[str, Any]) -> str:
    """A TOML text of ``doc`` (the subset tomllib produces)."""
    lines: list[str] = []

    def emit(tbl: dict[str, Any], path: list[str]) -> None:
        subs = []
        for k, v in tbl.items():
            if isinstance(v, dict) or _is_aot(v):
                subs.append((k, v))
            else:
                lines.append(f"{_key(k)} = {_value(v)}")
        for k, v in subs:
            name = ".".join(_key(p) for p in [*path, k])
            if isinstance(v, dict):
                lines.append(f"\n[{name}]")
                emit(v, [*path, k])
            else:
                for item in v:
                    lines.append(f"\n[[{name}]]")
                    emit(item, [*path, k])

    emit(doc, [])
    return "\n".join(lines) + "\n"


# ============================================================================ mutation sites
Path_ = tuple[Any, ...]

#: free-text fields: any text is valid there
TEXT_FREE = {"name", "description"}
#: fields where a list of texts is as valid as one text
LIST_OK = {"responses", "histograms", "springs", "constraints", "success", "locked",
           "instances"}  # lists whose length is free (a group's instances: how many poles)
#: fields that must be > 0 or >= 0 (a negated non-zero value is an error)
POSITIVE = {"mass", "inertia", "stiffness", "pin_radius", "t_end", "damping", "free_length",
            "length", "gap", "rest_speed", "wave_speed", "radius", "restitution", "mu",
            "mu_static", "viscous", "exponent", "n", "tol", "sd", "tolerance", "sigmas",
            "maxiter", "popsize", "confidence", "clearance"}
#: pure-number fields of the model files
DIMENSIONLESS = {"mu", "mu_static", "restitution", "exponent", "axis"}
#: whole-number fields
INTEGER = {"direction", "schema_version", "n", "seed", "maxiter", "popsize",
           "points_per_round"}
REFERENCE = {"a", "b", "guide", "slider", "point", "joint", "body", "coordinate", "output",
             "travel", "touch"}
_QTY = re.compile(r"^\s*([+-]?\d+(?:\.\d*)?(?:[eE][+-]?\d+)?)\s+(\S.*)$")


def leaves(doc: Any, path: Path_ = ()) -> list[Path_]:
    """Paths of every scalar value in ``doc``."""
    out: list[Path_] = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += leaves(v, (*path, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += leaves(v, (*path, i))
    else:
        out.append(path)
    return out


def containers(doc: Any, path: Path_ = ()) -> list[Path_]:
    """Paths of every table and array in ``doc`` (not the root)."""
    out: list[Path_] = []
    if isinstance(doc, dict | list):
        if path:
            out.append(path)
        items = doc.items() if isinstance(doc, dict) else enumerate(doc)
        for k, v in items:
            out += containers(v, (*path, k))
    return out


def get(doc: Any, path: Path_) -> Any:
    for p in path:
        doc = doc[p]
    return doc


def put(doc: Any, path: Path_, value: Any) -> None:
    get(doc, path[:-1])[path[-1]] = value


def field_of(path: Path_) -> str:
    """The field name a path ends in (the last text key)."""
    for p in reversed(path):
        if isinstance(p, str):
            return p
    return ""


def target(doc: dict[str, Any], path: Path_) -> tuple[str, str]:
    """(element, field) a message should name for a mutation at ``path``."""
    fld = field_of(path)
    strs = [p for p in path if isinstance(p, str)]
    if path and path[0] == "operations" and len(path) > 1 and isinstance(path[1], int):
        try:
            elem = str(doc["operations"][path[1]]["name"])
        except (KeyError, IndexError, TypeError):
            elem = "operations"
        return elem, fld
    if path and path[0] == "variables" and len(path) > 1 and isinstance(path[1], int):
        return "variables", fld
    if len(strs) >= 2:
        return strs[1], fld
    return (strs[0] if strs else "model"), fld


@dataclass
class Mutant:
    """One malformed file: its bytes, the mutation kind, whether it must be refused,
    and the element and field an error should name ("" when not one field)."""

    kind: str
    data: bytes
    must_fail: bool
    element: str = ""
    field: str = ""
    detail: str = ""
    is_dir: bool = False


@dataclass
class Base:
    kind: str            # "model" | "study" | "curve"
    name: str
    doc: dict[str, Any] = field(default_factory=dict)
    text: str = ""


Mutation = Callable[[random.Random, Base], Mutant | None]
MUTATIONS: dict[str, tuple[tuple[str, ...], Mutation]] = {}


def mutation(*kinds: str) -> Callable[[Mutation], Mutation]:
    def deco(fn: Mutation) -> Mutation:
        MUTATIONS[fn.__name__.removeprefix("m_")] = (kinds, fn)
        return fn
    return deco


def _pick(rng: random.Random, base: Base, pred: Callable[[Path_, Any], bool]) -> Path_ | None:
    cands = [p for p in leaves(base.doc) if pred(p, get(base.doc, p))]
    return rng.choice(cands) if cands else None


def _doc_mutant(kind: str, base: Base, path: Path_, value: Any, must_fail: bool,
                names_field: bool = True) -> Mutant:
    doc = copy.deepcopy(base.doc)
    put(doc, path, value)
    elem, fld = target(base.doc, path) if names_field else ("", "")
    return Mutant(kind, dumps(doc).encode(), must_fail, elem, fld,
                  f"{'.'.join(map(str, path))} = {_value(value)[:60]}")


def _num(p: Path_, v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _qty(p: Path_, v: Any) -> bool:
    return isinstance(v, str) and _QTY.match(v) is not None


def _numeric(p: Path_, v: Any) -> bool:
    return _num(p, v) or _qty(p, v)


def _scale(v: Any, f: Callable[[float], float]) -> Any:
    if isinstance(v, str):
        m = _QTY.match(v)
        assert m
        return f"{f(float(m.group(1))):.6g} {m.group(2)}"
    return f(float(v))


def _not_text(p: Path_, v: Any) -> bool:
    return field_of(p) not in TEXT_FREE


# ---------------------------------------------------------------- type swaps (TOML docs)
@mutation("model", "study")
def m_scalar_to_list(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, lambda p, v: _not_text(p, v) and field_of(p) not in LIST_OK
              and not isinstance(p[-1], int))
    return p and _doc_mutant("scalar_to_list", b, p, [get(b.doc, p)] * 2, True)


@mutation("model", "study")
def m_scalar_to_table(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, lambda p, v: not isinstance(p[-1], int))
    return p and _doc_mutant("scalar_to_table", b, p, {"value": get(b.doc, p)}, True)


@mutation("model", "study")
def m_value_to_bool(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, lambda p, v: not isinstance(v, bool))
    return p and _doc_mutant("value_to_bool", b, p, rng.choice([True, False]), True)


@mutation("model", "study")
def m_bool_to_text(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, lambda p, v: isinstance(v, bool))
    if p is None:  # no boolean in this file: add a stop's terminal flag as text
        p = _pick(rng, b, lambda p, v: "stops" in p and field_of(p) == "output")
        if p is None:
            return None
        p = (*p[:-1], "terminal")
    return _doc_mutant("bool_to_text", b, p, rng.choice(["no", "yes", "false", "0"]), True)


@mutation("model", "study")
def m_number_to_text(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, lambda p, v: _numeric(p, v) and _not_text(p, v))
    return p and _doc_mutant("number_to_text", b, p, rng.choice(
        ["abc", "five", "1 2 3", "--", "0x1F mm", "½ mm", "∞", "1e mm"]), True)


@mutation("model", "study")
def m_text_to_number(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, lambda p, v: isinstance(v, str) and not _qty(p, v)
              and field_of(p) not in TEXT_FREE)
    if p is None:
        return None
    percent = get(b.doc, p).strip().endswith("%")  # a share may also be given as a value
    return _doc_mutant("text_to_number", b, p, rng.choice([1, 0, -1, 2.5]), not percent)


@mutation("model", "study")
def m_empty_text(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, lambda p, v: isinstance(v, str) and field_of(p) not in TEXT_FREE)
    if p is None:
        return None
    value = rng.choice(["", " ", "\t"])
    return _doc_mutant("empty_text", b, p, value, field_of(p) != "role" or value != "")


@mutation("model", "study")
def m_huge_text(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, lambda p, v: isinstance(v, str) and field_of(p) not in TEXT_FREE)
    return p and _doc_mutant("huge_text", b, p, "x" * rng.choice([1000, 100_000, 1_000_000]),
                             True)


# ---------------------------------------------------------------- unit-string corruptions
def _qty_mut(kind: str, rng: random.Random, b: Base,
             make: Callable[[re.Match[str]], str]) -> Mutant | None:
    p = _pick(rng, b, _qty)
    if p is None:
        return None
    m = _QTY.match(get(b.doc, p))
    assert m
    return _doc_mutant(kind, b, p, make(m), True)


@mutation("model", "study")
def m_decimal_comma(rng: random.Random, b: Base) -> Mutant | None:
    return _qty_mut("decimal_comma", rng, b,
                    lambda m: f"{m.group(1).split('.')[0]},{rng.randint(1, 9)} {m.group(2)}")


@mutation("model", "study")
def m_two_numbers(rng: random.Random, b: Base) -> Mutant | None:
    return _qty_mut("two_numbers", rng, b,
                    lambda m: f"{m.group(1)} {rng.randint(1, 9)} {m.group(2)}")


@mutation("model", "study")
def m_bare_unit(rng: random.Random, b: Base) -> Mutant | None:
    return _qty_mut("bare_unit", rng, b, lambda m: m.group(2))


@mutation("model", "study")
def m_wrong_unit(rng: random.Random, b: Base) -> Mutant | None:
    def make(m: re.Match[str]) -> str:
        import pint

        ureg = _ureg()
        try:
            dim = ureg.Quantity(1, m.group(2)).dimensionality
        except pint.errors.PintError:
            dim = None
        options = [u for u in ("kg", "s", "N", "N/m", "m/s", "mm", "J", "N*m*s", "m/s^2")
                   if ureg.Quantity(1, u).dimensionality != dim]
        return f"{m.group(1)} {rng.choice(options)}"
    return _qty_mut("wrong_unit", rng, b, make)


@mutation("model", "study")
def m_unit_typo(rng: random.Random, b: Base) -> Mutant | None:
    tail = rng.choice(["x", "/", "^", "**", ")", "(", "*", "/s/", " per"])
    return _qty_mut("unit_typo", rng, b, lambda m: f"{m.group(1)} {m.group(2)}{tail}")


@mutation("model")
def m_unit_on_pure_number(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, lambda p, v: field_of(p) in DIMENSIONLESS and _num(p, v))
    return p and _doc_mutant("unit_on_pure_number", b, p,
                             f"{get(b.doc, p)} {rng.choice(['deg', 'rad', '%', 'mm', 'kg'])}",
                             True)


@mutation("model", "study")
def m_huge_digits(rng: random.Random, b: Base) -> Mutant | None:
    return _qty_mut("huge_digits", rng, b,
                    lambda m: "1" * rng.choice([400, 5000, 200_000]) + f" {m.group(2)}")


@mutation("model", "study")
def m_non_finite_text(rng: random.Random, b: Base) -> Mutant | None:
    return _qty_mut("non_finite_text", rng, b,
                    lambda m: f"{rng.choice(['nan', 'inf', '-inf', 'NaN', '1e999'])} "
                              f"{m.group(2)}")


# ---------------------------------------------------------------- extreme numbers
@mutation("model", "study")
def m_nan(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, _num)
    return p and _doc_mutant("nan", b, p, math.nan, True)


@mutation("model", "study")
def m_inf(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, _num)
    return p and _doc_mutant("inf", b, p, rng.choice([math.inf, -math.inf]), True)


@mutation("model", "study")
def m_absurd_magnitude(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, _numeric)
    if p is None:
        return None
    f = rng.choice([1e300, 1e30, -1e300, 1e15])
    return _doc_mutant("absurd_magnitude", b, p, _scale(get(b.doc, p), lambda x: (x or 1) * f),
                       True)


@mutation("model", "study")
def m_denormal(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, _numeric)
    if p is None:
        return None
    v = get(b.doc, p)
    new: Any = rng.choice([5e-324, 1e-310, 2.2e-308, 1e-200])
    if isinstance(v, str):
        new = f"{new!r} {_QTY.match(v).group(2)}"  # type: ignore[union-attr]
    return _doc_mutant("denormal", b, p, new, True)


@mutation("model", "study")
def m_huge_int(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, _numeric)
    return p and _doc_mutant("huge_int", b, p, 10 ** rng.choice([19, 30, 400, 4000]), True)


@mutation("model", "study")
def m_negated(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, lambda p, v: _numeric(p, v) and field_of(p) in POSITIVE
              and _scale(v, lambda x: x) not in (0.0, "0 " + str(v).split(" ")[-1]))
    if p is None:
        return None
    v = get(b.doc, p)
    zero = float(_QTY.match(v).group(1)) == 0 if isinstance(v, str) else v == 0  # type: ignore[union-attr]
    return _doc_mutant("negated", b, p, _scale(v, lambda x: -abs(x)), not zero)


@mutation("model", "study")
def m_fractional_integer(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, lambda p, v: field_of(p) in INTEGER and _num(p, v))
    if p is None:  # add a stop direction of 0.5 where a stop exists
        p = _pick(rng, b, lambda p, v: "stops" in p and field_of(p) == "output")
        if p is None:
            return None
        p = (*p[:-1], "direction")
        v: Any = 0
    else:
        v = get(b.doc, p)
    bad = [0.5, v + 0.5, math.nan, 1e10] + ([2, -3] if field_of(p) == "direction" else [])
    return _doc_mutant("fractional_integer", b, p, rng.choice(bad), True)


@mutation("model", "study")
def m_scaled_plausible(rng: random.Random, b: Base) -> Mutant | None:
    """Scale a number by 10^-3 .. 10^3: often still a valid model (a hang finder)."""
    p = _pick(rng, b, _numeric)
    if p is None:
        return None
    f = rng.choice([1e-3, 1e-2, 0.1, 10.0, 100.0, 1e3])
    return _doc_mutant("scaled_plausible", b, p, _scale(get(b.doc, p), lambda x: x * f), False,
                       names_field=False)


@mutation("model")
def m_friction_range(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, lambda p, v: field_of(p) in ("mu", "mu_static"))
    return p and _doc_mutant("friction_range", b, p, rng.choice([2.0, 1.6, 10.0, -0.1]), True)


# ---------------------------------------------------------------- deletions, duplications
@mutation("model", "study")
def m_delete_key(rng: random.Random, b: Base) -> Mutant | None:
    p = rng.choice([*leaves(b.doc), *containers(b.doc)])
    doc = copy.deepcopy(b.doc)
    parent = get(doc, p[:-1])
    del parent[p[-1]]
    return Mutant("delete_key", dumps(doc).encode(), False, detail=".".join(map(str, p)))


@mutation("model", "study")
def m_unknown_key(rng: random.Random, b: Base) -> Mutant | None:
    tables = [p for p in containers(b.doc) if isinstance(get(b.doc, p), dict)]
    p = rng.choice(tables) if tables else ()
    doc = copy.deepcopy(b.doc)
    key = rng.choice(["stifness", "mas", "Mass", "type_", "unit s", "pin-radius"])
    get(doc, p)[key] = 1
    elem = target(b.doc, (*p, key))[0] if p else "model"
    return Mutant("unknown_key", dumps(doc).encode(), True, elem, key, ".".join(map(str, p)))


@mutation("model", "study")
def m_duplicate_key(rng: random.Random, b: Base) -> Mutant | None:
    lines = dumps(b.doc).splitlines()
    idx = [i for i, ln in enumerate(lines) if " = " in ln and not ln.startswith("[")]
    i = rng.choice(idx)
    lines.insert(i + 1, lines[i])
    return Mutant("duplicate_key", ("\n".join(lines) + "\n").encode(), True, detail=lines[i][:60])


@mutation("model", "study")
def m_duplicate_table(rng: random.Random, b: Base) -> Mutant | None:
    text = dumps(b.doc)
    heads = [m.group(0) for m in re.finditer(r"^\[[^\[].*\]$", text, re.M)]
    if not heads:
        return None
    h = rng.choice(heads)
    return Mutant("duplicate_table", (text + "\n" + h + "\n").encode(), True, detail=h)


# ---------------------------------------------------------------- structure damage
@mutation("model", "study")
def m_table_to_list(rng: random.Random, b: Base) -> Mutant | None:
    cands = [p for p in containers(b.doc) if isinstance(get(b.doc, p), dict)
             and get(b.doc, p)]
    if not cands:
        return None
    p = rng.choice(cands)
    v = get(b.doc, p)
    new = list(v.values()) if rng.random() < 0.7 else list(v.keys())
    return _doc_mutant("table_to_list", b, p, new, True)


@mutation("model", "study")
def m_list_to_table(rng: random.Random, b: Base) -> Mutant | None:
    cands = [p for p in containers(b.doc) if isinstance(get(b.doc, p), list)
             and field_of(p) not in LIST_OK]
    if not cands:
        return None
    p = rng.choice(cands)
    return _doc_mutant("list_to_table", b, p,
                       {str(i): x for i, x in enumerate(get(b.doc, p))}, True)


@mutation("model", "study")
def m_wrong_length(rng: random.Random, b: Base) -> Mutant | None:
    cands = [p for p in containers(b.doc) if isinstance(get(b.doc, p), list)
             and get(b.doc, p) and not isinstance(get(b.doc, p)[0], dict | list)
             and field_of(p) not in LIST_OK]
    if not cands:
        return None
    p = rng.choice(cands)
    v = get(b.doc, p)
    new = v[:-1] if rng.random() < 0.5 else [*v, v[-1]]
    return _doc_mutant("wrong_length", b, p, new, True)


@mutation("model", "study")
def m_deep_nesting(rng: random.Random, b: Base) -> Mutant | None:
    depth = rng.choice([100, 1000, 50_000])
    nest = "[" * depth + "]" * depth if rng.random() < 0.5 else "{a = " * depth + "1" + "}" * depth
    key = rng.choice(["name", "gravity", "deep"])
    text = dumps({k: v for k, v in b.doc.items() if k != key})
    return Mutant("deep_nesting", f"{key} = {nest}\n{text}".encode(), True, detail=str(depth))


@mutation("model")
def m_bad_reference(rng: random.Random, b: Base) -> Mutant | None:
    p = _pick(rng, b, lambda p, v: field_of(p) in REFERENCE and isinstance(v, str))
    if p is None:
        return None
    v = get(b.doc, p)
    new = rng.choice([v + "x", v.replace(".", ".."), v.replace(".", ""), "ground." + v,
                      v.upper()])
    return _doc_mutant("bad_reference", b, p, new, new != v)


@mutation("model")
def m_zero_length_link(rng: random.Random, b: Base) -> Mutant | None:
    """Two pin points of one body moved to one place."""
    pins: dict[str, set[str]] = defaultdict(set)
    for j in b.doc.get("joints", {}).values():
        if j.get("type", "revolute") == "revolute":
            for ref in (j["a"], j["b"]):
                body, pt = ref.split(".")
                if body != "ground" and pt != "cg":
                    pins[body].add(pt)
    cands = [(body, sorted(pts)) for body, pts in pins.items() if len(pts) >= 2]
    if not cands:
        return None
    body, pts = rng.choice(cands)
    p1, p2 = rng.sample(pts, 2)
    doc = copy.deepcopy(b.doc)
    doc["bodies"][body]["points"][p2] = list(doc["bodies"][body]["points"][p1])
    return Mutant("zero_length_link", dumps(doc).encode(), True, body, "", f"{body}.{p2}")


@mutation("model")
def m_coincident_pivots(rng: random.Random, b: Base) -> Mutant | None:
    """Two ground pivots of one assembly moved to one place."""
    joints = b.doc.get("joints", {})
    parent: dict[str, str] = {}

    def root(n: str) -> str:
        while parent.setdefault(n, n) != n:
            n = parent[n]
        return n
    for j in joints.values():
        refs = (j["a"], j["b"]) if j.get("type", "revolute") == "revolute" else (
            j["guide"], j["slider"])
        ba, bb = (r.split(".")[0] for r in refs)
        if "ground" not in (ba, bb):
            parent[root(ba)] = root(bb)
    pivots: dict[str, list[tuple[str, str]]] = defaultdict(list)
    for jn, j in joints.items():
        if j.get("type", "revolute") != "revolute":
            continue
        for ref, other in ((j["a"], j["b"]), (j["b"], j["a"])):
            if ref.startswith("ground."):
                pivots[root(other.split(".")[0])].append((jn, ref.split(".")[1]))
    groups = [g for g in pivots.values() if len({pt for _, pt in g}) >= 2]
    if not groups:
        return None
    g = rng.choice(groups)
    (_j1, p1), (j2, p2) = rng.sample(sorted(set(g)), 2)
    if p1 == p2:
        return None
    doc = copy.deepcopy(b.doc)
    doc["ground"][p2] = list(doc["ground"][p1])
    return Mutant("coincident_pivots", dumps(doc).encode(), True, j2, "", f"ground.{p2}")


# ---------------------------------------------------------------- encoding and bytes
@mutation("model", "study", "curve")
def m_invalid_utf8(rng: random.Random, b: Base) -> Mutant | None:
    data = (dumps(b.doc) if b.doc else b.text).encode()
    k = rng.randrange(len(data))
    bad = rng.choice([b"\xff", b"\xfe\xff", b"\xc3\x28", b"\xe2\x82", b"\x80", b"\xed\xa0\x80"])
    return Mutant("invalid_utf8", data[:k] + bad + data[k:], True, detail=f"at {k}")


@mutation("model", "study", "curve")
def m_truncated(rng: random.Random, b: Base) -> Mutant | None:
    data = (dumps(b.doc) if b.doc else b.text).encode()
    return Mutant("truncated", data[:rng.randrange(len(data))], False)


@mutation("model", "study", "curve")
def m_byte_noise(rng: random.Random, b: Base) -> Mutant | None:
    data = bytearray((dumps(b.doc) if b.doc else b.text).encode())
    for _ in range(rng.choice([1, 3, 10])):
        data[rng.randrange(len(data))] = rng.choice(b'\x00 =[]{}"\',.#\n\\01eE-+')
    return Mutant("byte_noise", bytes(data), False)


@mutation("model", "study", "curve")
def m_directory(rng: random.Random, b: Base) -> Mutant | None:
    return Mutant("directory", b"", True, is_dir=True)


# ---------------------------------------------------------------- study-specific
@mutation("study")
def m_study_values(rng: random.Random, b: Base) -> Mutant | None:
    doc = copy.deepcopy(b.doc)
    choice = rng.randrange(7)
    if choice == 0:
        doc["kind"] = rng.choice(["sweeps", "Sweep", "", "monte-carlo"])
        fld = "kind"
    elif choice == 1:
        doc["model"] = rng.choice(["no-such-model", ".", "..", "/", "a\x00b", "/dev/null"])
        fld = "model"
    elif choice == 2:
        tbl = {"montecarlo": "montecarlo", "sweep": "sampling", "optimize": "optimize",
               "sensitivity": "sensitivity"}.get(doc["kind"], "sampling")
        doc.setdefault(tbl, {})["n" if tbl != "optimize" else "maxiter"] = 10 ** 12
        fld = "n" if tbl != "optimize" else "maxiter"
    elif choice == 3:
        doc["simulation"] = {"rtol": rng.choice([10.0, -1.0, 0.0])}
        fld = "rtol"
    elif choice == 4:
        doc["simulation"] = {"dt": rng.choice(["1e-9 s", "0 s", "-1 ms", "1 h"]),
                             "method": "rk4"}
        fld = "dt"
    elif choice == 5:
        v = next((v for v in doc.get("variables", []) if "tolerance" in v or "sd" in v), None)
        if v is None:
            return None
        k = "tolerance" if "tolerance" in v else "sd"
        v[k] = rng.choice(["nan%", "5,5%", "inf%", "1_0%", "%", "-5%", "1e400%"])
        fld = k
    else:
        doc["responses"] = rng.choice([["no_such_response"], [1], "latched latched"])
        fld = "responses"
    return Mutant("study_values", dumps(doc).encode(), True, "", fld,
                  f"{fld}")


# ---------------------------------------------------------------- measured curves
def _curve_rows(text: str) -> tuple[str, list[list[str]]]:
    lines = text.splitlines()
    return lines[0], [ln.split(",") for ln in lines[1:]]


def _curve(header: str, rows: list[list[str]]) -> bytes:
    return ("\n".join([header, *(",".join(r) for r in rows)]) + "\n").encode()


@mutation("curve")
def m_curve_cell(rng: random.Random, b: Base) -> Mutant | None:
    header, rows = _curve_rows(b.text)
    i, c = rng.randrange(len(rows)), rng.randrange(2)
    rows[i][c] = rng.choice(["nan", "inf", "-inf", "abc", "", "1,5", "1_000", "5 mm", "1e400",
                             "1" * 5000, "0x10", "1e-310", "--1", "NaN"])
    return Mutant("curve_cell", _curve(header, rows), True, f"line {i + 2}",
                  ("time", "travel")[c], rows[i][c][:20])


@mutation("curve")
def m_curve_time_order(rng: random.Random, b: Base) -> Mutant | None:
    header, rows = _curve_rows(b.text)
    i = rng.randrange(1, len(rows))
    if rng.random() < 0.5:
        rows[i][0] = rows[i - 1][0]  # a repeated time
    else:
        rows[i - 1], rows[i] = rows[i], rows[i - 1]
    return Mutant("curve_time_order", _curve(header, rows), True, f"line {i + 2}", "")


@mutation("curve")
def m_curve_columns(rng: random.Random, b: Base) -> Mutant | None:
    header, rows = _curve_rows(b.text)
    i = rng.randrange(len(rows))
    rows[i] = rows[i][:1] if rng.random() < 0.5 else [*rows[i], "1.0"]
    return Mutant("curve_columns", _curve(header, rows), True, f"line {i + 2}", "")


@mutation("curve")
def m_curve_header(rng: random.Random, b: Base) -> Mutant | None:
    _, rows = _curve_rows(b.text)
    header = rng.choice(["t [kg],travel [mm]", "t [ms,travel [mm]", "t [ms],travel [deg]",
                         "t [1,5 ms],x [mm]", "t [ms];travel [mm]", "t [ms],x [mm],y",
                         "t [ms],x [bananas]", "t [2 3 ms],x [mm]", "t [],x []"])
    return Mutant("curve_header", _curve(header, rows), True, "header", "")


@mutation("curve")
def m_curve_separator(rng: random.Random, b: Base) -> Mutant | None:
    text = b.text.replace(",", rng.choice([";", "\t", " "]))
    return Mutant("curve_separator", text.encode(), True)


@mutation("curve")
def m_curve_benign(rng: random.Random, b: Base) -> Mutant | None:
    """Valid variations: a BOM, blank and comment lines, CRLF line ends, quoted cells."""
    header, rows = _curve_rows(b.text)
    k = rng.randrange(4)
    if k == 0:
        return Mutant("curve_benign", b"\xef\xbb\xbf" + _curve(header, rows), False)
    if k == 1:
        return Mutant("curve_benign", _curve(header, rows).replace(b"\n", b"\r\n"), False)
    if k == 2:
        return Mutant("curve_benign", b"# measured\n\n" + _curve(header, rows), False)
    return Mutant("curve_benign", _curve(header, [[f'"{c}"' for c in r] for r in rows]), False)


@mutation("curve")
def m_curve_empty(rng: random.Random, b: Base) -> Mutant | None:
    header, rows = _curve_rows(b.text)
    data = rng.choice([b"", header.encode() + b"\n", _curve(header, rows[:1]), b"\x00" * 10,
                       b"\n\n\n"])
    return Mutant("curve_empty", data, True)


_UREG: Any = None


def _ureg() -> Any:
    global _UREG
    if _UREG is None:
        import pint

        _UREG = pint.UnitRegistry()
    return _UREG


# ============================================================================ the bases
def bases() -> list[Base]:
    """The bundled models and studies, two small studies of a four-bar, a valid curve."""
    import toggledyn as td
    from toggledyn.examples import _dir

    out = [Base("model", n, tomllib.loads(td.example_path(n).read_text("utf-8")))
           for n in td.example_names()]
    for p in sorted((_dir() / "studies").glob("*.toml")):
        out.append(Base("study", p.stem, tomllib.loads(p.read_text("utf-8"))))
    out.append(Base("study", "fourbar-sweep", {
        "schema_version": 1, "kind": "sweep", "model": "fourbar-toggle",
        "responses": ["closed"],
        "variables": [{"path": "springs.drive.stiffness", "lower": "400 N/m",
                       "upper": "600 N/m", "n": 3, "unit": "N/m"}],
        "sampling": {"method": "grid"}, "simulation": {"friction": "off", "t_end": "20 ms"}}))
    out.append(Base("study", "fourbar-montecarlo", {
        "schema_version": 1, "kind": "montecarlo", "model": "fourbar-toggle",
        "responses": ["closed"],
        "variables": [{"path": "joints.A.mu", "distribution": "uniform", "lower": 0.1,
                       "upper": 0.2},
                      {"path": "springs.drive.stiffness", "distribution": "tolerance",
                       "tolerance": "5%"}],
        "montecarlo": {"n": 20, "seed": 3}}))
    t = [i * 1.0 for i in range(41)]
    x = [0.5 * 12.0 * (1 - math.cos(math.pi * ti / 40)) for ti in t]
    out.append(Base("curve", "travel", text="t [ms],travel [mm]\n" + "\n".join(
        f"{a:g},{v:.6g}" for a, v in zip(t, x, strict=True)) + "\n"))
    return out


def make_cases(n: int, seed: int) -> list[tuple[str, Base, Mutant]]:
    """``n`` mutants, the mutation kinds and bases drawn in turn."""
    rng = random.Random(seed)
    bs = bases()
    out: list[tuple[str, Base, Mutant]] = []
    kinds = sorted(MUTATIONS)
    attempts = 0
    while len(out) < n and attempts < 50 * n:
        attempts += 1
        name = kinds[len(out) % len(kinds)] if rng.random() < 0.8 else rng.choice(kinds)
        applies, fn = MUTATIONS[name]
        cands = [b for b in bs if b.kind in applies]
        base = rng.choice(cands)
        m = fn(rng, base)
        if m is not None:
            m.kind = name
            out.append((name, base, m))
    return out


# ============================================================================ running a case
@dataclass
class Outcome:
    cls: str
    message: str = ""
    named: bool | None = None
    seconds: float = 0.0


def _finite_result(result: Any) -> bool:
    import numpy as np

    arrays = [result.t, result.theta, result.omega, *result.channels.values()]
    return all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays)


_REFERENCE: Any = None


def _reference_result() -> Any:
    global _REFERENCE
    if _REFERENCE is None:
        import toggledyn as td

        _REFERENCE = td.simulate(td.load_model("slider-crank-toggle"), friction="off",
                                 t_end=0.05)
    return _REFERENCE


def run_case(kind: str, path: str, sim_t_end: float) -> tuple[str, str]:
    """Try one file through the public API: (class, message)."""
    import toggledyn as td
    from toggledyn.errors import ToggledynError

    try:
        if kind == "model":
            mech = td.load_model(path)
            op = mech.operation() if mech.operations else None
            if op is None:
                return "ok", "no operation"
            res = td.simulate(mech, t_end=min(op.t_end, sim_t_end))
            return ("ok" if _finite_result(res) else "nonsense"), res.status
        if kind == "study":
            from toggledyn.design import load_study

            study = load_study(path)
            study.base_mechanism()
            return "ok", study.kind
        from toggledyn.measured import compare_curve, load_curve

        curve = load_curve(path)
        ref = _reference_result()
        cmp = compare_curve(ref, curve, "point.plunger.C.x")
        ok = math.isfinite(cmp.rms) and math.isfinite(cmp.max_abs)
        return ("ok" if ok else "nonsense"), f"rms {cmp.rms:g}"
    except ToggledynError as exc:
        return "clean", str(exc)
    except RecursionError as exc:
        return "traceback", f"RecursionError: {str(exc)[:200]}"
    except Exception as exc:
        import traceback

        tb = traceback.extract_tb(exc.__traceback__)
        where = f"{Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else "?"
        return "traceback", f"{type(exc).__name__} at {where}: {str(exc)[:200]}"


def _worker(conn: Connection, sim_t_end: float) -> None:
    tmp = Path(tempfile.mkdtemp(prefix="fuzz-inputs-"))
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        kind, data, suffix, is_dir = job
        path = tmp / f"case{suffix}"
        if path.is_dir():
            path.rmdir()
        elif path.exists():
            path.unlink()
        if is_dir:
            path.mkdir()
        else:
            path.write_bytes(data)
        t0 = time.perf_counter()
        cls, msg = run_case(kind, str(path), sim_t_end)
        conn.send((cls, msg[:2000] if cls != "clean" else msg, time.perf_counter() - t0))


class Pool:
    """Worker processes that each run one case at a time; a worker that overruns its
    timeout is killed and replaced."""

    def __init__(self, jobs: int, timeout: float, sim_t_end: float) -> None:
        self.timeout = timeout
        self.sim_t_end = sim_t_end
        self.ctx = mp.get_context("fork" if sys.platform != "win32" else "spawn")
        self.idle: list[tuple[Any, Connection]] = [self._start() for _ in range(jobs)]

    def _start(self) -> tuple[Any, Connection]:
        a, b = self.ctx.Pipe()
        p = self.ctx.Process(target=_worker, args=(b, self.sim_t_end), daemon=True)
        p.start()
        return p, a

    def run(self, jobs: list[tuple[int, tuple[Any, ...]]],
            done: Callable[[int, str, str, float], None]) -> None:
        queue = list(reversed(jobs))
        busy: dict[Connection, tuple[Any, int, float]] = {}
        while queue or busy:
            while queue and self.idle:
                p, conn = self.idle.pop()
                idx, job = queue.pop()
                conn.send(job)
                busy[conn] = (p, idx, time.perf_counter())
            deadline = min(t + self.timeout for _, _, t in busy.values())
            ready = wait(list(busy), timeout=max(0.0, deadline - time.perf_counter()))
            for conn in ready:
                p, idx, _t = busy.pop(conn)  # type: ignore[call-overload]
                try:
                    cls, msg, secs = conn.recv()  # type: ignore[union-attr]
                except EOFError:
                    cls, msg, secs = "traceback", "worker died", 0.0
                    p.join()
                    self.idle.append(self._start())
                else:
                    self.idle.append((p, conn))  # type: ignore[arg-type]
                done(idx, cls, msg, secs)
            now = time.perf_counter()
            for conn, (p, idx, t) in list(busy.items()):
                if now - t > self.timeout:
                    p.kill()
                    p.join()
                    del busy[conn]
                    self.idle.append(self._start())
                    done(idx, "hang", f"no answer within {self.timeout:g} s", now - t)

    def close(self) -> None:
        for p, conn in self.idle:
            with contextlib.suppress(OSError):
                conn.send(None)
            p.join(timeout=5)
            if p.is_alive():
                p.kill()


def run_cli(path: Path, timeout: float) -> tuple[str, str]:
    """One model file through ``toggledyn run FILE --t-end 0.002 --json``."""
    import json

    exe = Path(sys.executable).with_name("toggledyn")
    cmd = [str(exe), "run", str(path), "--t-end", "0.002", "--json"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                              errors="replace")
    except subprocess.TimeoutExpired:
        return "hang", "CLI timed out"
    if "Traceback (most recent call last)" in proc.stderr:
        return "traceback", proc.stderr.strip().splitlines()[-1][:200]
    if proc.returncode == 0:
        try:
            json.loads(proc.stdout, parse_constant=lambda c: (_ for _ in ()).throw(
                ValueError(c)))
        except ValueError as exc:
            return "nonsense", f"exit 0 with invalid JSON: {exc}"[:200]
        return "ok", ""
    return "clean", proc.stderr.strip()[:300]


# ============================================================================ main
def _names(msg: str, m: Mutant) -> bool | None:
    if not (m.element or m.field):
        return None
    low = msg.lower()
    return all(s.lower() in low for s in (m.element, m.field) if s)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=10_000, help="number of cases")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=20.0, help="seconds per case")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--cli-every", type=int, default=50,
                    help="run every k-th model case through the CLI too (0: never)")
    ap.add_argument("--sim-t-end", type=float, default=0.002,
                    help="simulated time (s) of a model that loads")
    ap.add_argument("--show", type=int, default=3, help="examples shown per bad class")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    cases = make_cases(args.n, args.seed)
    suffix = {"model": ".toml", "study": ".toml", "curve": ".csv"}
    jobs = [(i, (b.kind, m.data, suffix[b.kind], m.is_dir)) for i, (_, b, m) in enumerate(cases)]
    results: dict[int, Outcome] = {}

    def done(i: int, cls: str, msg: str, secs: float) -> None:
        _, _b, m = cases[i]
        if cls == "ok":
            cls = "misread" if m.must_fail else "accepted"
        named = _names(msg, m) if cls == "clean" else None
        results[i] = Outcome(cls, msg if cls != "clean" else msg[:5000], named, secs)
        if len(results) % 500 == 0:
            print(f"  {len(results)} / {len(cases)} cases, {time.perf_counter() - t0:.0f} s",
                  file=sys.stderr, flush=True)

    pool = Pool(args.jobs, args.timeout, args.sim_t_end)
    try:
        pool.run(jobs, done)
    finally:
        pool.close()

    cli: Counter[str] = Counter()
    cli_bad: list[str] = []
    if args.cli_every:
        with tempfile.TemporaryDirectory() as tmp:
            model_cases = [c for c in cases if c[1].kind == "model"][::args.cli_every]
            for k, (name, _b, m) in enumerate(model_cases):
                p = Path(tmp) / f"cli{k}"
                if m.is_dir:
                    p.mkdir()
                else:
                    p = p.with_suffix(".toml")
                    p.write_bytes(m.data)
                cls, msg = run_cli(p, args.timeout + 10)
                if cls == "ok":
                    cls = "misread" if m.must_fail else "accepted"
                cli[cls] += 1
                if cls in ("traceback", "hang", "nonsense", "misread"):
                    cli_bad.append(f"{name} [{cls}] {m.detail[:60]}: {msg}")

    classes = ["clean", "traceback", "hang", "nonsense", "misread", "accepted"]
    table: dict[str, Counter[str]] = defaultdict(Counter)
    named: dict[str, list[bool]] = defaultdict(list)
    bad: dict[str, list[str]] = defaultdict(list)
    for i, out in results.items():
        name, base, m = cases[i]
        table[name][out.cls] += 1
        if out.named is not None:
            named[name].append(out.named)
        if out.cls in ("traceback", "hang", "nonsense", "misread"):
            bad[f"{name}/{out.cls}"].append(
                f"{base.name}: {m.detail[:70]!r} -> {out.message[:220]}")
    print(f"\n{len(results)} cases ({len(MUTATIONS)} mutation kinds) in "
          f"{time.perf_counter() - t0:.0f} s, timeout {args.timeout:g} s, seed {args.seed}\n")
    head = f"{'mutation kind':<22}" + "".join(f"{c:>10}" for c in classes) + f"{'named':>9}"
    print(head)
    print("-" * len(head))
    total: Counter[str] = Counter()
    all_named: list[bool] = []
    for name in sorted(table):
        row = table[name]
        total.update(row)
        all_named += named[name]
        share = (f"{100 * sum(named[name]) / len(named[name]):8.0f}%" if named[name]
                 else f"{'-':>9}")
        print(f"{name:<22}" + "".join(f"{row[c]:>10}" for c in classes) + share)
    print("-" * len(head))
    share = f"{100 * sum(all_named) / len(all_named):8.1f}%" if all_named else f"{'-':>9}"
    print(f"{'total':<22}" + "".join(f"{total[c]:>10}" for c in classes) + share)
    print("\n'named': share of clean errors of single-field mutations whose message names "
          "both the element and the field.")
    if args.cli_every:
        print(f"\nCLI sample ({sum(cli.values())} model cases): "
              + ", ".join(f"{c} {cli[c]}" for c in classes if cli[c]))
        for line in cli_bad[:args.show * 3]:
            print("  " + line)
    if bad:
        print("\nExamples of the bad classes:")
        for key in sorted(bad):
            print(f"  {key} ({len(bad[key])}):")
            for line in bad[key][:args.show]:
                print(f"    {line}")
    long = [o for o in results.values() if o.cls == "clean" and len(o.message) > 1000]
    print(f"\nClean errors longer than 1000 characters: {len(long)}")
    for o in long[:args.show]:
        print(f"    {o.message[:160]}... ({len(o.message)} characters)")
    unnamed = [(cases[i][0], cases[i][2], o.message) for i, o in results.items()
               if o.named is False]
    if unnamed:
        print(f"\nClean errors not naming element and field ({len(unnamed)}), first ones:")
        for name, m, msg in unnamed[:args.show * 4]:
            print(f"    {name} [{m.element}/{m.field}] {msg[:160]}")
    failing = sum(total[c] for c in ("traceback", "hang", "nonsense", "misread"))
    failing += sum(cli[c] for c in ("traceback", "hang", "nonsense", "misread"))
    return 1 if failing else 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    sys.exit(main())
