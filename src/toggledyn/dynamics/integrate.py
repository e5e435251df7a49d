"""Forward dynamics of one operation: I θ'' + C θ'² = M + M_f from a given state.

Two integrators (small strategy classes with typed options):

* :class:`RK4` — classical fixed-step fourth-order Runge–Kutta, the paper's method;
  stop conditions are located inside a step on the cubic Hermite interpolant.
* :class:`Adaptive` — scipy's embedded Runge–Kutta (DOP853 by default) with step-size
  control and event location; it restarts at kinks of the force laws (a spring
  engaging) instead of stepping across them.

Three friction schemes: ``"off"``; ``"coupled"`` — reactions and friction made
consistent at every evaluation (:class:`~toggledyn.dynamics.kinetostatics.Kinetostatics`);
``"lagged"`` — the paper's flow chart: friction from the reactions at the end of the
previous step, held over the next one (RK4 only; zero at t = 0).

With friction the motion runs in *phases* of constant direction.  When θ' reaches
zero the phase ends ("stall"); static friction then either holds the mechanism
(it sticks: the run ends, with the torque deficit) or the motion restarts in the
direction of the net moment.  Friction never pushes the wrong way.

The state is (θ, θ', E_d, E_f,1 … E_f,n): E_d the energy dissipated by dampers and
E_f,j the friction loss at joint j (J), integrated alongside so that the energy books
close: kinetic + potential + E_d + Σ E_f is constant.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from toggledyn.dynamics.generalized import Dynamics
from toggledyn.dynamics.guards import GuardedRhs, Limits, check_reach, describe_coordinate
from toggledyn.dynamics.impacts import rayleigh_split
from toggledyn.dynamics.kinetostatics import JointFriction, Kinetostatics
from toggledyn.errors import AssemblyError, LockupError, ModelError, SimulationError
from toggledyn.kinematics.channels import coefficient, evaluate, evaluator
from toggledyn.kinematics.path import Path
from toggledyn.kinematics.system import KinState
from toggledyn.model.channels import Channel, parse_output
from toggledyn.model.elements import (
    HardStop,
    Mechanism,
    Operation,
    Prismatic,
    StopCondition,
)
from toggledyn.model.integration import check_t_out, check_tolerances, parse_times
from toggledyn.result import Event, SimulationResult

FrictionScheme = Literal["off", "coupled", "lagged"]


@dataclass(frozen=True)
class RK4:
    """Fixed-step classical Runge–Kutta.  ``dt`` s (default t_end/2000);
    ``max_samples`` caps the stored samples (steps are decimated evenly)."""

    dt: float | None = None
    max_samples: int = 4001
    name: str = field(default="rk4", init=False)


def rk4_settings(integrator: RK4, t_end: float) -> Any:
    """The compiled engine's settings of an RK4 run over ``t_end`` s: its step (default
    t_end / 2000) and one recorded sample per step, at most ``max_samples``."""
    from toggledyn.dynamics.coupled import CoupledSettings

    dt = integrator.dt if integrator.dt is not None else float(t_end) / 2000.0
    if not (isinstance(dt, int | float) and dt > 0):
        raise ModelError(f"RK4 step dt must be > 0 s, got {dt!r}")
    return CoupledSettings(method="RK4", dt=float(dt),
                           n_out=int(min(integrator.max_samples,
                                         max(2, round(float(t_end) / dt) + 1))))


@dataclass(frozen=True)
class Adaptive:
    """Adaptive embedded Runge–Kutta (scipy ``solve_ivp``).

    ``method``: ``"DOP853"`` (default), ``"RK45"`` or ``"Radau"``; ``rtol``/``atol``
    tolerances (an ``rtol`` below 100 ε, which scipy would silently raise, is refused);
    ``max_step`` s; ``n_out`` evenly spaced output samples (event times are added), or
    ``t_out``: explicit output times (s; a tuple, or text such as ``"0:1ms:30ms"``) —
    the result then holds exactly these times up to the end of the run, the end itself,
    and the state just after each impact.  ``table_step`` is retired: the tabulated
    equation of motion this engine once integrated in Python is the compiled engine's
    (:mod:`toggledyn.dynamics.engine`, ``engine="tabulated"``); giving it is an error
    that says so.
    """

    method: str = "DOP853"
    rtol: float = 1e-11
    atol: float = 1e-13
    max_step: float = math.inf
    n_out: int = 401
    table_step: float | None = None
    t_out: tuple[float, ...] | None = None
    name: str = field(default="adaptive", init=False)

    def __post_init__(self) -> None:
        where = "Adaptive integrator"
        check_tolerances(self.rtol, self.atol, self.max_step, where)
        if self.table_step is not None:
            raise ModelError(
                "Adaptive(table_step=...) is retired: the tabulated equation of motion is "
                "the compiled engine's — run the operation with engine='tabulated' "
                "(toggledyn.dynamics.engine.simulate_operation, or `toggledyn run MODEL "
                "--engine tabulated`); leave table_step out for the exact evaluation",
                where)
        if self.t_out is not None:
            object.__setattr__(self, "t_out", check_t_out(
                parse_times(self.t_out, where + " t_out")
                if not isinstance(self.t_out, tuple) else self.t_out, where + " t_out"))


Integrator = RK4 | Adaptive


@dataclass
class _Condition:
    label: str
    kind: str  # stop | mark | lockup | kink | stall
    fn: Callable[[float, float], float]
    direction: int
    terminal: bool


@dataclass
class _Phase:
    """One integrated stretch of constant motion direction."""

    t0: float
    t1: float
    direction: float
    dense: Callable[[np.ndarray], np.ndarray] | None = None  # adaptive
    ts: np.ndarray | None = None  # RK4 samples
    ys: np.ndarray | None = None
    F: np.ndarray | None = None  # lagged friction magnitudes per RK4 sample
    e_impact: float = 0.0  # impact losses before this phase, J
    path: Any = None  # the chart (Path) the phase was integrated in (None: the own one)
    knots: np.ndarray | None = None  # adaptive: the accepted step times


@dataclass
class _PhaseEnd:
    t: float
    y: np.ndarray
    kind: str  # t_end | stop | lockup | stall
    label: str


class _Model:
    """The right-hand side and bookkeeping shared by both integrators."""

    def __init__(self, dyn: Dynamics, friction: FrictionScheme) -> None:
        self.dyn = dyn
        self.kin = Kinetostatics(dyn.system)
        self.friction = friction if self.kin.has_friction else "off"
        self.nj = self.kin.nj
        # friction-energy states only when friction acts (they would dilute the error norm)
        self.ny = 3 + (self.nj if self.friction != "off" else 0)
        self.direction = 1.0
        self.F_lag = np.zeros(self.nj)
        self.clamped = False  # set when a trial state lay past a known lock-up
        self.guard: GuardedRhs | None = None  # the guarded rhs the steppers call
        # adaptive runs: refuse trial stages far beyond the solved branch (check_reach)
        self.check_reach = False
        # adaptive runs follow the motion through limit positions of the coordinate by
        # switching charts: a trial stage beyond a limit is a failed trial (the step
        # shrinks), never a clamped state; RK4 keeps clamping (it halves its step)
        self.fixed_step = False

    def evaluate(self, theta: float, omega: float, direction: float | None = None):  # type: ignore[no-untyped-def]
        """(Generalized, KinetoState | None) at a state (clamped beyond a known lock-up)."""
        path = self.dyn.path
        for d, lim in path.limits.items():
            if d * (theta - lim.theta) >= 0:
                if not self.fixed_step:
                    raise AssemblyError(
                        f"trial coordinate {theta:.9g} lies beyond the limit position "
                        f"{lim.theta:.9g} of joint {path.coordinate!r}", theta=theta)
                self.clamped = True
        try:
            g = self.dyn.at(theta, omega, clamp=True)
        except LockupError as exc:
            if self.fixed_step:
                raise
            raise AssemblyError(str(exc), theta=theta) from None
        if self.friction == "off":
            return g, None
        d = self.direction if direction is None else direction
        lag = self.F_lag if self.friction == "lagged" else None
        st = self.kin.solve(g.ks, g.forces, g.I, g.C, omega, d, lagged_F=lag)
        return g, st

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        return self._rhs_exact(t, y)

    def _rhs_exact(self, t: float, y: np.ndarray) -> np.ndarray:
        theta = float(y[0])
        path = self.dyn.path
        if self.check_reach and not any(d * (theta - lim.theta) >= 0
                                        for d, lim in path.limits.items()):
            check_reach(path, theta, f"operation {self.dyn.op.name!r}")
        g, st = self.evaluate(theta, float(y[1]))
        out = np.zeros(self.ny)
        out[0] = y[1]
        out[2] = g.forces.power_loss
        if st is None:
            out[1] = g.alpha
        else:
            out[1] = st.alpha
            out[3:] = st.F * np.abs(st.rate * y[1])
        return out

    def update_lag(self, y: np.ndarray) -> None:
        """Paper's scheme: friction for the next step from the reactions now."""
        if self.friction != "lagged":
            return
        g = self.dyn.at(float(y[0]), float(y[1]))
        st = self.kin.solve(g.ks, g.forces, g.I, g.C, float(y[1]), self.direction,
                            lagged_F=self.F_lag)
        self.F_lag = self.kin.friction_magnitudes(st.lam, st.rate, float(y[1]))


