"""Operating sequences: back to back (``O-C-O``) and rated sequences with dead times
(``O-0.3s-CO-3min-CO``, ``CO-15s-CO``, ``O-3min-CO-3min-CO``).

Grammar (:func:`parse_sequence`): steps joined by ``-`` (or an en/em dash or a comma),
each an *operation* — ``O`` (open), ``C`` (close), ``CO`` (close, then open at once) or
``CO@10ms`` / ``CO@5mm`` (a *trip-free* CO, IEC 62271-100: a close with the trip
command at that instant, a time after the close's release or a travel of the first pole
from open, run by :func:`toggledyn.dynamics.tripfree.simulate_trip_free`) — or a *dead
time* between two operations, a non-negative number with the unit ``s``, ``ms`` or
``min`` (``0.3s``, ``300 ms``, ``3min``).  Two operations without a dead time between
them run back to back.  A sequence starts and ends with an operation and alternates as
a breaker can: ``O`` needs a closed breaker, ``C`` and ``CO`` an open one; a trip-free
CO ends with the breaker open.

The sequence clock (s, from the release of the first operation):

* an operation after a dead time starts that dead time after the end of the previous
  operation's run (the model's ``t_end`` or a terminal stop);
* back to back (no dead time): at the end of the previous run;
* the ``O`` of a ``CO`` gets its command as soon as the close has latched (the
  breaker's own logic without trip-free operation: the trip latch can release only
  once the closing has latched), at ``start + time_to_latched_s`` of the close; when
  the close did not latch, at the end of the close's run.  The opening simulation
  starts from the state the close's run ended in; the kinetic energy the close still
  had at its latched instant (the motion of that state not carried over, J) is
  reported as ``kinetic_at_command_J``, for the reference model about 5e-10 J.

Each operation starts from the state the previous one left (``start = "previous"``):
its locked bodies are held where they were, the moving bodies start where they came
to rest.  An operation declared with ``start = "declared"`` follows a *return* — the
charging motor recharges the closing spring and the trip latch resets, bringing the
linkage to the operation's declared start; the work of that return (the change of
every element's stored energy between the previous end and the new start) is booked
as ``return_work_J``, so the books of the whole sequence close.

A trip-free CO is one run (the close and, from the trip, the released linkage with two
degrees of freedom) and one row of the summary: its ``parted`` column says whether the
contacts are open at its end, its time is the parting time (from its release; none when
the contacts never touched) and its speed the average opening speed.  It starts like a C
(its declared start after a return, or the state the previous step left) and discharges
the closing spring like a C: the next closing needs the recharge.

The sequence starts with the closing spring charged.  The recharge begins when a
closing latches (or its run ends, if it did not latch — a trip-free CO never latches);
a model declaring ``[breaker] recharge_time`` gets an error naming the step when the
next closing would start before the recharge is complete.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from toggledyn.breaker.results import BreakerResults, breaker_of, breaker_results, open_positions
from toggledyn.breaker.tripfree import trip_free_results
from toggledyn.errors import ModelError
from toggledyn.kinematics.system import rot
from toggledyn.model.elements import Mechanism
from toggledyn.result import SimulationResult

#: the separators between steps: hyphen, en dash, em dash, comma
SEPARATORS = "-\u2013\u2014,"
#: dead-time units and their value in seconds
DEAD_TIME_UNITS = {"ms": 1e-3, "s": 1.0, "min": 60.0}
OPERATIONS = ("O", "C", "CO")
EXAMPLE = "'O-0.3s-CO-3min-CO'"
_NUMBER = re.compile(r"^(?P<num>(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*(?P<unit>\S*)$")
_TRIP = re.compile(r"^(?P<op>[A-Za-z]+)\s*@\s*(?P<at>.*)$")


@dataclass(frozen=True)
class PlannedStep:
    """One operation of a parsed sequence: ``operation`` ``"O"``, ``"C"`` or ``"CO"``,
    the dead time before it (s; 0 back to back or first) and its step number (from 1)."""

    index: int
    operation: str
    dead_time_s: float = 0.0
    dead_time_text: str = ""
    #: a trip-free CO: the trip instant as written (``"10ms"``, ``"5mm"``), else ""
    trip_text: str = ""

    @property
    def trip(self) -> Any:
        """The :class:`~toggledyn.dynamics.tripfree.Trip` of a trip-free CO (None
        otherwise)."""
        if not self.trip_text:
            return None
        from toggledyn.dynamics.tripfree import Trip

        return Trip.parse(self.trip_text)

    @property
    def text(self) -> str:
        """The step as written in a sequence (``CO@10ms``)."""
        return f"{self.operation}@{self.trip_text}" if self.trip_text else self.operation


def _fail(sequence: str, message: str) -> ModelError:
    return ModelError(f"{message} (in {sequence!r}; a rated sequence is written like "
                      f"{EXAMPLE} or 'CO-15s-CO')", "sequence")


def _dead_time(token: str) -> tuple[float, str] | None:
    """(seconds, unit) of a dead-time token such as ``0.3s``; None when it is no number."""
    m = _NUMBER.match(token)
    if m is None:
        return None
    return float(m.group("num")), m.group("unit")


def _trip_step(sequence: str, tok: str, nxt: str | None) -> str:
    """The trip instant of a trip-free token ``CO@…`` (checked: a time after release or
    a travel, non-negative); a :class:`ModelError` naming the token otherwise."""
    from toggledyn.dynamics.tripfree import Trip

    m = _TRIP.match(tok)
    assert m is not None
    op, at = m.group("op").upper(), m.group("at").strip()
    if op != "CO":
        raise _fail(sequence, f"{tok!r}: only a CO takes a trip instant (a trip-free CO, "
                              "the close tripped while it closes), e.g. 'CO@10ms' or "
                              "'CO@5mm'")
    if not at:
        if nxt is not None and _dead_time(nxt) is not None:
            raise _fail(sequence, f"'{tok}-{nxt}': a negative trip instant; give the trip "
                                  "as a time after the close's release or a pole travel "
                                  "from open, zero or more, e.g. 'CO@10ms' or 'CO@5mm'")
        raise _fail(sequence, f"{tok!r}: the trip instant after '@' is missing; write "
                              "e.g. 'CO@10ms' (10 ms after the close's release) or "
                              "'CO@5mm' (at 5 mm of pole travel)")
    try:
        Trip.parse(at)
    except ModelError as exc:
        raise _fail(sequence, f"{tok!r}: cannot read the trip instant {at!r} ({exc}); "
                              "write a time such as '10ms' or a travel such as '5mm'") from None
    return at


def parse_sequence(sequence: str) -> tuple[PlannedStep, ...]:
    """The operations of ``sequence`` with their dead times (s), checked: every bad
    token is a :class:`ModelError` naming it and the fix."""
    if not isinstance(sequence, str) or not sequence.strip():
        raise _fail(str(sequence), "the sequence is empty: give operations O, C or CO")
    tokens = [t.strip() for t in re.split(f"[{SEPARATORS}]", sequence)]
    steps: list[PlannedStep] = []
    dead: tuple[float, str] | None = None  # a dead time waiting for its operation
    last: str | None = None  # "op" or "dead"
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        nxt = tokens[i + 1] if i + 1 < len(tokens) else None
        if not tok:
            if nxt is not None and nxt and _dead_time(nxt) is not None and last != "dead":
                raise _fail(sequence, f"negative dead time '-{nxt}': a dead time is the "
                                      "time between two operations, zero or more")
            where = ("at the start" if i == 0 else "at the end" if nxt is None
                     else f"after {tokens[i - 1]!r}")
            raise _fail(sequence, f"an empty step {where} (a '-' with nothing on one side): "
                                  "join each two operations by one '-', with an optional dead "
                                  "time between them, e.g. 'O-C' or 'O-0.3s-C'")
        up = tok.upper().replace(" ", "")
        dt = _dead_time(tok)
        if _TRIP.match(tok):
            at = _trip_step(sequence, tok, nxt)
            steps.append(PlannedStep(len(steps) + 1, "CO", dead[0] if dead else 0.0,
                                     dead[1] if dead else "", at))
            dead, last = None, "op"
        elif up in OPERATIONS:
            steps.append(PlannedStep(len(steps) + 1, up, dead[0] if dead else 0.0,
                                     dead[1] if dead else ""))
            dead, last = None, "op"
        elif dt is not None:
            value, unit = dt
            if not unit:
                raise _fail(sequence, f"dead time {tok!r} has no unit: write '{tok}s', "
                                      f"'{tok}ms' or '{tok}min'")
            if unit not in DEAD_TIME_UNITS:
                raise _fail(sequence, f"dead time {tok!r}: unit {unit!r} is not one of "
                                      f"{', '.join(DEAD_TIME_UNITS)} (e.g. '0.3s', '300ms', "
                                      "'3min')")
            if last is None:
                raise _fail(sequence, f"the sequence starts with the dead time {tok!r}: it "
                                      "starts with an operation (O, C or CO)")
            if last == "dead":
                raise _fail(sequence, f"two dead times in a row ({tokens[i - 1]!r}, {tok!r}): "
                                      "give one dead time between two operations")
            seconds = value * DEAD_TIME_UNITS[unit]
            if not math.isfinite(seconds):
                raise _fail(sequence, f"dead time {tok!r} is not a finite time")
            dead, last = (seconds, tok), "dead"
        else:
            hint = (" (IEC writes t and t' for the rated dead times: give their values, "
                    "e.g. 0.3s and 3min)" if up in ("T", "T'") else "")
            raise _fail(sequence, f"unknown step {tok!r}: operations are O, C and CO; dead "
                                  f"times a number with s, ms or min, e.g. '0.3s'{hint}")
        i += 1
    if last == "dead":
        raise _fail(sequence, f"the sequence ends with the dead time {tokens[-1]!r}: it ends "
                              "with an operation (O, C or CO)")
    state = "closed" if steps[0].operation == "O" else "open"
    for s in steps:
        need = "closed" if s.operation == "O" else "open"
        if state != need:
            raise _fail(sequence, f"step {s.index} {s.text!r}: the breaker is {state} "
                                  f"there and {'an opening' if need == 'closed' else 'a closing'}"
                                  f" needs it {need}; O follows a C, and C or CO an O or a CO")
        state = "open" if s.operation in ("O", "CO") else "closed"
    return tuple(steps)


@dataclass(frozen=True)
class Step:
    """One operation of a sequence: its result, breaker results and the return work
    (J) done on the mechanism before it (0 when it starts from the previous state);
    ``step``/``part``: the sequence step (from 1) and its operation (``O``, ``C`` or
    ``CO``); ``start_s``: its start on the sequence clock (s); ``dead_time_s``: the dead
    time before it; ``kinetic_at_command_J``: for the O of a CO, the close's kinetic
    energy at the open command (see the module docstring), else 0; ``returned``: a
    return (recharge, latch reset) brought the mechanism to this operation's declared
    start (otherwise ``return_work_J`` is the rounding-level difference of the stored
    energy between the previous end and this start, booked all the same)."""

    letter: str
    operation: str
    result: SimulationResult
    breaker: BreakerResults
    return_work_J: float
    start_potential_J: float
    end_potential_J: float
    step: int = 1
    part: str = ""
    start_s: float = 0.0
    dead_time_s: float = 0.0
    kinetic_at_command_J: float = 0.0
    returned: bool = False
    #: a trip-free CO: its trip-free numbers (:class:`TripFreeResults`), else None
    trip_free: Any = None

    @property
    def duration_s(self) -> float:
        """Length of the operation's run (s)."""
        return float(self.result.t[-1] - self.result.t[0])

    def row(self) -> dict[str, Any]:
        """This operation's line of the summary table: the breaker results' times,
        speeds and latching, and its ledger split into energy released by the elements
        that gave energy up, stored in those that took it, dissipated (friction,
        impacts, contacts, dampers), and the return (recharge) work before it (J)."""
        b = self.breaker
        tf = self.trip_free
        L = b.ledger if tf is None else tf.ledger
        closing = b.kind == "closing"
        released = sum(v for v in L.released.values() if v > 0.0) if L else math.nan
        stored = -sum(v for v in L.released.values() if v < 0.0) if L else math.nan
        if tf is not None:  # a trip-free CO: parting time and opening speed
            time_s, speed = tf.parting_time_s, tf.opening_speed_m_s
            closed, latched, kind = tf.touched, False, "trip-free"
        else:
            time_s = b.closing_time_s if closing else b.opening_time_s
            speed = b.contact_speed_at_touch_m_s if closing else b.opening_speed_m_s
            closed, latched, kind = b.closed, b.latched, b.kind
        return {"step": self.step, "part": self.part, "operation": self.letter,
                "name": self.operation, "kind": kind, "start_s": self.start_s,
                "dead_time_s": self.dead_time_s,
                "time_s": time_s, "speed_m_s": speed,
                "closed": closed, "latched": latched,
                "trip_s": tf.trip_time_s if tf is not None else None,
                "parted": tf.parted if tf is not None else None,
                "released_J": released, "stored_J": stored,
                "dissipated_J": L.total_losses if L else math.nan,
                "kinetic_start_J": L.kinetic_start if L else math.nan,
                "kinetic_end_J": sum(L.kinetic_end.values()) if L else math.nan,
                "recharge_J": self.return_work_J,
                "residual_J": L.residual if L else math.nan,
                "residual_rel": (b.closure_residual_rel if tf is None
                                 else tf.closure_residual_rel)}


