"""Coulomb joint friction: direction, magnitude, monotonicity, sticking, stalling, energy.

References: friction power rebuilt from the joint loads and the bodies' relative
velocities (independent of the generalized friction moment); the friction-circle and
edge-load formulas applied to the reported reactions; energy conservation across runs
with different μ (ΔV is the same along the same path); closed-form motions of a single
crank on a pin (constant friction torque: uniform acceleration, Coulomb-damped harmonic
oscillation with stalls and reversals); statics of the stick check.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from functools import cache
from typing import Any

import numpy as np
import pytest

import toggledyn as td

EXAMPLES = ("fourbar-toggle", "slider-crank-toggle")


@cache
def _parsed(name: str) -> dict[str, Any]:
    return tomllib.loads(td.example_path(name).read_text(encoding="utf-8"))


def example_dict(name: str) -> dict[str, Any]:
    """A fresh copy of the bundled example's model file as a parsed TOML dict."""
    return copy.deepcopy(_parsed(name))


@cache
def coupled_run(name: str) -> td.SimulationResult:
    """The bundled example (μ = 0.15 at every joint), coupled friction, default
    adaptive integrator (2001 output samples), to its stop."""
    return td.simulate(td.load_model(name), friction="coupled",
                       integrator=td.Adaptive(n_out=2001))


def relative_velocity(res: td.SimulationResult, mech: td.Mechanism, joint: str) -> np.ndarray:
    """Relative angular velocity ω_b − ω_a (revolute, rad/s) or sliding velocity along the
    guide (prismatic on a ground guide, m/s), from the bodies' velocity channels."""
    j = mech.joint(joint)
    if isinstance(j, td.Revolute):
        a, b = j.a.split(".")[0], j.b.split(".")[0]
        wa = 0.0 if a == "ground" else res[f"body.{a}.omega"]
        return res[f"body.{b}.omega"] - wa
    assert j.guide.startswith("ground.")
    s = j.slider.split(".")[0]
    ax = np.array(j.axis) / math.hypot(*j.axis)
    return ax[0] * res[f"body.{s}.vx"] + ax[1] * res[f"body.{s}.vy"]


# ------------------------------------------------------------------ (a) direction
@pytest.mark.parametrize("name", EXAMPLES)
def test_friction_opposes_relative_motion(name: str) -> None:
    """Reference: the friction power rebuilt joint by joint, P_j = F_j |v_rel,j| with
    v_rel from the body velocity channels, must equal −M_friction·θ' (so every joint's
    friction opposes its own relative motion; a joint pushing the wrong way would make
    the sum exceed −M_f θ').  Checks F_j ≥ 0, M_friction·θ' ≤ 0, and the sum identity
    to 1e-9 relative to max Σ P_j."""
    res = coupled_run(name)
    mech = td.load_model(name)
    total = np.zeros(len(res.t))
    for j in res.joints:
        F = res[f"friction.{j}.load"]
        assert np.all(F >= 0.0), j
        total += F * np.abs(relative_velocity(res, mech, j))
    scale = float(np.max(total))
    mfw = res["M_friction"] * res.omega
    assert scale > 1.0  # watts: friction really acts
    assert np.all(mfw <= 1e-12 * scale)
    assert float(np.max(np.abs(-mfw - total))) <= 1e-9 * scale


@pytest.mark.parametrize("name", EXAMPLES)
def test_friction_energy_is_the_integral_of_the_joint_power(name: str) -> None:
    """Reference: cumulative trapezoidal integral of P_j = F_j |v_rel,j| over the stored
    samples.  The energy channel never decreases; it matches the quadrature to 5e-5 of
    the joint's final loss (the trapezoid rule on 2001 samples is the limit, ≈ 1e-5)."""
    res = coupled_run(name)
    mech = td.load_model(name)
    for j in res.joints:
        E = res[f"friction.{j}.energy"]
        P = res[f"friction.{j}.load"] * np.abs(relative_velocity(res, mech, j))
        quad = np.concatenate([[0.0], np.cumsum(0.5 * (P[1:] + P[:-1]) * np.diff(res.t))])
        assert E[0] == 0.0
        assert np.all(np.diff(E) >= -1e-15 * E[-1]), j
        assert E[-1] > 0.0, j
        assert float(np.max(np.abs(E - quad))) <= 5e-5 * E[-1], j
    assert res.friction_loss["total"] == pytest.approx(
        sum(float(res[f"friction.{j}.energy"][-1]) for j in res.joints), rel=1e-12)


