"""Tolerance windows of the simulated analyser test report: the file grammar.

The ``[breaker.tolerances]`` table of a model, or a spec file with the same
``[closing]`` / ``[opening]`` tables at its top level, read into a
:class:`ToleranceSpec` (SI units; the format is in ``docs/model-format.md``).  The
quantities are named here (:data:`QUANTITIES`) and defined and measured by
:mod:`toggledyn.breaker.analyser`; this module only reads and checks the windows, so
that the model layer needs nothing from the breaker layer.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from toggledyn.errors import ModelError, UnitError
from toggledyn.model.units import to_si

#: quantity → (label, dimension, display unit, SI → display factor), per operation kind;
#: :mod:`toggledyn.breaker.analyser` defines and measures each
QUANTITIES: dict[str, dict[str, tuple[str, str, str, float]]] = {
    "closing": {
        "closing_time": ("closing time", "time", "ms", 1e3),
        "pole_spread": ("pole spread", "time", "ms", 1e3),
        "stroke": ("stroke (total travel)", "length", "mm", 1e3),
        "overtravel": ("overtravel", "length", "mm", 1e3),
        "rebound": ("rebound", "length", "mm", 1e3),
        "wipe": ("wipe", "length", "mm", 1e3),
        "bounce_count": ("bounce count", "dimensionless", "", 1.0),
        "bounce_duration": ("bounce duration", "time", "ms", 1e3),
        "touch_speed": ("contact speed at touch", "velocity", "m/s", 1.0),
        "average_speed": ("average speed (closing window)", "velocity", "m/s", 1.0),
        "contact_force": ("contact force at the end", "force", "N", 1.0),
        "time_to_latched": ("time to latched", "time", "ms", 1e3),
    },
    "opening": {
        "opening_time": ("opening time", "time", "ms", 1e3),
        "pole_spread": ("pole spread", "time", "ms", 1e3),
        "stroke": ("stroke (total travel)", "length", "mm", 1e3),
        "overtravel": ("overtravel", "length", "mm", 1e3),
        "rebound": ("rebound", "length", "mm", 1e3),
        "separation_speed": ("contact speed at separation", "velocity", "m/s", 1.0),
        "average_speed": ("average speed (opening window)", "velocity", "m/s", 1.0),
    },
}

#: quantities that belong to the breaker as a whole, not to one pole
BREAKER_LEVEL = {"pole_spread", "time_to_latched"}

_EVENTS = ("touch", "separation")


# =============================================================================== the spec
@dataclass(frozen=True)
class Window:
    """A tolerance window in SI units; ``None`` for an open end."""

    min: float | None = None
    max: float | None = None

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies in the window (a value not measured, NaN, never does)."""
        if value is None or not math.isfinite(value):
            return False
        return (self.min is None or value >= self.min) and (self.max is None or value <= self.max)


@dataclass(frozen=True)
class CalculationPoint:
    """One end of a speed measurement.

    ``kind``: ``"travel"`` (``value`` m of travel from the start of the operation),
    ``"time"`` (``value`` s after release), ``"event_time"`` (``value`` s after the
    pole's ``event``) or ``"event_travel"`` (``value`` m of travel after the event's
    position; negative = before)."""

    kind: str
    value: float
    event: str = ""

    def describe(self) -> str:
        """Short text such as ``touch − 2.000 ms``."""
        if self.kind == "travel":
            return f"{self.value * 1e3:g} mm"
        if self.kind == "time":
            return f"t = {self.value * 1e3:g} ms"
        unit, k = ("ms", 1e3) if self.kind == "event_time" else ("mm", 1e3)
        if self.value == 0:
            return self.event
        sign = "−" if self.value < 0 else "+"
        return f"{self.event} {sign} {abs(self.value) * k:g} {unit}"


@dataclass(frozen=True)
class SpeedWindow:
    """The average speed between two calculation points, with its window (m/s)."""

    name: str
    start: CalculationPoint
    end: CalculationPoint
    window: Window


