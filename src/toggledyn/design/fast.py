"""Design responses from the tabulated engine (:mod:`toggledyn.dynamics.tabulated`).

A study evaluates thousands of variants of one model that differ only in force laws,
friction and stops.  :func:`tabulated_responses` computes the responses of such a
variant from the tabulated engine, with the same definitions as
:func:`toggledyn.design.responses.compute_responses` and
:func:`toggledyn.breaker.results.breaker_results` (the window crossings, touch and
separation instants are located exactly as events instead of being interpolated on
the 801 recorded samples).  :data:`SUPPORTED` lists the responses it computes; a study
that asks for another one, or a design the engine cannot run (a coordinate beyond the
tables), is evaluated with the coupled engine instead, and :func:`tabulated_run` says
so.

The tables of the study's model are built once per process (:func:`tabulated_for`); a
design that changes the geometry (a point, a link length, a mass, an inertia) gets
tables of its own (:func:`tables_for_design`, a few tens of milliseconds, seeded by the
model's tables and kept in a small LRU cache by geometry).  The compiled kernel is
cached on disk by numba.

Engine labels (:func:`tabulated_run`, and each study design's
:class:`~toggledyn.design.execute.Outcome`): ``"tabulated"`` (the model's tables),
``"tabulated:geometry"`` (tables built for the design's geometry),
``"tabulated:periodic"`` (periodic tables of one full turn, for a design whose motion
left the model's tables and whose assembly turns fully), ``"tabulated:wide"`` (tables
over a :data:`WIDER` range, for a design whose motion left
the default one), ``"exact"`` (the
coupled or single-assembly engine), ``"exact:fallback(…)"`` (the tabulated engine was
chosen but could not run the design, with the reason).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from typing import Any

from toggledyn.breaker.results import RunEvent, breaker_numbers
from toggledyn.design.responses import RunOutcome, responses_of
from toggledyn.dynamics.tabulated import (
    TabRun,
    TabulatedOperation,
    TabulationError,
    geometry_digest,
    geometry_key,
)
from toggledyn.energy import Ledger, books_ledger
from toggledyn.model.elements import Mechanism, Pole

#: responses the tabulated engine computes
SUPPORTED: frozenset[str] = frozenset({
    "closed", "t_final_s", "theta_final", "omega_final", "energy_released_J",
    "closing_spring_energy_J", "kinetic_energy_max_J", "friction_loss_J", "impact_loss_J",
    "impacts", "closure_residual_rel", "energy_margin_pct", "peak_reaction_N", "latch_load_N",
    "latched", "breaker_closed", "closing_time_s", "time_to_latched_s",
    "contact_speed_at_touch_m_s", "average_speed_m_s", "wipe_m", "contact_force_N",
    "bounce_count", "bounce_duration_s", "opening_time_s", "opening_speed_m_s",
    "speed_at_separation_m_s", "efficiency_eq5_pct",
})

#: default tolerances of the tabulated engine in studies (relative, absolute)
RTOL, ATOL = 1e-5, 1e-8

#: tables of design geometries other than the model's, most recently used last
_GEOMETRIES: OrderedDict[tuple, TabulatedOperation | TabulationError] = OrderedDict()
#: how many design geometries' tables a process keeps (about 15 MB each)
GEOMETRY_CACHE = 4
#: the range factor of the tables a design gets when its motion leaves the model's
WIDER = 2.0


def tabulated_capability(mech: Mechanism, operation: str | None, *,
                         friction: str = "coupled", method: str = "adaptive") -> str | None:
    """Whether the tabulated engine is the engine for ``operation`` of ``mech`` with
    ``friction`` and the study ``method`` (``"adaptive"`` or ``"rk4"``): None when it is
    (the operation needs the coupled engine — contacts or several assemblies — and
    :func:`toggledyn.dynamics.engine.refusal` has no objection), else why not."""
    from toggledyn.dynamics.coupled import needs_coupled
    from toggledyn.dynamics.engine import refusal

    op = mech.operation(operation) if operation else mech.operations[0]
    if not needs_coupled(mech, op):
        return (f"operation {op.name} has one assembly and no contacts: the single-assembly "
                "engine runs it")
    return refusal(mech, op, friction=friction,
                   method="RK4" if method == "rk4" else "DOP853")


def tabulated_for(mech: Mechanism, operation: str | None, *, friction: str = "coupled",
                  text: str | None = None, channels: tuple[str, ...] = ()
                  ) -> TabulatedOperation:
    """The tabulated operation of ``mech``, shared with every command of the process
    (:func:`toggledyn.dynamics.engine.tables_for`; ``text`` — the model file's text —
    keys the cache; ``channels`` further channels to tabulate).  Raises
    :class:`TabulationError` when the model cannot be tabulated; the tolerances are each
    run's (set on its parameters)."""
    from toggledyn.dynamics.engine import tables_for

    return tables_for(mech, operation or mech.operations[0].name, friction=friction,
                      text=text, channels=tuple(channels))


