"""Forward dynamics of one operation: I θ'' + C θ'² = M from a given state.

Two integrators (small strategy classes with typed options):

* :class:`RK4` — classical fixed-step fourth-order Runge–Kutta, the paper's method;
  stop conditions are located inside a step on the cubic Hermite interpolant.
* :class:`Adaptive` — scipy's embedded Runge–Kutta (DOP853 by default) with step-size
  control and event location.

The state is (θ, θ', E_d): E_d (J) is the energy dissipated by dampers, integrated
alongside so that the energy books close: kinetic + potential + E_d is constant.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from toggledyn.dynamics.generalized import Dynamics
from toggledyn.errors import LockupError, ModelError, SimulationError
from toggledyn.model.elements import Mechanism, Operation, Prismatic, Spring, StopCondition
from toggledyn.outputs import Channel, evaluate, parse_output
from toggledyn.result import Event, SimulationResult


@dataclass(frozen=True)
class RK4:
    """Fixed-step classical Runge–Kutta.  ``dt`` s (default t_end/2000);
    ``max_samples`` caps the stored samples (steps are decimated evenly)."""

    dt: float | None = None
    max_samples: int = 4001
    name: str = field(default="rk4", init=False)


@dataclass(frozen=True)
class Adaptive:
    """Adaptive embedded Runge–Kutta (scipy ``solve_ivp``).

    ``method``: ``"DOP853"`` (default), ``"RK45"`` or ``"Radau"``; ``rtol``/``atol``
    tolerances; ``max_step`` s; ``n_out`` evenly spaced output samples (event times are
    added).
    """

    method: str = "DOP853"
    rtol: float = 1e-11
    atol: float = 1e-13
    max_step: float = math.inf
    n_out: int = 401
    name: str = field(default="adaptive", init=False)


Integrator = RK4 | Adaptive


@dataclass
class _Condition:
    label: str
    kind: str
    fn: Callable[[float, float], float]
    direction: int
    terminal: bool


def _conditions(dyn: Dynamics, stops: Sequence[StopCondition]) -> list[_Condition]:
    out: list[_Condition] = []
    for s in stops:
        ch = parse_output(dyn.mech, s.output, "stop condition")

        def fn(theta: float, omega: float, ch: Channel = ch, v: float = s.value) -> float:
            if ch.kind == "theta":
                return theta - v
            if ch.kind == "omega":
                return omega - v
            ks = dyn.path.state(theta)
            fe = dyn.forces.evaluate(ks, omega) if ch.kind == "spring" else None
            return evaluate(ch, dyn.system, ks, omega, fe) - v

        out.append(_Condition(s.label, "stop" if s.terminal else "mark", fn, s.direction,
                              s.terminal))
    for direction, lim in dyn.path.limits.items():
        out.append(_Condition(f"lockup at theta={lim.theta:.6g}", "lockup",
                              lambda th, om, L=lim.theta: th - L, direction, True))
    return out


def simulate(mech: Mechanism, operation: Operation | str | None = None, *,
             integrator: Integrator | None = None, theta0: float | None = None,
             omega0: float | None = None, t_end: float | None = None,
             stops: Sequence[StopCondition] | None = None,
             dynamics: Dynamics | None = None) -> SimulationResult:
    """Simulate one operation of ``mech`` from rest (or the given state).

    Parameters
    ----------
    mech: the mechanism.
    operation: operation object or name (default: the first one).
    integrator: :class:`Adaptive` (default) or :class:`RK4`.
    theta0, omega0, t_end: override the operation's start state (rad or m, /s) and
        end time (s).
    stops: stop conditions (default: the operation's).
    dynamics: a prepared :class:`Dynamics` to reuse (its path anchors are kept).
    """
    integrator = integrator or Adaptive()
    dyn = dynamics or Dynamics(mech, operation, theta0=theta0)
    op = dyn.op
    th0 = op.theta0 if theta0 is None else float(theta0)
    om0 = op.omega0 if omega0 is None else float(omega0)
    tf = op.t_end if t_end is None else float(t_end)
    if not tf > 0:
        raise ModelError(f"t_end must be > 0 s, got {tf!r}", f"operation {op.name}")
    stops = op.stops if stops is None else tuple(stops)
    # look for lock-ups around the start so they become events
    span = math.pi if dyn.system.drive_kind == "revolute" else 2.0 * dyn.path.scale
    dyn.path.scan(th0 - span, th0 + span)

    for _attempt in range(4):
        conds = _conditions(dyn, stops)
        try:
            if isinstance(integrator, RK4):
                ts, ys, events, status, msg = _run_rk4(dyn, integrator, th0, om0, tf, conds)
            elif isinstance(integrator, Adaptive):
                ts, ys, events, status, msg = _run_adaptive(dyn, integrator, th0, om0, tf, conds)
            else:
                raise ModelError(f"unknown integrator {integrator!r}; use RK4 or Adaptive")
            break
        except LockupError:
            if _attempt == 3:
                raise
            continue  # the path now knows the lock-up: run again with it as an event
    return _record(dyn, integrator, ts, ys, events, status, msg, tf)


def _rhs(dyn: Dynamics) -> Callable[[float, np.ndarray], np.ndarray]:
    def f(t: float, y: np.ndarray) -> np.ndarray:
        g = dyn.at(float(y[0]), float(y[1]))
        return np.array([y[1], g.alpha, g.forces.power_loss])
    return f


def _kinks(dyn: Dynamics) -> list[_Condition]:
    """Where the force law has a kink (a spring engaging, a table break point): the
    adaptive integrator restarts there instead of stepping across the discontinuity."""
    out: list[_Condition] = []
    for f, extra in dyn.forces.items:
        if not isinstance(f, Spring):
            continue
        law = extra[3]
        name = f"spring.{f.name}.length"
        ch = parse_output(dyn.mech, name)
        L0 = dyn.free_lengths[f.name]
        # lengths at which the law changes slope
        marks: list[float] = []
        if f.mode == "tension":
            marks.append(L0 + f.gap)
            if law is not None:
                marks += [L0 + f.gap + x for x in law.x if x > 0]
        elif f.mode == "compression":
            marks.append(L0 - f.gap)
            if law is not None:
                marks += [L0 - f.gap - x for x in law.x if x > 0]
        elif law is not None:
            marks += [L0 + x for x in law.x]
        for Lk in marks:
            def fn(theta: float, omega: float, ch: Channel = ch, Lk: float = Lk) -> float:
                ks = dyn.path.state(theta)
                return dyn.forces.evaluate(ks, omega).elements[ch.args[0]].length - Lk
            out.append(_Condition(f"kink {name}={Lk:.6g}", "kink", fn, 0, True))
    return out


def _run_adaptive(dyn: Dynamics, opt: Adaptive, th0: float, om0: float, tf: float,
                  conds: list[_Condition]):  # type: ignore[no-untyped-def]
    if opt.method not in ("DOP853", "RK45", "Radau", "LSODA", "BDF", "RK23"):
        raise ModelError(f"unknown adaptive method {opt.method!r}; use DOP853, RK45 or Radau")
    conds = conds + _kinks(dyn)
    f = _rhs(dyn)
    t0, y0 = 0.0, np.array([th0, om0, 0.0])
    pieces: list[tuple[float, float, object]] = []
    events: list[Event] = []
    just_fired: dict[int, float] = {}  # condition index -> side it was left on
    status, msg = "t_end", f"reached t_end = {tf:g} s"
    for _segment in range(10_000):
        evfns = []
        for i, c in enumerate(conds):
            side = just_fired.get(i, 0.0)

            def ev(t: float, y: np.ndarray, c: _Condition = c, side: float = side,
                   ts: float = t0) -> float:
                if side and t <= ts:
                    return side * 1e-300
                return c.fn(float(y[0]), float(y[1]))
            ev.terminal = c.terminal  # type: ignore[attr-defined]
            ev.direction = c.direction  # type: ignore[attr-defined]
            evfns.append(ev)
        sol = solve_ivp(f, (t0, tf), y0, method=opt.method, rtol=opt.rtol, atol=opt.atol,
                        max_step=opt.max_step, events=evfns or None, dense_output=True)
        if sol.status == -1:
            raise SimulationError(f"operation {dyn.op.name!r}: integration failed: {sol.message}")
        t1 = float(sol.t[-1])
        pieces.append((t0, t1, sol.sol))
        stopper: tuple[int, float, np.ndarray] | None = None
        for i, (c, te, ye) in enumerate(zip(conds, sol.t_events or [], sol.y_events or [],
                                            strict=False)):
            for t, y in zip(te, ye, strict=False):
                if c.kind != "kink":
                    events.append(Event(c.kind, c.label, float(t), float(y[0]), float(y[1])))
                if c.terminal and abs(float(t) - t1) <= 1e-12 * max(1.0, t1):
                    if stopper is None or c.kind != "kink":
                        stopper = (i, float(t), np.asarray(y, float))
        if sol.status != 1 or stopper is None:
            break
        i, te, ye = stopper
        c = conds[i]
        if c.kind != "kink":
            status, msg = c.kind, f"stopped by {c.label} at t = {te:.6g} s"
            break
        # restart at the kink, on the far side of it
        g_prev = c.fn(float(sol.y[0, max(0, sol.y.shape[1] - 2)]),
                      float(sol.y[1, max(0, sol.y.shape[1] - 2)]))
        just_fired = {i: -math.copysign(1.0, g_prev) if g_prev != 0 else 1.0}
        t0, y0 = te, ye.copy()
    else:  # pragma: no cover - a defence against chattering kinks
        raise SimulationError(f"operation {dyn.op.name!r}: more than 10000 restarts at force "
                              "law kinks; the motion chatters on a spring's engagement point")
    t_final = pieces[-1][1]
    grid = np.linspace(0.0, t_final, max(2, opt.n_out))
    tev = [e.t for e in events if e.t <= t_final]
    ts = np.unique(np.concatenate([grid, tev, [t[0] for t in pieces], [t_final]]))
    ys = np.empty((3, len(ts)))
    for k, (a, b, solf) in enumerate(pieces):
        sel = (ts >= a) & ((ts < b) if k < len(pieces) - 1 else (ts <= b))
        if np.any(sel):
            ys[:, sel] = solf(ts[sel])  # type: ignore[operator]
    ys[:, -1] = sol.y[:, -1]
    events.sort(key=lambda e: e.t)
    if status == "t_end":
        events.append(Event("t_end", "t_end", t_final, float(ys[0, -1]), float(ys[1, -1])))
    return ts, ys, events, status, msg


def _hermite(t0: float, t1: float, y0: float, y1: float, d0: float, d1: float,
             t: float) -> tuple[float, float]:
    """Cubic Hermite value and derivative at t."""
    h = t1 - t0
    s = (t - t0) / h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, \
        s**3 - s**2
    v = h00 * y0 + h10 * h * d0 + h01 * y1 + h11 * h * d1
    dv = ((6 * s**2 - 6 * s) * y0 + (3 * s**2 - 4 * s + 1) * h * d0 + (-6 * s**2 + 6 * s) * y1
          + (3 * s**2 - 2 * s) * h * d1) / h
    return v, dv


def _run_rk4(dyn: Dynamics, opt: RK4, th0: float, om0: float, tf: float,
             conds: list[_Condition]):  # type: ignore[no-untyped-def]
    f = _rhs(dyn)
    dt = opt.dt if opt.dt is not None else tf / 2000.0
    if not dt > 0:
        raise ModelError(f"RK4 step dt must be > 0 s, got {dt!r}")
    n = max(1, math.ceil(tf / dt - 1e-9))
    y = np.array([th0, om0, 0.0])
    t = 0.0
    k1 = f(t, y)
    ts, ys = [0.0], [y.copy()]
    gvals = [c.fn(y[0], y[1]) for c in conds]
    events: list[Event] = []
    status, msg = "t_end", f"reached t_end = {tf:g} s"
    for step in range(n):
        h = min(dt, tf - t) if step == n - 1 else dt
        k2 = f(t + h / 2, y + h / 2 * k1)
        k3 = f(t + h / 2, y + h / 2 * k2)
        k4 = f(t + h, y + h * k3)
        y1 = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if not np.all(np.isfinite(y1)):
            raise SimulationError(f"operation {dyn.op.name!r}: RK4 state became non-finite at "
                                  f"t = {t + h:.6g} s; reduce dt")
        t1 = t + h
        k1n = f(t1, y1)
        stop_here: tuple[float, np.ndarray, _Condition] | None = None
        for i, c in enumerate(conds):
            g1 = c.fn(y1[0], y1[1])
            g0 = gvals[i]
            gvals[i] = g1
            crossed = (g0 < 0 <= g1 and c.direction >= 0) or (g0 > 0 >= g1 and c.direction <= 0)
            if not crossed or g0 == 0.0:
                continue

            def interp(tt: float) -> np.ndarray:
                th, _ = _hermite(t, t1, y[0], y1[0], y[1], y1[1], tt)
                om, _ = _hermite(t, t1, y[1], y1[1], k1[1], k1n[1], tt)
                ed = y[2] + (tt - t) / h * (y1[2] - y[2])
                return np.array([th, om, ed])

            te = brentq(lambda tt, c=c: c.fn(*interp(tt)[:2]), t, t1, xtol=1e-15)
            ye = interp(te)
            events.append(Event(c.kind, c.label, te, float(ye[0]), float(ye[1])))
            if c.terminal and (stop_here is None or te < stop_here[0]):
                stop_here = (te, ye, c)
        if stop_here is not None:
            te, ye, c = stop_here
            events = [e for e in events if e.t <= te]
            ts.append(te)
            ys.append(ye)
            status, msg = c.kind, f"stopped by {c.label} at t = {te:.6g} s"
            break
        t, y, k1 = t1, y1, k1n
        ts.append(t)
        ys.append(y.copy())
    else:
        events.append(Event("t_end", "t_end", t, float(y[0]), float(y[1])))
    ts_a = np.array(ts)
    ys_a = np.array(ys).T
    if len(ts_a) > opt.max_samples:
        keep = np.unique(np.concatenate([
            np.linspace(0, len(ts_a) - 1, opt.max_samples).round().astype(int), [len(ts_a) - 1]]))
        ts_a, ys_a = ts_a[keep], ys_a[:, keep]
    return ts_a, ys_a, events, status, msg


def _record(dyn: Dynamics, integ: Integrator, ts: np.ndarray, ys: np.ndarray,
            events: list[Event], status: str, msg: str, tf: float) -> SimulationResult:
    sys = dyn.system
    n = len(ts)
    ch: dict[str, np.ndarray] = {}
    names_b = [b.name for b in sys.free]
    for b in names_b:
        for k in ("x", "y", "angle", "vx", "vy", "omega", "kinetic"):
            ch[f"body.{b}.{k}"] = np.empty(n)
    for s in dyn.forces.spring_names:
        ch[f"spring.{s}.length"] = np.empty(n)
        ch[f"spring.{s}.force"] = np.empty(n)
    for k in ("I", "C", "M", "energy.kinetic", "energy.potential", "energy.dissipated",
              "energy.total"):
        ch[k] = np.empty(n)
    out_ch = parse_output(dyn.mech, dyn.op.output) if dyn.op.output else None
    if out_ch is not None and dyn.op.output not in ch:
        ch[dyn.op.output] = np.empty(n)
    alpha = np.empty(n)
    for i in range(n):
        th, om, ed = float(ys[0, i]), float(ys[1, i]), float(ys[2, i])
        g = dyn.at(th, om)
        ks = g.ks
        alpha[i] = g.alpha
        qb = ks.q.reshape(-1, 3)
        vb = (ks.h * om).reshape(-1, 3)
        ke = dyn.kinetic_energy(ks, om)
        for j, b in enumerate(names_b):
            ch[f"body.{b}.x"][i], ch[f"body.{b}.y"][i], ch[f"body.{b}.angle"][i] = qb[j]
            ch[f"body.{b}.vx"][i], ch[f"body.{b}.vy"][i], ch[f"body.{b}.omega"][i] = vb[j]
            ch[f"body.{b}.kinetic"][i] = ke[j]
        for s in dyn.forces.spring_names:
            st = g.forces.elements[s]
            ch[f"spring.{s}.length"][i] = st.length
            ch[f"spring.{s}.force"][i] = st.force
        T = 0.5 * g.I * om * om
        ch["I"][i], ch["C"][i], ch["M"][i] = g.I, g.C, g.M
        ch["energy.kinetic"][i] = T
        ch["energy.potential"][i] = g.forces.potential
        ch["energy.dissipated"][i] = ed
        ch["energy.total"][i] = T + g.forces.potential + ed
        if out_ch is not None:
            ch[out_ch.name][i] = evaluate(out_ch, sys, ks, om, g.forces)
    unit = "m" if isinstance(dyn.system.driver, Prismatic) else "rad"
    settings = {"integrator": integ.name}
    settings.update({k: v for k, v in integ.__dict__.items() if k != "name"})
    settings["t_end_requested_s"] = tf
    return SimulationResult(
        output=dyn.op.output,
        t=ts, theta=ys[0].copy(), omega=ys[1].copy(), alpha=alpha, channels=ch,
        events=tuple(events), success=True, message=msg, status=status,
        settings=settings, model=dyn.mech.name, operation=dyn.op.name, coordinate_unit=unit)