@dataclass(frozen=True)
class OperationTolerances:
    """The windows of one operation kind (``"closing"`` or ``"opening"``)."""

    kind: str
    windows: dict[str, Window] = field(default_factory=dict)
    speeds: tuple[SpeedWindow, ...] = ()


@dataclass(frozen=True)
class ToleranceSpec:
    """A breaker's tolerance specification: windows for closing and/or opening."""

    name: str
    closing: OperationTolerances | None = None
    opening: OperationTolerances | None = None
    source: str = ""

    def for_kind(self, kind: str) -> OperationTolerances | None:
        """The tolerances of operation kind ``kind`` (None when the spec has none)."""
        return self.closing if kind == "closing" else self.opening if kind == "opening" else None


def _window(raw: Any, dim: str, where: str) -> Window:
    if isinstance(raw, list | tuple):
        if len(raw) != 2:
            raise ModelError(f"a window is [min, max] or {{ min = ..., max = ... }}, got {raw!r}",
                             where)
        lo, hi = raw
    elif isinstance(raw, Mapping):
        unknown = set(raw) - {"min", "max"}
        if unknown:
            raise ModelError(f"unknown key(s) {', '.join(sorted(unknown))}; a window has "
                             "min and/or max", where)
        if not raw:
            raise ModelError("a window needs min, max or both", where)
        lo, hi = raw.get("min"), raw.get("max")
    else:
        raise ModelError(f"a window is [min, max] or {{ min = ..., max = ... }}, got {raw!r}",
                         where)
    vlo = None if lo is None else to_si(lo, dim, f"{where}.min")
    vhi = None if hi is None else to_si(hi, dim, f"{where}.max")
    if vlo is not None and vhi is not None and vlo > vhi:
        raise ModelError(f"min {lo!r} is above max {hi!r}: swap them", where)
    return Window(vlo, vhi)


def _dimension_of(value: str, where: str) -> str:
    from toggledyn.model.units import registry

    try:
        q = registry().Quantity(value)
    except Exception:
        raise UnitError(f"cannot read {value!r}; write a travel such as '2 mm' or a time "
                        "such as '5 ms'", where) from None
    if q.check("[length]"):
        return "length"
    if q.check("[time]"):
        return "time"
    raise UnitError(f"{value!r} is neither a travel (e.g. '2 mm') nor a time (e.g. '5 ms')",
                    where)


def _point(raw: Any, kind: str, where: str) -> CalculationPoint:
    if raw in _EVENTS:
        return CalculationPoint("event_time", 0.0, str(raw))
    if isinstance(raw, str):
        dim = _dimension_of(raw, where)
        return CalculationPoint("travel" if dim == "length" else "time",
                                to_si(raw, dim, where))
    if isinstance(raw, Mapping):
        unknown = set(raw) - {"event", "offset", "travel"}
        if unknown:
            raise ModelError(f"unknown key(s) {', '.join(sorted(unknown))}; a calculation "
                             "point relative to an event has event and offset (a time) or "
                             "travel (a length)", where)
        event = raw.get("event", "touch" if kind == "closing" else "separation")
        if event not in _EVENTS:
            raise ModelError(f"event {event!r} is not one of {', '.join(_EVENTS)}",
                             f"{where}.event")
        if "offset" in raw and "travel" in raw:
            raise ModelError("give offset (a time) or travel (a length), not both", where)
        if "travel" in raw:
            return CalculationPoint("event_travel", to_si(raw["travel"], "length",
                                                          f"{where}.travel"), event)
        return CalculationPoint("event_time", to_si(raw.get("offset", 0.0), "time",
                                                    f"{where}.offset"), event)
    raise ModelError(f"a calculation point is a travel ('2 mm'), a time after release "
                     f"('5 ms') or a table {{ event = 'touch', offset = '-2 ms' }}; got {raw!r}",
                     where)


