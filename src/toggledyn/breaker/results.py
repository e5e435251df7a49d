"""Breaker results in the field's vocabulary, read from a simulated operation.

For a model with a ``[breaker]`` table (its poles: each moving contact's travel channel
and the contact or stop whose engagement is *touch*):

* closing: closing time (release → contact touch, the last pole), pole spread, time to
  latched, contact speed at touch, average speed over a travel window, wipe (the
  contact spring's compression after touch) and contact force at the end, overtravel,
  bounce count and bounce duration (first touch → last re-touch);
* opening: opening time (release → contact separation, the last pole), speed at
  separation and over a travel window, overtravel past the open position;
* both: peak joint reactions, peak latch load, the energy ledger and the paper's books.

Travel is measured from the open position (the start of the model's closing
operation), in m, positive towards closed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from toggledyn.energy import Ledger, ledger
from toggledyn.errors import ModelError
from toggledyn.model.elements import Breaker, Mechanism, Pole, Spring
from toggledyn.result import SimulationResult


@dataclass(frozen=True)
class PoleResult:
    """One pole of one operation (SI units; NaN where not defined)."""

    name: str
    touch_time_s: float = math.nan
    touch_speed_m_s: float = math.nan
    average_speed_m_s: float = math.nan
    wipe_m: float = math.nan
    contact_force_N: float = math.nan
    overtravel_m: float = math.nan
    bounce_count: int = 0
    bounce_duration_s: float = 0.0
    separation_time_s: float = math.nan
    separation_speed_m_s: float = math.nan
    closed_at_end: bool = False


@dataclass(frozen=True)
class BreakerResults:
    """The breaker results of one operation (``kind`` ``"closing"`` or ``"opening"``)."""

    operation: str
    kind: str
    status: str
    closed: bool
    latched: bool
    poles: tuple[PoleResult, ...]
    closing_time_s: float = math.nan
    pole_spread_s: float = math.nan
    time_to_latched_s: float = math.nan
    contact_speed_at_touch_m_s: float = math.nan
    average_speed_m_s: float = math.nan
    wipe_m: float = math.nan
    contact_force_N: float = math.nan
    overtravel_m: float = math.nan
    bounce_count: int = 0
    bounce_duration_s: float = 0.0
    opening_time_s: float = math.nan
    opening_speed_m_s: float = math.nan
    speed_at_separation_m_s: float = math.nan
    window_m: tuple[float, float] = (math.nan, math.nan)
    peak_reactions_N: dict[str, float] = field(default_factory=dict)
    latch_load_peak_N: float = math.nan
    closure_residual_rel: float = math.nan
    ledger: Ledger | None = None
    dynamic_margin_pct: float = math.nan
    dynamic_margin_bracket: tuple[float, float] | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (NaN → None)."""
        d = asdict(self)
        d["poles"] = [asdict(p) for p in self.poles]
        d["ledger"] = self.ledger.as_dict() if self.ledger is not None else None
        paper = d["ledger"].get("paper") if d["ledger"] else None
        d["energy_margin_pct"] = paper["energy_margin_pct"] if paper else None
        d["efficiency_eq5_pct"] = paper["efficiency_eq5_pct"] if paper else None
        d["efficiency_table2_pct"] = paper["efficiency_table2_pct"] if paper else None
        return _clean(d)


