"""Property: every malformed model file gives a package error, never another exception.

Starting from the bundled models, one value (or table) is replaced by an arbitrary TOML
value — numbers of any size including NaN, inf and denormals, booleans, texts that look
like quantities, lists and tables nested a few deep — or a key is deleted, or the
file's bytes are damaged.  Loading must either succeed (the change was harmless) or
raise :class:`toggledyn.errors.ToggledynError`.  Derandomized and bounded (a few
hundred cases, a few seconds).
"""

from __future__ import annotations

import contextlib
import copy
import tempfile
import tomllib
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import toggledyn as td
from toggledyn.errors import ToggledynError

MODELS = {n: tomllib.loads(td.example_path(n).read_text("utf-8")) for n in
          ("fourbar-toggle", "slider-crank-toggle", "toggle-clamp")}


def _paths(doc: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [path] if path else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*path, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*path, i))
    return out


PATHS = [(name, p) for name, doc in MODELS.items() for p in _paths(doc)]

quantity_text = st.builds(
    lambda num, unit: f"{num} {unit}",
    st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(), st.just("1,5"),
              st.just("2 3"), st.text("0123456789.,e-+ ", max_size=12)),
    st.sampled_from(["mm", "kg", "deg", "N/m", "g*mm^2", "N*m/rad", "%", "rpm", "Hz", "",
                     "m//s", "mm^99", "bananas", "s", "rad/s"]))
scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([10**400, -(10**4000), 5e-324, 1e-310, 1e300, -1e300, 0, 0.5, -1, 2]),
    st.floats(allow_nan=True, allow_infinity=True),
    quantity_text,
    st.text(max_size=20),
    st.sampled_from(["", "crank.B", "ground.A", "ground.", ".x", "a.b.c", "theta",
                     "joint.A.coordinate", "equilibrium", "no", "true"]),
)
toml_values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=3),
                            st.dictionaries(st.sampled_from(["a", "b", "mass", "x", "0"]),
                                            inner, max_size=3)),
    max_leaves=8)


def _set(doc: Any, path: tuple[Any, ...], value: Any) -> None:
    for p in path[:-1]:
        doc = doc[p]
    if value is _DELETE:
        del doc[path[-1]]
    else:
        doc[path[-1]] = value


_DELETE = object()


def _load_dict(d: dict[str, Any]) -> None:
    with contextlib.suppress(ToggledynError):
        td.model_from_dict(d)


@settings(max_examples=300, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(site=st.sampled_from(PATHS),
       value=st.one_of(toml_values, st.just(_DELETE)))
def test_a_replaced_value_gives_a_package_error_or_loads(site: tuple[str, tuple[Any, ...]],
                                                         value: Any) -> None:
    name, path = site
    d = copy.deepcopy(MODELS[name])
    _set(d, path, value)
    _load_dict(d)  # any exception but a ToggledynError fails the test


@settings(max_examples=100, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(sorted(MODELS)),
       edits=st.lists(st.tuples(st.floats(0, 1, exclude_max=True),
                                st.binary(min_size=0, max_size=3)), min_size=1, max_size=4))
def test_damaged_bytes_give_a_package_error_or_load(name: str,
                                                    edits: list[tuple[float, bytes]]) -> None:
    raw = bytearray(td.example_path(name).read_bytes())
    for where, new in edits:
        k = int(where * len(raw))
        raw[k:k + len(new)] = new
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "damaged.toml"
        p.write_bytes(bytes(raw))
        with contextlib.suppress(ToggledynError):
            td.load_model(str(p))
