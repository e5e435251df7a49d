"""A simulated motion-analyser test report: breaker quantities against tolerance windows.

A breaker analyser (timing and travel test set, as in the timing tests of IEC
62271-100) reports, for each operation and pole, the quantities below and compares each with
the window of the product's specification.  This module reads them from the breaker
results of a simulated operation (:class:`~toggledyn.breaker.results.BreakerResults`)
and the poles' travel curves; nothing here plots.

Quantities (SI inside; shown in ms, mm, m/s, N):

closing operation
    ``closing_time`` release → first contact touch, per pole (the breaker's closing
    time is the last pole's); ``pole_spread`` last − first pole's touch; ``stroke``
    total travel, from the open position to the rest position at the end;
    ``overtravel`` the largest travel past the rest position at the end; ``rebound``
    (defined here) how far the contact falls back short of its rest position after the
    instant of largest travel; ``wipe`` the contact spring's compression after touch;
    ``bounce_count`` and ``bounce_duration`` (first touch → last re-touch);
    ``touch_speed`` the contact speed at touch; ``average_speed`` over the
    ``[breaker]`` table's ``closing_window``; ``contact_force`` at the end;
    ``time_to_latched``.
opening operation
    ``opening_time`` release → contact separation, per pole; ``pole_spread``;
    ``stroke`` from the closed position to the rest position at the end;
    ``overtravel`` past the open position; ``rebound`` the return towards closed past
    the rest position after the largest travel; ``separation_speed``;
    ``average_speed`` over the ``opening_window``.
speeds over calculation points (both)
    ``[[closing.speeds]]`` / ``[[opening.speeds]]``: the average speed between two
    *calculation points*, each a travel position (``"2 mm"``: travel from the start of
    the operation), a time after release (``"5 ms"``), or an offset from the pole's
    contact event (``{event = "touch", offset = "-2 ms"}`` or
    ``{event = "touch", travel = "-6 mm"}``, or just ``"touch"``; ``event`` is ``"touch"`` or
    ``"separation"``, default the operation's: touch when closing, separation when
    opening).

Tolerances come from a ``[breaker.tolerances]`` table in the model or from a spec file
(:func:`load_spec`) with the same ``[closing]`` / ``[opening]`` tables::

    [closing]
    closing_time = { min = "12 ms", max = "25 ms" }
    pole_spread = { max = "1 ms" }
    bounce_count = [0, 3]
    [[closing.speeds]]
    name = "speed 6 mm before touch"
    from = { event = "touch", travel = "-6 mm" }
    to = { event = "touch" }
    min = "0.6 m/s"
    max = "1.3 m/s"
"""


from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toggledyn.errors import ModelError
from toggledyn.model.tolerances import (
    BREAKER_LEVEL,
    QUANTITIES,
    CalculationPoint,
    OperationTolerances,
    SpeedWindow,
    ToleranceSpec,
    Window,
    load_spec,
    parse_tolerances,
    spec_path,
)

if TYPE_CHECKING:
    from toggledyn.breaker.results import BreakerResults
    from toggledyn.model.elements import Breaker
    from toggledyn.result import SimulationResult

__all__ = ["BREAKER_LEVEL", "QUANTITIES", "AnalyserReport", "CalculationPoint", "Check",
           "OperationTolerances", "SpeedWindow", "ToleranceSpec", "Window", "analyse",
           "calculation_points", "format_report", "load_spec",
           "parse_tolerances", "point_speed", "rebound", "spec_path", "tolerances_of"]

