"""Offset slider-crank against its closed-form kinematics.

Geometry (SI): crank OB of length r pivoting at the origin, connecting rod BC of
length l, slider C on a ground guide along x at height e (e != 0).  With the crank
angle θ and s(θ) = r sinθ − e, S(θ) = sqrt(l² − s²) (the branch with C to the right
of B), the loop closure |C − B| = l gives

    x(θ)   = r cosθ + S
    x'(θ)  = −r sinθ − r cosθ · s / S
    x''(θ) = −r cosθ − (r² cos²θ − r sinθ · s) / S − s² r² cos²θ / S³

(using s' = r cosθ, s'' = −r sinθ, S' = −s s'/S).  The rod's angle ψ (from B to C,
direction (S, −s)) is

    ψ(θ)   = asin((e − r sinθ)/l) = asin(−s/l)
    ψ'(θ)  = −s'/S = −r cosθ / S
    ψ''(θ) = −s''/S + s' S'/S² = r sinθ / S − s s'² / S³.

For the slider-driven inversion (coordinate = slider displacement x) the crank angle
is the inverse function φ(x) of x(θ): dφ/dx = 1/x'(φ), d²φ/dx² = −x''(φ)/x'(φ)³.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

import toggledyn as td

R, L, E = 0.04, 0.12, 0.015  # crank, rod, guide offset (m); r < l − |e|: crank rotates fully
THETA_DRAWN = 0.3  # rad


@dataclass(frozen=True)
class ClosedForm:
    x: float
    xp: float
    xpp: float
    psi: float
    psip: float
    psipp: float


def closed_form(theta: float, r: float = R, l: float = L, e: float = E) -> ClosedForm:
    """The analytic slider position, rod angle and their θ-derivatives (see module doc)."""
    st, ct = math.sin(theta), math.cos(theta)
    s = r * st - e
    sp = r * ct
    spp = -r * st
    S = math.sqrt(l * l - s * s)
    x = r * ct + S
    xp = -r * st - sp * s / S
    xpp = -r * ct - (sp * sp + s * spp) / S - s * s * sp * sp / S**3
    psi = math.asin((e - r * st) / l)
    psip = -sp / S
    psipp = -spp / S - s * sp * sp / S**3
    return ClosedForm(x, xp, xpp, psi, psip, psipp)


def offset_slider_crank(coordinate: str = "O", theta0: float = THETA_DRAWN,
                        forces: tuple[td.Torque, ...] = ()) -> td.Mechanism:
    """The offset slider-crank built with the Python API, drawn at crank angle 0.3 rad."""
    cf = closed_form(THETA_DRAWN)
    bx, by = R * math.cos(THETA_DRAWN), R * math.sin(THETA_DRAWN)
    return td.Mechanism(
        name="offset-slider-crank",
        bodies=(
            td.Body("crank", mass=0.10, inertia=2.0e-5, cg=(R / 2, 0.0),
                    points={"O": (0.0, 0.0), "B": (R, 0.0)}, pose=(0.0, 0.0, THETA_DRAWN)),
            td.Body("rod", mass=0.20, inertia=3.0e-4, cg=(L / 2, 0.0),
                    points={"B": (0.0, 0.0), "C": (L, 0.0)}, pose=(bx, by, cf.psi)),
            td.Body("slider", mass=0.30, inertia=1.0e-5, points={"C": (0.0, 0.0)},
                    pose=(cf.x, E, 0.0)),
        ),
        joints=(
            td.Revolute("O", "ground.O", "crank.O"),
            td.Revolute("B", "crank.B", "rod.B"),
            td.Revolute("C", "rod.C", "slider.C"),
            td.Prismatic("guide", "ground.G", "slider.C", axis=(1.0, 0.0)),
        ),
        ground={"O": (0.0, 0.0), "G": (0.0, E)},
        forces=forces,
        operations=(td.Operation("run", coordinate, theta0=theta0, t_end=0.05),),
    )


# q layout: free bodies in declaration order, [x_cg, y_cg, angle] each
CRANK_ANGLE, ROD_ANGLE, SLIDER_X, SLIDER_Y = 2, 5, 6, 7
THETAS = np.linspace(-3.0, 3.0, 50)  # crank angles (rad); one branch, full rotation


@pytest.fixture(scope="module")
def crank_driven() -> td.Dynamics:
    return td.Dynamics(offset_slider_crank())


def test_slider_position_closed_form(crank_driven: td.Dynamics) -> None:
    """Slider x(θ) = r cosθ + sqrt(l² − (r sinθ − e)²) and y = e at 50 crank angles in
    [−3, 3] rad.  Reference: closed form; tolerance 1e-12 m absolute (lengths ~0.1 m)."""
    err_x, err_y = [], []
    for th in THETAS:
        ks = crank_driven.path.state(float(th))
        cf = closed_form(float(th))
        err_x.append(abs(ks.q[SLIDER_X] - cf.x))
        err_y.append(abs(ks.q[SLIDER_Y] - E))
        assert ks.q[CRANK_ANGLE] == pytest.approx(th, abs=1e-12)
    print(f"\n[slider-crank] max |x - x_cf| = {max(err_x):.3e} m, "
          f"max |y - e| = {max(err_y):.3e} m")
    assert max(err_x) <= 1e-12
    assert max(err_y) <= 1e-12


def test_slider_velocity_and_acceleration_coefficients(crank_driven: td.Dynamics) -> None:
    """dx/dθ and d²x/dθ² of the slider (h and h' of its q entry) against the analytic
    derivatives x'(θ), x''(θ) written out in the module docstring.  Tolerances: 1e-12 m/rad
    and 1e-10 m/rad², absolute."""
    e1, e2 = [], []
    for th in THETAS:
        ks = crank_driven.path.state(float(th))
        cf = closed_form(float(th))
        e1.append(abs(ks.h[SLIDER_X] - cf.xp))
        e2.append(abs(ks.hp[SLIDER_X] - cf.xpp))
        # the slider neither moves vertically nor rotates
        assert abs(ks.h[SLIDER_Y]) < 1e-13
        assert abs(ks.h[SLIDER_Y + 1]) < 1e-13
    print(f"\n[slider-crank] max |dx/dθ err| = {max(e1):.3e} m/rad, "
          f"max |d²x/dθ² err| = {max(e2):.3e} m/rad²")
    assert max(e1) <= 1e-12
    assert max(e2) <= 1e-10


def test_rod_angle_closed_form(crank_driven: td.Dynamics) -> None:
    """Rod angle ψ = asin((e − r sinθ)/l) with ψ' = −r cosθ/S, ψ'' = r sinθ/S − s s'²/S³.
    Reference: closed form.  Tolerances: 1e-10 rad (Newton stops at a 1e-12 m loop
    residual, i.e. ~1e-11 rad of rod angle for l = 0.12 m), 1e-10 rad/rad, 1e-9 rad/rad²."""
    e0, e1, e2 = [], [], []
    for th in THETAS:
        ks = crank_driven.path.state(float(th))
        cf = closed_form(float(th))
        e0.append(abs(ks.q[ROD_ANGLE] - cf.psi))
        e1.append(abs(ks.h[ROD_ANGLE] - cf.psip))
        e2.append(abs(ks.hp[ROD_ANGLE] - cf.psipp))
    print(f"\n[slider-crank] rod angle max errors: ψ {max(e0):.3e}, ψ' {max(e1):.3e}, "
          f"ψ'' {max(e2):.3e}")
    assert max(e0) <= 1e-10
    assert max(e1) <= 1e-10
    assert max(e2) <= 1e-9


def test_slider_driven_inverse_coefficients() -> None:
    """Same linkage driven by the slider displacement (prismatic coordinate).  Reference:
    inverse-function rule on the closed form, dφ/dx = 1/x'(φ), d²φ/dx² = −x''/x'³, at 20
    crank angles φ in [0.25, 2.8] rad (between the two dead centres).  Tolerances: the
    crank-angle error times |x'(φ)| (the slider travel it corresponds to) ≤ 2e-12 m — the
    loop closure is solved to 1e-12 m and near a dead centre |x'| is small, so the angle
    error is amplified by 1/|x'|; dφ/dx 5e-9 relative; d²φ/dx² 2e-8 relative."""
    mech = offset_slider_crank("guide", theta0=closed_form(THETA_DRAWN).x)
    dyn = td.Dynamics(mech)
    worst = [0.0, 0.0, 0.0]
    for phi in np.linspace(0.25, 2.8, 20):
        cf = closed_form(float(phi))
        ks = dyn.path.state(cf.x)
        d1 = 1.0 / cf.xp
        d2 = -cf.xpp / cf.xp**3
        worst[0] = max(worst[0], abs(ks.q[CRANK_ANGLE] - phi) * abs(cf.xp))
        worst[1] = max(worst[1], abs(ks.h[CRANK_ANGLE] - d1) / abs(d1))
        worst[2] = max(worst[2], abs(ks.hp[CRANK_ANGLE] - d2) / abs(d2))
        assert ks.h[SLIDER_X] == pytest.approx(1.0, abs=1e-12)
        assert ks.hp[SLIDER_X] == pytest.approx(0.0, abs=1e-9)
    print(f"\n[slider-driven] max errors: |Δφ·x'| {worst[0]:.3e} m, dφ/dx {worst[1]:.3e} rel, "
          f"d²φ/dx² {worst[2]:.3e} rel")
    assert worst[0] <= 2e-12
    assert worst[1] <= 5e-9
    assert worst[2] <= 2e-8


def test_slider_velocity_in_time() -> None:
    """A motor torque spins the crank (RK4, dt = 0.1 ms, 50 ms).  At every sample the
    channel body.slider.vx must equal x'(θ)·ω with the closed-form x'(θ) evaluated at the
    sampled θ, ω.  Also body.slider.x = x(θ).  Tolerances: 1e-10 m/s + 1e-9 relative;
    5e-12 m for x (over 500 samples the Newton stopping residual of 1e-12 m shows up as
    position errors slightly above 1e-12 m)."""
    mech = offset_slider_crank(forces=(td.Torque("motor", "crank", 0.5),))
    res = td.simulate(mech, integrator=td.RK4(dt=1e-4))
    assert res.status == "t_end"
    assert res.theta[-1] - res.theta[0] > 1.0  # the crank really turned
    vx = res["body.slider.vx"]
    x = res["body.slider.x"]
    ref_v = np.array([closed_form(float(th)).xp * om for th, om in
                      zip(res.theta, res.omega, strict=True)])
    ref_x = np.array([closed_form(float(th)).x for th in res.theta])
    err_v = float(np.max(np.abs(vx - ref_v)))
    print(f"\n[slider-crank] max |vx - x'(θ)ω| = {err_v:.3e} m/s "
          f"(max |vx| = {np.max(np.abs(vx)):.3g} m/s)")
    np.testing.assert_allclose(vx, ref_v, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(x, ref_x, rtol=0, atol=5e-12)