#: conditioning of the chart coordinate (its rate relative to the best-conditioned
#: joint's, :meth:`~toggledyn.kinematics.path.Path.conditioning`) below which the motion
#: continues in the best chart, and above which it returns to the operation's own
SWITCH_AWAY, SWITCH_BACK = 0.35, 0.7


def own(dyn: Dynamics, u: float, w: float) -> tuple[float, float]:
    """The operation's own coordinate and rate (rad or m, /s) at chart coordinate ``u``
    and rate ``w`` of the path in use."""
    path = dyn.path
    if path.is_own:
        return u, w
    th, a, _ = path.user_coordinate(path.state(u))
    return th, a * w


def _switch_conditions(dyn: Dynamics) -> list[_Condition]:
    """Terminal events where the chart in use degrades (towards a limit position of its
    coordinate) and, in another chart, where the operation's own coordinate is well
    conditioned again."""
    path = dyn.path
    away, back = switch_thresholds(path)
    out = [_Condition(f"switch away from {path.coordinate}", "switch",
                      lambda th, om, p=path: p.conditioning(p.state(th))[0] - away,
                      -1, True)]
    if not path.is_own:
        out.append(_Condition(f"switch back to {path.root.coordinate}", "switch",
                              lambda th, om, p=path: p.conditioning(p.state(th))[1]
                              - back, 1, True))
    return out


def _blocked_condition(dyn: Dynamics, model: _Model) -> _Condition:
    """A terminal event just short of a change point the motion cannot cross (change
    points are found while integrating, so this is read at every call; +1 while there
    is none ahead):

    * past which the chart in use has only the other assembly branch (less a margin:
      trial stages beyond it fail, and the motion would creep into it);
    * with joint friction, any change point ahead, at the edge of its window: there the
      reactions grow as 1/distance (the links in line), so does the Coulomb friction,
      and its loss diverges — the rigid model locks (label ``friction``)."""
    path = dyn.path
    margin = 1e-6 * path.step
    friction = model.friction != "off" and any(
        jf.mu > 0 or jf.mu_static > 0 for jf in model.kin.joints)
    direction = model.direction

    def fn(theta: float, omega: float) -> float:
        out = 1.0
        for d, (tc, _) in path._blocked.items():
            out = min(out, d * (tc - theta) - margin)
        if friction:
            for cp in path.change_points:
                if direction * (cp.theta - theta) > 0:
                    edge = cp.lo.theta if direction > 0 else cp.hi.theta
                    out = min(out, direction * (edge - theta))
        return out
    return _Condition("change point friction" if friction else "change point needs an impulse",
                      "blocked", fn, 0, True)


def switch_thresholds(path: Path) -> tuple[float, float]:
    """(away, back): :data:`SWITCH_AWAY` and :data:`SWITCH_BACK` scaled by the best
    conditioning the operation's own coordinate reaches (a chart other than the own
    is left for it only where the own coordinate is well conditioned; a chart in use
    is left where its own conditioning falls to ``away``)."""
    ref = path.own_reference()
    return SWITCH_AWAY * (ref if path.is_own else 1.0), SWITCH_BACK * ref


def _conditions(dyn: Dynamics, stops: Sequence[StopCondition],
                fixed_step: bool = False) -> list[_Condition]:
    out: list[_Condition] = []
    for s in stops:
        ch = parse_output(dyn.mech, s.output, "stop condition")

        def fn(theta: float, omega: float, ch: Channel = ch, v: float = s.value) -> float:
            if ch.kind == "theta":
                return own(dyn, theta, omega)[0] - v
            if ch.kind == "omega":
                return own(dyn, theta, omega)[1] - v
            ks = dyn.path.state(theta)
            fe = dyn.forces.evaluate(ks, omega) if ch.kind == "spring" else None
            return evaluate(ch, dyn.system, ks, omega, fe) - v

        out.append(_Condition(s.label, "stop" if s.terminal else "mark", fn, s.direction,
                              s.terminal))
    margin = 1e-7 * (1.0 if dyn.system.drive_kind == "revolute" else dyn.path.scale)
    for direction, lim in (dyn.path.limits.items() if fixed_step else ()):
        # just short of the limit: there h → ∞ and the motion creeps into the fold
        out.append(_Condition(f"lockup at theta={lim.theta:.6g}", "lockup",
                              lambda th, om, L=lim.theta - direction * margin: th - L,
                              direction, True))
    for hs in dyn.mech.hard_stops:
        gap = _stop_gap(dyn, hs)
        out.append(_Condition(hs.name, "impact", lambda th, om, gap=gap: gap(th)[0], -1, True))
    return out


def _stop_gap(dyn: Dynamics, hs: HardStop) -> Callable[[float], tuple[float, float]]:
    """(gap, d gap/dθ) of a hard stop: ≥ 0 in the allowed region."""
    ch = parse_output(dyn.mech, hs.output, f"hard stop {hs.name}")
    sign, limit = (1.0, hs.min) if hs.min is not None else (-1.0, hs.max)
    assert limit is not None

    def gap(theta: float) -> tuple[float, float]:
        ks = dyn.path.state(theta)
        if ch.kind == "theta":
            th, a, _ = dyn.path.user_coordinate(ks)
            return sign * (th - limit), sign * a
        fe = dyn.forces.evaluate(ks, 0.0) if ch.kind == "spring" else None
        return (sign * (evaluate(ch, dyn.system, ks, 0.0, fe) - limit),
                sign * coefficient(ch, dyn.system, ks))
    return gap


def _kinks(dyn: Dynamics, model: _Model | None = None) -> list[_Condition]:
    """Where the force law has a kink (a spring engaging, a table break point, a joint's
    relative motion reversing so that its friction flips, a slider's normal force
    changing sign or its edge loads changing regime): the adaptive integrator restarts
    there instead of stepping across the discontinuity."""
    out: list[_Condition] = []
    if model is not None:
        kin = model.kin
        for k, jf in enumerate(kin.joints):
            if jf.mu == 0 and jf.mu_static == 0:
                continue

            def rate(theta: float, omega: float, k: int = k) -> float:
                return float(kin.rates(dyn.path.state(theta, clamp=True))[k])
            out.append(_Condition(f"kink joint {jf.name} reverses", "kink", rate, 0, True))
            if jf.kind != "prismatic":
                continue

            def normal(theta: float, omega: float, jf: JointFriction = jf) -> float:
                return float(kin.reaction(jf, model.evaluate(theta, omega)[1].lam)[0])
            out.append(_Condition(f"kink joint {jf.name} normal force", "kink", normal, 0,
                                  True))
            if jf.length > 0:
                # the edge-load regime changes where |N| = 2|M|/ℓ; as a difference of two
                # magnitudes it only touches zero when both vanish, so it is written with
                # the signs that make it cross: N² − (2M/ℓ)² changes sign there
                def regime(theta: float, omega: float, jf: JointFriction = jf) -> float:
                    N, Mz = kin.reaction(jf, model.evaluate(theta, omega)[1].lam)
                    m2 = 2.0 * Mz / jf.length
                    return float((N - m2) * (N + m2)) if m2 != 0.0 else 1.0
                out.append(_Condition(f"kink joint {jf.name} edge loads", "kink", regime, 0,
                                      True))
    for name, ia, ib, Lk in dyn.forces.kink_lengths(dyn.free_lengths):
        def fn(theta: float, omega: float, ia: int = ia, ib: int = ib, Lk: float = Lk) -> float:
            P = dyn.path.state(theta, clamp=True).P
            return math.hypot(*(P[ib] - P[ia])) - Lk
        out.append(_Condition(f"kink spring.{name}.length={Lk:.6g}", "kink", fn, 0, True))
    return out