def tables_for_design(mech: Mechanism, tab: TabulatedOperation, *,
                      span: float | None = None, periodic: bool = False
                      ) -> TabulatedOperation:
    """Tables for design ``mech``: ``tab`` itself when the design has its geometry, else
    tables built for the design's geometry — or for its friction, where ``tab`` has
    an assembly without friction and the design has some there — (seeded by ``tab``;
    kept in an LRU cache of :data:`GEOMETRY_CACHE` geometries).  ``span``: the range
    factor of the tables (default ``tab``'s; :data:`WIDER` for a design whose motion leaves them);
    ``periodic``: one periodic turn for every fully rotatable assembly (see
    :class:`~toggledyn.dynamics.tabulated.TabulatedOperation`).  Raises
    :class:`TabulationError` when the design's geometry cannot be tabulated."""
    gk = geometry_key(mech, tab.op.name)
    span = tab.span if span is None else float(span)
    fits = gk != tab.key or tab.friction_fits(mech)
    if gk == tab.key and span == tab.span and not periodic and fits:
        return tab
    key = (id(tab), tab.op.name, tab.friction, tab.rtol, tuple(tab.marks),
           span, bool(periodic), fits, geometry_digest(mech, tab.op.name))
    hit = _GEOMETRIES.get(key)
    if hit is None or (not isinstance(hit, TabulationError) and hit.key != gk):
        from toggledyn.dynamics.engine import build_tables

        try:
            hit = build_tables(mech, tab.op.name, friction=tab.friction, like=tab, span=span,
                               channels=tuple(tab.channels), periodic=periodic)
        except TabulationError as exc:
            hit = exc
        _GEOMETRIES[key] = hit
        while len(_GEOMETRIES) > GEOMETRY_CACHE:
            _GEOMETRIES.popitem(last=False)
    else:
        _GEOMETRIES.move_to_end(key)
    if isinstance(hit, TabulationError):
        raise hit
    return hit


def ledger_of(tab: TabulatedOperation, run: TabRun, mech: Mechanism) -> Ledger:
    """The energy ledger of a tabulated run, from the kernel's books
    (:func:`toggledyn.energy.books_ledger`)."""
    s, e = run.start, run.end
    names = ([f.name for f in tab.e_list], [f.name for f in tab.r_list],
             [c.name for c in tab.c_list])
    start: dict[str, float] = {}
    end: dict[str, float] = {}
    for key, group in zip(("e_pot", "r_pot", "c_pot"), names, strict=True):
        for i, name in enumerate(group):
            start[name], end[name] = float(s[key][i]), float(e[key][i])
    start["gravity"] = float(s["vg"].sum())  # ndarray.sum: np.sum without its dispatch
    end["gravity"] = float(e["vg"].sum())
    n, nc = tab.n, len(tab.c_list)
    y = run.y_final
    return books_ledger(
        mech, start, end, float(sum(s["kinetic"].values())), e["kinetic"],
        {jf.name: float(y[2 * n + 1 + nc + j]) for j, (_, jf) in enumerate(tab.j_list)},
        ((name, v) for kind, name, _t, _y, v in run.events if kind == "impact"),
        float(y[2 * n]), {c.name: float(y[2 * n + 1 + i]) for i, c in enumerate(tab.c_list)})