@pytest.mark.parametrize("name", EXAMPLES)
def test_friction_loads_follow_friction_circle_and_edge_loads(name: str) -> None:
    """Reference: the friction laws applied by hand to the reported reactions — revolute
    F = μ r_pin |R| with |R| = hypot(R_x, R_y); prismatic with bearing length L: the
    normal force N and moment M are carried by two edge loads F₁,₂ = N/2 ∓ M/L and
    F = μ (|F₁| + |F₂|).  μ and r_pin from the model file.  Tolerance 1e-9 relative to
    each joint's largest load (the friction/reaction consistency of the coupled solve)."""
    res = coupled_run(name)
    data = example_dict(name)
    mech = td.load_model(name)
    for j in res.joints:
        jd = data["joints"][j]
        mu = float(jd["mu"])
        F = res[f"friction.{j}.load"]
        if jd["type"] == "revolute":
            R = np.hypot(res[f"reaction.{j}.x"], res[f"reaction.{j}.y"])
            ref = mu * mech.joint(j).pin_radius * R
        else:
            N, M = res[f"reaction.{j}.normal"], res[f"reaction.{j}.moment"]
            L = mech.joint(j).length
            assert math.isclose(L, 0.030)
            R = np.abs(N / 2 - M / L) + np.abs(N / 2 + M / L)
            ref = mu * R
        assert np.allclose(res[f"reaction.{j}.magnitude"], R, rtol=1e-12, atol=0.0), j
        assert float(np.max(np.abs(F - ref))) <= 1e-9 * float(np.max(ref)), j


# ------------------------------------------------------------ (b) monotone in μ
MUS = (0.0, 0.05, 0.1, 0.2, 0.3)


def _with_mu(name: str, mu: float) -> td.Mechanism:
    d = example_dict(name)
    for j in d["joints"].values():
        j["mu"] = mu
    return td.model_from_dict(d)


@pytest.mark.parametrize("name", EXAMPLES)
def test_more_friction_is_slower_and_loses_more_energy(name: str) -> None:
    """Reference: physics of dissipation along a fixed path (one degree of freedom, same
    start and stop angle, so the same released energy ΔV for every μ): the time to the
    stop strictly grows and the kinetic energy at the stop strictly falls with μ ∈ {0,
    0.05, 0.1, 0.2, 0.3}; and kinetic energy + friction loss at the stop equals the
    frictionless kinetic energy at the stop to 1e-6 relative (energy books across runs;
    adaptive rtol 1e-10: at 1e-8 one of the slider-crank runs closes only to 1.3e-6,
    from the stiff workpiece spring's stretch, while 1e-7 and 1e-9 give 8e-8 and 1.5e-8 —
    the books are as exact as the integration)."""
    runs = [td.simulate(_with_mu(name, mu), friction="coupled",
                        integrator=td.Adaptive(rtol=1e-10, atol=1e-12, n_out=11))
            for mu in MUS]
    t_stop = [r.t_end for r in runs]
    ke = [float(r["energy.kinetic"][-1]) for r in runs]
    loss = [r.friction_loss["total"] for r in runs]
    print(f"{name}: t_stop ms {[round(t * 1e3, 4) for t in t_stop]}, "
          f"KE_stop J {[round(k, 5) for k in ke]}")
    assert all(r.status == "stop" for r in runs)
    assert np.all(np.diff(t_stop) > 0)
    assert np.all(np.diff(ke) < 0)
    assert loss[0] == 0.0
    for k, e in zip(ke[1:], loss[1:], strict=True):
        assert k + e == pytest.approx(ke[0], rel=1e-6)


# --------------------------------------------- (c) a single crank on a friction pin
J_CRANK = 2e-3  # kg m², centroidal inertia; the CG is on the pin
M_CRANK = 0.5  # kg
R_PIN = 0.01  # m
MU, MU_S = 0.2, 0.3
F_RADIAL = 30.0  # N, horizontal force applied at the pin (no moment about it)
G = 9.81