def simulate(mech: Mechanism, operation: Operation | str | None = None, *,
             integrator: Integrator | None = None, friction: FrictionScheme = "coupled",
             theta0: float | None = None, omega0: float | None = None,
             t_end: float | None = None, stops: Sequence[StopCondition] | None = None,
             dynamics: Dynamics | None = None, max_phases: int = 200,
             limits: Limits | None = None, engine: str | None = None,
             rtol: float | None = None, atol: float | None = None,
             max_step: float | None = None,
             t_out: Sequence[float] | str | None = None) -> SimulationResult:
    """Simulate one operation of ``mech`` from rest (or the given state).

    Parameters
    ----------
    mech: the mechanism.
    operation: operation object or name (default: the first one).
    integrator: :class:`Adaptive` (default) or :class:`RK4`.
    friction: ``"coupled"`` (default), ``"lagged"`` (the paper's scheme, RK4 only) or
        ``"off"``; joints without friction coefficients have none in any scheme.
    theta0, omega0, t_end: override the operation's start state (rad or m, /s) and
        end time (s).
    stops: stop conditions (default: the operation's).
    dynamics: a prepared :class:`Dynamics` to reuse (its path anchors are kept).
    max_phases: bound on stall/restart phases (ends a slowly decaying oscillation).
    limits: the run's guards (:class:`~toggledyn.dynamics.guards.Limits`: evaluation
        count and wall time); exceeding one ends the run with a ``GuardError``.
    engine: which engine runs it (:mod:`toggledyn.dynamics.engine`): ``"auto"`` (what
        ``toggledyn run`` takes: the compiled tabulated engine where it declares it can
        model the run, else the exact one), ``"tabulated"`` (a refusal is an error),
        ``"coupled"`` or ``"exact"``.  Default (None): ``"auto"`` for an operation with
        several assemblies or contacts, ``"exact"`` for one assembly — this function's
        own engine, the reference to the tolerance asked.  The engine that ran is in
        ``result.settings["engine"]``.
    rtol, atol, max_step (s), t_out (explicit output times, s, or text such as
        ``"0:1ms:30ms"``): the adaptive integrator's settings.  Precedence: these
        keywords, then ``integrator`` when given, then the operation table's ``rtol`` /
        ``atol`` / ``max_step`` / ``t_out``, then the defaults.  With ``t_out`` and no
        ``t_end`` the run ends at the last output time.  ``result.settings`` holds the
        values the integrator used.
    """
    import time

    started = time.perf_counter()
    limits = limits or Limits()
    op_sel = (dynamics.op if dynamics is not None else
              operation if isinstance(operation, Operation) else mech.operation(operation))
    explicit = integrator is not None
    integrator = _integrator_for(op_sel, integrator, rtol=rtol, atol=atol, max_step=max_step,
                                 t_out=t_out)
    t_out_given = t_out is not None or (explicit and getattr(integrator, "t_out", None)
                                        is not None)
    if t_end is None and t_out_given:
        t_end = integrator.t_out[-1]  # type: ignore[union-attr]
    if friction not in ("off", "coupled", "lagged"):
        raise ModelError(f"friction must be 'off', 'coupled' or 'lagged', got {friction!r}")
    if friction == "lagged" and not isinstance(integrator, RK4):
        raise ModelError("the lagged friction scheme (the paper's) needs the fixed-step RK4 "
                         "integrator; use integrator=RK4(dt=...) or friction='coupled'")
    if not isinstance(integrator, RK4 | Adaptive):
        raise ModelError(f"unknown integrator {integrator!r}; use RK4 or Adaptive")
    if dynamics is None:
        from toggledyn.dynamics.coupled import CoupledSettings, needs_coupled
        from toggledyn.dynamics.engine import simulate_operation

        op_ = operation if isinstance(operation, Operation) else mech.operation(operation)
        several = needs_coupled(mech, op_)
        if engine is not None and engine not in ("auto", "tabulated", "coupled", "exact"):
            raise ModelError(f"engine must be one of auto, tabulated, coupled, exact; got "
                             f"{engine!r}", "simulation")
        th = {op_.coordinate: float(theta0)} if theta0 is not None else None
        om = {op_.coordinate: float(omega0)} if omega0 is not None else None
        if not several and engine not in (None, "exact"):
            # the rule of `toggledyn run`: the exact run below is this function's own
            if isinstance(integrator, RK4):  # the kernel's RK4 (lagged friction too)
                cs = rk4_settings(integrator, op_.t_end if t_end is None else t_end)
            else:
                assert isinstance(integrator, Adaptive)
                cs = CoupledSettings(method=integrator.method, rtol=integrator.rtol,
                                     atol=integrator.atol, max_step=integrator.max_step,
                                     n_out=integrator.n_out, t_out=integrator.t_out)

            def exact_run() -> SimulationResult:
                return simulate(mech, op_, integrator=integrator, friction=friction,
                                theta0=theta0, omega0=omega0, t_end=t_end, stops=stops,
                                max_phases=max_phases, limits=limits, engine="exact")
            return simulate_operation(mech, op_, settings=cs, friction=friction,
                                      t_end=t_end, stops=stops, theta0s=th, omega0s=om,
                                      limits=limits, engine=engine, exact=exact_run)
        if several:
            if isinstance(integrator, RK4):  # on the compiled engine only
                if engine in ("coupled", "exact"):
                    raise ModelError("the fixed-step RK4 method of an operation with contacts "
                                     "or several assemblies runs on the compiled engine: use "
                                     "engine 'auto' or 'tabulated', or integrator=Adaptive()",
                                     f"operation {op_.name}")
                cs = rk4_settings(integrator, op_.t_end if t_end is None else t_end)
            else:
                default = Adaptive()
                # the coupled engine's own defaults stand unless a value was set (by
                # keyword, an integrator given, or the operation table)
                chosen = {k: v for k, v in (("rtol", rtol), ("atol", atol)) if v is not None}
                for k in ("rtol", "atol"):
                    if k not in chosen and getattr(op_, k) is not None and not explicit:
                        chosen[k] = getattr(op_, k)
                    elif k not in chosen and getattr(integrator, k) != getattr(default, k):
                        chosen[k] = getattr(integrator, k)
                cs = CoupledSettings(
                    method=integrator.method, **chosen, max_step=integrator.max_step,
                    n_out=max(integrator.n_out, 801), t_out=integrator.t_out)
            return simulate_operation(mech, op_, settings=cs, friction=friction,
                                      t_end=t_end, stops=stops, theta0s=th, omega0s=om,
                                      limits=limits, engine=engine or "auto")
    dyn = dynamics or Dynamics(mech, operation, theta0=theta0)
    op = dyn.op
    # the loop closure tightened with the integrator, so that its digits are the run's
    if isinstance(integrator, Adaptive):
        dyn.path.set_tolerance(integrator.rtol)
    th0 = op.theta0 if theta0 is None else float(theta0)
    om0 = op.omega0 if omega0 is None else float(omega0)
    tf = op.t_end if t_end is None else float(t_end)
    if not tf > 0:
        raise ModelError(f"t_end must be > 0 s, got {tf!r}", f"operation {op.name}")
    if isinstance(integrator, Adaptive) and integrator.t_out is not None:
        check_t_out(integrator.t_out, f"operation {op.name}: t_out", tf)
    stops = op.stops if stops is None else tuple(stops)
    # RK4: look ahead for a limit position in the direction the motion starts (others are
    # found when a trial stage reaches them, and the run is repeated with them as events)
    d0 = om0 if om0 != 0 else dyn.at(th0, 0.0).M
    if d0 != 0 and isinstance(integrator, RK4):  # adaptive runs switch charts at limits
        span = 0.5 * math.pi if dyn.system.drive_kind == "revolute" else dyn.path.scale
        dyn.path.scan(*sorted((th0, th0 + math.copysign(span, d0))))
    root = dyn.path.root
    for attempt in range(4):
        dyn.path = root  # every attempt starts in the operation's own coordinate
        model = _Model(dyn, friction)
        model.fixed_step = isinstance(integrator, RK4)
        model.check_reach = isinstance(integrator, Adaptive)
        model.guard = GuardedRhs(
            model.rhs, where=f"operation {op.name!r}", limits=limits, started=started,
            describe=describe_coordinate([op.coordinate], [dyn.system.drive_kind == "revolute"]))
        try:
            phases, events, status, msg = _run(model, integrator, th0, om0, tf, stops,
                                               max_phases)
            events = sorted(events + _change_point_events(dyn, phases), key=lambda e: e.t)
            break
        except LockupError:
            if attempt == 3:
                dyn.path = root
                raise
            continue  # the path now knows the lock-up: run again with it as an event
        except BaseException:
            dyn.path = root
            raise
    try:
        return _record(model, integrator, phases, events, status, msg, tf, limits)
    finally:
        dyn.path = root


