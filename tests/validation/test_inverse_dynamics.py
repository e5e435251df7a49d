"""Inverse dynamics: virtual work vs matrix method, and forward/inverse round trips.

References used here:

* the two inverse routes against each other (virtual work τ = I θ'' + C θ'² − M − M_f,
  matrix method τ = −μ from Jᵀ[λ; μ] = Q + Q_f − M_b q̈ solved afresh);
* the work–energy theorem for a frictionless prescribed motion, ∫ τ dθ = ΔT + ΔV,
  with the integral taken by Gauss–Legendre quadrature;
* the statics fact that a mechanism held by exactly its quasi-static torque and
  released from rest stays at rest (forward simulation of the equilibrium);
* round trips: a known extra drive (a constant torque, or a torsion spring whose torque
  −k(θ − θ_f) varies along — and so in time during — the motion) is added to the
  example, the forward simulation is differentiated numerically (θ'' from θ'(t) by
  fourth-order central differences, not from the solver's right-hand side), and the
  inverse dynamics of the *unmodified* example along that motion must return the
  known drive torque.

A truly time-dependent torque τ(t) cannot be applied: the API's drives are constant
(:class:`toggledyn.Torque`) or functions of the configuration (springs).  The torsion-
spring round trip is the time-varying check the API allows.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import numpy as np
import pytest
from scipy.optimize import brentq

import toggledyn as td
from toggledyn.dynamics.inverse import inverse_dynamics, quasi_static_torque

EXAMPLES = ("fourbar-toggle", "slider-crank-toggle")
# input body and drive joint of each example
INPUT = {"fourbar-toggle": ("crank", "A"), "slider-crank-toggle": ("handle", "O")}


@cache
def _mech(name: str) -> td.Mechanism:
    return td.load_model(name)


def prescribed_motion(name: str, n: int = 61, T: float = 0.03
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A smooth polynomial motion over the operation's range, t ∈ [0, T]:
    θ(s) = θ0 + Δ (s + s²/2 − s³/2), s = t/T, monotone (θ'/Δ ≥ 0.5/T), from θ0 to the
    stop angle θ_s with Δ = θ_s − θ0 (passes the toggle of both examples)."""
    mech = _mech(name)
    op = mech.operation()
    th0 = op.theta0
    delta = op.stops[0].value - th0
    t = np.linspace(0.0, T, n)
    s = t / T
    theta = th0 + delta * (s + 0.5 * s**2 - 0.5 * s**3)
    omega = delta * (1.0 + s - 1.5 * s**2) / T
    alpha = delta * (1.0 - 3.0 * s) / T**2
    return t, theta, omega, alpha


@pytest.mark.parametrize("friction", ["off", "coupled"])
@pytest.mark.parametrize("name", EXAMPLES)
def test_virtual_work_and_matrix_method_agree(name: str, friction: str) -> None:
    """Reference: the matrix method (multiplier of the driving constraint from a fresh
    solve of the body-coordinate equations) as a second method for the virtual-work
    torque.  Prescribed polynomial motion through the toggle; tolerance 1e-9 relative to
    max |τ|."""
    _, theta, omega, alpha = prescribed_motion(name)
    res = inverse_dynamics(td.Dynamics(_mech(name)), theta, omega, alpha, friction=friction)
    tvw, tmx = res.torque_virtual_work, res.torque_matrix
    scale = float(np.max(np.abs(tvw)))
    dis = float(np.max(np.abs(tvw - tmx))) / scale
    print(f"{name} friction={friction}: max |τ| = {scale:.4g} N·m, disagreement {dis:.2e}")
    assert scale > 0.1  # a real load, not a vanishing one
    assert dis <= 1e-9
    if friction == "coupled":
        # friction acts: it costs torque along the motion (θ decreases: τ more negative)
        ref_off = inverse_dynamics(td.Dynamics(_mech(name)), theta, omega, alpha,
                                   friction="off").torque_virtual_work
        d = np.sign(omega)
        assert np.all(d * (tvw - ref_off) > 0)