def crank_on_pin(tau: float, *, gravity: bool = True, radial: float = F_RADIAL,
                 spring: float | None = None, omega0: float = 0.0, t_end: float = 0.05,
                 mu: float = MU, mu_s: float = MU_S, inertia: float = J_CRANK) -> td.Mechanism:
    """A crank pivoted on a ground pin through its CG, loaded by a radial force at the
    pin (and its weight), driven by a constant torque τ and optionally a torsion spring
    k (free angle 0) at the pin.  The pin reaction is then constant:
    R = −(F_radial, −m g), |R| = hypot(F_radial, m g)."""
    forces: list[td.Force | td.Torque | td.TorsionSpring] = [
        td.Force("radial", "crank.O", fx=radial, fy=0.0)]
    if tau:
        forces.append(td.Torque("drive", "crank", tau))
    if spring is not None:
        forces.append(td.TorsionSpring("spring", "pin", spring, free_angle=0.0))
    return td.Mechanism(
        "crank-on-pin",
        (td.Body("crank", M_CRANK, inertia, (0.0, 0.0), {"O": (0.0, 0.0), "P": (0.05, 0.0)}),),
        (td.Revolute("pin", "ground.O", "crank.O", pin_radius=R_PIN, mu=mu, mu_static=mu_s),),
        {"O": (0.0, 0.0)}, forces=tuple(forces),
        operations=(td.Operation("turn", "pin", 0.0, omega0=omega0, t_end=t_end),),
        gravity=(0.0, -G if gravity else 0.0))


R_PIN_LOAD = math.hypot(F_RADIAL, M_CRANK * G)


def _deficit_from_detail(ev: td.Event) -> float:
    m = re.search(r"torque deficit\s+([-+0-9.eE]+)", ev.detail)
    assert m, ev.detail
    return float(m.group(1))


@pytest.mark.parametrize("tau", [0.05, 0.07, -0.07])
def test_drive_below_static_friction_is_stuck(tau: float) -> None:
    """Reference: stick condition by hand, |τ| ≤ μ_s r |R| with |R| = hypot(30 N, m g)
    (capacity 0.0912 N·m); 0.07 N·m lies between the kinetic (0.0608) and the static
    capacity, so only the static coefficient holds it.  Status "stuck", θ unchanged, the
    event's deficit μ_s r |R| − |τ| (detail text, 6 significant digits: 1e-5 relative;
    the event data: 1e-9 relative)."""
    res = td.simulate(crank_on_pin(tau), friction="coupled")
    deficit = MU_S * R_PIN * R_PIN_LOAD - abs(tau)
    assert res.status == "stuck"
    assert np.all(res.theta == 0.0)
    assert np.all(res.omega == 0.0)
    ev = [e for e in res.events if e.kind == "stuck"]
    assert len(ev) == 1
    assert _deficit_from_detail(ev[0]) == pytest.approx(deficit, rel=1e-5)
    assert ev[0].data["deficit"] == pytest.approx(deficit, rel=1e-9)


@pytest.mark.parametrize("tau", [0.2, -0.15])
def test_drive_above_static_friction_accelerates_uniformly(tau: float) -> None:
    """Reference: constant kinetic friction torque μ r |R| (the CG is on the pin, so the
    reaction does not change with the motion): α = (τ − sign(τ) μ r |R|)/J,
    θ = α t²/2, θ' = α t, friction loss μ r |R| |θ|.  Tolerances 1e-9 relative."""
    res = td.simulate(crank_on_pin(tau), friction="coupled")
    Tf = MU * R_PIN * R_PIN_LOAD
    alpha = (tau - math.copysign(Tf, tau)) / J_CRANK
    assert res.status == "t_end"
    assert np.allclose(res.theta, 0.5 * alpha * res.t**2, rtol=1e-9, atol=1e-12)
    assert np.allclose(res.omega, alpha * res.t, rtol=1e-9, atol=1e-12)
    assert np.allclose(res.alpha, alpha, rtol=1e-9, atol=0.0)
    assert np.allclose(res["friction.pin.load"], Tf, rtol=1e-9, atol=0.0)
    assert res.friction_loss["pin"] == pytest.approx(Tf * abs(res.theta[-1]), rel=1e-9)


# ---------------------------------------------------- (d) stalling mid-motion
K_SPRING = 1.0  # N m/rad
J_OSC = 1e-3
F_OSC = 100.0  # N radial at the pin, gravity off: |R| = 100 N
TF = 0.1 * R_PIN * F_OSC  # kinetic friction torque 0.1 N m (μ = 0.1)
TS = 0.15 * R_PIN * F_OSC  # static capacity 0.15 N m (μ_s = 0.15)


Phase = tuple[float, float, float, float, float]  # t0, t1, θ0, θ1, direction