def _integrator_for(op: Operation, integrator: Integrator | None, *, rtol: float | None,
                    atol: float | None, max_step: float | None,
                    t_out: Sequence[float] | str | None) -> Integrator:
    """The integrator a run uses: ``integrator`` (or one from the operation table's
    settings, or the default :class:`Adaptive`) with the keyword settings applied."""
    import dataclasses

    given: dict[str, object] = {k: v for k, v in (("rtol", rtol), ("atol", atol),
                                                  ("max_step", max_step)) if v is not None}
    if t_out is not None:
        given["t_out"] = (parse_times(t_out, f"operation {op.name}: t_out")
                          if isinstance(t_out, str) else tuple(float(x) for x in t_out))
    if isinstance(integrator, RK4):
        if given:
            raise ModelError(f"{', '.join(given)} set the adaptive integrator; the fixed-step "
                             "RK4 integrator takes dt: use integrator=Adaptive() or leave "
                             "them out", f"operation {op.name}")
        return integrator
    if integrator is None:
        table = {k: getattr(op, k) for k in ("rtol", "atol", "max_step", "t_out")
                 if getattr(op, k, None) is not None}
        integrator = Adaptive(**table)  # type: ignore[arg-type]
    if not isinstance(integrator, Adaptive):
        raise ModelError(f"unknown integrator {integrator!r}; use RK4 or Adaptive")
    return dataclasses.replace(integrator, **given) if given else integrator  # type: ignore[arg-type]