#: the summary's energy columns summed over the operations
SUMMED = ("released_J", "stored_J", "dissipated_J", "recharge_J", "residual_J")


@dataclass(frozen=True)
class SequenceResult:
    """The steps of a sequence, its plan and the closing spring's recharge time (s,
    None when the model declares none)."""

    steps: tuple[Step, ...]
    sequence: str = ""
    plan: tuple[PlannedStep, ...] = ()
    recharge_time_s: float | None = None

    @property
    def residual_rel(self) -> float:
        """Largest closure residual of the steps' books."""
        return max(s.row()["residual_rel"] for s in self.steps)

    def rows(self) -> list[dict[str, Any]]:
        """The summary table: one row per operation (:meth:`Step.row`)."""
        return [s.row() for s in self.steps]

    def totals(self) -> dict[str, float]:
        """The energy columns of :meth:`rows` summed over the operations (J)."""
        rows = self.rows()
        return {k: float(sum(r[k] for r in rows)) for k in SUMMED}

    def books(self) -> dict[str, float]:
        """The whole sequence's energy books (J): the recharge work done on the
        mechanism, less the rise of the energy held in its elements from the first
        start to the last end, equals the energy dissipated plus the rise of kinetic
        energy (the kinetic energy an operation ended with and the next did not start
        with counted as ``kinetic_between_J``); ``residual`` what is left over."""
        first, last = self.steps[0], self.steps[-1]
        work = float(sum(s.return_work_J for s in self.steps))
        held = last.end_potential_J - first.start_potential_J
        rows = self.rows()
        lost = float(sum(r["dissipated_J"] for r in rows))
        between = float(sum(rows[k - 1]["kinetic_end_J"] - rows[k]["kinetic_start_J"]
                            for k in range(1, len(rows))))
        dT = rows[-1]["kinetic_end_J"] - rows[0]["kinetic_start_J"]
        residual = work - held - lost - dT - between
        scale = max(abs(work), float(sum(r["released_J"] for r in rows)), lost, 1e-300)
        return {"recharge_work_J": work, "held_change_J": held, "dissipated_J": lost,
                "kinetic_change_J": dT, "kinetic_between_J": between, "residual_J": residual,
                "residual_rel": abs(residual) / scale}

    def as_dict(self) -> dict[str, Any]:
        from toggledyn.breaker.results import _clean

        return _clean({
            "sequence": self.sequence, "recharge_time_s": self.recharge_time_s,
            "plan": [{"step": p.index, "operation": p.operation, "dead_time_s": p.dead_time_s}
                     for p in self.plan],
            "steps": [{"letter": s.letter, "operation": s.operation, "step": s.step,
                       "part": s.part, "start_s": s.start_s, "dead_time_s": s.dead_time_s,
                       "duration_s": s.duration_s,
                       "engine": s.result.settings.get("engine"),
                       "kinetic_at_command_J": s.kinetic_at_command_J,
                       "returned": s.returned,
                       "return_work_J": s.return_work_J,
                       "start_potential_J": s.start_potential_J,
                       "end_potential_J": s.end_potential_J,
                       **s.breaker.as_dict(),
                       **({"trip_free": s.trip_free.as_dict()} if s.trip_free is not None
                          else {})} for s in self.steps],
            "summary": {"rows": self.rows(), "totals": self.totals(), "books": self.books()}})