class KernelView:
    """The compiled engine's run as the breaker numbers read it
    (:class:`toggledyn.breaker.results.RunView`): its events and their states straight
    from the kernel, lengths, forces and travel from the tables, window crossings from
    the kernel's travel marks (timed as events).  Travel is measured from where the run
    started (the open position for a closing from its declared start); the travel's
    extremes are not tracked (NaN), nor is the approach speed of an impact on a stop."""

    def __init__(self, tab: TabulatedOperation, run: TabRun) -> None:
        self.tab, self.run = tab, run
        self.status = run.status
        self.primary: str | None = tab.assemblies[0]
        stop_asm = {hs.name: tab.assemblies[k] for k, hs in tab.s_list}
        events = []
        for i, (kind, name, t, _y, v) in enumerate(run.events):
            asm = None
            if kind == "rest" and name.startswith("rests on "):
                asm = stop_asm.get(name[len("rests on "):])
            elif kind == "release" and name.startswith("breaks away "):
                asm, name = name[len("breaks away "):], "breaks away"
            elif kind == "release" and name.startswith("leaves "):
                asm = stop_asm.get(name[len("leaves "):])
            elif kind in ("latched", "impact"):
                asm = stop_asm.get(name)
            events.append(RunEvent(kind, name, t, v if kind == "touch" else math.nan, asm, i))
        self.events = events
        self._springs = {f.name: i for i, f in enumerate(tab.e_list)}
        self._contacts = {c.name: i for i, c in enumerate(tab.c_list)}
        self._marks = {name: t for kind, name, t, _y, _v in run.events if kind == "mark"}
        self._x0: dict[str, float] = {}
        self._wk: Any = None

    def spring_length_at(self, spring: str, ev: RunEvent) -> float:
        if self._wk is None:  # scratch for the tables' report, made once per view
            self._wk = self.tab.work()
            self._wk.v_in[:] = self.run.end["v_in"]
        at = self.tab.spring_lengths(self.run.params, self._wk, self.run.events[ev.index][3])
        return float(at[self._springs[spring]])

    def final_spring(self, spring: str) -> tuple[float, float]:
        i = self._springs[spring]
        return float(self.run.end["e_len"][i]), float(self.run.end["e_force"][i])

    def final_contact_force(self, contact: str) -> float:
        return float(self.run.end["c_force"][self._contacts[contact]])

    def travel_at(self, pole: Pole, ev: RunEvent) -> tuple[float, float]:
        if pole.travel not in self._x0:
            self._x0[pole.travel] = self.tab.channel(pole.travel, self.run.y_start)[0]
        x, v = self.tab.channel(pole.travel, self.run.events[ev.index][3])
        return x - self._x0[pole.travel], v

    def crossing(self, pole: Pole, level: float, kind: str) -> float:
        sgn = 1.0 if kind == "closing" else -1.0
        return self._marks.get(f"{pole.travel}@{sgn * level:.9g}", math.nan)

    def extremes(self, pole: Pole) -> tuple[float, float, float, float]:
        return math.nan, math.nan, math.nan, math.nan


def _stop_asm(tab: TabulatedOperation, name: str) -> int:
    return next((k for k, hs in tab.s_list if hs.name == name), -1)


def tabulated_responses(mech: Mechanism, operation: str | None, names: Sequence[str],
                        options: Mapping[str, Any], *, text: str | None = None,
                        base: Mechanism | None = None) -> dict[str, float] | None:
    """The named responses of design ``mech`` from the tabulated engine, or None when
    this design or these responses need the coupled engine (see the module docstring).
    ``base``: the model the tables are built from (default ``mech``); a design with
    another geometry gets tables of its own (:func:`tables_for_design`)."""
    return tabulated_run(mech, operation, names, options, text=text, base=base)[0]


def tabulated_run(mech: Mechanism, operation: str | None, names: Sequence[str],
                  options: Mapping[str, Any], *, text: str | None = None,
                  base: Mechanism | None = None) -> tuple[dict[str, float] | None, str]:
    """:func:`tabulated_responses` with the engine that ran: (responses, label) — the
    label ``"tabulated"`` or ``"tabulated:geometry"`` with the responses, or the
    reason the tabulated engine cannot run the design with None."""
    if any(nm not in SUPPORTED for nm in names):
        return None, "a response the tabulated engine does not compute"
    if "latch_load_N" in names and not _latch_ok(mech, operation, options, text, base):
        return None, "the latch load of a locked guide"
    reactions = "peak_reaction_N" in names or "latch_load_N" in names
    tab, run, engine = tabulated_motion(mech, operation, options, text=text, base=base,
                                        reactions=reactions)
    if run is None:
        return None, engine
    out = responses_of(outcome_of_run(tab, run, mech), names, options)
    if out is None:
        return None, "a breaker response of an operation that is not the breaker's"
    return out, engine


def outcome_of_run(tab: TabulatedOperation, run: TabRun, mech: Mechanism) -> RunOutcome:
    """The :class:`~toggledyn.design.responses.RunOutcome` of a kernel run of design
    ``mech``: the end state, the kinetic-energy maximum and joint loads the kernel
    tracked, its ledger (:func:`ledger_of`) and breaker numbers (:class:`KernelView`;
    None for an operation that is not the breaker's closing or opening)."""
    cache: dict[str, Any] = {}

    def books() -> Ledger:
        if "books" not in cache:
            cache["books"] = ledger_of(tab, run, mech)
        return cache["books"]

    def breaker() -> Any:
        if "breaker" not in cache:
            kind = mech.breaker.kind_of(tab.op.name) if mech.breaker is not None else None
            latch = max(run.latch_loads.values()) if run.latch_loads else math.nan
            cache["breaker"] = None if kind is None else breaker_numbers(
                KernelView(tab, run), mech, kind, operation=tab.op.name, books=books(),
                latch_peak=latch)
        return cache["breaker"]

    n = tab.n
    return RunOutcome(run.status, run.t_final, float(run.y_final[0]),
                      0.0 if run.end["held"][0] else float(run.y_final[n]), run.kinetic_max,
                      sum(1 for x in run.events if x[0] == "impact"),
                      max(run.peak_loads.values()) if run.peak_loads else math.nan,
                      books, breaker)