def _run(model: _Model, integ: Integrator, th0: float, om0: float, tf: float,
         stops: Sequence[StopCondition], max_phases: int):  # type: ignore[no-untyped-def]
    dyn = model.dyn
    kinks = (_kinks(dyn, model if model.friction != "off" else None)
             if isinstance(integ, Adaptive) else [])
    stops_by_name = {hs.name: hs for hs in dyn.mech.hard_stops}
    gaps = {hs.name: _stop_gap(dyn, hs) for hs in dyn.mech.hard_stops}
    t, y = 0.0, np.zeros(model.ny)
    y[0], y[1] = th0, om0
    events: list[Event] = []
    phases: list[_Phase] = []
    impacts: list[Event] = []
    sides: dict[str, float] = {}
    for name, gap in gaps.items():
        g0 = gap(th0)[0]
        if g0 < -1e-12 * max(1.0, dyn.path.scale):
            raise ModelError(f"the start θ0 = {th0:.6g} lies beyond the stop (gap {g0:.3g}); "
                             "start inside the allowed range", f"hard stop {name}")
        if g0 <= 1e-12 * max(1.0, dyn.path.scale):
            sides[name] = 1.0  # starting on the stop: only a motion into it is an impact
    status, msg = "t_end", f"reached t_end = {tf:g} s"
    for _ in range(max_phases):
        # the chart in use: leave it at once if its coordinate is near a limit position
        # (before the direction of motion and friction are read in it)
        ks_now = dyn.path.state(float(y[0]))
        r_self, _, best = dyn.path.conditioning(ks_now)
        if r_self < switch_thresholds(dyn.path)[0] and best != dyn.path.coordinate:
            y[0], y[1] = _switch(dyn, best, ks_now, t, y, events, "start")
        if y[1] == 0.0:
            g = dyn.at(float(y[0]), 0.0)
            resting = [n for n, s in sides.items() if s > 0 and n in gaps and abs(
                gaps[n](float(y[0]))[0]) <= 1e-9 * max(1.0, dyn.path.scale)]
            pushing = [n for n in resting if gaps[n](float(y[0]))[1] * g.M < 0]
            if pushing:
                n = pushing[0]
                events.append(Event("rest", f"rests on {n}", t, own(dyn, float(y[0]), 0.0)[0], 0.0,
                                    "held against the stop by the net moment"))
                status, msg = "rest", f"comes to rest on stop {n} at t = {t:.6g} s"
                if not phases:
                    phases.append(_Phase(t, t, 1.0, ts=np.array([t]), ys=y[:, None].copy(),
                                         path=dyn.path, F=np.zeros((model.nj, 1))))
                break
        if model.friction != "off" and y[1] == 0.0:
            g = dyn.at(float(y[0]), 0.0)
            sticks, Mabs, cap = model.kin.stick_check(g.ks, g.forces)
            if sticks:
                deficit = cap - Mabs
                detail = (f"drive moment {Mabs:.6g} <= static friction capacity {cap:.6g}; "
                          f"torque deficit {deficit:.6g}")
                first = not phases
                kind = "stuck" if first else "stalled"
                events.append(Event(kind, kind, t, own(dyn, float(y[0]), 0.0)[0], 0.0, detail,
                                    {"drive_moment": Mabs, "static_capacity": cap,
                                     "deficit": deficit}))
                status = kind
                msg = (f"{'does not start' if first else 'stalled and sticks'} at "
                       f"theta = {y[0]:.6g}: {detail}")
                if first:
                    phases.append(_Phase(t, t, 1.0, ts=np.array([t]), ys=y[:, None].copy(),
                                         path=dyn.path, F=np.zeros((model.nj, 1))))
                break
            model.direction = math.copysign(1.0, g.M)
            sides["stall"] = model.direction
            if events and events[-1].kind == "stall":
                last = events[-1]
                events[-1] = Event("reversal", "reversal", last.t, last.theta, 0.0,
                                   "theta' reached zero and the net moment exceeds static "
                                   "friction: the motion reverses")
        elif y[1] != 0.0:
            model.direction = math.copysign(1.0, y[1])
        elif model.friction == "off":
            g = dyn.at(float(y[0]), 0.0)
            model.direction = math.copysign(1.0, g.M) if g.M != 0 else 1.0
        conds = _conditions(dyn, stops, model.fixed_step)
        phase_conds = list(conds) + _switch_conditions(dyn) + [_blocked_condition(dyn, model)]
        if model.friction != "off":
            d = model.direction
            phase_conds.append(_Condition("stall", "stall", lambda th, om: om, -int(d), True))
        if isinstance(integ, Adaptive):
            ph, evs, end = _phase_adaptive(model, integ, t, y, tf, phase_conds, kinks, sides)
        else:
            ph, evs, end = _phase_rk4(model, integ, t, y, tf, phase_conds, sides)
        ph.e_impact = sum(e.data["loss_J"] for e in impacts)
        ph.path = dyn.path
        phases.append(ph)
        events += [_own_event(dyn, e) for e in evs]
        if end.kind == "blocked" and dyn.path._blocked and any(
                d * (tc - float(end.y[0])) <= 2e-6 * dyn.path.step
                for d, (tc, _) in dyn.path._blocked.items()):
            # the motion reached a change point past which only the other branch lies
            raise next(iter(dyn.path._blocked.values()))[1]
        if end.kind == "blocked":
            # joint friction at a change point: the friction lock of the rigid model
            t, y = end.t, end.y.copy()
            cp = min(dyn.path.change_points, key=lambda c: abs(c.theta - float(y[0])))
            th, om = own(dyn, float(y[0]), float(y[1]))
            at = describe_coordinate([dyn.path.coordinate],
                                     [dyn.path.sys.drive_kind == "revolute"], rates=False)(
                np.array([cp.theta, 0.0]))
            detail = (f"the motion reaches the change point at {at} (joints "
                      f"{', '.join(cp.joints)} in line) with joint friction: the reactions "
                      "there grow as 1/distance (a load across the links in line), so does "
                      "the Coulomb friction, and its loss diverges — the rigid linkage locks; "
                      "the run ends at the edge of the change point's window")
            phases[-1].t1 = t
            events.append(Event("stalled", "friction at change point", t, th, om, detail,
                                {"chart_coordinate": cp.theta,
                                 "joints": list(cp.joints)}))  # type: ignore[dict-item]
            status, msg = "stalled", f"stalled at a change point at t = {t:.6g} s: {detail}"
            break
        if end.kind == "switch":
            t, y = end.t, end.y.copy()
            ks_now = dyn.path.state(float(y[0]))
            _, _, best = dyn.path.conditioning(ks_now)
            target = dyn.path.root.coordinate if end.label.startswith("switch back") else best
            if target == dyn.path.coordinate:  # pragma: no cover - the best is this chart
                target = max((k for k in dyn.path.chart_rates(ks_now) if k != target),
                             key=lambda k: dyn.path.chart_rates(ks_now)[k])
            y[0], y[1] = _switch(dyn, target, ks_now, t, y, events, "limit")
            if t >= tf:
                break
            continue
        from_rest = y[1] == 0.0 and end.t - t <= 1e-12 * max(1.0, abs(end.t))
        t, y = end.t, end.y.copy()
        sides = {}
        if end.kind == "stall" and from_rest and model.friction != "off":
            # from rest the net moment drives the motion one way and static friction does
            # not hold it, yet no motion that way is consistent with Coulomb friction (it
            # stalls at once): a friction lock on the motion — it stays where it is
            Mnet = dyn.at(float(y[0]), 0.0).M
            first = not any(p.t1 > p.t0 for p in phases)
            kind = "stuck" if first else "stalled"
            detail = (f"drive moment {abs(Mnet):.6g} exceeds the static friction capacity, but "
                      "no motion in its direction is consistent with Coulomb friction: the "
                      "mechanism self-locks (friction lock)")
            events.append(Event(kind, kind, t, own(dyn, float(y[0]), 0.0)[0], 0.0, detail,
                                {"drive_moment": abs(Mnet)}))
            status = kind
            at = describe_coordinate([dyn.op.coordinate],
                                     [dyn.system.drive_kind == "revolute"], rates=False)(y)
            msg = (f"{'does not start' if first else 'stalled and sticks'} at {at}: {detail}; "
                   "lower the friction coefficients or pin radii, or move the dead centre")
            break
        if end.kind == "stall":
            y[1] = 0.0
            events.append(Event("stall", "stall", t, own(dyn, float(y[0]), 0.0)[0], 0.0,
                                "theta' reached zero and static friction holds"))
            if t >= tf:
                break
            continue
        if end.kind == "impact":
            hs = stops_by_name[end.label]
            ev = _impact(dyn, hs, gaps[hs.name], t, y)
            if abs(ev.data["gap_speed_after"]) < hs.rest_speed:
                # chattering ended: this impact is taken as plastic, the rest speed lost
                ev = _impact(dyn, hs, gaps[hs.name], t, y, restitution=0.0)
            impacts.append(ev)
            events.append(ev)
            y[1] = ev.data["omega_after"]
            sides[hs.name] = 1.0
            if abs(ev.data["gap_speed_after"]) < hs.rest_speed:
                y[1] = 0.0  # chattering ended: resting contact (checked at the loop top)
            if t >= tf:
                break
            # the state just after the jump, as a sample of its own
            phases.append(_Phase(t, t, model.direction, ts=np.array([t]), ys=y[:, None].copy(),
                                 path=dyn.path, F=model.F_lag[:, None].copy(),
                                 e_impact=sum(e.data["loss_J"] for e in impacts)))
            continue
        if end.kind == "t_end":
            events.append(Event("t_end", "t_end", t, *own(dyn, float(y[0]), float(y[1]))))
        else:
            events.append(Event(end.kind, end.label, t, *own(dyn, float(y[0]), float(y[1]))))
            status, msg = end.kind, f"stopped by {end.label} at t = {t:.6g} s"
        break
    else:
        status, msg = "max_phases", (f"ended after {max_phases} stall/impact/restart phases at "
                                     f"t = {t:.6g} s (a decaying oscillation)")
    events.sort(key=lambda e: e.t)
    return phases, events, status, msg


def _switch(dyn: Dynamics, joint: str, ks: KinState, t: float, y: np.ndarray,
            events: list[Event], why: str) -> tuple[float, float]:
    """Continue in the chart of ``joint`` (generalized coordinate partitioning): the
    path in use becomes that chart's through the present configuration; returns the
    state (u, u') in the new chart and records a ``switch`` event (in the operation's
    own coordinate)."""
    old = dyn.path
    th, a, _ = old.user_coordinate(ks)
    new, u, factor = old.switch(joint, ks)
    dyn.path = new
    r_old = old.conditioning(ks)[0]
    detail = (f"the motion continues with joint {joint!r} as the independent coordinate "
              f"(joint {old.coordinate!r} {'starts' if why == 'start' else 'is'} near a "
              f"limit position, conditioning {r_old:.3g})"
              if joint != old.root.coordinate else
              f"joint {joint!r} (the operation's coordinate) is regular again")
    events.append(Event("switch", f"coordinate {old.coordinate} -> {joint}", t, th,
                        a * float(y[1]), detail, {"from": old.coordinate, "to": joint,
                                                  "chart_coordinate": u}))
    return u, factor * float(y[1])


def _change_point_events(dyn: Dynamics, phases: list[_Phase]) -> list[Event]:
    """An event ``change_point`` wherever the motion crossed a change point of the
    chart it was integrated in (:class:`~toggledyn.kinematics.path.ChangePoint`): the
    time, the operation's own coordinate and rate there, the joints in line."""
    out: list[Event] = []
    for ph in phases:
        path = ph.path or dyn.path.root
        if not path.change_points or not ph.t1 > ph.t0:
            continue
        if ph.dense is not None:
            ts = ph.knots if ph.knots is not None else np.linspace(ph.t0, ph.t1, 257)
            ys = ph.dense(ts)

            def at(tt: float, f: Callable = ph.dense) -> np.ndarray:
                return f(np.array([tt]))[:, 0]
        else:
            assert ph.ts is not None
            assert ph.ys is not None
            ts, ys = ph.ts, ph.ys

            def at(tt: float, ts: np.ndarray = ts, ys: np.ndarray = ys) -> np.ndarray:
                k = min(max(int(np.searchsorted(ts, tt)) - 1, 0), len(ts) - 2)
                t0, t1 = ts[k], ts[k + 1]
                return np.array([_hermite(t0, t1, ys[0, k], ys[0, k + 1], ys[1, k],
                                          ys[1, k + 1], tt),
                                 ys[1, k] + (tt - t0) / (t1 - t0) * (ys[1, k + 1] - ys[1, k])])
        for cp in path.change_points:
            g = ys[0] - cp.theta
            for k in np.flatnonzero(g[:-1] * g[1:] < 0):
                tc = float(brentq(lambda tt, c=cp: float(at(tt)[0]) - c.theta,
                                  float(ts[k]), float(ts[k + 1]), xtol=1e-15))
                w = float(at(tc)[1])
                th, a, _ = path.user_coordinate(path.state(cp.theta))
                unit = (f"{math.degrees(cp.theta):.9g} deg" if path.sys.drive_kind == "revolute"
                        else f"{cp.theta * 1e3:.9g} mm")
                joints = ", ".join(cp.joints)
                out.append(Event(
                    "change_point", f"change point ({joints})", tc, th, a * w,
                    f"two assembly branches meet at joint {path.coordinate} = {unit}: the "
                    f"constraint Jacobian loses rank (joints {joints} in line; their reactions "
                    "carry an indeterminate self-stress there); the motion continues on the "
                    "branch that keeps the velocities continuous (no impulse)",
                    {"coordinate": path.coordinate, "chart_coordinate": cp.theta,
                     "joints": list(cp.joints), "tangent_mismatch": cp.jump}))  # type: ignore[dict-item]
    return out


