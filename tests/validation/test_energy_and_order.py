"""Energy conservation, RK4 convergence order, and closed-form one-body oscillators."""

from __future__ import annotations

import math

import numpy as np
import pytest

import toggledyn as td

EXAMPLES = ("fourbar-toggle", "slider-crank-toggle")


@pytest.mark.parametrize("name", EXAMPLES)
def test_examples_conserve_energy(name: str, record_property: pytest.RecordProperty) -> None:
    """Both bundled examples are undamped, and conservative with joint friction switched
    off (their pins carry mu = 0.15 otherwise).  Reference: conservation of kinetic +
    potential energy (theory); tolerance: energy_drift_rel (max |E − E0| / energy
    converted) ≤ 1e-9 with the default Adaptive integrator."""
    res = td.simulate(td.load_model(name), friction="off")
    drift = res.energy_drift_rel
    print(f"\n[{name}] energy_drift_rel = {drift:.3e} (status {res.status}, "
          f"t_end {res.t_end:.5f} s, max T {np.max(res['energy.kinetic']):.4g} J)")
    record_property("energy_drift_rel", drift)
    assert res.status == "stop"  # ran to its stop condition, so the energy was converted
    assert np.max(res["energy.kinetic"]) > 1e-3
    assert drift <= 1e-9


@pytest.mark.parametrize("name", EXAMPLES)
def test_examples_with_friction_close_the_energy_books(
        name: str, record_property: pytest.RecordProperty) -> None:
    """With the examples' Coulomb joint friction (default scheme): mechanical energy is
    lost, and the loss is exactly the integrated friction work.  Reference: the energy
    balance ΔT + ΔV + E_friction = 0 (theory); tolerance closure_residual_rel ≤ 1e-9, and
    the drift of T + V itself is far above that (friction really acts)."""
    res = td.simulate(td.load_model(name))
    print(f"\n[{name}] with friction: closure_residual_rel = {res.closure_residual_rel:.3e}, "
          f"friction loss {res.friction_loss['total']:.4g} J, "
          f"energy_drift_rel = {res.energy_drift_rel:.3g}")
    record_property("closure_residual_rel", res.closure_residual_rel)
    assert res.friction_loss["total"] > 0
    assert res.energy_drift_rel > 1e-3
    assert res.closure_residual_rel <= 1e-9