def _latch_ok(mech: Mechanism, operation: str | None, options: Mapping[str, Any],
              text: str | None, base: Mechanism | None) -> bool:
    """Whether the model's tables track the latch load (a locked guide's is not)."""
    src = base if base is not None else mech
    try:
        tab = tabulated_for(src, operation or src.operations[0].name,
                            friction=options.get("friction", "coupled"), text=text)
    except TabulationError:
        return True  # the motion's own refusal says why
    return bool(tab.latch_ok)


def tabulated_motion(mech: Mechanism, operation: str | None, options: Mapping[str, Any], *,
                     text: str | None = None, base: Mechanism | None = None,
                     reactions: bool = False, record: int = 0,
                     channels: tuple[str, ...] = ()
                     ) -> tuple[Any, TabRun | None, str]:
    """One kernel run of design ``mech`` on the tables of ``base`` (or tables of the
    design's own geometry, or wider ones when the motion leaves them): (tables, run,
    engine label), or (None, None, why) when the tabulated engine cannot run it
    (see :func:`tabulated_run`).  ``record``: keep the trajectory (records to start
    with); ``channels``: further channels the tables must carry.  Raises the errors a
    self-locking mechanism or a start beyond a hard stop raise on every engine."""
    method = options.get("method", "adaptive")
    if method not in ("adaptive", "rk4") or (options.get("t_end") is not None
                                             and not float(options["t_end"]) > 0):
        return None, None, f"method {method!r} or no t_end"
    friction = options.get("friction", "coupled")
    if friction not in ("coupled", "off", "lagged") or (friction == "lagged"
                                                        and method != "rk4"):
        return None, None, f"friction {friction!r} with method {method!r}"
    from toggledyn.design.responses import RK4_DT

    # the kernel's fixed-step RK4 (with the paper's lagged friction on the coupled
    # scheme's tables), or its adaptive Dormand–Prince
    step = ({"h_fixed": float(options.get("dt", RK4_DT)), "lagged": friction == "lagged"}
            if method == "rk4" else {})
    friction = "coupled" if friction == "lagged" else friction
    rtol = float(options.get("rtol") or RTOL)
    src = base if base is not None else mech
    op = operation or src.operations[0].name
    t_end = options.get("t_end")
    try:
        model_tab = tabulated_for(src, op, friction=friction, text=text, channels=channels)
        tab = tables_for_design(mech, model_tab)
        p = tab.start(mech, t_end=None if t_end is None else float(t_end))
        p = p._replace(rtol=rtol, atol=rtol * ATOL / RTOL, **step)
    except TabulationError as exc:
        return None, None, str(exc)
    engine = "tabulated" if tab is model_tab else "tabulated:geometry"
    run = tab.run(p, reactions=reactions, record=record)
    if run.status == "range":  # the motion leaves the tables: once more on wider ones,
        # one periodic turn for a fully rotatable assembly
        try:
            tab = tables_for_design(mech, model_tab, span=WIDER, periodic=True)
            p = tab.start(mech, t_end=None if t_end is None else float(t_end))
            p = p._replace(rtol=rtol, atol=rtol * ATOL / RTOL, **step)
        except TabulationError as exc:
            return None, None, f"the motion leaves the tabulated range ({exc})"
        engine = "tabulated:periodic" if any(tab.periodic) else "tabulated:wide"
        run = tab.run(p, reactions=reactions, record=record)
    if run.status in ("range", "max_steps", "failed", "max_events"):
        return None, None, f"run status {run.status!r}" + (
            " (the motion leaves the tabulated range)" if run.status == "range" else "")
    if run.status == "selflock":
        from toggledyn.errors import SimulationError

        raise SimulationError(f"operation {op!r}: joint friction has no consistent solution "
                              "(the mechanism self-locks); lower the friction coefficients "
                              "or pin radii, or move the dead centre")
    if run.status == "start":
        from toggledyn.errors import ModelError

        raise ModelError("the start lies beyond a hard stop; start inside the allowed range",
                         f"operation {op}")
    return tab, run, engine