def _clean(o: Any) -> Any:
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_clean(v) for v in o]
    if isinstance(o, float | np.floating):
        return None if not math.isfinite(float(o)) else float(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def breaker_of(mech: Mechanism) -> Breaker:
    """The model's ``[breaker]`` table, with a clear error when it has none."""
    if mech.breaker is None:
        raise ModelError("the model has no [breaker] table: declare its poles (travel channel "
                         "and touch contact) to get breaker results", mech.name)
    return mech.breaker


def open_positions(mech: Mechanism) -> dict[str, float]:
    """Travel channel value of each pole in the open position: at the start of the
    closing operation (its assemblies settled in equilibrium)."""
    from toggledyn.dynamics.coupled import CoupledOperation

    br = breaker_of(mech)
    op = br.closing or mech.operations[0].name
    co = CoupledOperation(mech, op, friction="off")
    out = {}
    for p in br.poles:
        out[p.name] = _channel_at(co, p.travel, co.theta0)
    return out


def pole_travel(x: np.ndarray, *, x_open: float, x_start: float, kind: str) -> np.ndarray:
    """A pole's travel (m) from its travel channel's values ``x`` (m), as breaker
    analysers show it: for a closing, from the open position ``x_open`` (the channel at
    the start of the closing), positive towards closed; for an opening, from the
    operation's start ``x_start`` (closed), positive along the motion (towards open)."""
    x = np.asarray(x, float)
    return x - x_open if kind == "closing" else x_start - x


def _channel_at(co: Any, name: str, thetas: np.ndarray) -> float:
    from toggledyn.dynamics.coupled import _channel_bodies
    from toggledyn.kinematics.channels import evaluate
    from toggledyn.model.channels import parse_output

    bodies = _channel_bodies(co.mech, name)
    k = next((co.owner[b] for b in bodies if b in co.owner), 0)
    d = co.dyn[k]
    ch = parse_output(co.mech, name)
    ks = d.path.state(float(thetas[k]))
    fe = d.forces.evaluate(ks, 0.0) if ch.kind == "spring" else None
    return float(evaluate(ch, d.system, ks, 0.0, fe))


def _crossing_time(t: np.ndarray, x: np.ndarray, level: float) -> float:
    """First time the samples x(t) reach ``level`` (rising), linearly interpolated."""
    idx = np.nonzero(x >= level)[0]
    if not len(idx):
        return math.nan
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    x0, x1 = x[i - 1], x[i]
    return float(t[i - 1] + (level - x0) / (x1 - x0) * (t[i] - t[i - 1])) if x1 != x0 else float(
        t[i])


def _speed(result: SimulationResult, channel: str) -> np.ndarray:
    """d(channel)/dt (m/s): the assembly's rate for a joint coordinate, else by finite
    differences over distinct sample times."""
    parts = channel.split(".")
    key = f"assembly.{parts[1]}.omega" if parts[0] == "joint" else ""
    if key in result.channels:
        return result[key]
    t, x = result.t, result[channel]
    keep = np.concatenate([[True], np.diff(t) > 0])
    if keep.sum() < 3:
        return np.zeros_like(t)
    v = np.gradient(x[keep], t[keep])
    return np.interp(t, t[keep], v)


def _contact_springs(mech: Mechanism, pole: Pole) -> list[Spring]:
    from toggledyn.dynamics.coupled import _channel_bodies

    bodies = _channel_bodies(mech, pole.travel)
    return [f for f in mech.forces if isinstance(f, Spring) and f.role == "contact"
            and ({f.a.split(".")[0], f.b.split(".")[0]} & bodies)]


@dataclass(frozen=True)
class RunEvent:
    """One event of a run as the breaker numbers read it: kind and name as the engines
    report them, time (s), the approach speed of a touch (m/s) and the assembly an
    event of a stop or latch belongs to; ``index`` is the view's own handle."""

    kind: str
    name: str
    t: float
    speed: float = math.nan
    assembly: str | None = None
    index: int = -1


class RunView(Protocol):
    """What the breaker numbers read from one simulated operation — a sampled
    :class:`~toggledyn.result.SimulationResult` (:class:`ResultView`) or the compiled
    engine's run (``toggledyn.design.fast.KernelView``).  Lengths in m, forces in N,
    times in s."""

    status: str
    events: Sequence[RunEvent]
    primary: str | None  # the first assembly's coordinate (the latch and toggle stop)

    def spring_length_at(self, spring: str, ev: RunEvent) -> float:
        """The spring's length at the event."""

    def final_spring(self, spring: str) -> tuple[float, float]:
        """(length, force) of the spring at the end of the run."""

    def final_contact_force(self, contact: str) -> float:
        """The contact's force at the end of the run."""

    def travel_at(self, pole: Pole, ev: RunEvent) -> tuple[float, float]:
        """(travel from open, its rate) of the pole at the event."""

    def crossing(self, pole: Pole, level: float, kind: str) -> float:
        """The first time the pole's travel from where the run started, in the
        operation's direction, reaches ``level`` (NaN when not known)."""

    def extremes(self, pole: Pole) -> tuple[float, float, float, float]:
        """(first, last, largest, smallest) travel from open over the run (NaN where
        the view does not know)."""


class ResultView:
    """:class:`RunView` of a sampled result (every event time is a sample)."""

    def __init__(self, result: SimulationResult, x_open: dict[str, float]) -> None:
        self.result, self.x_open = result, x_open
        self.status = result.status
        assemblies = result.settings.get("assemblies")
        self.primary = assemblies[0] if isinstance(assemblies, list) and assemblies else None
        events = []
        for e in result.events:
            d = e.data
            speed = float(d.get("approach_speed_m_s", abs(d.get("gap_speed_before", 0.0)))) \
                if e.kind in ("touch", "impact") else math.nan
            events.append(RunEvent(e.kind, e.name, e.t, speed, d.get("assembly")))
        self.events = events

    def _at(self, channel: str, t: float) -> float:
        return float(np.interp(t, self.result.t, self.result[channel]))

    def spring_length_at(self, spring: str, ev: RunEvent) -> float:
        return self._at(f"spring.{spring}.length", ev.t)

    def final_spring(self, spring: str) -> tuple[float, float]:
        r = self.result
        return float(r[f"spring.{spring}.length"][-1]), float(r[f"spring.{spring}.force"][-1])

    def final_contact_force(self, contact: str) -> float:
        return float(self.result[f"contact.{contact}.force"][-1])

    def _x(self, pole: Pole) -> np.ndarray:
        if pole.travel not in self.result.channels:
            raise ModelError(f"the result has no channel {pole.travel!r} (pole {pole.name}); "
                             "simulate the model with its [breaker] table", "breaker")
        return self.result[pole.travel] - self.x_open[pole.name]

    def travel_at(self, pole: Pole, ev: RunEvent) -> tuple[float, float]:
        t = self.result.t
        return (float(np.interp(ev.t, t, self._x(pole))),
                float(np.interp(ev.t, t, _speed(self.result, pole.travel))))

    def crossing(self, pole: Pole, level: float, kind: str) -> float:
        x = self._x(pole)
        trv = x if kind == "closing" else float(x[0]) - x
        return _crossing_time(self.result.t, trv, level)

    def extremes(self, pole: Pole) -> tuple[float, float, float, float]:
        x = self._x(pole)
        return float(x[0]), float(x[-1]), float(np.max(x)), float(np.min(x))


def breaker_results(result: SimulationResult, mech: Mechanism, *,
                    x_open: dict[str, float] | None = None,
                    kind: str | None = None) -> BreakerResults:
    """Breaker results of a simulated closing or opening of ``mech``.

    ``x_open``: open position of each pole's travel channel (default: computed by
    :func:`open_positions`); ``kind``: ``"closing"`` or ``"opening"`` (default from the
    ``[breaker]`` table's operation names, else from the direction of travel)."""
    br = breaker_of(mech)
    if x_open is None:
        x_open = open_positions(mech)
    if kind is None:
        kind = br.kind_of(result.operation)
        if kind is None:
            p0 = br.poles[0]
            x = result[p0.travel]
            kind = "closing" if x[-1] >= x[0] else "opening"
    peaks = {k.split(".")[1]: float(np.max(v)) for k, v in result.channels.items()
             if k.startswith("reaction.") and k.endswith(".magnitude")}
    latch = [float(np.max(v)) for k, v in result.channels.items()
             if k.startswith("latch.") and k.endswith(".magnitude")]
    return breaker_numbers(ResultView(result, x_open), mech, kind, operation=result.operation,
                           books=ledger(result, mech), peak_reactions=peaks,
                           latch_peak=max(latch) if latch else math.nan)


def breaker_numbers(view: RunView, mech: Mechanism, kind: str, *, operation: str,
                    books: Ledger | None, peak_reactions: dict[str, float] | None = None,
                    latch_peak: float = math.nan) -> BreakerResults:
    """The breaker results of one operation read from ``view`` (the one implementation
    every engine's results go through); ``kind``: ``"closing"`` or ``"opening"``;
    ``books``: the run's energy ledger."""
    br = breaker_of(mech)
    ev = view.events
    contacts = {c.name for c in mech.contacts}
    poles: list[PoleResult] = []
    for p in br.poles:
        touches = [e for e in ev if e.name == p.touch and e.kind in ("touch", "impact")]
        seps = [e for e in ev if e.name == p.touch and e.kind in ("separation", "release")]
        if p.touch in contacts:
            F_end = view.final_contact_force(p.touch)
            closed_end = F_end > 0.0
        else:
            last = max((e for e in ev if e.name == p.touch or e.name.endswith(p.touch)),
                       key=lambda e: e.t, default=None)
            closed_end = bool(last is not None and last.kind in ("impact", "rest"))
            F_end = math.nan
        springs = _contact_springs(mech, p)
        x_first, x_last, x_max, x_min = view.extremes(p)
        if kind == "closing":
            t_touch = touches[0].t if touches else math.nan
            v_touch = touches[0].speed if touches else math.nan
            if br.closing_window is not None:
                w0, w1 = br.closing_window
            else:  # 10 % … 90 % of the travel to touch
                gap = view.travel_at(p, touches[0])[0] if touches else x_max
                w0, w1 = 0.1 * gap, 0.9 * gap
            ta, tb = view.crossing(p, w0, kind), view.crossing(p, w1, kind)
            avg = (w1 - w0) / (tb - ta) if tb > ta else math.nan
            wipe = math.nan
            if touches and springs:
                wipe = view.spring_length_at(springs[0].name, touches[0]) - \
                    view.final_spring(springs[0].name)[0]
            if math.isnan(F_end) and springs:
                F_end = abs(view.final_spring(springs[0].name)[1])
            after = [e for e in seps if touches and e.t > t_touch]
            retouch = list(touches[1:])
            bounce_dur = (retouch[-1].t - t_touch) if retouch and after else 0.0
            over = x_max - x_last if touches else math.nan
            poles.append(PoleResult(p.name, t_touch, v_touch, avg, wipe, F_end, over,
                                    len(after), bounce_dur, closed_at_end=closed_end))
        else:
            t_sep = seps[0].t if seps else math.nan
            v_sep = abs(view.travel_at(p, seps[0])[1]) if seps else math.nan
            w0, w1 = br.opening_window or (0.1 * x_first, 0.9 * x_first)
            ta, tb = view.crossing(p, w0, kind), view.crossing(p, w1, kind)
            avg = (w1 - w0) / (tb - ta) if tb > ta else math.nan
            over = (-x_min if x_min < 0 else 0.0) if math.isfinite(x_min) else math.nan
            poles.append(PoleResult(p.name, average_speed_m_s=avg, overtravel_m=over,
                                    separation_time_s=t_sep, separation_speed_m_s=v_sep,
                                    closed_at_end=closed_end,
                                    contact_force_N=F_end if closed_end else 0.0))
    stuck = view.status in ("stuck", "stalled", "lockup")
    closed = all(p.closed_at_end for p in poles) and not stuck
    latched_ev = [e for e in ev if e.kind == "latched"]
    rest_ev = [e for e in ev if e.kind == "rest" and e.assembly == view.primary
               and e.name.startswith("rests on")]
    released = [e for e in ev if e.kind == "release" and e.assembly == view.primary]
    held_end = bool(rest_ev) and (not released or released[-1].t < rest_ev[-1].t)
    latched = closed and (bool(latched_ev) or held_end) if kind == "closing" else False
    t_latched = (latched_ev[0].t if latched_ev else rest_ev[-1].t) if latched else math.nan
    common: dict[str, Any] = {
        "operation": operation, "kind": kind, "status": view.status,
        "closed": closed if kind == "closing" else all(p.closed_at_end for p in poles),
        "latched": latched, "poles": tuple(poles),
        "peak_reactions_N": dict(peak_reactions or {}), "latch_load_peak_N": latch_peak,
        "closure_residual_rel": books.residual_rel if books is not None else math.nan,
        "ledger": books}
    if kind == "closing":
        tt = [p.touch_time_s for p in poles]
        w = br.closing_window or (math.nan, math.nan)
        return BreakerResults(
            **common, closing_time_s=max(tt) if all(map(math.isfinite, tt)) else math.nan,
            pole_spread_s=(max(tt) - min(tt)) if all(map(math.isfinite, tt)) else math.nan,
            time_to_latched_s=t_latched,
            contact_speed_at_touch_m_s=float(np.mean([p.touch_speed_m_s for p in poles])),
            average_speed_m_s=float(np.mean([p.average_speed_m_s for p in poles])),
            wipe_m=min(p.wipe_m for p in poles), contact_force_N=min(
                p.contact_force_N for p in poles),
            overtravel_m=max(p.overtravel_m for p in poles),
            bounce_count=max(p.bounce_count for p in poles),
            bounce_duration_s=max(p.bounce_duration_s for p in poles), window_m=w)
    ts = [p.separation_time_s for p in poles]
    w = br.opening_window or (math.nan, math.nan)
    return BreakerResults(
        **common, opening_time_s=max(ts) if all(map(math.isfinite, ts)) else math.nan,
        pole_spread_s=(max(ts) - min(ts)) if all(map(math.isfinite, ts)) else math.nan,
        speed_at_separation_m_s=float(np.mean([p.separation_speed_m_s for p in poles])),
        opening_speed_m_s=float(np.mean([p.average_speed_m_s for p in poles])),
        overtravel_m=max(p.overtravel_m for p in poles), window_m=w)
