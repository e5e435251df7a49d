"""Run toggledyn and Exudyn on the same motion and report the largest differences.

:func:`compare` simulates one operation with toggledyn (adaptive DOP853 at a tight
tolerance) up to its first event that Exudyn does not model — a terminal stop
condition, a hard-stop impact, a lock-up, a stall — or to its end time, then runs the
Exudyn model of :mod:`toggledyn.validate.exudyn_model` over the same interval with a
fixed step, and compares at toggledyn's sample times:

* every body angle and the coordinate θ (rad), every CG position (m);
* every joint reaction (N; a prismatic joint's moment in N·m), absolutely and relative
  to the peak of that reaction over the motion;
* kinetic energy and the change of mechanical energy T + V (J, relative to the peak
  kinetic energy), and each engine's own energy drift.

The Exudyn step is chosen so that every toggledyn sample time is an Exudyn step time
(no interpolation error; a cubic spline through Exudyn's step values handles any
extra sample).  With ``richardson=True`` Exudyn also runs at twice the step and the
two are combined, x_ref = x_h + (x_h − x_2h)/3, the trapezoidal rule being of second
order; the report then gives toggledyn's difference from that reference and Exudyn's
own error estimate |x_h − x_ref|.

Friction (``friction="coupled"``): toggledyn's coupled scheme against Exudyn with the
same Coulomb law applied as loads computed from Exudyn's own Lagrange multipliers
(:class:`~toggledyn.validate.exudyn_model.ExudynSettings`, ``friction``).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from toggledyn.errors import ModelError
from toggledyn.model.elements import Mechanism, Operation, Prismatic

if TYPE_CHECKING:
    from toggledyn.result import SimulationResult
    from toggledyn.validate.exudyn_model import ExudynResult

#: events after which Exudyn's model no longer describes toggledyn's motion
ENDING_EVENTS = ("stop", "impact", "lockup", "stall", "stuck", "stalled", "rest")


def exudyn_available() -> bool:
    """Whether Exudyn can be imported."""
    try:
        import exudyn  # noqa: F401
    except ImportError:
        return False
    return True


def exudyn_version() -> str | None:
    """Exudyn's version string, or None when it is not installed."""
    try:
        import exudyn
    except ImportError:
        return None
    from toggledyn.validate.exudyn_model import engine_version

    return engine_version(exudyn)


@dataclass(frozen=True)
class ChannelDiff:
    """The largest difference of one channel (or one joint's reaction vector).

    ``max_abs`` in ``unit``; ``peak`` the largest magnitude of toggledyn's channel;
    ``rel`` = max_abs / reference, the reference being ``peak`` (or, for a prismatic
    moment that stays near zero, the peak normal force times the mechanism size).
    """

    name: str
    kind: str  # angle | cg | reaction | moment | energy
    unit: str
    max_abs: float
    peak: float
    rel: float


@dataclass
class Comparison:
    """toggledyn against Exudyn on one motion; all numbers SI.

    Summary numbers: ``max_angle_diff_rad`` (every body angle and θ of a revolute
    coordinate), ``max_cg_diff_m``, ``max_theta_diff`` (θ in rad or m),
    ``max_reaction_diff_N`` and ``max_reaction_diff_rel`` (the largest over joints of
    |R_toggledyn − R_exudyn| / peak |R|), ``energy_diff_rel`` (max |ΔE_td − ΔE_exu| /
    max kinetic energy, ΔE the change of T + V since the start), ``kinetic_diff_rel``;
    ``exudyn_error_angle_rad`` Exudyn's own Richardson error estimate (None without
    Richardson).  ``channels`` lists every per-channel difference; ``series`` keeps the
    time histories for the overlay plot.
    """

    model: str
    operation: str
    friction: str
    exudyn_friction: str
    t_end: float
    end_reason: str
    step_requested: float
    step_used: float
    n_steps: int
    richardson: bool
    engine: str
    engine_version: str
    toggledyn_version: str
    max_angle_diff_rad: float
    max_theta_diff: float
    coordinate_unit: str
    max_cg_diff_m: float
    max_reaction_diff_N: float
    max_reaction_diff_rel: float
    max_moment_diff_Nm: float
    reaction_peak_N: float
    energy_diff_rel: float
    kinetic_diff_rel: float
    toggledyn_energy_drift_rel: float
    exudyn_energy_drift_rel: float
    exudyn_error_angle_rad: float | None
    exudyn_error_reaction_rel: float | None
    toggledyn_time_s: float
    exudyn_time_s: float
    exudyn_build_time_s: float
    toggledyn_settings: dict[str, Any]
    exudyn_settings: dict[str, Any]
    channels: list[ChannelDiff]
    notes: list[str] = field(default_factory=list)
    series: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def within(self, tol_angle: float | None = None, tol_reaction: float | None = None) -> bool:
        """True when the angle (rad) and relative reaction differences are within the
        given tolerances (None: not checked)."""
        ok = True
        if tol_angle is not None:
            ok &= self.max_angle_diff_rad <= tol_angle
        if tol_reaction is not None:
            ok &= self.max_reaction_diff_rel <= tol_reaction
        return bool(ok)

    def as_dict(self) -> dict[str, Any]:
        """A JSON-able summary (no time series)."""
        d = {k: v for k, v in asdict(self).items() if k not in ("series", "channels")}
        d["channels"] = [asdict(c) for c in self.channels]
        return d