def _final_poses(mech: Mechanism, result: SimulationResult) -> Mechanism:
    """``mech`` with every body drawn where ``result`` left it."""
    bodies = []
    for b in mech.bodies:
        kx = f"body.{b.name}.x"
        if kx not in result.channels:
            bodies.append(b)
            continue
        cg = np.array([result[kx][-1], result[f"body.{b.name}.y"][-1]])
        ang = float(result[f"body.{b.name}.angle"][-1])
        origin = cg - rot(ang) @ np.array(b.cg)
        bodies.append(replace(b, pose=(float(origin[0]), float(origin[1]), ang)))
    return replace(mech, bodies=tuple(bodies))


def _spring_potential(result: SimulationResult, k: int) -> float:
    """Energy held in the elements (and gravity) at sample ``k`` (J): the terms the
    ledger's ``released`` takes the difference of."""
    ch = result.channels
    held = float(sum(v[k] for name, v in ch.items() if name.startswith("energy.element.")))
    if "energy.gravity" in ch and ch["energy.gravity"].any():
        held += float(ch["energy.gravity"][k])
    return held


#: the letter of a trip-free CO's one run (a close that discharges the closing spring)
TRIP_FREE = "T"


def _flatten(plan: tuple[PlannedStep, ...]) -> list[tuple[PlannedStep, str]]:
    """(step, letter) per operation run: a CO is its C and then its O; a trip-free CO is
    one run, letter :data:`TRIP_FREE`."""
    out: list[tuple[PlannedStep, str]] = []
    for p in plan:
        out += [(p, TRIP_FREE)] if p.trip_text else [(p, c) for c in p.operation]
    return out