@pytest.mark.parametrize("name", EXAMPLES)
def test_kinetic_energy_channel_matches_body_velocities(name: str) -> None:
    """energy.kinetic = ½ I θ'² must equal Σ ½ mᵢ (vxᵢ² + vyᵢ²) + ½ Jᵢ ωᵢ² recomputed here
    from the body velocity channels and the masses/inertias declared in the model
    (eq. 6 vs eq. 2).  Tolerance 1e-12 relative to max kinetic energy."""
    mech = td.load_model(name)
    res = td.simulate(mech, integrator=td.Adaptive(n_out=101), friction="off")
    T = np.zeros_like(res.t)
    for b in mech.bodies:
        vx, vy, om = res[f"body.{b.name}.vx"], res[f"body.{b.name}.vy"], res[f"body.{b.name}.omega"]
        T += 0.5 * b.mass * (vx**2 + vy**2) + 0.5 * b.inertia * om**2
    scale = float(np.max(T))
    np.testing.assert_allclose(res["energy.kinetic"], T, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(res["energy.kinetic"], 0.5 * res["I"] * res.omega**2, rtol=1e-12,
                               atol=1e-15)


def _orders(errors: list[float]) -> list[float]:
    return [math.log2(errors[i] / errors[i + 1]) for i in range(len(errors) - 1)]


# (example, t_end s, RK4 steps) — t_end before the stop condition fires, before the
# slider-crank's plunger meets its workpiece spring (a kink would spoil the order),
# and errors large enough to stay well above the reference's ~1e-12 floor.
ORDER_CASES = [
    ("fourbar-toggle", 0.032, (4e-4, 2e-4, 1e-4)),
    ("slider-crank-toggle", 0.032, (8e-4, 4e-4, 2e-4)),
]


@pytest.mark.parametrize(("name", "t_end", "dts"), ORDER_CASES)
def test_rk4_observed_order(name: str, t_end: float, dts: tuple[float, float, float],
                            record_property: pytest.RecordProperty) -> None:
    """RK4 at dt, dt/2, dt/4 to a fixed end time, no stop events, friction off (Coulomb
    friction flipping sign is a discontinuity that lowers the order).  Reference: θ(t_end) of
    an Adaptive DOP853 run with rtol 1e-13, atol 1e-14 (theory: global error ∝ dt⁴).
    Tolerance: observed orders log2(e₁/e₂), log2(e₂/e₃) in (3.7, 4.3)."""
    mech = td.load_model(name)
    ref = td.simulate(mech, integrator=td.Adaptive(rtol=1e-13, atol=1e-14), stops=(),
                      t_end=t_end, friction="off")
    assert ref.status == "t_end"
    assert ref.t_end == pytest.approx(t_end, abs=1e-15)
    errors = []
    for dt in dts:
        res = td.simulate(mech, integrator=td.RK4(dt=dt), stops=(), t_end=t_end,
                          friction="off")
        assert res.status == "t_end"
        assert res.t_end == pytest.approx(t_end, abs=1e-12)
        errors.append(abs(float(res.theta[-1] - ref.theta[-1])))
    orders = _orders(errors)
    print(f"\n[{name}] RK4 dt={dts}: |Δθ(t_end)| = {[f'{e:.3e}' for e in errors]}, "
          f"observed orders = {[f'{o:.3f}' for o in orders]}")
    record_property("rk4_orders", orders)
    assert min(errors) > 1e-10  # above the reference and round-off floor
    for o in orders:
        assert 3.7 < o < 4.3


# ------------------------------------------------------------------ one-body oscillator
K = 0.05       # N·m/rad
J = 1.0e-4     # kg·m², centroidal
MASS = 0.2     # kg
D_CG = 0.02    # m, CG offset from the pivot
I_PIVOT = J + MASS * D_CG**2   # parallel-axis theorem: 1.8e-4 kg·m²
WN = math.sqrt(K / I_PIVOT)    # 16.67 rad/s
A = 0.5                        # rad


def rotor(damping: float = 0.0, cg_offset: float = D_CG) -> td.Mechanism:
    """One body on a ground pivot with a torsion spring (free angle 0), no gravity."""
    forces: list[td.TorsionSpring | td.RotaryDamper] = [
        td.TorsionSpring("spring", "pivot", stiffness=K, free_angle=0.0)]
    if damping:
        forces.append(td.RotaryDamper("damper", "pivot", damping))
    return td.Mechanism(
        name="rotor",
        bodies=(td.Body("disk", MASS, J, cg=(cg_offset, 0.0), points={"O": (0.0, 0.0)}),),
        joints=(td.Revolute("pivot", "ground.O", "disk.O"),),
        ground={"O": (0.0, 0.0)},
        forces=tuple(forces),
        operations=(td.Operation("swing", "pivot", theta0=A, t_end=0.5),),
    )


def test_rotor_generalized_inertia_parallel_axis() -> None:
    """I(θ) = J + m d² for a body pivoting about a point at distance d from its CG, C = 0,
    M = −k θ.  Reference: parallel-axis theorem and Hooke's law; tolerance 1e-14 relative."""
    dyn = td.Dynamics(rotor())
    for th in np.linspace(-2.0, 2.0, 9):
        g = dyn.at(float(th))
        inertia, damping, moment = g.I, g.C, g.M
        assert inertia == pytest.approx(I_PIVOT, rel=1e-14)
        assert damping == pytest.approx(0.0, abs=1e-18)
        assert moment == pytest.approx(-K * th, rel=1e-14, abs=1e-16)


def test_rotor_generalized_moment_of_loads_closed_form() -> None:
    """One body on a pivot, CG at distance d on its x axis, point P at distance p on it.
    Virtual work by hand, with body angle θ:
    gravity (0, −g):  M = −m g d cos θ;
    force (fx, fy) at P: M = p (fy cos θ − fx sin θ);
    torque τ: M = τ;
    linear spring k, free length L0, from ground G = (gx, gy) to P:
    L = |P − G|, M = −k (L − L0) dL/dθ, dL/dθ = ((P − G) · dP/dθ) / L,
    dP/dθ = p (−sin θ, cos θ).  Tolerance 1e-12 relative to the largest term."""
    g, p, fx, fy, tau = 9.81, 0.05, 1.5, -2.0, 0.03
    k, L0, G = 400.0, 0.02, (0.06, 0.04)
    mech = td.Mechanism(
        name="loaded-rotor",
        bodies=(td.Body("disk", MASS, J, cg=(D_CG, 0.0), points={"O": (0, 0), "P": (p, 0)}),),
        joints=(td.Revolute("pivot", "ground.O", "disk.O"),),
        ground={"O": (0.0, 0.0), "G": G},
        forces=(td.Force("push", "disk.P", fx=fx, fy=fy), td.Torque("motor", "disk", tau),
                td.Spring("sp", "ground.G", "disk.P", stiffness=k, free_length=L0)),
        gravity=(0.0, -g),
        operations=(td.Operation("swing", "pivot", theta0=0.3),),
    )
    dyn = td.Dynamics(mech)
    for th in np.linspace(-3.0, 3.0, 13):
        c, s = math.cos(th), math.sin(th)
        P = np.array([p * c, p * s])
        dP = np.array([-p * s, p * c])
        L = float(np.linalg.norm(P - np.array(G)))
        M_ref = (-MASS * g * D_CG * c + p * (fy * c - fx * s) + tau
                 - k * (L - L0) * float((P - np.array(G)) @ dP) / L)
        scale = MASS * g * D_CG + p * math.hypot(fx, fy) + tau + k * abs(L - L0) * p
        assert abs(dyn.M(float(th)) - M_ref) <= 1e-12 * scale


@pytest.mark.parametrize("cg_offset", [0.0, D_CG])
def test_undamped_rotor_matches_harmonic_solution(cg_offset: float) -> None:
    """θ(t) = A cos(√(k/I) t) with I = J + m d² (d = 0 and d = 20 mm), default Adaptive,
    0.5 s ≈ 1.3 periods.  Reference: closed-form harmonic solution; tolerance 1e-9·A on
    θ and 1e-9·A·ωn on θ'."""
    Ip = J + MASS * cg_offset**2
    wn = math.sqrt(K / Ip)
    res = td.simulate(rotor(cg_offset=cg_offset))
    err = float(np.max(np.abs(res.theta - A * np.cos(wn * res.t))))
    err_w = float(np.max(np.abs(res.omega + A * wn * np.sin(wn * res.t))))
    print(f"\n[rotor d={cg_offset}] max |θ − A cos ωt| = {err:.3e} rad, "
          f"max |θ' err| = {err_w:.3e} rad/s, energy drift {res.energy_drift_rel:.2e}")
    assert err <= 1e-9 * A
    assert err_w <= 1e-9 * A * wn
    assert res.energy_drift_rel <= 1e-9


def test_rk4_order_on_harmonic_rotor(record_property: pytest.RecordProperty) -> None:
    """RK4 on the rotor at dt = 4, 2, 1 ms over 0.5 s.  Reference: the closed form
    A cos(ωn t) at t_end; tolerance: observed orders in (3.7, 4.3) and the finest error
    below 1e-6 rad."""
    errors = []
    for dt in (4e-3, 2e-3, 1e-3):
        res = td.simulate(rotor(), integrator=td.RK4(dt=dt))
        assert res.t_end == pytest.approx(0.5, abs=1e-12)
        errors.append(abs(float(res.theta[-1]) - A * math.cos(WN * 0.5)))
    orders = _orders(errors)
    print(f"\n[rotor] RK4 errors {[f'{e:.3e}' for e in errors]}, orders "
          f"{[f'{o:.3f}' for o in orders]}")
    record_property("rk4_rotor_orders", orders)
    assert errors[-1] < 1e-6
    for o in orders:
        assert 3.7 < o < 4.3


def test_damped_rotor_matches_closed_form() -> None:
    """Rotary damper c with ζ = c / (2√(k I)) = 0.1: θ(t) = A e^(−ζωn t)
    [cos ωd t + ζ/√(1−ζ²) sin ωd t], ωd = ωn √(1−ζ²).  Reference: closed-form
    underdamped solution; tolerance 1e-9·A.  The energy books must close: the damper's
    dissipated energy equals E0 − (kinetic + potential) with E0 = ½ k A² (theory), to
    1e-9·E0."""
    zeta = 0.1
    c = 2 * zeta * math.sqrt(K * I_PIVOT)
    wd = WN * math.sqrt(1 - zeta**2)
    res = td.simulate(rotor(damping=c))
    t = res.t
    ref = A * np.exp(-zeta * WN * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2)
                                        * np.sin(wd * t))
    err = float(np.max(np.abs(res.theta - ref)))
    print(f"\n[damped rotor] max |θ − θ_cf| = {err:.3e} rad")
    assert err <= 1e-9 * A
    E0 = 0.5 * K * A**2
    # theory: E(t_end) ≈ E0·e^(−2ζωn t) ≈ 0.19·E0, so most of E0 is dissipated
    assert res["energy.dissipated"][-1] > 0.5 * E0
    # dissipated energy = initial spring energy − current mechanical energy
    E_mech = res["energy.kinetic"] + res["energy.potential"]
    np.testing.assert_allclose(res["energy.dissipated"], E0 - E_mech, rtol=0, atol=1e-9 * E0)
