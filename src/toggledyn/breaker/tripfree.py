"""Trip-free results: what the contacts do when a trip arrives during the closing.

Read from a trip-free run (:func:`toggledyn.dynamics.tripfree.simulate_trip_free`):

* ``parted``: every pole's contacts are open at the end of the run (a pole that had
  touched has separated again; one that never touched stayed open);
* ``parting_time_s``: the last pole's contact separation after the trip (s from
  release; NaN when no pole had touched, the contacts never closed);
* ``max_travel_m``: the largest pole travel from the open position over the run (m);
* ``opening_speed_m_s``: the average speed over the breaker's opening window on the
  way back (m/s; NaN when the travel did not reach the window's upper level),
  ``speed_at_separation_m_s`` and ``peak_opening_speed_m_s`` (the largest speed
  towards open after the trip);
* the books: the energy ledger of the whole run and its closure residual.

Travel is measured from the open position, positive towards closed, as for a closing.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from toggledyn.breaker.results import ResultView, _clean, _speed, breaker_of, open_positions
from toggledyn.energy import Ledger, ledger
from toggledyn.model.elements import Mechanism
from toggledyn.result import SimulationResult


@dataclass(frozen=True)
class TripFreePole:
    """One pole of a trip-free run (SI units; NaN where not defined)."""

    name: str
    touched: bool
    parted: bool
    parting_time_s: float = math.nan
    max_travel_m: float = math.nan
    final_travel_m: float = math.nan
    speed_at_separation_m_s: float = math.nan
    opening_speed_m_s: float = math.nan
    peak_opening_speed_m_s: float = math.nan


@dataclass(frozen=True)
class TripFreeResults:
    """The trip-free numbers of one run."""

    trip: str
    trip_time_s: float
    trip_travel_m: float
    status: str
    touched: bool
    parted: bool
    poles: tuple[TripFreePole, ...]
    parting_time_s: float = math.nan
    max_travel_m: float = math.nan
    speed_at_separation_m_s: float = math.nan
    opening_speed_m_s: float = math.nan
    peak_opening_speed_m_s: float = math.nan
    closure_residual_rel: float = math.nan
    closure_J: float = math.nan
    ledger: Ledger | None = None
    engine: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (NaN → None)."""
        d = asdict(self)
        d["poles"] = [asdict(p) for p in self.poles]
        d["ledger"] = self.ledger.as_dict() if self.ledger is not None else None
        return _clean(d)


def trip_free_results(result: SimulationResult, mech: Mechanism, *,
                      x_open: dict[str, float] | None = None) -> TripFreeResults:
    """The trip-free numbers of ``result`` (a :func:`simulate_trip_free` run of
    ``mech``); ``x_open``: the poles' travel channels at the open position (default
    computed)."""
    br = breaker_of(mech)
    if x_open is None:
        x_open = open_positions(mech)
    tf = result.settings.get("trip_free") or {}
    t_trip = tf.get("trip_time_s")
    t_trip = float(t_trip) if t_trip is not None else math.nan
    view = ResultView(result, x_open)
    t = result.t
    after = t >= t_trip if math.isfinite(t_trip) else np.zeros_like(t, dtype=bool)
    poles = []
    for p in br.poles:
        x = view._x(p)
        v = _speed(result, p.travel)
        touches = [e for e in result.events if e.name == p.touch and e.kind in ("touch",
                                                                                "impact")]
        seps = [e for e in result.events if e.name == p.touch and e.kind == "separation"
                and math.isfinite(t_trip) and e.t >= t_trip]
        if f"contact.{p.touch}.force" in result.channels:
            open_end = bool(result[f"contact.{p.touch}.force"][-1] <= 0.0)
        else:  # a hard stop as the touch: open unless the run ends resting on it
            last = max((e for e in result.events if e.name.endswith(p.touch)),
                       key=lambda e: e.t, default=None)
            open_end = not (last is not None and last.kind in ("impact", "rest"))
        t_sep = seps[-1].t if touches and seps else math.nan
        v_sep = abs(float(np.interp(t_sep, t, v))) if math.isfinite(t_sep) else math.nan
        peak_v = float(np.max(-v[after])) if after.any() else math.nan
        x_max = float(np.max(x))
        avg = math.nan
        if br.opening_window is not None:
            w0, w1 = br.opening_window  # travel from open, crossed downwards after the peak
            i_max = int(np.argmax(x))
            ta = _down_crossing(t[i_max:], x[i_max:], w1)
            tb = _down_crossing(t[i_max:], x[i_max:], w0)
            if tb > ta:
                avg = (w1 - w0) / (tb - ta)
        poles.append(TripFreePole(p.name, bool(touches), open_end, t_sep, x_max,
                                  float(x[-1]), v_sep, avg, peak_v))
    books = ledger(result, mech)
    closure = result.channels.get("energy.closure")
    tt = [q.parting_time_s for q in poles]
    trip_x = float(np.interp(t_trip, t, view._x(br.poles[0]))) if math.isfinite(t_trip) \
        else math.nan
    trip = tf.get("trip_at") or {}
    if trip:
        from toggledyn.dynamics.tripfree import Trip

        text = Trip(str(trip["kind"]), float(trip["value"])).describe()
    else:
        text = "none"
    return TripFreeResults(
        trip=text, trip_time_s=t_trip, trip_travel_m=trip_x, status=result.status,
        touched=any(q.touched for q in poles), parted=all(q.parted for q in poles),
        poles=tuple(poles),
        parting_time_s=max(tt) if all(map(math.isfinite, tt)) else math.nan,
        max_travel_m=max(q.max_travel_m for q in poles),
        speed_at_separation_m_s=float(np.mean([q.speed_at_separation_m_s for q in poles])),
        opening_speed_m_s=float(np.mean([q.opening_speed_m_s for q in poles])),
        peak_opening_speed_m_s=max(q.peak_opening_speed_m_s for q in poles),
        closure_residual_rel=books.residual_rel,
        closure_J=float(np.max(np.abs(closure))) if closure is not None else math.nan,
        ledger=books,
        engine={k: result.settings.get(k) for k in ("engine", "provider", "integrator",
                                                    "rtol", "atol")})