def _clock(flat: list[tuple[PlannedStep, str]], durations: list[float],
           latched_at: list[float | None], bound: bool = False
           ) -> tuple[list[float], list[float]]:
    """Start time of each operation on the sequence clock and the instant each closing
    begins the recharge (s): ``durations`` the operations' runs, ``latched_at`` a
    closing's time to latched from its start (None: not latched).  ``bound``: the
    recharge taken to begin at the closing's start (the earliest it can), for a bound
    before anything has run."""
    starts: list[float] = []
    charge: list[float] = []
    for k, (p, c) in enumerate(flat):
        if k == 0:
            t0 = 0.0
        elif c == "O" and p.operation == "CO":  # the open command once the close latched
            lat = latched_at[k - 1]
            t0 = starts[k - 1] + (lat if lat is not None else durations[k - 1])
        else:
            t0 = starts[k - 1] + durations[k - 1] + p.dead_time_s
        starts.append(t0)
        lat = latched_at[k]
        off = 0.0 if bound else (lat if lat is not None else durations[k])
        charge.append(t0 + off if c in ("C", TRIP_FREE) else math.nan)
    return starts, charge


def _check_recharge(sequence: str, flat: list[tuple[PlannedStep, str]], starts: list[float],
                    charge: list[float], recharge: float | None) -> None:
    """A :class:`ModelError` naming the step when a closing would start before the
    closing spring has recharged (``recharge`` s after the previous closing latched)."""
    if recharge is None:
        return
    prev: int | None = None
    for k, (p, c) in enumerate(flat):
        if c not in ("C", TRIP_FREE):  # a trip-free CO discharges the spring as a C
            continue
        if prev is not None:
            avail = starts[k] - charge[prev]
            if avail < recharge:
                short = recharge - avail
                raise _fail(sequence, f"step {p.index} {p.text!r}"
                            + (f" after the dead time {p.dead_time_text!r}" if p.dead_time_text
                               else "")
                            + f": the closing spring recharges in {recharge:g} s "
                            "([breaker] recharge_time) from the closing of step "
                            f"{flat[prev][0].index}, but this closing starts {avail:.4g} s "
                            f"after it; lengthen the dead time by at least {short:.4g} s "
                            f"(to {p.dead_time_s + short:.4g} s)")
        prev = k