def _operation(raw: Any, kind: str, where: str) -> OperationTolerances:
    if not isinstance(raw, Mapping):
        raise ModelError(f"expected a table of windows, got {raw!r}", where)
    known = QUANTITIES[kind]
    windows: dict[str, Window] = {}
    speeds: list[SpeedWindow] = []
    for key, value in raw.items():
        w = f"{where}.{key}"
        if key == "speeds":
            if not isinstance(value, list):
                raise ModelError("speeds is an array of tables: write [[" + where
                                 + ".speeds]]", w)
            for i, s in enumerate(value):
                ws = f"{w}[{i}]"
                if not isinstance(s, Mapping):
                    raise ModelError(f"expected a table, got {s!r}", ws)
                allowed = {"name", "from", "to", "min", "max"}
                unknown = set(s) - allowed
                if unknown:
                    raise ModelError(f"unknown key(s) {', '.join(sorted(unknown))}; allowed: "
                                     f"{', '.join(sorted(allowed))}", ws)
                for req in ("from", "to"):
                    if req not in s:
                        raise ModelError(f"missing calculation point {req!r}", ws)
                name = s.get("name", f"speed {i + 1}")
                if not isinstance(name, str):
                    raise ModelError(f"name must be a text, got {name!r}", f"{ws}.name")
                a, b = _point(s["from"], kind, f"{ws}.from"), _point(s["to"], kind, f"{ws}.to")
                win = _window({k: s[k] for k in ("min", "max") if k in s}, "velocity", ws)
                if a == b:
                    raise ModelError("from and to are the same point: no speed between them",
                                     ws)
                speeds.append(SpeedWindow(name, a, b, win))
            continue
        if key not in known:
            raise ModelError(f"unknown quantity {key!r} for the {kind} operation; known: "
                             f"{', '.join(known)}, speeds", w)
        windows[key] = _window(value, known[key][1], w)
    return OperationTolerances(kind, windows, tuple(speeds))


def parse_tolerances(raw: Any, where: str = "breaker.tolerances", name: str = "",
                     file: bool = False) -> ToleranceSpec:
    """A :class:`ToleranceSpec` from a table with ``closing`` and/or ``opening`` sub-tables
    (the model's ``[breaker.tolerances]``, or a spec file's top level when ``file``);
    errors name ``where`` and the key at fault."""
    pre = f"{where}: " if file else f"{where}."
    if not isinstance(raw, Mapping):
        raise ModelError(f"expected a table with [closing] and/or [opening] windows, got "
                         f"{raw!r}", where)
    unknown = set(raw) - {"closing", "opening", "name", "description", "schema_version"}
    if unknown:
        raise ModelError(f"unknown key(s) {', '.join(sorted(unknown))}; allowed: closing, "
                         "opening, name, description, schema_version", where)
    if "closing" not in raw and "opening" not in raw:
        raise ModelError("no windows: add a [closing] or [opening] table", where)
    return ToleranceSpec(
        name=str(raw.get("name", name)),
        closing=_operation(raw["closing"], "closing", f"{pre}closing")
        if "closing" in raw else None,
        opening=_operation(raw["opening"], "opening", f"{pre}opening")
        if "opening" in raw else None,
        source=where)


def spec_path(source: str | Path) -> Path:
    """A spec file: ``source`` itself, or the bundled spec of that name (e.g.
    ``"vacuum-breaker"`` → ``examples/specs/vacuum-breaker.toml``)."""
    p = Path(source)
    if p.is_file():
        return p
    from importlib import resources

    d = Path(str(resources.files("toggledyn.examples"))) / "specs"
    q = d / f"{source}.toml"
    if p.suffix == "" and q.is_file():
        return q
    known = ", ".join(sorted(x.stem for x in d.glob("*.toml")))
    raise ModelError(f"spec {str(source)!r} is neither a file nor a bundled spec "
                     f"(bundled: {known})")


def load_spec(source: str | Path) -> ToleranceSpec:
    """Read a tolerance spec file (TOML with ``[closing]`` / ``[opening]`` tables)."""
    p = spec_path(source)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"not valid TOML: {exc}", str(p)) from None
    return parse_tolerances(data, where=str(p), name=str(data.get("name", p.stem)), file=True)