def _own_event(dyn: Dynamics, e: Event) -> Event:
    """An event of the chart in use, its θ and θ' in the operation's own coordinate."""
    if dyn.path.is_own:
        return e
    import dataclasses

    th, om = own(dyn, e.theta, e.omega)
    return dataclasses.replace(e, theta=th, omega=om)


def _impact(dyn: Dynamics, hs: HardStop, gap: Callable[[float], tuple[float, float]],
            t: float, y: np.ndarray, restitution: float | None = None) -> Event:
    """Velocity jump and energy loss of an impact on a hard stop (generalized eq. 10)."""
    theta, w_in = float(y[0]), float(y[1])
    _, gp = gap(theta)
    I = dyn.I(theta)
    e = hs.restitution if restitution is None else restitution
    w_out = -e * w_in
    e_in = 0.5 * I * w_in * w_in
    loss = 0.5 * I * (w_in * w_in - w_out * w_out)
    v_in = gp * w_in
    data = {"omega_before": w_in, "omega_after": w_out, "gap_speed_before": v_in,
            "gap_speed_after": gp * w_out, "kinetic_before_J": e_in, "loss_J": loss,
            "restitution": e, "generalized_inertia": I}
    extra, text = rayleigh_split(dyn.mech, hs, v_in, e_in, loss)
    data.update(extra)
    detail = f"loss {loss:.6g} J" + text
    return Event("impact", hs.name, t, *own(dyn, theta, w_in), detail, data)


def _phase_adaptive(model: _Model, opt: Adaptive, t0: float, y0: np.ndarray, tf: float,
                    conds: list[_Condition], kinks: list[_Condition],
                    sides: dict[str, float]):  # type: ignore[no-untyped-def]
    if opt.method not in ("DOP853", "RK45", "Radau", "LSODA", "BDF", "RK23"):
        raise ModelError(f"unknown adaptive method {opt.method!r}; use DOP853, RK45 or Radau")
    allc = conds + kinks
    pieces: list[tuple[float, float, Callable]] = []
    knots: list[np.ndarray] = []
    events: list[Event] = []
    just_fired: dict[int, float] = {}
    t_start, y = t0, y0.copy()
    end = _PhaseEnd(tf, y, "t_end", "t_end")
    for _segment in range(10_000):
        evfns = []
        for i, c in enumerate(allc):
            side = just_fired.get(i, 0.0)
            if t_start == t0 and c.label in sides:
                side = sides[c.label]  # leaving a stop or rest: start on the allowed side

            def ev(t: float, yy: np.ndarray, c: _Condition = c, side: float = side,
                   ts: float = t_start) -> float:
                if side and t <= ts:
                    return side * 1e-300
                return c.fn(float(yy[0]), float(yy[1]))
            ev.terminal = c.terminal  # type: ignore[attr-defined]
            ev.direction = c.direction  # type: ignore[attr-defined]
            evfns.append(ev)
        guard = model.guard or GuardedRhs(model.rhs, where=f"operation {model.dyn.op.name!r}")
        sol = solve_ivp(guard, (t_start, tf), y, method=opt.method, rtol=opt.rtol,
                        atol=opt.atol, max_step=opt.max_step, events=evfns or None,
                        dense_output=True)
        if sol.status == -1:
            raise guard.confirm(float(sol.t[-1]), sol.y[:, -1], sol.message)
        t1 = float(sol.t[-1])
        pieces.append((t_start, t1, sol.sol))
        knots.append(sol.t)
        stopper: tuple[int, float, np.ndarray] | None = None
        for i, (c, te, ye) in enumerate(zip(allc, sol.t_events or [], sol.y_events or [],
                                            strict=False)):
            for tt, yy in zip(te, ye, strict=False):
                if c.kind in ("mark", "stop", "lockup"):
                    events.append(Event(c.kind, c.label, float(tt), float(yy[0]), float(yy[1])))
                if c.terminal and abs(float(tt) - t1) <= 1e-12 * max(1.0, t1) and (
                        stopper is None or c.kind != "kink"):
                    stopper = (i, float(tt), np.asarray(yy, float))
        if sol.status != 1 or stopper is None:
            end = _PhaseEnd(t1, sol.y[:, -1].copy(), "t_end", "t_end")
            break
        i, te, ye = stopper
        c = allc[i]
        if c.kind != "kink":
            end = _PhaseEnd(te, ye.copy(), c.kind, c.label)
            break
        # restart on the far side of this kink and of every other kink crossed at the
        # same instant (several coincide at a dead centre: a joint's rotation reverses
        # where a slider's normal force changes sign)
        k = max(0, sol.y.shape[1] - 2)
        previous, just_fired = just_fired, {}
        for jdx, cj in enumerate(allc):
            if cj.kind != "kink":
                continue
            g_prev = cj.fn(float(sol.y[0, k]), float(sol.y[1, k]))
            g_now = cj.fn(float(ye[0]), float(ye[1]))
            if jdx == i or (g_prev != 0 and (g_now * g_prev <= 0
                                             or abs(g_now) <= 1e-6 * abs(g_prev))):
                just_fired[jdx] = -math.copysign(1.0, g_prev) if g_prev != 0 else 1.0
        if te - t_start <= 1e-12 * max(1.0, abs(te)) and i in previous:
            # the kink fired again at the restart point itself: it was touched, not
            # crossed, and the side taken for the restart was wrong (g_prev above is the
            # restart state's own value, ≈ 0): restart on the other side instead of
            # restarting here until the restart limit
            just_fired[i] = -previous[i]
        t_start, y = te, ye.copy()
    else:  # pragma: no cover - a defence against chattering kinks
        raise SimulationError(
            f"operation {model.dyn.op.name!r}: more than 10000 restarts at force-law kinks; "
            "the motion chatters on a spring's engagement point")
    # a terminal event's own record: keep only events up to the phase end
    events = [e for e in events if e.t <= end.t + 1e-15 and not (
        e.kind in ("stop", "lockup") and e.t == end.t)]

    def dense(ts: np.ndarray, pieces: list = pieces) -> np.ndarray:
        out = np.empty((len(y0), len(ts)))
        for k, (a, b, f) in enumerate(pieces):
            sel = (ts >= a) & ((ts < b) if k < len(pieces) - 1 else (ts <= b))
            if np.any(sel):
                out[:, sel] = f(ts[sel])
        return out

    return (_Phase(t0, end.t, model.direction, dense=dense,
                   knots=np.unique(np.concatenate(knots)) if knots else None), events, end)


def _hermite(t0: float, t1: float, y0: float, y1: float, d0: float, d1: float,
             t: float) -> float:
    """Cubic Hermite interpolant at t."""
    h = t1 - t0
    s = (t - t0) / h
    return ((2 * s**3 - 3 * s**2 + 1) * y0 + (s**3 - 2 * s**2 + s) * h * d0
            + (-2 * s**3 + 3 * s**2) * y1 + (s**3 - s**2) * h * d1)