# =============================================================================== measuring
@dataclass(frozen=True)
class Check:
    """One quantity against its window: ``value`` the breaker's figure (SI; the last
    pole for times, the pole farthest out of the window otherwise), ``poles`` per
    pole (empty for breaker-level quantities), ``passed`` all of them inside;
    ``points``: for a speed, each pole's two calculation points ((t s, travel m from the
    start of the operation), ...)."""

    quantity: str
    label: str
    unit: str
    scale: float
    window: Window
    value: float
    poles: dict[str, float]
    pole_passed: dict[str, bool]
    passed: bool
    note: str = ""
    points: dict[str, tuple[tuple[float, float], tuple[float, float]]] = field(
        default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        def f(v: float | None) -> float | None:
            return None if v is None or not math.isfinite(v) else float(v)

        return {"quantity": self.quantity, "label": self.label, "unit_si": _SI[self.unit],
                "display_unit": self.unit, "min": f(self.window.min), "max": f(self.window.max),
                "value": f(self.value), "poles": {k: f(v) for k, v in self.poles.items()},
                "pole_passed": dict(self.pole_passed), "passed": self.passed,
                "note": self.note,
                "calculation_points": {k: [{"t_s": f(a[0]), "travel_m": f(a[1])} for a in v]
                                       for k, v in self.points.items()}}


_SI = {"ms": "s", "mm": "m", "m/s": "m/s", "N": "N", "": ""}


@dataclass(frozen=True)
class AnalyserReport:
    """The analyser test report of one operation: every check and the overall verdict."""

    operation: str
    kind: str
    spec: str
    checks: tuple[Check, ...]
    poles: tuple[str, ...]

    @property
    def passed(self) -> bool:
        """True when every check passes."""
        return all(c.passed for c in self.checks)

    @property
    def pole_passed(self) -> dict[str, bool]:
        """Verdict per pole over its per-pole checks."""
        return {p: all(c.pole_passed.get(p, True) for c in self.checks) for p in self.poles}

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (SI units; NaN → None)."""
        return {"operation": self.operation, "kind": self.kind, "spec": self.spec,
                "passed": self.passed, "pole_passed": self.pole_passed,
                "checks": [c.as_dict() for c in self.checks]}


def _travel_from_start(result: SimulationResult, channel: str, x_open: float,
                       kind: str) -> np.ndarray:
    from toggledyn.breaker.results import pole_travel

    x = result[channel]
    return pole_travel(x, x_open=x_open, x_start=float(x[0]), kind=kind)


def _cross(t: np.ndarray, s: np.ndarray, level: float, after: float = -math.inf) -> float:
    """First time (≥ ``after``) the travel ``s`` reaches ``level`` going forwards."""
    from toggledyn.breaker.results import _crossing_time

    keep = t >= after
    if not keep.any():
        return math.nan
    tt, ss = t[keep], s[keep]
    if ss[0] >= level and math.isfinite(after):
        return float(tt[0])
    return _crossing_time(tt, ss, level)


def rebound(s: np.ndarray) -> float:
    """Rebound of a travel curve ``s`` (m, travel from the start of the operation,
    positive along the motion): after the instant of largest travel, the farthest the
    contact falls back short of its rest position at the end, ``max(s_end − s)`` over the
    samples from that instant on (0 when it never does)."""
    k = int(np.argmax(s))
    return max(0.0, float(s[-1] - np.min(s[k:])))


def _point_at(p: CalculationPoint, t: np.ndarray, s: np.ndarray,
              t_event: float) -> tuple[float, float]:
    """(time s, travel m) of a calculation point on one pole's curve (NaN if never)."""
    if p.kind == "time":
        tp = p.value
    elif p.kind == "event_time":
        tp = t_event + p.value
    elif p.kind == "travel":
        return _cross(t, s, p.value), p.value
    else:
        if not math.isfinite(t_event):
            return math.nan, math.nan
        level = float(np.interp(t_event, t, s)) + p.value
        tp = _cross(t, s, level) if p.value <= 0 else _cross(t, s, level, after=t_event)
        return tp, level
    if not math.isfinite(tp) or tp < t[0] or tp > t[-1]:
        return math.nan, math.nan
    return tp, float(np.interp(tp, t, s))


def calculation_points(sw: SpeedWindow, t: np.ndarray, s: np.ndarray, t_event: float
                       ) -> tuple[tuple[float, float], tuple[float, float]]:
    """The two calculation points of ``sw`` on the travel curve ``s(t)`` (m from the
    start of the operation; ``t_event`` s the pole's touch or separation), as
    ((t, s), (t, s)) in s and m; NaN where a point is never reached."""
    return _point_at(sw.start, t, s, t_event), _point_at(sw.end, t, s, t_event)


def point_speed(sw: SpeedWindow, t: np.ndarray, s: np.ndarray, t_event: float) -> float:
    """Average speed (m/s, magnitude) between the two calculation points of ``sw`` on the
    travel curve ``s(t)`` (m from the start); NaN when a point is never reached."""
    (ta, sa), (tb, sb) = calculation_points(sw, t, s, t_event)
    if not all(map(math.isfinite, (ta, sa, tb, sb))) or ta == tb:
        return math.nan
    return abs((sb - sa) / (tb - ta))


def _check(quantity: str, meta: tuple[str, str, str, float], window: Window,
           per_pole: dict[str, float], overall: float | None = None, note: str = "") -> Check:
    label, _, unit, scale = meta
    pp = {k: window.contains(v) for k, v in per_pole.items()}
    if overall is None:  # the pole farthest outside (or nearest to the edge)
        def badness(v: float) -> float:
            if not math.isfinite(v):
                return math.inf
            lo = -math.inf if window.min is None else window.min - v
            hi = -math.inf if window.max is None else v - window.max
            return max(lo, hi)
        overall = max(per_pole.values(), key=badness) if per_pole else math.nan
    passed = window.contains(overall) and all(pp.values())
    if not math.isfinite(overall) and not note:
        note = "not measured"
    return Check(quantity, label, unit, scale, window, float(overall), per_pole, pp, passed,
                 note)


def analyse(tolerances: ToleranceSpec | OperationTolerances, b: BreakerResults,
            result: SimulationResult, breaker: Breaker, x_open: Mapping[str, float]
            ) -> AnalyserReport:
    """Check the breaker results ``b`` of the simulated operation ``result`` against
    ``tolerances``.  ``breaker``: the model's ``[breaker]`` table (poles, travel
    channels); ``x_open``: each pole's travel channel in the open position (m; see
    :func:`~toggledyn.breaker.results.open_positions`).  Every breaker figure comes from
    ``b``; only stroke, rebound and the calculation-point speeds are read from the
    travel curves."""
    kind = b.kind
    spec_name = ""
    if isinstance(tolerances, ToleranceSpec):
        spec_name = tolerances.name
        ops = tolerances.for_kind(kind)
        if ops is None:
            raise ModelError(f"the spec has no [{kind}] windows for operation "
                             f"{b.operation!r}", tolerances.source or "spec")
    else:
        ops = tolerances
    if ops.kind != kind:
        raise ModelError(f"{ops.kind} windows cannot check the {kind} operation "
                         f"{b.operation!r}", "spec")
    poles = {p.name: p for p in b.poles}
    t = result.t
    curves = {p.name: _travel_from_start(result, p.travel, x_open[p.name], kind)
              for p in breaker.poles}
    meta = QUANTITIES[kind]

    def per(attr: str) -> dict[str, float]:
        return {n: float(getattr(p, attr)) for n, p in poles.items()}

    per_pole: dict[str, dict[str, float]] = {
        "stroke": {n: float(s[-1]) for n, s in curves.items()},
        "rebound": {n: rebound(s) for n, s in curves.items()},
        "overtravel": per("overtravel_m"), "average_speed": per("average_speed_m_s"),
    }
    overall: dict[str, float] = {"pole_spread": b.pole_spread_s}
    if kind == "closing":
        per_pole.update(closing_time=per("touch_time_s"), wipe=per("wipe_m"),
                        bounce_count={n: float(p.bounce_count) for n, p in poles.items()},
                        bounce_duration=per("bounce_duration_s"),
                        touch_speed=per("touch_speed_m_s"), contact_force=per("contact_force_N"))
        overall.update(closing_time=b.closing_time_s, time_to_latched=b.time_to_latched_s)
        events = per("touch_time_s")
    else:
        per_pole.update(opening_time=per("separation_time_s"),
                        separation_speed=per("separation_speed_m_s"))
        overall.update(opening_time=b.opening_time_s)
        events = per("separation_time_s")
    checks: list[Check] = []
    for q, w in ops.windows.items():
        if q in BREAKER_LEVEL:
            checks.append(_check(q, meta[q], w, {}, overall[q]))
        else:
            checks.append(_check(q, meta[q], w, per_pole[q], overall.get(q)))
    for sw in ops.speeds:
        vals = {n: point_speed(sw, t, curves[n], events[n]) for n in curves}
        pts = {n: calculation_points(sw, t, curves[n], events[n]) for n in curves}
        label = f"{sw.name} ({sw.start.describe()} → {sw.end.describe()})"
        c = _check(sw.name, (label, "velocity", "m/s", 1.0), sw.window, vals)
        checks.append(replace(c, points=pts))
    return AnalyserReport(b.operation, kind, spec_name, tuple(checks),
                          tuple(p.name for p in breaker.poles))


# =============================================================================== text
def _num(v: float | None, scale: float, unit: str) -> str:
    if v is None or not math.isfinite(v):
        return "—"
    if unit == "":
        return f"{v * scale:.0f}"
    nd = 0 if unit == "N" else 3
    return f"{v * scale:.{nd}f}"


def format_report(rep: AnalyserReport) -> list[str]:
    """The analyser test report as text lines: one row per quantity, a column per pole,
    the window and PASS/FAIL; the overall verdict last."""
    header = ["quantity", "unit", "min", "max", *rep.poles, "breaker", "verdict"]
    rows = []
    for c in rep.checks:
        row = [c.label, c.unit, _num(c.window.min, c.scale, c.unit),
               _num(c.window.max, c.scale, c.unit)]
        for p in rep.poles:
            if p in c.poles:
                mark = "" if c.pole_passed[p] else " ✗"
                row.append(_num(c.poles[p], c.scale, c.unit) + mark)
            else:
                row.append("")
        row.append(_num(c.value, c.scale, c.unit))
        row.append(("PASS" if c.passed else "FAIL") + (f" ({c.note})" if c.note else ""))
        rows.append(row)
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
              for i, h in enumerate(header)]
    title = (f"analyser test report: operation {rep.operation} ({rep.kind})"
             + (f", spec {rep.spec}" if rep.spec else ""))
    out = [title, "  " + "  ".join(h.ljust(w) if i == 0 else h.rjust(w)
                                   for i, (h, w) in enumerate(zip(header, widths, strict=True)))]
    for r in rows:
        out.append("  " + "  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                                    for i, (c, w) in enumerate(zip(r, widths, strict=True))))
    pp = ", ".join(f"{p} {'PASS' if ok else 'FAIL'}" for p, ok in rep.pole_passed.items())
    out.append(f"  verdict: {'PASS' if rep.passed else 'FAIL'}   poles: {pp}")
    return out


def tolerances_of(mech: Any, spec: str | Path | None = None) -> ToleranceSpec | None:
    """The spec to check ``mech`` against: the file ``spec`` when given, else the model's
    ``[breaker.tolerances]``, else None."""
    if spec is not None:
        return load_spec(spec)
    br = getattr(mech, "breaker", None)
    return getattr(br, "tolerances", None) if br is not None else None
