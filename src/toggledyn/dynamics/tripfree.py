"""Trip-free operation: a trip command while the breaker is closing.

A breaker mechanism must be *trip-free*: a trip arriving during the closing stroke must
open the contacts whatever the closing mechanism does.  In the reference topology the
trip releases the latched link (a body the closing operation locks and the opening
operation frees): from that instant the main linkage has one degree of freedom more —
the closing crank still driven by its spring, and the collapsing toggle driven by the
trip and opening springs.

The run has two phases in the one coupled engine (:mod:`toggledyn.dynamics.coupled`,
the exact provider; trip-free is not available on the tabulated engine, whose kernel
is one-degree-of-freedom, and the result's settings say so):

1. the closing operation as it is, up to the trip (a time after release, or a travel
   of the first pole from the open position);
2. the same operation with the latch released: the released bodies move, the opening
   operation's coordinate (the latch pivot) becomes a further coordinate of the main
   assembly, every coordinate and rate starts where phase 1 left it (the latch at rest
   in its latched pose), with the same spring free lengths and the contacts' approach
   speeds carried over.

What ends the crank's stroke after a trip is the model's own elements: the collapsed
linkage comes to rest on its stops (the open buffer) and the remaining motion of the
crank and latch — one degree of freedom once the shaft rests on the buffer — is
stopped by the closing spring running slack (a tension-only spring), the trip spring
and the joint friction.  No stop is invented by the engine; a model whose crank needs
an end stop declares it as a hard stop.

The result joins both phases on one time axis; energy accumulators (damper, contact,
friction and impact losses) continue across the trip, so the books close over the
whole run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from toggledyn.dynamics.guards import Limits
from toggledyn.errors import ModelError
from toggledyn.model.elements import AssemblyStart, Mechanism, Operation, StopCondition
from toggledyn.result import Event, SimulationResult

#: the guards of a trip-free run's phases: as a one-DOF run's, with 10 min of wall time
TRIP_FREE_LIMITS = Limits(max_wall_s=600.0)

#: channels that accumulate a loss (J): phase 2 continues from phase 1's final value
_ACCUMULATED = ("energy.dissipated", "energy.contact", "energy.friction", "energy.impact")


@dataclass(frozen=True)
class Trip:
    """When the trip command acts: ``kind`` ``"time"`` (``value`` s after release) or
    ``"travel"`` (``value`` m of the first pole's travel from the open position)."""

    kind: str
    value: float

    def __post_init__(self) -> None:
        if self.kind not in ("time", "travel"):
            raise ModelError(f"a trip acts at a time or a travel, got {self.kind!r}",
                             "trip-at")
        if not (math.isfinite(self.value) and self.value >= 0):
            raise ModelError(f"the trip instant must be a finite value >= 0, got "
                             f"{self.value!r}", "trip-at")

    @classmethod
    def parse(cls, text: str) -> Trip:
        """``"10ms"``, ``"0.01 s"`` (time after release) or ``"5mm"`` (travel)."""
        from toggledyn.model.units import to_si

        s = str(text).strip()
        for kind, dim in (("time", "time"), ("travel", "length")):
            try:
                return cls(kind, float(to_si(s, dim, "trip-at")))
            except ModelError:
                continue
        raise ModelError(f"cannot read {text!r} as a time (e.g. 10ms) or a travel (e.g. "
                         "5mm)", "trip-at")

    def describe(self) -> str:
        """The trip instant in the units an engineer reads (ms or mm)."""
        return (f"{self.value * 1e3:g} ms after release" if self.kind == "time"
                else f"{self.value * 1e3:g} mm of travel")


def trip_operation(mech: Mechanism, closing: Operation) -> tuple[Operation, tuple[str, ...],
                                                                 AssemblyStart]:
    """The closing operation with the latch released: the bodies the closing locks and
    the breaker's opening operation frees, and the opening operation's coordinate as a
    further coordinate.  Returns (operation, released bodies, further coordinate)."""
    br = mech.breaker
    if br is None or br.opening is None:
        raise ModelError("trip-free operation needs a [breaker] table naming its opening "
                         "operation (the latch it releases)", mech.name)
    opening = mech.operation(br.opening)
    released = tuple(b for b in closing.locked if b not in opening.locked)
    if not released:
        raise ModelError(f"the closing operation {closing.name!r} locks no body that the "
                         f"opening operation {opening.name!r} frees: there is no latch to "
                         "release on a trip", mech.name)
    further = AssemblyStart(opening.coordinate, None, 0.0, opening.offset)
    op2 = replace(closing, locked=tuple(b for b in closing.locked if b not in released),
                  free_coordinates=(*closing.free_coordinates, further), stops=())
    return op2, released, further


def simulate_trip_free(mech: Mechanism, trip: Trip, *, operation: str | None = None,
                       settings: object | None = None, friction: str = "coupled",
                       t_end: float | None = None,
                       x_open: Mapping[str, float] | None = None,
                       limits: Limits | None = None,
                       theta0s: Mapping[str, float] | None = None,
                       guesses: Mapping[str, float] | None = None,
                       free_lengths: Mapping[str, float] | None = None) -> SimulationResult:
    """Close ``mech`` (its breaker's closing operation, or ``operation``) and trip it at
    ``trip``; returns the joined run (see the module docstring).  ``x_open``: the
    poles' travel channel values at the open position (for a trip at a travel;
    default: computed).  ``t_end`` (s): end of the whole run (default the closing
    operation's).  ``limits``: the guards of each phase (default
    :data:`TRIP_FREE_LIMITS`: the two-DOF phase takes some 20–60 s of wall time on a
    shared machine, more than a one-DOF run's default guard).  ``theta0s``,
    ``guesses``, ``free_lengths``: a start other than the closing's declared one (the
    state a previous operation left, as :class:`CoupledOperation` takes them: start
    coordinates, equilibrium guesses by coordinate joint, spring free lengths)."""
    from toggledyn.dynamics.coupled import CoupledOperation, CoupledSettings, simulate_coupled
    from toggledyn.kinematics.system import System

    limits = limits or TRIP_FREE_LIMITS
    br = mech.breaker
    name = operation or (br.closing if br is not None else None)
    if name is None:
        raise ModelError("trip-free operation needs a [breaker] table naming its closing "
                         "operation", mech.name)
    closing = mech.operation(name)
    opt = settings if isinstance(settings, CoupledSettings) else CoupledSettings.of_operation(
        closing)
    tf = closing.t_end if t_end is None else float(t_end)
    op2, released, further = trip_operation(mech, closing)
    co1 = CoupledOperation(mech, closing, friction=friction, theta0s=theta0s,
                           guesses=guesses, free_lengths=free_lengths)
    stops: list[StopCondition] = []
    t1_end = tf
    if trip.kind == "time":
        if trip.value >= tf:
            raise ModelError(f"the trip at {trip.describe()} lies after the end of the run "
                             f"({tf * 1e3:g} ms); raise t_end", "trip-at")
        t1_end = trip.value
    else:
        if br is None or not br.poles:
            raise ModelError("a trip at a travel needs the [breaker] poles", mech.name)
        pole = br.poles[0]
        x0 = (x_open[pole.name] if x_open is not None
              else _channel_at_start(co1, pole.travel))
        stops.append(StopCondition(pole.travel, x0 + trip.value, 1, True,
                                   f"trip at {trip.describe()}"))
    phase1_opt = replace(opt, t_out=None) if opt.t_out is not None else opt
    if trip.kind == "time" and trip.value == 0.0:
        r1 = None
    else:
        r1 = simulate_coupled(mech, closing, settings=phase1_opt, friction=friction,
                              t_end=t1_end, stops=stops or None, compiled=co1, limits=limits)
    tripped = r1 is None or (r1.status in ("stop", "t_end") and (
        trip.kind == "time" or r1.status == "stop"))
    if r1 is not None and not tripped:  # the stroke ended before the travel was reached
        r1.settings.update(_declared(trip, None, released, further.coordinate, False))
        return r1
    t_trip = 0.0 if r1 is None else float(r1.t[-1])
    # ---------------------------------------------------------------- phase 2 start
    thetas2: dict[str, float] = {}
    omega0s: dict[str, float] = {}
    for k, p in enumerate(co1.parts):
        if r1 is None:
            thetas2[p.coordinate] = float(co1.theta0[k])
            omega0s[p.coordinate] = float(co1.omega0[k])
        else:
            thetas2[p.coordinate] = float(r1.channels[f"assembly.{p.coordinate}.theta"][-1])
            omega0s[p.coordinate] = float(r1.channels[f"assembly.{p.coordinate}.omega"][-1])
    main = co1.parts[0]
    free_main = [b for b in mech.bodies if b.name in main.bodies or b.name in released]
    q = np.empty(3 * len(free_main))
    ks0 = co1.state_of(0, co1.theta0) if r1 is None else None
    for i, b in enumerate(free_main):
        if b.name in released:
            q[3 * i:3 * i + 2] = System._drawn_cg(b)
            q[3 * i + 2] = b.pose[2]
        elif r1 is not None:
            q[3 * i:3 * i + 3] = [float(r1.channels[f"body.{b.name}.{c}"][-1])
                                  for c in ("x", "y", "angle")]
        else:
            assert ks0 is not None
            j = co1.dyn[0].system.body_index[b.name]
            q[3 * i:3 * i + 3] = ks0.q[3 * j:3 * j + 3]
    co2 = CoupledOperation(mech, op2, free_lengths=co1.free_lengths, theta0s=thetas2,
                           friction=friction, configurations={main.coordinate: q})
    speeds = None if r1 is None else dict(zip([c.element.name for c in co1.contacts],
                                              co1.v_in.tolist(), strict=True))
    opt2 = opt
    if opt.t_out is not None:
        later = tuple(t - t_trip for t in opt.t_out if t > t_trip)
        opt2 = replace(opt, t_out=later or None)
    r2 = simulate_coupled(mech, op2, settings=opt2, friction=friction,
                          t_end=tf - t_trip, compiled=co2, omega0s=omega0s,
                          contact_speeds=speeds, limits=limits)
    out = _join(r1, r2, t_trip, released, further.coordinate, trip)
    out.settings.update(_declared(trip, t_trip, released, further.coordinate, True))
    return out


def _channel_at_start(co: object, channel: str) -> float:
    """Value of ``channel`` (a pole's travel) at the start of the compiled closing
    operation ``co`` (the open position)."""
    from toggledyn.dynamics.coupled import CoupledOperation, _channel_bodies
    from toggledyn.kinematics.channels import evaluate
    from toggledyn.model.channels import parse_output

    assert isinstance(co, CoupledOperation)
    bodies = _channel_bodies(co.mech, channel)
    k = next((co.owner[b] for b in bodies if b in co.owner), 0)
    ks = co.state_of(k, co.theta0)
    return float(evaluate(parse_output(co.mech, channel), co.dyn[k].system, ks, 0.0, None))


def _declared(trip: Trip, t_trip: float | None, released: tuple[str, ...], coordinate: str,
              tripped: bool) -> dict[str, object]:
    return {"engine": "coupled", "provider": "exact",
            "trip_free": {"trip_at": {"kind": trip.kind, "value": trip.value},
                          "tripped": tripped, "trip_time_s": t_trip,
                          "released": list(released), "further_coordinate": coordinate,
                          "engine_required": "coupled"}}


def _join(r1: SimulationResult | None, r2: SimulationResult, t_trip: float,
          released: tuple[str, ...], coordinate: str, trip: Trip) -> SimulationResult:
    """Both phases on one time axis (phase 2's first sample, the trip instant, kept
    once), losses accumulated across the trip, the books recomputed over the whole."""
    if r1 is None:
        ch = {k: v.copy() for k, v in r2.channels.items()}
        events = list(r2.events)
        t = r2.t.copy()
        theta, omega, alpha = r2.theta, r2.omega, r2.alpha
    else:
        m1 = len(r1.t)
        m2 = len(r2.t) - 1  # the trip instant is phase 1's last sample
        ch = {}
        for name in sorted(set(r1.channels) | set(r2.channels)):
            a = r1.channels.get(name)
            b = r2.channels.get(name)
            if b is None:  # the released latch carries no load any more
                b = np.zeros(m2 + 1)
            if a is None:  # the released bodies rest in their latched pose until the trip
                still = name.endswith((".theta", ".x", ".y", ".angle", ".length"))
                a = np.full(m1, b[0] if still else 0.0)
            b = b[1:]
            if name in _ACCUMULATED or (name.endswith((".dissipated", ".energy"))
                                        and name.startswith(("contact.", "friction."))):
                b = b + a[-1]
            ch[name] = np.concatenate((a, b))
        t = np.concatenate((r1.t, r2.t[1:] + t_trip))
        theta = np.concatenate((r1.theta, r2.theta[1:]))
        omega = np.concatenate((r1.omega, r2.omega[1:]))
        alpha = np.concatenate((r1.alpha, r2.alpha[1:]))
        events = [e for e in r1.events if e.kind not in ("t_end", "stop")]
        events.append(Event("trip", "trip", t_trip, float(r1.theta[-1]), float(r1.omega[-1]),
                            f"trip at {trip.describe()}: {', '.join(released)} released, "
                            f"{coordinate} a further coordinate", {"released": list(released)}))
        for e in r2.events:
            data = dict(e.data)
            events.append(replace(e, t=e.t + t_trip, data=data))
    E = (ch["energy.total"] + ch["energy.dissipated"] + ch["energy.friction"]
         + ch["energy.impact"] + ch["energy.contact"])
    ch["energy.closure"] = E - E[0]
    settings = dict(r2.settings)
    settings["phases"] = [r1.settings if r1 is not None else None, r2.settings]
    return SimulationResult(
        t=t, theta=theta, omega=omega, alpha=alpha, channels=ch, events=tuple(events),
        success=r2.success, message=r2.message, status=r2.status, settings=settings,
        model=r2.model, operation=r2.operation, coordinate_unit=r2.coordinate_unit,
        output=r2.output, joints=r2.joints)