def _crossing(g: Callable[[float], float], t0: float, t1: float, g1: float) -> float:
    """Time in [t0, t1] where g crosses to the sign of g1 (the last crossing on the
    step's interpolant; t0 when g already has that sign there, e.g. leaving a stop)."""
    if g(t0) * g1 < 0:
        return float(brentq(g, t0, t1, xtol=1e-15))
    ts = np.linspace(t0, t1, 17)
    vals = [g(float(x)) for x in ts]
    for k in range(len(ts) - 1, 0, -1):
        if vals[k - 1] * g1 < 0 <= vals[k] * g1:
            return float(brentq(g, ts[k - 1], ts[k], xtol=1e-15))
    return t0


def _phase_rk4(model: _Model, opt: RK4, t0: float, y0: np.ndarray, tf: float,
               conds: list[_Condition], sides: dict[str, float]):  # type: ignore[no-untyped-def]
    f = model.guard or model.rhs
    dt = opt.dt if opt.dt is not None else model.dyn.op.t_end / 2000.0
    if not dt > 0:
        raise ModelError(f"RK4 step dt must be > 0 s, got {dt!r}")
    t, y = t0, y0.copy()
    k1 = f(t, y)
    ts, ys, Fs = [t], [y.copy()], [model.F_lag.copy()]
    gvals = [c.fn(y[0], y[1]) for c in conds]
    for i, c in enumerate(conds):  # leaving a stop or rest: start on the allowed side
        if c.label in sides:
            gvals[i] = sides[c.label] * 1e-300
    events: list[Event] = []
    end = None
    while end is None:
        if t >= tf * (1 - 1e-14):
            end = _PhaseEnd(t, y, "t_end", "t_end")
            break
        h = min(dt, tf - t)
        # near a known lock-up h → ∞ and a fixed step cannot follow the creep into the
        # fold: shorten the step while it would travel more than half the distance left
        for d_, lim in model.dyn.path.limits.items():
            left = d_ * (lim.theta - y[0])
            while 0 <= left < 2.0 * (abs(y[1]) * h + 0.5 * abs(k1[1]) * h * h) \
                    and h > 1e-9 * dt:
                h *= 0.5
        while True:
            model.clamped = False
            k2 = f(t + h / 2, y + h / 2 * k1)
            k3 = f(t + h / 2, y + h / 2 * k2)
            k4 = f(t + h, y + h * k3)
            y1 = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            k1n = f(t + h, y1)
            if not model.clamped:
                break
            # a stage reached past a known lock-up: creep up to it with shorter steps
            h *= 0.5
            if h < 1e-9 * dt:
                break
        if model.clamped:
            end = _PhaseEnd(t, y, "lockup", next((c.label for c in conds if c.kind == "lockup"),
                                                 "lockup"))
            break
        if not np.all(np.isfinite(y1)):
            why = (f": {model.guard.last_failure}" if model.guard is not None
                   and model.guard.last_failure is not None else "")
            raise SimulationError(f"operation {model.dyn.op.name!r}: RK4 state became "
                                  f"non-finite at t = {t + h:.6g} s; reduce dt{why}")
        t1 = t + h
        first: tuple[float, np.ndarray, _Condition] | None = None
        for i, c in enumerate(conds):
            g1 = c.fn(y1[0], y1[1])
            g0 = gvals[i]
            gvals[i] = g1
            crossed = (g0 < 0 <= g1 and c.direction >= 0) or (g0 > 0 >= g1 and c.direction <= 0)
            if not crossed:
                continue

            def interp(tt: float, y: np.ndarray = y, y1: np.ndarray = y1, t: float = t,
                       t1: float = t1, k1: np.ndarray = k1, k1n: np.ndarray = k1n) -> np.ndarray:
                out = y + (tt - t) / (t1 - t) * (y1 - y)
                out[0] = _hermite(t, t1, y[0], y1[0], y[1], y1[1], tt)
                out[1] = _hermite(t, t1, y[1], y1[1], k1[1], k1n[1], tt)
                return out

            te = _crossing(lambda tt, c=c, interp=interp: c.fn(*interp(tt)[:2]), t, t1,
                           g1)
            ye = interp(te)
            if c.kind == "mark":
                events.append(Event(c.kind, c.label, te, float(ye[0]), float(ye[1])))
            elif first is None or te < first[0]:
                first = (te, ye, c)
        if first is not None:
            te, ye, c = first
            ts.append(te)
            ys.append(ye)
            Fs.append(model.F_lag.copy())
            end = _PhaseEnd(te, ye, c.kind, c.label)
            break
        t, y = t1, y1
        model.update_lag(y)
        k1 = f(t, y) if model.friction == "lagged" else k1n
        ts.append(t)
        ys.append(y.copy())
        Fs.append(model.F_lag.copy())
    ts_a, ys_a, Fs_a = np.array(ts), np.array(ys).T, np.array(Fs).T
    if len(ts_a) > opt.max_samples:
        keep = np.unique(np.concatenate([
            np.linspace(0, len(ts_a) - 1, opt.max_samples).round().astype(int), [len(ts_a) - 1]]))
        ts_a, ys_a, Fs_a = ts_a[keep], ys_a[:, keep], Fs_a[:, keep]
    events = [e for e in events if e.t <= end.t]
    return _Phase(t0, end.t, model.direction, ts=ts_a, ys=ys_a, F=Fs_a), events, end


def _samples(phases: list[_Phase], integ: Integrator, events: list[Event]):  # type: ignore[no-untyped-def]
    """(t, y, direction, F_lag or None, impact energy) of the stored samples, by phase.

    A phase's first sample repeats the previous phase's last one and is dropped, except
    after an impact, where the two samples at the same time show the velocity jump.
    """
    t_all, y_all, d_all, F_all, e_all, p_all = [], [], [], [], [], []
    t_final = phases[-1].t1
    last: tuple[float, np.ndarray] | None = None  # the last sample kept (a phase may be empty)
    for k, ph in enumerate(phases):
        t_out = getattr(integ, "t_out", None)
        if ph.dense is not None and t_out is not None:
            # explicit output times in this phase, plus the start and end of the run
            tt = np.asarray(t_out, float)
            sel = tt[(tt >= ph.t0) & (tt <= ph.t1)]
            ends = ([ph.t0] if k == 0 else []) + ([ph.t1] if k == len(phases) - 1 else [])
            ts = np.unique(np.concatenate([sel, ends]))
            ys = ph.dense(ts)
            F = None
        elif ph.dense is not None:
            n = max(2, round(integ.n_out * (ph.t1 - ph.t0) / max(t_final, 1e-300)))  # type: ignore[union-attr]
            tev = [e.t for e in events if ph.t0 <= e.t <= ph.t1]
            ts = np.unique(np.concatenate([np.linspace(ph.t0, ph.t1, n), tev]))
            ys = ph.dense(ts)
            F = None
        else:
            ts, ys, F = ph.ts, ph.ys, ph.F
        if (k > 0 and len(ts) and last is not None and ts[0] <= last[0]
                and np.allclose(ys[:2, 0], last[1], rtol=1e-9, atol=1e-12)):
            ts, ys = ts[1:], ys[:, 1:]  # the restart sample is the previous phase's last
            if F is not None:
                F = F[:, 1:]
        if len(ts):
            last = (float(ts[-1]), ys[:2, -1])
        t_all.append(ts)
        y_all.append(ys)
        d_all.append(np.full(len(ts), ph.direction))
        F_all.append(F)
        e_all.append(np.full(len(ts), ph.e_impact))
        p_all.append(ph.path)
    return t_all, y_all, d_all, F_all, e_all, p_all