def run_sequence(mech: Mechanism, sequence: str, *, friction: str = "coupled",
                 settings: Any = None, engine: str = "auto") -> SequenceResult:
    """Run ``sequence`` (see :func:`parse_sequence`: ``"O-C-O"``,
    ``"O-0.3s-CO-3min-CO"``, …) on a breaker model; O and C are the ``[breaker]``
    table's opening and closing operations.  Every step runs on the engine
    :mod:`toggledyn.dynamics.engine` picks (``engine``): a step with a declared start
    from that start, a step that starts where the previous one left from that state (its
    coordinate where it was left, the assemblies that start in equilibrium settled from
    where they were left, the free lengths of the model's first operation).  A declared
    ``recharge_time`` too long for the dead times is an error before anything runs
    (with each run's ``t_end`` as its length) and again on the simulated clock.
    """
    from toggledyn.dynamics.coupled import CoupledOperation, CoupledSettings
    from toggledyn.dynamics.engine import simulate_operation
    from toggledyn.dynamics.tabulated import drawn_coordinates

    br = breaker_of(mech)
    plan = parse_sequence(sequence)
    flat = _flatten(plan)
    names = {"O": br.opening, "C": br.closing, TRIP_FREE: br.closing}
    for c in {c for _, c in flat}:
        if names[c] is None:
            raise ModelError(f"the [breaker] table names no {'opening' if c == 'O' else 'closing'}"
                             " operation", "sequence")
    for p, c in flat:
        if c != TRIP_FREE:
            continue
        if engine not in ("auto", "coupled"):
            raise _fail(sequence, f"step {p.index} {p.text!r}: a trip-free CO runs on the "
                                  f"coupled engine only (its kernel-free two-degree-of-freedom "
                                  f"phase), not on engine {engine!r}; use engine 'auto' or "
                                  "'coupled'")
        trip, close = p.trip, mech.operation(br.closing)  # type: ignore[arg-type]
        if trip.kind == "time" and trip.value >= close.t_end:
            raise _fail(sequence, f"step {p.index} {p.text!r}: the trip at "
                                  f"{trip.describe()} lies at or after the end of the close's "
                                  f"run ({close.t_end * 1e3:g} ms, t_end of operation "
                                  f"{close.name!r}); trip earlier or raise its t_end")
    # before anything runs, the most time there can be: every run as long as its t_end,
    # the recharge from the start of each closing
    longest = [mech.operation(names[c]).t_end for _, c in flat]  # type: ignore[arg-type]
    starts, charge = _clock(flat, longest, [None] * len(flat), bound=True)
    _check_recharge(sequence, flat, starts, charge, br.recharge_time)
    base = CoupledOperation(mech, mech.operations[0], friction="off")
    free_lengths = base.free_lengths
    x_open = open_positions(mech)
    opt = settings or CoupledSettings()
    runs: list[tuple[str, Any, SimulationResult, BreakerResults, float, float, float]] = []
    returns: list[bool] = []
    trip_free: list[Any] = []
    prev: SimulationResult | None = None
    prev_mech = mech
    for _p, c in flat:
        op = mech.operation(names[c])  # type: ignore[arg-type]
        returns.append(prev is not None and op.start == "declared")
        start: dict[str, Any] = {}
        if prev is None or op.start == "declared":
            m_used = mech
        else:  # the state the previous step left
            m_used = _final_poses(prev_mech, prev)
            left = drawn_coordinates(m_used, op)  # every assembly's coordinate there
            start = {"theta0s": {op.coordinate: left[op.coordinate]},
                     "guesses": {k: v for k, v in left.items() if k != op.coordinate},
                     "free_lengths": free_lengths}
        if c == TRIP_FREE:
            r = _trip_free_run(mech, op.name, _p, sequence, opt, friction, x_open, start)
            trip_free.append(trip_free_results(r, m_used, x_open=x_open))
        else:
            r = simulate_operation(mech, op, settings=opt, friction=friction, engine=engine,
                                   **start)
            trip_free.append(None)
        res = breaker_results(r, m_used, x_open=x_open,
                              kind="opening" if c == "O" else "closing")
        v0 = _spring_potential(r, 0)
        w_ret = 0.0 if prev is None else v0 - _spring_potential(prev, -1)
        runs.append((c, op.name, r, res, w_ret, v0, _spring_potential(r, -1)))
        prev, prev_mech = r, m_used
    durations = [float(r[2].t[-1] - r[2].t[0]) for r in runs]
    latched = [r[3].time_to_latched_s if r[3].latched and r[0] != TRIP_FREE else None
               for r in runs]
    starts, charge = _clock(flat, durations, latched)
    _check_recharge(sequence, flat, starts, charge, br.recharge_time)
    steps = []
    for k, ((p, c), run) in enumerate(zip(flat, runs, strict=True)):
        ke = 0.0
        if c == "O" and p.operation == "CO":  # the close's motion at the open command
            rc = runs[k - 1][2]
            t_cmd = starts[k] - starts[k - 1] + float(rc.t[0])
            ke = float(np.interp(t_cmd, rc.t, rc["energy.kinetic"]))
        first_of_step = k == 0 or flat[k - 1][0] is not p
        steps.append(Step(*run, step=p.index, part=p.text, start_s=starts[k],
                          dead_time_s=p.dead_time_s if first_of_step else 0.0,
                          kinetic_at_command_J=ke, returned=returns[k],
                          trip_free=trip_free[k]))
    return SequenceResult(tuple(steps), sequence, plan, br.recharge_time)


def _trip_free_run(mech: Mechanism, closing: str, step: PlannedStep, sequence: str,
                   settings: Any, friction: str, x_open: dict[str, float],
                   start: dict[str, Any]) -> SimulationResult:
    """The one run of trip-free CO ``step``: the close ``closing`` tripped at the step's
    instant (:func:`~toggledyn.dynamics.tripfree.simulate_trip_free`), from ``start``
    (empty: the declared start; else the previous step's state).  A close that never
    reaches a trip travel is an error naming the step."""
    from toggledyn.dynamics.coupled import CoupledSettings
    from toggledyn.dynamics.tripfree import simulate_trip_free

    opt = settings if isinstance(settings, CoupledSettings) else None
    r = simulate_trip_free(mech, step.trip, operation=closing, settings=opt,
                           friction=friction, x_open=x_open, **start)
    if not (r.settings.get("trip_free") or {}).get("tripped", False):
        raise _fail(sequence, f"step {step.index} {step.text!r}: the close never reached the "
                              f"trip at {step.trip.describe()} (it ended with status "
                              f"{r.status!r}); give a travel within the stroke, or a time")
    return r