def coulomb_oscillator(omega0: float, t_free: float = 0.0) -> list[Phase]:
    """Phases (t_start, t_end, θ_start, θ_end, direction) of J θ'' = −k θ − d T_f by hand.

    Within a phase of direction d the motion is harmonic about θ_c = −d T_f/k with
    w = sqrt(k/J).  The motion starts at θ = 0 with θ' = ω₀ > 0; during an optional
    first interval t_free there is no friction (the lagged scheme's first step), so
    phase 1 starts at t_s = t_free from θ_s = (ω₀/w) sin w t_s, ω_s = ω₀ cos w t_s.
    Then θ − θ_c = (θ_s − θ_c) cos wτ + (ω_s/w) sin wτ (τ = t − t_s), at rest when
    tan wτ₁ = ω_s / (w (θ_s − θ_c)), at θ₁ = θ_c + hypot(θ_s − θ_c, ω_s/w).  At rest the
    spring moment k|θ| is compared with the static capacity T_s: if it is larger the
    motion reverses and lasts half a period π/w, ending at θ_{n+1} = 2θ_c − θ_n (θ_c of
    the new direction); otherwise it sticks.  Returns [(t0, t1, θ0, θ1, d), ...]."""
    w = math.sqrt(K_SPRING / J_OSC)
    a = TF / K_SPRING
    th_s, om_s = omega0 / w * math.sin(w * t_free), omega0 * math.cos(w * t_free)
    t1 = t_free + math.atan2(om_s, w * (th_s + a)) / w
    th1 = -a + math.hypot(th_s + a, om_s / w)
    phases: list[Phase] = [(0.0, t1, 0.0, th1, 1.0)]
    while K_SPRING * abs(phases[-1][3]) > TS:
        _, t_prev, _, th, d_prev = phases[-1]
        d = -d_prev
        thc = -d * a
        phases.append((t_prev, t_prev + math.pi / w, th, 2 * thc - th, d))
    return phases


def _oscillator_theta(t: np.ndarray, omega0: float) -> np.ndarray:
    """θ(t) of :func:`coulomb_oscillator` (no friction-free interval)."""
    w = math.sqrt(K_SPRING / J_OSC)
    a = TF / K_SPRING
    out = np.full_like(t, np.nan)
    phases = coulomb_oscillator(omega0)
    for k, (t0, t1, th0, _, d) in enumerate(phases):
        sel = (t >= t0) & ((t <= t1) | (k == len(phases) - 1))
        thc = -d * a
        if k == 0:
            out[sel] = thc + a * np.cos(w * t[sel]) + omega0 / w * np.sin(w * t[sel])
        else:
            out[sel] = thc + (th0 - thc) * np.cos(w * (t[sel] - t0))
    return out


@pytest.mark.parametrize(("omega0", "n_phases"), [(6.2, 1), (20.0, 3)])
def test_coulomb_oscillator_stalls_and_reverses(omega0: float, n_phases: int) -> None:
    """Reference: the closed-form Coulomb-damped oscillator (coulomb_oscillator): crank on
    a pin with constant friction torque T_f = 0.1 N·m (μ = 0.1, r = 10 mm, |R| = 100 N),
    static capacity T_s = 0.15 N·m, torsion spring 1 N·m/rad, J = 1e-3 kg·m², released
    at θ = 0 with θ' = ω₀.  ω₀ = 6.2 rad/s: stops at θ₁ ≈ 0.120 rad where the spring
    moment (0.120 N·m) exceeds kinetic but not static friction → "stalled".  ω₀ = 20:
    reverses twice, sticks at θ₃ ≈ 0.140 rad.  Checks the status, the reversal/stall
    times and angles (1e-8 s, 1e-9 rad), θ(t) at every sample (1e-8 rad), the deficit
    T_s − k|θ_end| (1e-9 rel), and that in every phase θ' keeps the phase's sign and the
    friction moment is −sign(θ') T_f (never pushing the wrong way)."""
    mech = crank_on_pin(0.0, gravity=False, radial=F_OSC, spring=K_SPRING, omega0=omega0,
                        t_end=0.5, mu=0.1, mu_s=0.15, inertia=J_OSC)
    res = td.simulate(mech, friction="coupled")
    phases = coulomb_oscillator(omega0)
    assert len(phases) == n_phases
    assert res.status == "stalled"
    turning = [e for e in res.events if e.kind in ("reversal", "stall")]
    assert [e.kind for e in turning] == ["reversal"] * (n_phases - 1) + ["stall"]
    for e, (_, t1, _, th1, _) in zip(turning, phases, strict=True):
        assert e.t == pytest.approx(t1, abs=1e-8)
        assert e.theta == pytest.approx(th1, abs=1e-9)
    stalled = [e for e in res.events if e.kind == "stalled"]
    assert len(stalled) == 1
    th_end = phases[-1][3]
    assert stalled[0].theta == pytest.approx(th_end, abs=1e-9)
    assert stalled[0].data["deficit"] == pytest.approx(TS - K_SPRING * abs(th_end), rel=1e-9)
    assert _deficit_from_detail(stalled[0]) == pytest.approx(TS - K_SPRING * abs(th_end),
                                                             rel=1e-5)
    assert res.t_end == pytest.approx(phases[-1][1], abs=1e-8)
    assert float(np.max(np.abs(res.theta - _oscillator_theta(res.t, omega0)))) <= 1e-8
    for t0, t1, _, _, d in phases:
        inside = (res.t > t0 + 1e-6) & (res.t < t1 - 1e-6)
        assert inside.sum() > 5
        assert np.all(np.sign(res.omega[inside]) == d)
        assert np.allclose(res["M_friction"][inside], -d * TF, rtol=1e-9, atol=0.0)