def _record(model: _Model, integ: Integrator, phases: list[_Phase], events: list[Event],
            status: str, msg: str, tf: float, limits: Limits | None = None) -> SimulationResult:
    dyn = model.dyn
    sys = dyn.system
    kin = model.kin
    t_parts, y_parts, d_parts, F_parts, e_parts, p_parts = _samples(phases, integ, events)
    ts = np.concatenate(t_parts)
    ys = np.concatenate(y_parts, axis=1)
    dirs = np.concatenate(d_parts)
    lagF = None
    if model.friction == "lagged":
        lagF = np.concatenate([F for F in F_parts if F is not None], axis=1)
    n = len(ts)
    ch: dict[str, np.ndarray] = {}
    names_b = [b.name for b in sys.free]
    for b in names_b:
        for k in ("x", "y", "angle", "vx", "vy", "omega", "kinetic"):
            ch[f"body.{b}.{k}"] = np.empty(n)
    for s in dyn.forces.spring_names:
        ch[f"spring.{s}.length"] = np.empty(n)
        ch[f"spring.{s}.force"] = np.empty(n)
    element_names = [f.name for f, _ in dyn.forces.items]
    for name in element_names:
        ch[f"energy.element.{name}"] = np.zeros(n)
    ch["energy.gravity"] = np.zeros(n)
    for jf in kin.joints:
        comps = ("x", "y", "magnitude") if jf.kind == "revolute" else ("normal", "moment",
                                                                        "magnitude")
        for c in comps:
            ch[f"reaction.{jf.name}.{c}"] = np.empty(n)
        ch[f"friction.{jf.name}.load"] = np.zeros(n)
        ch[f"friction.{jf.name}.energy"] = np.zeros(n)
    for b in sys.fixed:
        for c in ("fx", "fy", "moment", "magnitude"):
            ch[f"latch.{b.name}.{c}"] = np.zeros(n)
    for k in ("I", "C", "M", "M_friction", "drive_reaction", "energy.kinetic",
              "energy.potential", "energy.total", "energy.dissipated", "energy.friction",
              "energy.closure"):
        ch[k] = np.zeros(n)
    ch["energy.impact"] = np.concatenate(e_parts)
    out_ch = parse_output(dyn.mech, dyn.op.output) if dyn.op.output else None
    out_fn = evaluator(out_ch, sys) if out_ch is not None else None
    if out_ch is not None and dyn.op.output not in ch:
        ch[dyn.op.output] = np.empty(n)
    alpha = np.empty(n)
    # each phase's samples in the chart it was integrated in; θ, θ', θ'' of the result
    # in the operation's own coordinate (continuous across the switches)
    kss: list[KinState] = []
    paths = []
    for yp, pth in zip(y_parts, p_parts, strict=True):
        pth = pth or dyn.path.root
        kss += pth.states(yp[0]) if yp.shape[1] else []
        paths += [pth] * yp.shape[1]
    own_th, own_a, own_b = np.array(ys[0]), np.ones(n), np.zeros(n)
    for i in range(n):
        if not paths[i].is_own:
            own_th[i], own_a[i], own_b[i] = paths[i].user_coordinate(kss[i])
    for i in range(n):
        om = float(ys[1, i])
        g = dyn.at_state(kss[i], om)
        ks = g.ks
        if model.friction == "off":
            st = kin.solve(ks, g.forces, g.I, g.C, om, dirs[i], lagged_F=np.zeros(kin.nj))
        elif model.friction == "lagged":
            assert lagF is not None
            st = kin.solve(ks, g.forces, g.I, g.C, om, dirs[i], lagged_F=lagF[:, i])
        else:
            st = kin.solve(ks, g.forces, g.I, g.C, om, dirs[i])
        alpha[i] = st.alpha
        qb = ks.q.reshape(-1, 3)
        vb = (ks.h * om).reshape(-1, 3)
        ke = dyn.kinetic_energy(ks, om)
        for j, b in enumerate(names_b):
            ch[f"body.{b}.x"][i], ch[f"body.{b}.y"][i], ch[f"body.{b}.angle"][i] = qb[j]
            ch[f"body.{b}.vx"][i], ch[f"body.{b}.vy"][i], ch[f"body.{b}.omega"][i] = vb[j]
            ch[f"body.{b}.kinetic"][i] = ke[j]
        for s in dyn.forces.spring_names:
            est = g.forces.elements[s]
            ch[f"spring.{s}.length"][i] = est.length
            ch[f"spring.{s}.force"][i] = est.force
        if sys.fixed:
            for bname, W in kin.latch_loads(ks, g.forces, st.lam).items():
                ch[f"latch.{bname}.fx"][i], ch[f"latch.{bname}.fy"][i] = W[0], W[1]
                ch[f"latch.{bname}.moment"][i] = W[2]
                ch[f"latch.{bname}.magnitude"][i] = math.hypot(W[0], W[1])
        loads = kin.normal_loads(st.lam)
        for k, jf in enumerate(kin.joints):
            r = kin.reaction(jf, st.lam)
            if jf.kind == "revolute":
                ch[f"reaction.{jf.name}.x"][i], ch[f"reaction.{jf.name}.y"][i] = r
            else:
                ch[f"reaction.{jf.name}.normal"][i], ch[f"reaction.{jf.name}.moment"][i] = r
            ch[f"reaction.{jf.name}.magnitude"][i] = loads[k]
            ch[f"friction.{jf.name}.load"][i] = st.F[k]
            if model.ny > 3:
                ch[f"friction.{jf.name}.energy"][i] = ys[3 + k, i]
        for name in element_names:
            est = g.forces.elements.get(name)
            if est is not None:
                ch[f"energy.element.{name}"][i] = est.potential
        ch["energy.gravity"][i] = g.forces.gravity_potential
        T = 0.5 * g.I * om * om
        ch["I"][i], ch["C"][i], ch["M"][i] = g.I, g.C, g.M
        ch["M_friction"][i] = st.Mf
        ch["drive_reaction"][i] = st.lam[-1]
        ch["energy.kinetic"][i] = T
        ch["energy.potential"][i] = g.forces.potential
        ch["energy.total"][i] = T + g.forces.potential
        ch["energy.dissipated"][i] = ys[2, i]
        ch["energy.friction"][i] = float(np.sum(ys[3:, i]))
        if out_ch is not None and out_fn is not None:
            ch[out_ch.name][i] = out_fn(ks, om, g.forces)
    E = (ch["energy.total"] + ch["energy.dissipated"] + ch["energy.friction"]
         + ch["energy.impact"])
    ch["energy.closure"] = E - E[0]
    unit = "m" if isinstance(dyn.system.driver, Prismatic) else "rad"
    settings: dict[str, object] = {
        "engine": "single-assembly", "provider": "exact",
        "integrator": integ.name, "friction": model.friction}
    settings.update({k: v for k, v in integ.__dict__.items()
                     if k not in ("name", "table_step")})
    if settings.get("t_out") is not None:
        settings["t_out"] = list(settings["t_out"])  # type: ignore[call-overload]
        settings["n_out"] = None  # the explicit output times replace the even samples
    settings["t_end_requested_s"] = tf
    settings["closure_tol_m"] = dyn.path.closure_tol
    lim = limits or Limits()
    settings["max_evaluations"], settings["max_wall_s"] = lim.max_evaluations, lim.max_wall_s
    if model.guard is not None:
        settings["rhs_evaluations"] = model.guard.evaluations
        settings["rejected_trial_stages"] = model.guard.rejected_trials
    switched = any(p is not dyn.path.root for p in paths)
    settings["coordinate_switches"] = sum(1 for e in events if e.kind == "switch")
    settings["change_points"] = sum(1 for e in events if e.kind == "change_point")
    if switched:
        ch["chart_coordinate"] = np.array(ys[0])  # the coordinate integrated, per sample
        alpha = own_a * alpha + own_b * ys[1] * ys[1]
    return SimulationResult(
        t=ts, theta=own_th, omega=own_a * ys[1], alpha=alpha, channels=ch,
        events=tuple(events), success=True, message=msg, status=status, settings=settings,
        model=dyn.mech.name, operation=dyn.op.name, coordinate_unit=unit,
        output=dyn.op.output, joints=tuple(jf.name for jf in kin.joints))
