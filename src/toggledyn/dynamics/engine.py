"""Which engine runs an operation with several coupled assemblies or contacts.

One rule, declared once: the compiled tabulated engine
(:mod:`toggledyn.dynamics.tabulated`, integration on per-design tables of the exact
kinematics; channels recorded by the exact provider, :mod:`toggledyn.dynamics.trajectory`)
runs every operation it declares it can model (:func:`tabulated.unsupported` is None)
when the run asks for nothing it does not take (explicit stop conditions, start-state
overrides, a prepared coupled operation); otherwise the coupled engine
(:mod:`toggledyn.dynamics.coupled`, the exact provider at every evaluation) runs it.
``engine="coupled"`` forces the coupled engine, ``engine="tabulated"`` refuses a run
the tables cannot take.  The engine that ran, the provider and the tolerances are in
the result's ``settings``; a tabulated run that leaves its tables' range is re-run on
the coupled engine at the same tolerances and says so (``settings["fallback"]``).

The tables of a model's operation are built once per process (a small cache keyed by
the model and the operation) with the breaker's travel-window marks, so that a command
and the design searches it runs (the dynamic margin) share them.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from toggledyn.errors import ModelError
from toggledyn.model.elements import Mechanism, Operation, StopCondition

if TYPE_CHECKING:
    from toggledyn.dynamics.coupled import CoupledSettings
    from toggledyn.dynamics.guards import Limits
    from toggledyn.dynamics.tabulated import TabulatedOperation
    from toggledyn.result import SimulationResult

ENGINES = ("auto", "tabulated", "coupled")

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
                 like: TabulatedOperation | None = None, span: float = 1.0
                 ) -> TabulatedOperation:
    """New tables of ``operation`` of ``mech`` with the breaker's window marks; ``like``
    a nearby geometry's tables to seed the branch (and to take unchanged assemblies'
    tables from), ``span`` a factor on the tabulated range (with as many more nodes:
    the same spacing).  Raises ``TabulationError`` for a model the tables do not take."""
    from toggledyn.dynamics.tabulated import TabulatedOperation

    nodes = 1 + round(1200 * span)
    seed = like if like is not None and span == like.span else None
    return TabulatedOperation(mech, operation, friction=friction,
                              marks=window_marks(mech, operation), like=seed, span=span,
                              nodes=nodes)


def tables_key(mech: Mechanism, operation: str, friction: str,
               text: str | None = None) -> tuple:
    """What a model's tables depend on: its geometry and element topology
    (:func:`~toggledyn.dynamics.tabulated.geometry_key`), the operation, the friction
    scheme and the timed window marks — not the force laws, which each run sets.
    ``text`` (a model file's text) adds the file to the key."""
    from toggledyn.dynamics.tabulated import geometry_key

    g = hashlib.sha256(repr(geometry_key(mech, operation)).encode()).hexdigest()
    t = hashlib.sha256(text.encode()).hexdigest() if text is not None else ""
    return (g, t, operation, friction, window_marks(mech, operation))


def tables_for(mech: Mechanism, operation: str, *, friction: str = "coupled",
               text: str | None = None) -> TabulatedOperation:
    """The tabulated operation of ``mech`` (built once per process for each
    :func:`tables_key`: designs that differ only in force laws share them).  Raises
    ``TabulationError`` for a model the tables do not take (check
    :func:`toggledyn.dynamics.tabulated.unsupported` first)."""
    from toggledyn.dynamics.tabulated import TabulationError

    key = tables_key(mech, operation, friction, text)
    tab = _TABLES.get(key)
    if tab is None:
        try:
            tab = build_tables(mech, operation, friction=friction)
        except TabulationError as exc:  # remembered: a model refused once is refused fast
            tab = exc
        if len(_TABLES) >= 8:
            _TABLES.pop(next(iter(_TABLES)))
        _TABLES[key] = tab
    if isinstance(tab, TabulationError):
        raise tab
    return tab


def refusal(mech: Mechanism, op: Operation, *, friction: str = "coupled",
            method: str = "DOP853", overrides: bool = False) -> str | None:
    """The rule, declared once: None when the tabulated engine runs ``op`` of ``mech``
    (every element one the tables model, a friction scheme and method the kernel
    has, no stop-condition or start-state ``overrides``), else why not, as a phrase."""
    from toggledyn.dynamics.tabulated import unsupported

    why = unsupported(mech, op)
    if why is None and friction not in ("coupled", "off"):
        why = f"friction {friction!r} (the tabulated engine takes 'coupled' or 'off')"
    if why is None and overrides:
        why = "explicit stop conditions or start-state overrides"
    if why is None and method != "DOP853":
        why = f"integration method {method!r} (the kernel is Dormand–Prince)"
    return why


def simulate_operation(mech: Mechanism, op: Operation, *, settings: CoupledSettings,
                       friction: str = "coupled", t_end: float | None = None,
                       stops: Sequence[StopCondition] | None = None,
                       theta0s: Mapping[str, float] | None = None,
                       omega0s: Mapping[str, float] | None = None,
                       free_lengths: Mapping[str, float] | None = None,
                       guesses: Mapping[str, float] | None = None,
                       limits: Limits | None = None,
                       engine: str = "auto") -> SimulationResult:
    """Simulate ``op`` of ``mech`` (several assemblies or contacts) on the engine the
    module docstring's rule picks; the arguments are those of
    :func:`toggledyn.dynamics.coupled.simulate_coupled`, plus ``guesses``: start
    guesses (rad or m, by coordinate joint name) of the assemblies that start in
    equilibrium — e.g. where a previous operation left them.  A start given by
    ``theta0s``/``omega0s``/``free_lengths`` runs on the tabulated engine as a declared
    start does."""
    from toggledyn.dynamics.coupled import CoupledOperation, simulate_coupled

    if engine not in ENGINES:
        raise ModelError(f"engine must be one of {', '.join(ENGINES)}; got {engine!r}",
                         "simulation")
    started = bool(theta0s or omega0s or free_lengths is not None or guesses)

    def coupled() -> SimulationResult:
        co = None
        if started:
            co = CoupledOperation(mech, op, free_lengths=free_lengths, theta0s=theta0s,
                                  friction=friction, guesses=guesses)
        return simulate_coupled(mech, op, settings=settings, friction=friction, t_end=t_end,
                                stops=stops, compiled=co, theta0s=theta0s, omega0s=omega0s,
                                limits=limits)

    why = None
    if engine != "coupled":
        why = refusal(mech, op, friction=friction, method=settings.method,
                      overrides=stops is not None)
        if why is not None and engine == "tabulated":
            raise ModelError(f"the tabulated engine cannot run this: {why}; use engine "
                             "'auto' or 'coupled'", f"operation {op.name}")
    if engine == "coupled" or why is not None:
        res = coupled()
        if why is not None:
            res.settings["tabulated_refused"] = why
        return res
    from toggledyn.dynamics.trajectory import result_of

    tab = tables_for(mech, op.name, friction=friction)
    p = tab.start(mech, t_end=t_end, free_lengths=free_lengths, theta0s=theta0s,
                  omega0s=omega0s, guesses=guesses)
    p = p._replace(rtol=float(settings.rtol), atol=float(settings.atol),
                   max_events=int(settings.max_events))
    run = tab.run(p, record=4096)
    if run.status in ("range", "max_steps", "failed", "selflock", "start"):
        res = coupled()
        res.settings["fallback"] = (f"the tabulated run ended with status {run.status!r} at "
                                    f"t = {run.t_final:.6g} s; the coupled engine ran it")
        return res
    if tab.mech is mech and not started:
        co = tab.co
    else:  # other force laws or another start: the recorder takes this design's
        co = CoupledOperation(mech, op, friction=friction, free_lengths={},
                              theta0s={part.coordinate: float(th) for part, th
                                       in zip(tab.co.parts, p.theta0, strict=True)})
    return result_of(tab, run, co, n_out=settings.n_out, friction=friction)