def _spline(t: np.ndarray, y: np.ndarray, at: np.ndarray) -> np.ndarray:
    from scipy.interpolate import CubicSpline

    return np.asarray(CubicSpline(t, y)(at), float)


def _first_end(res: SimulationResult) -> tuple[float, str]:
    """(time, reason) of the first event that ends the comparable motion."""
    for e in sorted(res.events, key=lambda e: e.t):
        if e.kind in ENDING_EVENTS:
            return float(e.t), f"{e.kind} {e.name}"
    return float(res.t[-1]), "t_end"


def _resample(x: ExudynResult, t: np.ndarray, names: list[str]) -> dict[str, np.ndarray]:
    out = {"theta": _spline(x.t, x.theta, t)}
    for n in names:
        out[n] = _spline(x.t, x.channels[n], t)
    return out


def _richardson(fine: ExudynResult, coarse: ExudynResult, names: list[str]
                ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per channel (coarse-grid times, x_h + (x_h − x_2h)/3) for second-order runs."""
    nc = len(coarse.t)
    idx = np.arange(nc) * 2
    if len(fine.t) < idx[-1] + 1 or np.max(np.abs(fine.t[idx] - coarse.t)) > 1e-9 * coarse.t[-1]:
        raise ModelError("Richardson extrapolation needs the fine run's steps to halve the "
                         "coarse run's")
    out = {}
    for n in ["theta", *names]:
        xf = fine[n][idx]
        xc = coarse[n]
        out[n] = (coarse.t, xf + (xf - xc) / 3.0)
    return out


def _friction_mask(dyn: Any, res: SimulationResult, exu_rates: dict[str, np.ndarray]
                   ) -> np.ndarray:
    """Samples away from the start and from reversals of any frictional joint's relative
    motion: toggledyn's rates (kinematic coefficients times θ') change sign between two
    samples, or toggledyn's and Exudyn's rates have opposite signs."""
    from toggledyn.dynamics.kinetostatics import Kinetostatics

    kin = Kinetostatics(dyn.system)
    fr = [k for k, jf in enumerate(kin.joints)
          if (jf.mu > 0 or jf.viscous > 0) and jf.name in exu_rates]
    mask = np.ones(len(res.t), bool)
    mask[0] = False
    if not fr:
        return mask
    rates = np.array([kin.rates(dyn.path.state(float(th)))[fr] * om
                      for th, om in zip(res.theta, res.omega, strict=True)])
    sgn = np.sign(rates)
    flip = np.any(sgn[1:] * sgn[:-1] <= 0, axis=1)  # between sample i and i + 1
    mask[:-1] &= ~flip
    mask[1:] &= ~flip
    ex = np.column_stack([exu_rates[kin.joints[k].name] for k in fr])
    mask &= ~np.any(sgn * np.sign(ex) <= 0, axis=1)
    return mask


def compare(mech: Mechanism, operation: Operation | str | None = None, *,
            step: float = 1e-5, t_end: float | None = None, friction: str = "off",
            exudyn_friction: Literal["implicit", "lagged"] = "implicit",
            richardson: bool = False, rtol: float = 1e-12, n_out: int = 401,
            solver: Literal["trapezoidal", "generalized-alpha"] = "trapezoidal",
            spectral_radius: float = 0.9,
            engine: Literal["auto", "exact", "tabulated"] = "exact") -> Comparison:
    """Simulate ``operation`` of ``mech`` with both engines and compare.

    Parameters
    ----------
    mech, operation: the model and the operation (default: its first).
    step: Exudyn's time step (s); the step used is the largest ≤ ``step`` that puts an
        Exudyn step on every toggledyn sample time.
    t_end: end time (s); default: the operation's first stop event or its t_end.  With
        ``t_end`` given the operation's stop conditions are ignored.
    friction: ``"off"`` (both frictionless) or ``"coupled"`` (toggledyn's coupled
        friction; Exudyn's friction loads in mode ``exudyn_friction``).
    richardson: also run Exudyn at twice the step and extrapolate.
    rtol: toggledyn's adaptive tolerance (atol = rtol/100).
    n_out: toggledyn output samples (the comparison points).
    solver, spectral_radius: Exudyn's integrator (see ExudynSettings).
    engine: toggledyn's side: ``"exact"`` the single-assembly engine (a position solve
        at every evaluation), ``"tabulated"`` the compiled engine (tables of the exact
        kinematics, the compiled kernel, channels recorded by the kernel from the tables),
        ``"auto"`` the one :func:`toggledyn.dynamics.engine.simulate_operation` picks, as
        ``toggledyn run`` does.  The engine that ran is in ``toggledyn_settings``.
    """
    import toggledyn as td
    from toggledyn.validate.exudyn_model import ExudynSettings, build

    if friction not in ("off", "coupled"):
        raise ModelError(f"validation friction must be 'off' or 'coupled', got {friction!r}")
    if not (step > 0 and math.isfinite(step)):
        raise ModelError(f"the Exudyn step must be a positive number of seconds, got {step!r}")
    if t_end is not None and not (t_end > 0 and math.isfinite(t_end)):
        raise ModelError(f"t_end must be a positive number of seconds, got {t_end!r}")
    if not exudyn_available():
        raise ModelError("the validation needs Exudyn: pip install 'toggledyn[validate]'")
    from toggledyn.dynamics.coupled import needs_coupled

    op_ = operation if isinstance(operation, Operation) else mech.operation(operation)
    if needs_coupled(mech, op_):
        raise ModelError("the Exudyn comparison covers one-assembly operations without "
                         "compliant contacts; this operation has several assemblies or "
                         "contacts (validated against closed forms and the one-assembly "
                         "engine instead, tests/validation/test_coupled.py)",
                         f"operation {op_.name}")
    if engine not in ("auto", "exact", "tabulated"):
        raise ModelError(f"engine must be 'auto', 'exact' or 'tabulated', got {engine!r}",
                         "validation")
    dyn = td.Dynamics(mech, operation)
    op = dyn.op
    integ = td.Adaptive(rtol=rtol, atol=rtol * 1e-2, n_out=n_out)

    def run(t_stop: float | None, stops: tuple | None) -> SimulationResult:
        if engine == "exact":
            return td.simulate(mech, op, integrator=integ, friction=friction, dynamics=dyn,
                               t_end=t_stop, stops=stops)
        from toggledyn.dynamics.coupled import CoupledSettings
        from toggledyn.dynamics.engine import simulate_operation

        return simulate_operation(
            mech, op, settings=CoupledSettings(rtol=rtol, atol=rtol * 1e-2, n_out=n_out),
            friction=friction, t_end=t_stop, stops=stops, engine=engine)

    if t_end is None:
        first = run(None, None)
        t_cmp, reason = _first_end(first)
        if reason != "t_end":
            t_cmp *= 1.0 - 1e-9  # just before the event: both engines on the same motion
    else:
        t_cmp, reason = float(t_end), "t_end"
    t0 = time.perf_counter()
    # up to t_cmp; the exact engine without the stop conditions (the end is given), the
    # compiled one with them when the end is the first stop's (its tables reach the
    # stop; the run ends just before it)
    res = run(t_cmp, () if engine == "exact" or t_end is not None else None)
    td_time = time.perf_counter() - t0
    t_cmp2, reason2 = _first_end(res)
    notes: list[str] = []
    if (reason2 != "t_end" and t_cmp2 < res.t[-1] * (1 - 1e-12)) or res.t[-1] < t_cmp * (1 - 1e-9):
        notes.append(f"toggledyn ended early ({res.message}); compared to t = {res.t[-1]:.6g} s")
    t_cmp = float(res.t[-1])
    if not t_cmp > 0:
        raise ModelError(f"nothing to compare: toggledyn's motion of operation {op.name!r} "
                         f"ends at t = 0 ({res.message})")
    if getattr(mech, "hard_stops", ()):
        notes.append("hard stops are not modelled in Exudyn: the comparison ends before the "
                     "first impact")
    n_intervals = n_out - 1
    mult = n_intervals * (2 if richardson else 1)
    xs = ExudynSettings(step=step, step_multiple=mult, solver=solver,
                        spectral_radius=spectral_radius,
                        friction="off" if friction == "off" else exudyn_friction)
    fine = build(mech, op, settings=xs, dynamics=dyn).run(t_cmp)
    coarse = None
    if richardson:
        from dataclasses import replace

        coarse = build(mech, op, settings=replace(xs, step=2 * fine.step, step_multiple=1),
                       dynamics=dyn).run(t_cmp)
    names = [n for n in fine.channels if n in res.channels or n.startswith("energy.")]
    t = res.t
    exu_at = _resample(fine, t, names)
    ref_at = exu_at
    err_angle = err_react = None
    if coarse is not None:
        rich = _richardson(fine, coarse, names)
        ref_at = {n: _spline(tt, yy, t) for n, (tt, yy) in rich.items()}
    mask = np.ones(len(t), bool)
    if friction != "off":
        mask = _friction_mask(dyn, res, {
            j.name: _spline(fine.t, fine[f"joint.{j.name}.rate"], t)
            for j in mech.joints if f"joint.{j.name}.rate" in fine.channels})
        notes.append(
            f"friction: {int(np.sum(~mask))} of {len(t)} samples excluded from the reaction "
            "differences: the start (all relative velocities zero: Exudyn's sign(w) gives no "
            "friction, toggledyn applies it in the direction of the impending motion) and "
            "the samples next to a reversal of a joint's relative motion (the friction "
            "reverses within one sample interval, or the engines' rates differ in sign)")
    chans: list[ChannelDiff] = []
    sysm = dyn.system
    scale = sysm.length_scale()
    unit = "rad" if sysm.drive_kind == "revolute" else "m"

    def diff(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.max(np.abs(a - b)))

    # angles and θ
    ang = []
    dth = diff(res.theta, ref_at["theta"])
    chans.append(ChannelDiff("theta", "angle" if unit == "rad" else "coordinate", unit, dth,
                             float(np.max(np.abs(res.theta))),
                             dth / max(float(np.max(np.abs(res.theta))), 1e-300)))
    if unit == "rad":
        ang.append(dth)
    cg = []
    for b in sysm.free:
        n = f"body.{b.name}.angle"
        d = diff(res[n], ref_at[n])
        ang.append(d)
        chans.append(ChannelDiff(n, "angle", "rad", d, float(np.max(np.abs(res[n]))), d))
        dx = res[f"body.{b.name}.x"] - ref_at[f"body.{b.name}.x"]
        dy = res[f"body.{b.name}.y"] - ref_at[f"body.{b.name}.y"]
        dc = float(np.max(np.hypot(dx, dy)))
        cg.append(dc)
        chans.append(ChannelDiff(f"body.{b.name}.cg", "cg", "m", dc, scale, dc / scale))
    # reactions
    rmax_n, rmax_rel, mmax, rpeak = 0.0, 0.0, 0.0, 0.0
    for j in mech.joints:
        if not any(n.startswith(f"reaction.{j.name}.") for n in names):
            notes.append(f"joint {j.name}: joins two fixed bodies, not in the Exudyn model; "
                         "its reaction is not compared")
            continue
        if isinstance(j, Prismatic):
            nn, mn = f"reaction.{j.name}.normal", f"reaction.{j.name}.moment"
            dN = diff(res[nn][mask], ref_at[nn][mask])
            pN = float(np.max(np.abs(res[nn])))
            relN = dN / max(pN, 1e-300)
            chans.append(ChannelDiff(nn, "reaction", "N", dN, pN, relN))
            dM = diff(res[mn][mask], ref_at[mn][mask])
            pM = float(np.max(np.abs(res[mn])))
            refM = pM if pM > 1e-6 * pN * scale else max(pN * scale, 1e-300)
            chans.append(ChannelDiff(mn, "moment", "N*m", dM, pM, dM / refM))
            rmax_n = max(rmax_n, dN)
            rmax_rel = max(rmax_rel, relN, dM / refM)
            mmax = max(mmax, dM)
            rpeak = max(rpeak, pN)
        else:
            nx, ny = f"reaction.{j.name}.x", f"reaction.{j.name}.y"
            dv = float(np.max(np.hypot(res[nx] - ref_at[nx], res[ny] - ref_at[ny])[mask]))
            pk = float(np.max(np.hypot(res[nx], res[ny])))
            rel = dv / max(pk, 1e-300)
            chans.append(ChannelDiff(f"reaction.{j.name}", "reaction", "N", dv, pk, rel))
            rmax_n = max(rmax_n, dv)
            rmax_rel = max(rmax_rel, rel)
            rpeak = max(rpeak, pk)
    # energy
    Ttd = res["energy.kinetic"]
    Tpk = max(float(np.max(Ttd)), 1e-300)
    Etd = res["energy.total"]
    Eex = ref_at["energy.total"]
    dE = diff(Etd - Etd[0], Eex - Eex[0])
    dT = diff(Ttd, ref_at["energy.kinetic"])
    chans.append(ChannelDiff("energy.kinetic", "energy", "J", dT, Tpk, dT / Tpk))
    chans.append(ChannelDiff("energy.change", "energy", "J", dE, Tpk, dE / Tpk))
    if coarse is not None:
        angs = [n for n in names if n.endswith(".angle")] + (["theta"] if unit == "rad" else [])
        err_angle = max(diff(exu_at[n], ref_at[n]) for n in angs)
        errs = []
        for c in chans:
            if c.kind == "reaction":
                if c.name.endswith(".normal"):
                    errs.append(diff(exu_at[c.name], ref_at[c.name]) / max(c.peak, 1e-300))
                else:
                    nx, ny = f"{c.name}.x", f"{c.name}.y"
                    e = np.max(np.hypot(exu_at[nx] - ref_at[nx], exu_at[ny] - ref_at[ny]))
                    errs.append(float(e) / max(c.peak, 1e-300))
        err_react = max(errs) if errs else 0.0
    series = {"t": t, "theta.toggledyn": res.theta, "theta.exudyn": exu_at["theta"]}
    for n in names:
        if n in res.channels:
            series[f"{n}.toggledyn"] = res[n]
            series[f"{n}.exudyn"] = exu_at[n]
    if friction != "off":
        notes.append(
            "friction: Exudyn applies the same Coulomb law (mu r |R| at pins, mu max(|N|, "
            "2|M|/length) on guides) as loads computed from its own Lagrange multipliers "
            f"({exudyn_friction}); no static friction or stick in Exudyn")
    return Comparison(
        model=mech.name, operation=op.name, friction=friction,
        exudyn_friction="off" if friction == "off" else exudyn_friction,
        t_end=t_cmp, end_reason=reason, step_requested=step, step_used=fine.step,
        n_steps=fine.n_steps, richardson=richardson, engine="exudyn",
        engine_version=fine.engine_version, toggledyn_version=td.__version__,
        max_angle_diff_rad=max(ang) if ang else 0.0, max_theta_diff=dth,
        coordinate_unit=unit, max_cg_diff_m=max(cg) if cg else 0.0,
        max_reaction_diff_N=rmax_n, max_reaction_diff_rel=rmax_rel, max_moment_diff_Nm=mmax,
        reaction_peak_N=rpeak, energy_diff_rel=dE / Tpk, kinetic_diff_rel=dT / Tpk,
        toggledyn_energy_drift_rel=float(np.max(np.abs(Etd - Etd[0])) / Tpk),
        exudyn_energy_drift_rel=float(np.max(np.abs(fine["energy.total"]
                                                    - fine["energy.total"][0])) / Tpk),
        exudyn_error_angle_rad=err_angle, exudyn_error_reaction_rel=err_react,
        toggledyn_time_s=td_time, exudyn_time_s=fine.wall_time_s,
        exudyn_build_time_s=fine.build_time_s,
        toggledyn_settings={"engine": res.settings.get("engine"),
                            "provider": res.settings.get("provider"),
                            "integrator": str(res.settings.get("integrator")), "rtol": rtol,
                            "atol": rtol * 1e-2, "n_out": n_out, "friction": friction},
        exudyn_settings=fine.settings, channels=chans, notes=notes, series=series)