def _gauss(edges: np.ndarray, order: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes and weights on the panels between ``edges``."""
    x, w = np.polynomial.legendre.leggauss(order)
    h = np.diff(edges) / 2
    mid = (edges[1:] + edges[:-1]) / 2
    return (mid[:, None] + h[:, None] * x).ravel(), (h[:, None] * w).ravel()


def kink_angles(name: str) -> list[float]:
    """Crank angles where a force law has a kink, in closed form.

    slider-crank-toggle: the workpiece (compression spring from ground W = 200 mm, free
    length 62 mm) touches the plunger when x_C = X = 138 mm, with
    x_C = r cos θ + sqrt(l² − r² sin² θ) (r = 40 mm, l = 100 mm, no offset); squaring,
    cos θ = (X² − l² + r²)/(2 X r), on both sides of the dead centre.
    fourbar-toggle: its tension spring stays stretched over the range: no kink."""
    if name != "slider-crank-toggle":
        return []
    r, l, X = 0.04, 0.10, 0.200 - 0.062
    th = math.acos((X * X - l * l + r * r) / (2 * X * r))
    return [th, -th]


@pytest.mark.parametrize("name", EXAMPLES)
def test_prescribed_motion_work_equals_energy_change(name: str) -> None:
    """Reference: work–energy theorem ∫₀ᵀ τ θ' dt = ΔT + ΔV (friction off), the integral
    by 8-point Gauss–Legendre quadrature on 30 panels split at the closed-form kinks of
    the spring laws (kink_angles), T and V at the end points.  Tolerance 1e-9 relative to
    |ΔV|."""
    mech = _mech(name)
    op = mech.operation()
    T = 0.03
    th0, delta = op.theta0, op.stops[0].value - op.theta0

    def theta_of(s: float) -> float:
        return th0 + delta * (s + 0.5 * s**2 - 0.5 * s**3)

    cuts = [brentq(lambda s, k=k: theta_of(s) - k, 0.0, 1.0) for k in kink_angles(name)]
    edges = np.unique(np.concatenate([np.linspace(0.0, 1.0, 31), cuts])) * T
    t, w = _gauss(edges)
    s = t / T
    theta = th0 + delta * (s + 0.5 * s**2 - 0.5 * s**3)
    omega = delta * (1.0 + s - 1.5 * s**2) / T
    alpha = delta * (1.0 - 3.0 * s) / T**2
    dyn = td.Dynamics(mech)
    res = inverse_dynamics(dyn, theta, omega, alpha, friction="off")
    work = float(np.sum(w * res.torque_virtual_work * omega))
    g0, g1 = dyn.at(th0, delta / T), dyn.at(op.stops[0].value, 0.5 * delta / T)
    dT = 0.5 * g1.I * g1.omega**2 - 0.5 * g0.I * g0.omega**2
    dV = g1.forces.potential - g0.forces.potential
    print(f"{name}: work {work:.12g} J, ΔT + ΔV {dT + dV:.12g} J, "
          f"rel. diff {abs(work - dT - dV) / abs(dV):.2e}")
    assert abs(work - (dT + dV)) <= 1e-9 * abs(dV)


@pytest.mark.parametrize("name", EXAMPLES)
def test_quasi_static_torque_holds_the_mechanism_at_rest(name: str) -> None:
    """Reference: statics — with the drive torque equal to the quasi-static torque at
    θ0 (friction off) the net moment vanishes, so a release from rest must stay at rest:
    |θ(t) − θ0| ≤ 1e-9 rad over 50 ms.  Control: 0.1 % more torque must move it by more
    than 1e-6 rad (the check can fail)."""
    base = _mech(name)
    op = base.operation()
    body, _ = INPUT[name]
    tau = float(quasi_static_torque(td.Dynamics(base), op.theta0, op.theta0, n=1,
                                    friction="off").torque_virtual_work[0])
    assert abs(tau) > 0.1

    def run(value: float) -> td.SimulationResult:
        mech = dataclasses.replace(base, forces=(*base.forces, td.Torque("hold", body, value)))
        return td.simulate(mech, friction="off", stops=(), t_end=0.05,
                           integrator=td.Adaptive(n_out=51))

    held = run(tau)
    dev = float(np.max(np.abs(held.theta - op.theta0)))
    print(f"{name}: holding torque {tau:.6g} N·m, max |θ − θ0| = {dev:.2e} rad")
    assert held.t_end == pytest.approx(0.05)
    assert dev <= 1e-9
    assert float(np.max(np.abs(run(1.001 * tau).theta - op.theta0))) > 1e-6


def _central_alpha(t: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """θ'' at t[2:-2] by the fourth-order central difference of θ'(t) (uniform t)."""
    h = float(t[1] - t[0])
    assert np.allclose(np.diff(t), h, rtol=1e-6)
    return (-omega[4:] + 8 * omega[3:-1] - 8 * omega[1:-3] + omega[:-4]) / (12 * h)


@pytest.mark.parametrize("drive", ["torque", "torsion_spring"])
@pytest.mark.parametrize("name", EXAMPLES)
def test_forward_motion_inverted_returns_the_applied_drive(name: str, drive: str) -> None:
    """Reference: the known drive added to the example — a constant torque of 0.15 N·m
    on the input body, or a torsion spring at the drive joint with torque −0.4(θ − 0)
    N·m (varies along the motion, hence in time).  The forward simulation (friction off,
    adaptive, 20 ms, 2001 samples) is differentiated numerically; the inverse dynamics of
    the unmodified example along it must give the drive's torque.  Tolerance 1e-6
    relative to max |τ| (finite differences and integration)."""
    base = _mech(name)
    body, joint = INPUT[name]
    extra: td.Torque | td.TorsionSpring
    if drive == "torque":
        extra = td.Torque("extra", body, 0.15)
    else:
        extra = td.TorsionSpring("extra", joint, 0.4, free_angle=0.0)
    mech = dataclasses.replace(base, forces=(*base.forces, extra))
    res = td.simulate(mech, friction="off", stops=(), t_end=0.02,
                      integrator=td.Adaptive(n_out=2001))
    inner = slice(2, -2)
    theta, omega = res.theta[inner], res.omega[inner]
    alpha = _central_alpha(res.t, res.omega)
    inv = inverse_dynamics(td.Dynamics(base), theta, omega, alpha, friction="off")
    if isinstance(extra, td.Torque):
        ref = np.full(len(theta), extra.torque)
    else:
        ref = -extra.stiffness * (theta - 0.0)
    span = float(np.max(np.abs(theta - theta[0])))
    err = float(np.max(np.abs(inv.torque_virtual_work - ref)) / np.max(np.abs(ref)))
    err_mx = float(np.max(np.abs(inv.torque_matrix - ref)) / np.max(np.abs(ref)))
    print(f"{name} {drive}: travel {math.degrees(span):.1f} deg, torque error {err:.2e} "
          f"(matrix {err_mx:.2e})")
    assert span > math.radians(5)  # a real motion
    assert err <= 1e-6
    assert err_mx <= 1e-6
