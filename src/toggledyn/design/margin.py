"""The dynamic energy margin: how much closing-spring energy the design can lose (to
relaxation, wear, friction growing over life) and still close and latch.

The closing springs' preload (or stiffness, or both) is scaled by a factor s; the
least s at which the closing operation still closes and latches is bracketed by
bisection, and the margin is the fraction of the spring's *available* energy (its
release from the open, charged state to the latched state) that can be removed:
1 − E_avail(s_ok)/E_avail(1), with s_ok the bracket's upper (closing) end — the
conservative side.

Each trial factor is one closing simulation.  With ``engine="auto"`` (the default) an
operation that the tabulated engine declares it can model runs there (the kinematic
tables are built once for the nominal geometry, which a spring scaling does not
change; about a millisecond per closing), else on the coupled engine; ``"coupled"``
forces the coupled engine.  Which engine decided each factor is recorded in
:attr:`DynamicMargin.evaluations`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from toggledyn.breaker.results import BreakerResults, breaker_of, breaker_results, open_positions
from toggledyn.design.responses import RK4_DT, scale_closing_energy
from toggledyn.design.search import Bracket, bracket_boundary
from toggledyn.errors import ModelError
from toggledyn.model.elements import Mechanism, Spring
from toggledyn.result import SimulationResult

if TYPE_CHECKING:
    from toggledyn.dynamics.tabulated import TabulatedOperation


@dataclass(frozen=True)
class DynamicMargin:
    """Result of :func:`dynamic_margin` (energies in J, factors dimensionless)."""

    bracket: Bracket
    mode: str
    available_nominal_J: float
    available_at_boundary_J: float
    margin_pct: float
    engines: tuple[tuple[float, str], ...] = ()  # (factor, engine that simulated it)

    def as_dict(self) -> dict[str, object]:
        eng = dict(self.engines)
        return {"factor_fails": self.bracket.lo_fails, "factor_closes": self.bracket.hi_ok,
                "tolerance": self.bracket.tol, "mode": self.mode,
                "available_nominal_J": self.available_nominal_J,
                "available_at_boundary_J": self.available_at_boundary_J,
                "dynamic_margin_pct": self.margin_pct,
                "evaluations": [[s, ok, eng.get(s, "given")]
                                for s, ok in self.bracket.evaluations]}


def available_energy(mech: Mechanism, operation: str, theta_latched: float,
                     tab: TabulatedOperation | None = None) -> float:
    """Energy (J) the closing-role springs release from the start of ``operation`` to the
    primary coordinate ``theta_latched`` (the other assemblies settled at the start):
    by the exact provider (the coupled engine's settled start and evaluation), or from
    the tables ``tab`` of the operation's geometry (their settled start and the
    kernel's spring potentials, as the runs on them have them)."""
    names = [f.name for f in mech.forces if isinstance(f, Spring) and f.role == "closing"]
    if not names:
        raise ModelError("the model has no spring with role 'closing'", mech.name)
    if tab is not None:
        p = tab.start(mech)
        w = tab.work()
        if tab.model.nc:
            w.v_in[:] = p.c_par[:, 4]
        mine = [i for i, f in enumerate(tab.e_list) if f.name in names]
        y = np.zeros(tab.ny)
        y[:tab.n] = p.theta0

        def pot_tab(first: float) -> float:
            y[0] = first
            return float(np.sum(tab._report(p, w, y)[2][mine]))
        return pot_tab(float(p.theta0[0])) - pot_tab(float(theta_latched))
    from toggledyn.dynamics.coupled import CoupledOperation

    co = CoupledOperation(mech, operation, friction="off")

    def pot(th: np.ndarray) -> float:
        ev = co.evaluate(th, np.zeros(co.n), friction=False)
        return sum(a.fe.elements[n].potential for a in ev.asm for n in names
                   if n in a.fe.elements) + sum(
            ev.couplings[n][3] for n in names if n in ev.couplings)
    th1 = co.theta0.copy()
    th1[0] = theta_latched
    return pot(co.theta0) - pot(th1)


def dynamic_margin(mech: Mechanism, *, friction: str = "coupled", lower: float = 0.3,
                   tol: float = 0.01, mode: str = "preload",
                   nominal: BreakerResults | None = None,
                   nominal_result: SimulationResult | None = None,
                   x_open: dict[str, float] | None = None,
                   simulate: Callable[[Mechanism, str], object] | None = None,
                   engine: str = "auto", rtol: float = 1e-9,
                   method: str = "adaptive", dt: float | None = None
                   ) -> DynamicMargin:
    """Bracket the least closing-spring scale factor at which the closing operation
    closes and latches (within ``tol``, between ``lower`` and 1) and the margin.

    ``engine``: ``"auto"`` (the tabulated engine where it declares it can model the
    closing, see the module docstring), ``"tabulated"`` (an error where it cannot) or
    ``"coupled"``; ``rtol`` the tabulated engine's relative tolerance; ``method``
    ``"rk4"`` with its step ``dt`` (s) the compiled engine's fixed-step RK4 (with
    ``friction="lagged"`` the paper's scheme), which the coupled engine does not step.
    ``simulate(mech, operation)`` returns a result for the other factors (default
    :func:`toggledyn.simulate` with ``friction`` on the coupled engine; giving it selects
    that engine);
    ``nominal`` the already computed breaker results of the unscaled design and
    ``nominal_result`` its simulation (reused for the factor 1 when given);
    ``x_open`` the poles' open positions.
    """
    import toggledyn as td
    from toggledyn.design.fast import tabulated_capability, tabulated_for, tabulated_responses

    if engine not in ("auto", "tabulated", "coupled"):
        raise ModelError(f"engine must be 'auto', 'tabulated' or 'coupled', got {engine!r}",
                         "dynamic margin")
    br = breaker_of(mech)
    op = br.closing or mech.operations[0].name
    # the factors the tables do not decide run on the coupled engine (the reference); a
    # fixed-step run on the compiled engine with its recording
    fixed = method == "rk4"
    step = float(dt) if dt is not None else RK4_DT
    if fixed and engine == "coupled":
        raise ModelError("the coupled engine has no fixed step: the RK4 margin runs on the "
                         "compiled engine (engine 'auto' or 'tabulated')", "dynamic margin")
    sim = simulate or (
        (lambda m, o: td.simulate(m, o, friction=friction, integrator=td.RK4(dt=step),
                                  engine="tabulated")) if fixed else
        (lambda m, o: td.simulate(m, o, friction=friction, engine="coupled")))
    xo = x_open if x_open is not None else open_positions(mech)
    latched_theta: list[float] = []
    engines: list[tuple[float, str]] = []
    use_tab = False
    if simulate is None and engine != "coupled":
        why = tabulated_capability(mech, op, friction=friction, method=method)
        if why is not None and engine == "tabulated":
            raise ModelError(f"the tabulated engine cannot run the closing: {why}",
                             "dynamic margin")
        use_tab = why is None
    names = ("breaker_closed", "latched", "theta_final")
    opts: dict[str, object] = {"friction": friction, "rtol": rtol}
    if fixed:
        opts.update({"method": "rk4", "dt": step})

    def closes(s: float) -> bool:
        m = scale_closing_energy(mech, s, mode) if s != 1.0 else mech
        if s == 1.0 and nominal_result is not None:
            r = nominal_result
        elif use_tab:
            out = tabulated_responses(m, op, names, opts, base=mech)
            if out is not None:
                engines.append((s, "tabulated"))
                ok = bool(out["breaker_closed"]) and bool(out["latched"])
                if s == 1.0 and ok:
                    latched_theta.append(out["theta_final"])
                return ok
            r = sim(m, op)  # the run left the tables' range: the coupled engine decides
        else:
            r = sim(m, op)
        engines.append((s, str(getattr(r, "settings", {}).get("engine", "given"))))
        res = breaker_results(r, m, x_open=xo, kind="closing")  # type: ignore[arg-type]
        if s == 1.0 and res.latched:
            latched_theta.append(float(r.theta[-1]))  # type: ignore[attr-defined]
        return res.closed and res.latched

    if nominal is not None and not (nominal.closed and nominal.latched):
        raise ModelError("the nominal design does not close and latch: it has no margin",
                         mech.name)
    b = bracket_boundary(closes, lower, 1.0, tol)
    if not latched_theta:
        raise ModelError("the nominal design did not latch", mech.name)
    # the energies on the provider the factors ran on: the tables where they decided
    tab = tabulated_for(mech, op, friction=friction) if use_tab else None
    e1 = available_energy(mech, op, latched_theta[0], tab)
    m_ok = scale_closing_energy(mech, b.hi_ok, mode)
    e_ok = available_energy(m_ok, op, latched_theta[0], tab)
    return DynamicMargin(b, mode, e1, e_ok, 100.0 * (1.0 - e_ok / e1), tuple(engines))