@pytest.mark.parametrize("scheme", ["coupled", "lagged"])
def test_coulomb_oscillator_with_rk4(scheme: str) -> None:
    """Reference: the closed-form Coulomb oscillator as above (ω₀ = 20 rad/s: two
    reversals, then it sticks), integrated by fixed-step RK4 (dt = 2e-4 s, stall located
    on the Hermite interpolant).  The friction magnitude is constant here, so the lagged
    scheme differs only in its first step, where its friction is zero by design (t = 0
    has no previous step): its hand reference has a friction-free first interval of one
    step (the turning angles move by ≈ 3e-4 rad).  Turning times and angles within
    1e-9 s and 1e-9 rad (measured ≈ 1e-12), the event sequence, the status, θ' of one
    sign per phase."""
    dt = 2e-4
    mech = crank_on_pin(0.0, gravity=False, radial=F_OSC, spring=K_SPRING, omega0=20.0,
                        t_end=0.5, mu=0.1, mu_s=0.15, inertia=J_OSC)
    res = td.simulate(mech, friction=scheme, integrator=td.RK4(dt=dt))
    phases = coulomb_oscillator(20.0, t_free=dt if scheme == "lagged" else 0.0)
    assert res.status == "stalled"
    turning = [e for e in res.events if e.kind in ("reversal", "stall")]
    assert [e.kind for e in turning] == ["reversal", "reversal", "stall"]
    for e, (_, t1, _, th1, _) in zip(turning, phases, strict=True):
        assert e.t == pytest.approx(t1, abs=1e-9)
        assert e.theta == pytest.approx(th1, abs=1e-9)
    for t0, t1, _, _, d in phases:
        inside = (res.t > t0 + 1e-3) & (res.t < t1 - 1e-3)
        assert np.all(np.sign(res.omega[inside]) == d)


# ------------------------------------------------------------ (e) energy closure
@pytest.mark.parametrize("name", EXAMPLES)
def test_energy_books_close_with_coupled_friction(name: str) -> None:
    """Reference: energy conservation, T + V + E_friction (+ dampers, impacts) = const.
    Coupled friction, default adaptive integrator: closure_residual_rel ≤ 1e-6, checked
    also by rebuilding the books from the channels (1e-6 of the released energy)."""
    res = coupled_run(name)
    T, V = res["energy.kinetic"], res["energy.potential"]
    books = T + V + res["energy.friction"] + res["energy.dissipated"]
    rebuilt = float(np.max(np.abs(books - books[0]))) / abs(res.energy_released)
    print(f"{name}: coupled/adaptive closure_residual_rel = {res.closure_residual_rel:.3e}, "
          f"rebuilt {rebuilt:.3e}, friction loss {res.friction_loss['total']:.6g} J")
    assert res.friction_loss["total"] > 0.05 * abs(res.energy_released)
    assert res.closure_residual_rel <= 1e-6
    assert rebuilt <= 1e-6


@pytest.mark.parametrize("name", EXAMPLES)
def test_energy_books_close_with_lagged_rk4(name: str) -> None:
    """Reference: energy conservation as above, the paper's lagged scheme with fixed-step
    RK4 at dt = 5e-5 s to the stop (the friction energy is integrated with the same
    friction torque the motion sees, so the books close although the motion has a
    first-order error): closure_residual_rel ≤ 1e-5 (measured ≈ 2e-7 fourbar, ≈ 3e-6
    slider-crank, where the RK4 steps across the workpiece spring's kink).  At dt = 1e-5
    (≈ 1e-8 … 5e-8, 6–9 s per run) it is measured by the study script instead."""
    res = td.simulate(td.load_model(name), friction="lagged",
                      integrator=td.RK4(dt=5e-5, max_samples=401))
    print(f"{name}: lagged/RK4(5e-5) closure_residual_rel = {res.closure_residual_rel:.3e}")
    assert res.status == "stop"
    assert res.friction_loss["total"] > 0.05 * abs(res.energy_released)
    assert res.closure_residual_rel <= 1e-5
