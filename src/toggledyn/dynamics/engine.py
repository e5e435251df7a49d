"""Which engine runs an operation.

One rule, declared once: the compiled tabulated engine
(:mod:`toggledyn.dynamics.tabulated`, integration on per-design tables of the exact
kinematics; channels recorded by the kernel from the tables, :mod:`toggledyn.dynamics.trajectory`)
runs every operation it declares it can model (:func:`refusal` is None: every element
and stop condition one the tables model, a friction scheme and method the kernel has);
otherwise the *exact engine* of the operation runs it: the coupled engine
(:mod:`toggledyn.dynamics.coupled`) for several assemblies or contacts, the
single-assembly engine (:func:`toggledyn.dynamics.integrate.simulate`, with its
limit-position coordinate switching and change points) for one assembly — both with
the exact provider at every evaluation.  ``engine="exact"`` forces the exact engine,
``engine="coupled"`` the coupled engine, ``engine="tabulated"`` refuses a run the
tables cannot take.  The engine that ran, the provider and the tolerances are in the
result's ``settings``; a tabulated run that leaves its tables' range (status
``"range"``) runs once more on tables of one full turn (:data:`PERIODIC_SPAN`,
``periodic=True``) when an assembly declares itself fully rotatable — its branch
assembles over the whole circle and closes up, so its tables are periodic
(``TabulatedOperation.periodic``; a Grashof crank, a double crank, a slider-crank's
crank turning through full revolutions) — and ``settings["tables"]`` says
``"periodic"``; otherwise (a limit position, or the periodic run fails too) it is
re-run on the exact engine at the same tolerances and says so
(``settings["fallback"]``).

The tables of a model's operation are built once per process (a small cache keyed by
the model and the operation) with the breaker's travel-window marks, so that a command
and the design searches it runs (the dynamic margin) share them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from toggledyn.errors import ModelError
from toggledyn.model.elements import Mechanism, Operation, StopCondition, joint_rubs

if TYPE_CHECKING:
    from toggledyn.dynamics.coupled import CoupledSettings
    from toggledyn.dynamics.guards import Limits
    from toggledyn.dynamics.tabulated import TabulatedOperation
    from toggledyn.result import SimulationResult

ENGINES = ("auto", "tabulated", "coupled", "exact")

#: the range factor of the tables a run gets when its motion leaves the ordinary ones:
#: ±180° about the start for a revolute drive — for a fully rotatable assembly exactly
#: one period of its periodic tables (at the ordinary spacing)
PERIODIC_SPAN = 2.0

_TABLES: dict[tuple, TabulatedOperation | Exception] = {}


def window_marks(mech: Mechanism, operation: str) -> tuple[tuple[str, float, int], ...]:
    """The travel-window crossings of a breaker operation that the kernel times as
    events: (pole travel channel, level from the start in m, direction)."""
    br = mech.breaker
    kind = br.kind_of(operation) if br is not None else None
    if kind is None:
        return ()
    win = br.closing_window if kind == "closing" else br.opening_window
    if win is None:
        return ()
    sgn = 1 if kind == "closing" else -1
    marks: list[tuple[str, float, int]] = []
    for p in br.poles:
        marks += [(p.travel, sgn * win[0], sgn), (p.travel, sgn * win[1], sgn)]
    return tuple(marks)


def build_tables(mech: Mechanism, operation: str, *, friction: str = "coupled",
                 like: TabulatedOperation | None = None, span: float = 1.0,
                 channels: tuple[str, ...] = (),
                 stops: Sequence[StopCondition] | None = None,
                 periodic: bool = False) -> TabulatedOperation:
    """New tables of ``operation`` of ``mech`` with the breaker's window marks; ``like``
    a nearby geometry's tables to seed the branch (and to take unchanged assemblies'
    tables from), ``span`` a factor on the tabulated range (with as many more nodes:
    the same spacing), ``channels`` further channels to tabulate (besides the poles'
    travels), ``stops`` the stop conditions the kernel watches (default: the
    operation's), ``periodic``: one periodic turn for every fully rotatable assembly
    (see :class:`~toggledyn.dynamics.tabulated.TabulatedOperation`).  Raises
    ``TabulationError`` for a model the tables do not take."""
    from toggledyn.dynamics.tabulated import TabulatedOperation

    nodes = 1 + round(1200 * span)
    seed = like if like is not None and span == like.span \
        and bool(periodic) == any(like.periodic) else None
    return TabulatedOperation(mech, operation, friction=friction,
                              marks=window_marks(mech, operation), like=seed, span=span,
                              nodes=nodes, channels=tuple(channels), stops=stops,
                              periodic=periodic)


def tables_key(mech: Mechanism, operation: str, friction: str,
               text: str | None = None, channels: tuple[str, ...] = (),
               stops: Sequence[StopCondition] | None = None, span: float = 1.0,
               periodic: bool = False) -> tuple:
    """What a model's tables depend on: its geometry and element topology
    (:func:`~toggledyn.dynamics.tabulated.geometry_key`), the operation, the friction
    scheme, the timed window marks and which joints have friction — not the force
    laws, which each run sets.
    ``text`` (a model file's text) adds the file to the key; ``channels`` the further
    tabulated channels; ``stops`` explicit stop conditions (None: the operation's,
    which the geometry key holds); ``span`` and ``periodic`` those of
    :func:`build_tables`."""
    from toggledyn.dynamics.tabulated import geometry_digest

    g = geometry_digest(mech, operation)  # sha256 of repr(geometry_key(mech, operation))
    t = hashlib.sha256(text.encode()).hexdigest() if text is not None else ""
    # the joints with friction: tables of a model without friction on an assembly have
    # no friction loop there (TabulatedOperation.friction_fits)
    rubs = tuple(j.name for j in mech.joints if joint_rubs(j))
    key = (g, t, operation, friction, window_marks(mech, operation), tuple(channels),
           None if stops is None else tuple(stops), rubs)
    return key if span == 1.0 and not periodic else (*key, float(span), bool(periodic))


def tables_for(mech: Mechanism, operation: str, *, friction: str = "coupled",
               text: str | None = None, channels: tuple[str, ...] = (),
               stops: Sequence[StopCondition] | None = None, span: float = 1.0,
               periodic: bool = False) -> TabulatedOperation:
    """The tabulated operation of ``mech`` (built once per process for each
    :func:`tables_key`: designs that differ only in force laws share them), with the
    further ``channels`` tabulated and the stop conditions ``stops`` watched (default:
    the operation's); ``span`` / ``periodic`` as :func:`build_tables` takes them.  Raises
    ``TabulationError`` for a model the tables do not take (check
    :func:`toggledyn.dynamics.tabulated.unsupported` first).  ``friction="lagged"`` (the
    kernel's lagged scheme) reads the coupled scheme's tables."""
    from toggledyn.dynamics.tabulated import TabulationError

    if friction == "lagged":
        friction = "coupled"
    key = tables_key(mech, operation, friction, text, tuple(channels), stops, span, periodic)
    tab = _TABLES.get(key)
    if tab is None:
        try:
            tab = build_tables(mech, operation, friction=friction, channels=tuple(channels),
                               stops=stops, span=span, periodic=periodic)
        except TabulationError as exc:  # remembered: a model refused once is refused fast
            tab = exc
        if len(_TABLES) >= 8:
            _TABLES.pop(next(iter(_TABLES)))
        _TABLES[key] = tab
    if isinstance(tab, TabulationError):
        raise tab
    return tab


def refusal(mech: Mechanism, op: Operation, *, friction: str = "coupled",
            method: str = "DOP853", stops: Sequence[StopCondition] | None = None,
            t_out: Sequence[float] | None = None, max_step: float = math.inf
            ) -> str | None:
    """The rule, declared once: None when the tabulated engine runs ``op`` of ``mech``
    with the stop conditions ``stops`` (default: the operation's) — every element and
    stop condition one the tables model, a friction scheme and method the kernel has
    (``DOP853`` — its adaptive Dormand–Prince 5(4) — with coupled friction or none;
    ``RK4`` — fixed-step classical Runge–Kutta — with those or the paper's lagged
    friction), no explicit output times ``t_out`` (s) nor step bound ``max_step`` (s),
    which the kernel does not take — else why not, as a phrase."""
    from toggledyn.dynamics.tabulated import unsupported

    why = unsupported(mech, op, stops)
    if why is None and friction not in ("coupled", "off", "lagged"):
        why = (f"friction {friction!r} (the tabulated engine takes 'coupled', 'off' or, "
               "with RK4, 'lagged')")
    if why is None and method not in ("DOP853", "RK4"):
        why = (f"integration method {method!r} (the kernel steps adaptive Dormand–Prince "
               "or fixed-step RK4)")
    if why is None and friction == "lagged" and method != "RK4":
        why = "lagged friction without the fixed-step RK4 method (the paper's scheme is both)"
    if why is None and t_out is not None:
        why = "explicit output times t_out (the compiled run records even samples)"
    if why is None and math.isfinite(max_step):
        why = f"a step bound max_step = {max_step:g} s (the kernel's steps are unbounded)"
    return why


def simulate_operation(mech: Mechanism, op: Operation, *, settings: CoupledSettings,
                       friction: str = "coupled", t_end: float | None = None,
                       stops: Sequence[StopCondition] | None = None,
                       theta0s: Mapping[str, float] | None = None,
                       omega0s: Mapping[str, float] | None = None,
                       free_lengths: Mapping[str, float] | None = None,
                       guesses: Mapping[str, float] | None = None,
                       limits: Limits | None = None,
                       engine: str = "auto",
                       exact: Callable[[], SimulationResult] | None = None,
                       recorder: str = "table") -> SimulationResult:
    """Simulate ``op`` of ``mech`` on the engine the module docstring's rule picks; the
    arguments are those of :func:`toggledyn.dynamics.coupled.simulate_coupled`, plus
    ``guesses``: start guesses (rad or m, by coordinate joint name) of the assemblies
    that start in equilibrium — e.g. where a previous operation left them.  A start
    given by ``theta0s``/``omega0s``/``free_lengths`` runs on the tabulated engine as a
    declared start does; ``stops`` (default: the operation's) are watched by the kernel
    where :func:`refusal` allows.  ``exact``: the run of the exact engine to take where
    the tables do not (default: the coupled engine for several assemblies or contacts,
    :func:`toggledyn.dynamics.integrate.simulate` at ``settings``' tolerances for one
    assembly).  ``recorder``: who records a compiled run's channels
    (:data:`toggledyn.dynamics.trajectory.RECORDERS`: ``table``, the kernel from the
    tables, or ``exact``, a position solve and exact evaluation at every sample);
    ``settings["recorded_by"]`` says which did."""
    from toggledyn.dynamics.coupled import CoupledOperation, needs_coupled, simulate_coupled

    if engine not in ENGINES:
        raise ModelError(f"engine must be one of {', '.join(ENGINES)}; got {engine!r}",
                         "simulation")
    started = bool(theta0s or omega0s or free_lengths is not None or guesses)
    several = needs_coupled(mech, op)

    fixed = settings.method == "RK4"
    if fixed:
        dt = settings.dt if settings.dt is not None else (
            op.t_end if t_end is None else float(t_end)) / 2000.0
    table_friction = "coupled" if friction == "lagged" else friction

    def coupled() -> SimulationResult:
        if fixed or friction == "lagged":
            raise ModelError("the coupled engine steps adaptively with coupled friction: "
                             "for several assemblies or contacts the fixed-step RK4 method "
                             "and the lagged friction scheme run on the compiled engine "
                             "(engine 'auto' or 'tabulated'); or use the adaptive method",
                             f"operation {op.name}")
        co = None
        if started:
            co = CoupledOperation(mech, op, free_lengths=free_lengths, theta0s=theta0s,
                                  friction=friction, guesses=guesses)
        return simulate_coupled(mech, op, settings=settings, friction=friction, t_end=t_end,
                                stops=stops, compiled=co, theta0s=theta0s, omega0s=omega0s,
                                limits=limits)

    def single() -> SimulationResult:  # the single-assembly engine at these settings
        from toggledyn.dynamics.integrate import RK4, Adaptive, simulate

        if free_lengths is not None or guesses:
            raise ModelError("free lengths and start guesses are for several assemblies; "
                             "give theta0s / omega0s", f"operation {op.name}")
        return simulate(mech, op, friction=friction,  # type: ignore[arg-type]
                        theta0=(theta0s or {}).get(op.coordinate),
                        omega0=(omega0s or {}).get(op.coordinate), t_end=t_end, stops=stops,
                        limits=limits, engine="exact",
                        integrator=RK4(dt=dt) if fixed else
                        Adaptive(method=settings.method, rtol=settings.rtol,
                                 atol=settings.atol, max_step=settings.max_step,
                                 n_out=settings.n_out, t_out=settings.t_out))

    run_exact = exact if exact is not None else coupled if several else single
    why = None
    if engine not in ("coupled", "exact"):
        why = refusal(mech, op, friction=friction, method=settings.method, stops=stops,
                      t_out=settings.t_out, max_step=settings.max_step)
        if why is not None and engine == "tabulated":
            raise ModelError(f"the tabulated engine cannot run this: {why}; use engine "
                             "'auto' or 'exact'", f"operation {op.name}")
    if engine == "coupled":
        return coupled()
    if engine == "exact" or why is not None:
        res = run_exact()
        if why is not None:
            res.settings["tabulated_refused"] = why
        return res
    from toggledyn.dynamics.trajectory import output_is_geometric, result_of

    out = op.output
    extra = (out,) if out not in (None, "theta") and output_is_geometric(mech, out) else ()
    tab = tables_for(mech, op.name, friction=table_friction, stops=stops, channels=extra)
    step = {"h_fixed": float(dt), "lagged": friction == "lagged"} if fixed else {}

    def start(tab: TabulatedOperation) -> Any:  # the kernel parameters of this run
        p = tab.start(mech, t_end=t_end, free_lengths=free_lengths, theta0s=theta0s,
                      omega0s=omega0s, guesses=guesses)
        return p._replace(rtol=float(settings.rtol), atol=float(settings.atol),
                          max_events=int(settings.max_events), **step)
    p = start(tab)
    from toggledyn.dynamics.guards import GuardError, Limits, describe_coordinate

    wall = (limits or Limits()).max_wall_s
    run = tab.run(p, record=4096, max_wall_s=wall)
    left = None
    if run.status == "range":  # once more on one periodic turn, if an assembly has one
        wide = tables_for(mech, op.name, friction=table_friction, stops=stops,
                          channels=extra, span=PERIODIC_SPAN, periodic=True)
        if any(wide.periodic):
            left = run.t_final
            tab = wide
            p = start(tab)
            run = tab.run(p, record=4096, max_wall_s=wall)
    if run.status == "wall":
        where = describe_coordinate(tab.assemblies, [d.system.drive_kind == "revolute"
                                                     for d in tab.co.dyn])(run.y_final)
        raise GuardError(
            f"operation {op.name!r}: the simulation ran longer than {wall:g} s of wall time "
            f"(guard max_wall_s) and reached t = {run.t_final:.6g} s, {where}; loosen "
            "rtol/atol, shorten t_end or raise max_wall_s")
    if run.status in ("range", "max_steps", "failed", "selflock", "start"):
        if several and fixed:  # no exact engine steps RK4 for several assemblies
            why = ("its state became non-finite (the step is too long for the stiffest "
                   "element)" if run.status == "failed" else f"status {run.status!r}")
            raise ModelError(f"the compiled RK4 run (dt = {dt:.3g} s) ended with {why} at "
                             f"t = {run.t_final:.6g} s, and the coupled engine has no "
                             "fixed-step method; shorten dt, or use the adaptive method",
                             f"operation {op.name}")
        res = run_exact()
        res.settings["fallback"] = (f"the tabulated run ended with status {run.status!r} at "
                                    f"t = {run.t_final:.6g} s; the "
                                    f"{res.settings.get('engine', 'exact')} engine ran it")
        return res
    if tab.mech is mech and not started:
        co = tab.co
    else:  # other force laws or another start: the recorder takes this design's
        co = CoupledOperation(mech, op, friction=table_friction, free_lengths={},
                              theta0s={part.coordinate: float(th) for part, th
                                       in zip(tab.co.parts, p.theta0, strict=True)})
    res = result_of(tab, run, co, n_out=settings.n_out, friction=friction, recorder=recorder)
    if left is not None:
        res.settings["retry"] = (f"the run on the ordinary tables left their range at "
                                 f"t = {left:.6g} s; periodic tables of one turn ran it")
    if run.status == "stop":  # the stop condition that ended the run, as the exact engines say
        label = next(name for kind, name, *_ in reversed(run.events) if kind == "stop")
        res = dataclasses.replace(res, message=f"stopped by {label} at t = {run.t_final:.6g} s")
    return res