def _down_crossing(t: np.ndarray, x: np.ndarray, level: float) -> float:
    """First time the samples x(t) fall to ``level``, linearly interpolated (NaN when
    they do not)."""
    idx = np.nonzero(x <= level)[0]
    if not len(idx):
        return math.nan
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    x0, x1 = x[i - 1], x[i]
    return float(t[i - 1] + (level - x0) / (x1 - x0) * (t[i] - t[i - 1])) if x1 != x0 else float(
        t[i])


def format_trip_free(r: TripFreeResults) -> str:
    """A short text report of the trip-free numbers."""
    def f(v: float, scale: float = 1.0, nd: int = 4) -> str:
        return "-" if not math.isfinite(v) else f"{v * scale:.{nd}g}"
    lines = [f"trip-free: trip at {r.trip} -> t = {f(r.trip_time_s, 1e3)} ms, travel "
             f"{f(r.trip_travel_m, 1e3)} mm",
             f"  contacts touched before parting: {'yes' if r.touched else 'no'}",
             f"  contacts open at the end (parted): {'yes' if r.parted else 'NO'}",
             f"  parting time          {f(r.parting_time_s, 1e3)} ms",
             f"  max travel            {f(r.max_travel_m, 1e3)} mm",
             f"  speed at separation   {f(r.speed_at_separation_m_s)} m/s",
             f"  opening speed (window) {f(r.opening_speed_m_s)} m/s",
             f"  peak opening speed    {f(r.peak_opening_speed_m_s)} m/s",
             f"  books closed to       {f(r.closure_J)} J (relative "
             f"{f(r.closure_residual_rel, 1.0, 3)})",
             f"  engine {r.engine.get('engine')} / provider {r.engine.get('provider')}"]
    return "\n".join(lines)


@dataclass(frozen=True)
class WindowPoint:
    """One trip of the trip-free window: the trip instant as a fraction of the closing
    stroke (time from release to latched) and the trip-free numbers."""

    fraction: float
    result: TripFreeResults


def closing_stroke_s(mech: Mechanism, *, friction: str = "coupled",
                     settings: object | None = None) -> float:
    """The closing stroke's duration (s): release to latched (to the end of the run when
    the closing does not latch), from a normal closing on the coupled engine."""
    from toggledyn.breaker.results import breaker_results
    from toggledyn.dynamics.coupled import CoupledSettings, simulate_coupled

    br = breaker_of(mech)
    if br.closing is None:
        from toggledyn.errors import ModelError

        raise ModelError("the [breaker] table names no closing operation", mech.name)
    op = mech.operation(br.closing)
    opt = settings if isinstance(settings, CoupledSettings) else CoupledSettings.of_operation(op)
    r = simulate_coupled(mech, op, settings=opt, friction=friction)
    b = breaker_results(r, mech, kind="closing")
    return float(b.time_to_latched_s) if math.isfinite(b.time_to_latched_s) else float(r.t[-1])


def trip_free_window(mech: Mechanism, fractions: tuple[float, ...] | list[float], *,
                     friction: str = "coupled", settings: object | None = None,
                     stroke_s: float | None = None, t_end: float | None = None,
                     after_s: float | None = None) -> list[WindowPoint]:
    """Trip-free behaviour against the trip instant across the closing stroke: a trip at
    each ``fraction`` of the stroke (0 … 1 of the time from release to latched, or of
    ``stroke_s`` s).  ``t_end``: end of every run (s, default the closing operation's);
    ``after_s``: or each run ends this long after its trip."""
    from toggledyn.dynamics.tripfree import Trip, simulate_trip_free

    for f in fractions:
        if not (math.isfinite(f) and 0.0 <= f <= 1.0):
            from toggledyn.errors import ModelError

            raise ModelError(f"a trip fraction of the closing stroke must lie in 0 … 1, got "
                             f"{f!r}", "trip window")
    stroke = stroke_s if stroke_s is not None else closing_stroke_s(
        mech, friction=friction, settings=settings)
    xo = open_positions(mech)
    out = []
    for f in fractions:
        tt = f * stroke
        end = t_end if after_s is None else tt + after_s
        r = simulate_trip_free(mech, Trip("time", tt), settings=settings, friction=friction,
                               t_end=end, x_open=xo)
        out.append(WindowPoint(float(f), trip_free_results(r, mech, x_open=xo)))
    return out


def format_window(points: list[WindowPoint]) -> str:
    """The trip-free window as a table: one row per trip instant."""
    def f(v: float, scale: float = 1.0) -> str:
        return "      -" if not math.isfinite(v) else f"{v * scale:7.3f}"
    rows = ["stroke  trip[ms] travel[mm] touched parted part[ms] max[mm] v_open[m/s] "
            "books[J]"]
    for p in points:
        r = p.result
        rows.append(f"{p.fraction * 100:5.0f}%  {f(r.trip_time_s, 1e3)}  "
                    f"{f(r.trip_travel_m, 1e3)}    {'yes' if r.touched else ' no'}    "
                    f"{'yes' if r.parted else ' NO'}  {f(r.parting_time_s, 1e3)} "
                    f"{f(r.max_travel_m, 1e3)}  {f(r.peak_opening_speed_m_s)}    "
                    f"{r.closure_J:.1e}")
    return "\n".join(rows)
