"""Joint reactions and drive torque of a statically loaded slider-crank, by hand.

Mechanism (SI, built with the Python API)::

    ground pivot O at the origin; crank OB of length r at angle θ;
    connecting rod BC of length l; slider C on a horizontal ground guide through O
    (zero offset); a horizontal load −P (along −x, i.e. P > 0 pushes the slider back
    towards O and puts the rod in compression) on the slider.

Geometry.  B = r(cos θ, sin θ).  The rod angle β below the horizontal satisfies
sin β = r sin θ / l, the unit vector from B to C is u = (cos β, −sin β) and
C = (r cos θ + l cos β, 0).  The rod's body angle is −β.

Statics without gravity (θ' = θ'' = 0, so no inertia forces).

* The rod carries no load between its pins: it is a two-force member and the force
  on the slider from the rod is F·u, compression F > 0.
* Slider, x:  F cos β − P = 0            →  F = P / cos β.
* Slider, y:  −F sin β + N = 0           →  N = P tan β  (guide normal force on the
  slider, along the guide normal n = perp(axis) = +y).
* Slider, moment about C: when the load acts at a slider point D = C + (0, h), the
  guide carries the moment:  M_g + (0, h) × (−P, 0) = 0  →  M_g = −h P.
* Force on the rod from the crank at B: +F u = (P, −P tan β) (compression).
* Crank: the rod pushes it with −F u at B; the ground pivot reaction on the crank is
  R_O = +F u = (P, −P tan β).
* Crank moment about O:  τ + B × (−F u) = 0, with B × u = −r sin(θ + β), so

      τ = −F r sin(θ + β) = −P r sin(θ + β) / cos β.

  Sign convention (toggledyn's): τ is the torque the drive applies to the crank,
  counter-clockwise positive, i.e. the torque needed in the direction of +θ.  For a
  compressive load (P > 0) and 0 < θ < π the drive must hold the crank clockwise, so
  τ < 0; the brief's magnitude P r sin(θ+β)/cos β is recovered for a tensile load.
  Virtual work gives the same: the load's generalized moment is M = (−P)·dx_C/dθ
  with dx_C/dθ = −r sin θ − r cos θ tan β = −r sin(θ+β)/cos β, and τ = −M = P dx_C/dθ.

toggledyn's joint multipliers: revolute → force on body b from body a (global x, y);
prismatic → (normal force on the slider along the guide normal, moment on the slider).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

import toggledyn as td
from toggledyn.dynamics.inverse import inverse_dynamics, quasi_static_torque

R_CRANK = 0.04  # m
L_ROD = 0.10  # m
H_LOAD = 0.02  # m, height of the slider's load point D above the guide line
RTOL = 1e-9

THETAS_DEG = (20.0, 50.0, 80.0, 110.0, 140.0, -35.0, -100.0)


@dataclass(frozen=True)
class Masses:
    crank: float = 1e-6
    rod: float = 1e-6
    slider: float = 1e-6
    crank_cg: tuple[float, float] = (R_CRANK / 2, 0.0)
    rod_cg: tuple[float, float] = (L_ROD / 2, 0.0)


def beta_of(theta: float) -> float:
    return math.asin(R_CRANK * math.sin(theta) / L_ROD)


def slider_crank(theta0: float, P: float, *, load_height: float = 0.0,
                 masses: Masses | None = None, g: float = 0.0,
                 mu_o: float = 0.0, r_o: float = 0.0, mu_guide: float = 0.0,
                 guide_length: float = 0.0) -> td.Mechanism:
    """The slider-crank drawn at crank angle θ0 with load −P on the slider at height
    ``load_height`` above the guide; optional gravity (0, −g) and friction at the ground
    pivot O (μ, pin radius) and at the guide (μ, bearing length)."""
    ms = masses or Masses()
    b = beta_of(theta0)
    Bx, By = R_CRANK * math.cos(theta0), R_CRANK * math.sin(theta0)
    xC = Bx + L_ROD * math.cos(b)
    bodies = (
        td.Body("crank", ms.crank, 1e-7, ms.crank_cg, {"O": (0.0, 0.0), "B": (R_CRANK, 0.0)},
                (0.0, 0.0, theta0)),
        td.Body("rod", ms.rod, 1e-7, ms.rod_cg, {"B": (0.0, 0.0), "C": (L_ROD, 0.0)},
                (Bx, By, -b)),
        td.Body("slider", ms.slider, 1e-7, (0.0, 0.0),
                {"C": (0.0, 0.0), "D": (0.0, load_height)}, (xC, 0.0, 0.0)),
    )
    joints = (
        td.Revolute("O", "ground.O", "crank.O", pin_radius=r_o, mu=mu_o),
        td.Revolute("B", "crank.B", "rod.B"),
        td.Revolute("C", "rod.C", "slider.C"),
        td.Prismatic("guide", "ground.G", "slider.C", axis=(1.0, 0.0), mu=mu_guide,
                     length=guide_length),
    )
    return td.Mechanism(
        "hand-slider-crank", bodies, joints, {"O": (0.0, 0.0), "G": (0.0, 0.0)},
        forces=(td.Force("load", "slider.D", fx=-P, fy=0.0),),
        operations=(td.Operation("hold", "O", theta0, t_end=0.01),),
        gravity=(0.0, -g))


def hand_two_force(theta: float, P: float, h: float) -> dict[str, np.ndarray | float]:
    """Reactions and drive torque of the gravity-free slider-crank (module docstring)."""
    b = beta_of(theta)
    f = np.array([P, -P * math.tan(b)])
    return {"O": f, "B": f, "C": f, "N": P * math.tan(b), "Mg": -h * P,
            "tau": -P * R_CRANK * math.sin(theta + b) / math.cos(b)}


def _at_rest(mech: td.Mechanism, thetas: np.ndarray, friction: str = "off"):  # type: ignore[no-untyped-def]
    dyn = td.Dynamics(mech)
    n = len(thetas)
    return inverse_dynamics(dyn, thetas, np.zeros(n), np.zeros(n), friction=friction,
                            direction=1.0)


def _rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


@pytest.mark.parametrize("P", [25.0, -40.0])
def test_gravity_free_reactions_match_two_force_member(P: float) -> None:
    """Reference: the hand statics of the module docstring (rod as a two-force member;
    F = P/cos β, N = P tan β, pin and pivot reactions (P, −P tan β), guide moment −hP,
    τ = −P r sin(θ+β)/cos β).  Tolerance 1e-9 relative, every component, at seven crank
    angles on both sides of the dead centres; P > 0 compression, P < 0 tension.

    The prismatic components are compared in magnitude here; their sign is checked
    separately in :func:`test_prismatic_reaction_is_the_force_on_the_slider`."""
    thetas = np.radians(THETAS_DEG)
    mech = slider_crank(thetas[0], P, load_height=H_LOAD)
    res = _at_rest(mech, thetas)
    for i, th in enumerate(thetas):
        ref = hand_two_force(float(th), P, H_LOAD)
        for j in ("O", "B", "C"):
            got = res.reactions[j][i]
            for k in (0, 1):
                assert _rel(got[k], ref[j][k]) <= RTOL, (j, k, math.degrees(th), got, ref[j])
        N, Mg = res.reactions["guide"][i]
        assert _rel(abs(N), abs(ref["N"])) <= RTOL, (math.degrees(th), N, ref["N"])
        assert _rel(abs(Mg), abs(ref["Mg"])) <= RTOL, (math.degrees(th), Mg, ref["Mg"])
        assert _rel(res.torque_virtual_work[i], ref["tau"]) <= RTOL
        assert _rel(res.torque_matrix[i], ref["tau"]) <= RTOL


def test_prismatic_reaction_is_the_force_on_the_slider() -> None:
    """Reference: slider statics (module docstring): the guide pushes the slider with
    N = P tan β along n = +y and holds it with the moment −hP.  θ = 50°, P = 25 N (the
    rod presses the slider down onto the guide, so the guide must push up); 1e-9 rel."""
    th = math.radians(50.0)
    P = 25.0
    res = _at_rest(slider_crank(th, P, load_height=H_LOAD), np.array([th]))
    ref = hand_two_force(th, P, H_LOAD)
    N, Mg = res.reactions["guide"][0]
    assert _rel(N, ref["N"]) <= RTOL, (N, ref["N"])
    assert _rel(Mg, ref["Mg"]) <= RTOL, (Mg, ref["Mg"])


def test_quasi_static_torque_matches_hand_formula() -> None:
    """Reference: τ(θ) = −P r sin(θ+β)/cos β (module docstring) on the evenly spaced
    angles quasi_static_torque uses (15° … 165°, 11 positions, and back down), by both the
    virtual-work and the matrix method; the reactions as in the two-force test.
    Tolerance 1e-9 relative."""
    P = 30.0
    lo, hi = math.radians(15.0), math.radians(165.0)
    dyn = td.Dynamics(slider_crank(lo, P))
    for a, b in ((lo, hi), (hi, lo)):
        res = quasi_static_torque(dyn, a, b, n=11, friction="off")
        for i, th in enumerate(np.linspace(a, b, 11)):
            ref = hand_two_force(float(th), P, 0.0)
            assert res.theta[i] == pytest.approx(th, abs=1e-15)
            assert _rel(res.torque_virtual_work[i], ref["tau"]) <= RTOL
            assert _rel(res.torque_matrix[i], ref["tau"]) <= RTOL
            assert _rel(res.reactions["O"][i][1], ref["O"][1]) <= RTOL


# ----------------------------------------------------------------- gravity at rest
MASSES = Masses(crank=0.15, rod=0.10, slider=0.30, crank_cg=(0.022, 0.004),
                rod_cg=(0.041, -0.003))
G = 9.80665


def hand_gravity(theta: float, P: float, ms: Masses, g: float) -> dict[str, np.ndarray | float]:
    """Newton–Euler statics of every body with weights (gravity (0, −g)), load −P at C.

    Unknowns: f_C force on the slider from the rod, N guide normal on the slider,
    f_B force on the rod from the crank, R_O force on the crank from ground, τ.
    Slider (its weight and the load act at C, so the guide carries no moment):
        x: f_Cx − P = 0,   y: f_Cy + N − m_s g = 0.
    Rod (f_B at B, −f_C at C, weight at its CG c₂), moments about B, d = C − B:
        d × (−f_C) + (c₂ − B) × (0, −m_r g) = 0
        →  f_Cy = (d_y P − (c₂x − B_x) m_r g) / d_x;
        forces: f_B = f_C + (0, m_r g).
    Crank: R_O = f_B + (0, m_c g);  moments about O:  τ − B × f_B − c₁x m_c g = 0
        →  τ = B × f_B + c₁x m_c g.
    """
    b = beta_of(theta)
    B = np.array([R_CRANK * math.cos(theta), R_CRANK * math.sin(theta)])
    d = np.array([L_ROD * math.cos(b), -L_ROD * math.sin(b)])
    c1 = np.array([ms.crank_cg[0] * math.cos(theta) - ms.crank_cg[1] * math.sin(theta),
                   ms.crank_cg[0] * math.sin(theta) + ms.crank_cg[1] * math.cos(theta)])
    a2, b2 = ms.rod_cg
    c2 = B + np.array([a2 * math.cos(b) + b2 * math.sin(b), -a2 * math.sin(b) + b2 * math.cos(b)])
    fC = np.array([P, (d[1] * P - (c2[0] - B[0]) * ms.rod * g) / d[0]])
    N = ms.slider * g - fC[1]
    fB = fC + np.array([0.0, ms.rod * g])
    RO = fB + np.array([0.0, ms.crank * g])
    tau = float(B[0] * fB[1] - B[1] * fB[0] + c1[0] * ms.crank * g)
    return {"C": fC, "B": fB, "O": RO, "N": N, "tau": tau}


def hand_virtual_work(theta: float, P: float, ms: Masses, g: float) -> float:
    """τ = −M = P dx_C/dθ + Σ mᵢ g dy_ciᵢ/dθ from the closed-form geometry:
    x_C = r cos θ + l cos β,  dx_C/dθ = −r sin θ − r cos θ tan β;
    crank CG (a₁, b₁) in its frame: y₁ = a₁ sin θ + b₁ cos θ;
    rod CG (a₂, b₂) in its frame (angle −β): y₂ = r sin θ − a₂ sin β + b₂ cos β with
    β' = r cos θ / (l cos β); the slider does not move vertically."""
    b = beta_of(theta)
    bp = R_CRANK * math.cos(theta) / (L_ROD * math.cos(b))
    dxC = -R_CRANK * math.sin(theta) - R_CRANK * math.cos(theta) * math.tan(b)
    a1, b1 = ms.crank_cg
    a2, b2 = ms.rod_cg
    dy1 = a1 * math.cos(theta) - b1 * math.sin(theta)
    dy2 = R_CRANK * math.cos(theta) - a2 * math.cos(b) * bp - b2 * math.sin(b) * bp
    return P * dxC + g * (ms.crank * dy1 + ms.rod * dy2)


@pytest.mark.parametrize("P", [0.0, 12.0])
def test_static_torque_with_gravity_matches_virtual_work_of_weights(P: float) -> None:
    """Reference: virtual work of the weights and the load, Σ m g dy_cg/dθ + P dx_C/dθ,
    from the closed-form slider-crank geometry (hand_virtual_work), cross-checked
    against the Newton–Euler hand statics.  CGs off the link lines.  Tolerance 1e-9
    relative at seven crank angles (none where the torque vanishes)."""
    thetas = np.radians(THETAS_DEG)
    res = _at_rest(slider_crank(thetas[0], P, masses=MASSES, g=G), thetas)
    for i, th in enumerate(thetas):
        ref = hand_virtual_work(float(th), P, MASSES, G)
        # the two hand derivations agree (a check of the test's own algebra)
        assert _rel(hand_gravity(float(th), P, MASSES, G)["tau"], ref) <= 1e-12
        assert _rel(res.torque_virtual_work[i], ref) <= RTOL, (math.degrees(th), ref)
        assert _rel(res.torque_matrix[i], ref) <= RTOL, (math.degrees(th), ref)


def test_reactions_with_gravity_match_newton_euler() -> None:
    """Reference: Newton–Euler statics of each body with weights (hand_gravity): slider
    pin, crank pin, ground pivot, guide normal (in magnitude).  P = 12 N; tolerance 1e-9
    relative on every component."""
    P = 12.0
    thetas = np.radians(THETAS_DEG)
    res = _at_rest(slider_crank(thetas[0], P, masses=MASSES, g=G), thetas)
    for i, th in enumerate(thetas):
        ref = hand_gravity(float(th), P, MASSES, G)
        for j in ("O", "B", "C"):
            got = res.reactions[j][i]
            for k in (0, 1):
                assert _rel(got[k], ref[j][k]) <= RTOL, (j, k, math.degrees(th), got, ref[j])
        assert _rel(abs(res.reactions["guide"][i][0]), abs(ref["N"])) <= RTOL


# ------------------------------------------------------- quasi-static with friction
def hand_friction_torque(theta: float, P: float, d: float, mu_o: float, r_o: float,
                         mu_g: float) -> float:
    """Quasi-static drive torque with Coulomb friction at the ground pivot O and at the
    guide only (pins B and C frictionless, gravity off, load −P at C), moving in the
    direction d = ±1 of θ.

    The rod stays a two-force member (no couple acts on it), so the force on the slider
    from the rod is F u.  The slider slides with velocity sign s = sign(d · dx_C/dθ)
    and the guide's friction on it is f = −s μ_g |N|, N = F sin β.  Slider x:
    F cos β − P + f = 0.  With t = |tan β| and F cos β > 0:  f = −s μ_g t (P − f)
    → f = −s μ_g t P / (1 − s μ_g t),  F = (P − f)/cos β.
    The friction couple at O on the crank is −d μ_O r_O |R_O| with R_O = F u, |R_O| = |F|;
    crank moments about O:  τ − F r sin(θ+β) − d μ_O r_O |F| = 0."""
    b = beta_of(theta)
    dxC = -R_CRANK * math.sin(theta + b) / math.cos(b)
    s = math.copysign(1.0, d * dxC)
    t = abs(math.tan(b))
    f = -s * mu_g * t * P / (1.0 - s * mu_g * t)
    F = (P - f) / math.cos(b)
    assert F * math.cos(b) > 0
    return -F * R_CRANK * math.sin(theta + b) + d * mu_o * r_o * abs(F)


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_quasi_static_torque_with_pivot_and_guide_friction(direction: float) -> None:
    """Reference: closed-form friction statics (hand_friction_torque): friction circle
    at the ground pivot (μ = 0.2, r = 6 mm) and Coulomb friction on the guide (μ = 0.25),
    solved for the self-consistent guide friction by hand.  θ from 20° to 160° (and
    back), P = 30 N; tolerance 1e-9 relative, both methods."""
    P = 30.0
    mu_o, r_o, mu_g = 0.2, 0.006, 0.25
    lo, hi = math.radians(20.0), math.radians(160.0)
    a, b = (lo, hi) if direction > 0 else (hi, lo)
    dyn = td.Dynamics(slider_crank(lo, P, mu_o=mu_o, r_o=r_o, mu_guide=mu_g))
    res = quasi_static_torque(dyn, a, b, n=9, friction="coupled")
    for i, th in enumerate(np.linspace(a, b, 9)):
        ref = hand_friction_torque(float(th), P, direction, mu_o, r_o, mu_g)
        assert _rel(res.torque_virtual_work[i], ref) <= RTOL, (math.degrees(th), ref)
        assert _rel(res.torque_matrix[i], ref) <= RTOL, (math.degrees(th), ref)


def hand_edge_load_torque(theta: float, P: float, d: float, mu: float, h: float,
                          L: float) -> float:
    """Quasi-static drive torque with Coulomb friction on a guide of bearing length L
    only (pins frictionless, gravity off), the load −P acting at the slider point D at
    height h above C.

    Slider (module docstring): the guide carries N = F sin β and the moment
    M_g = −h P (the friction force acts along the guide line through C: no moment about
    C).  Two edge loads at ±L/2 carry them: F₁,₂ = N/2 ∓ M_g/L, and
    |F₁| + |F₂| = max(|N|, 2|M_g|/L).  With c = 2hP/L, s = sign(d · dx_C/dθ) and
    t = |tan β| the guide friction on the slider is f = −s μ max((P − f) t, c):
    N-branch f = −s μ t P/(1 − s μ t) when (P − f) t ≥ c, else the moment branch
    f = −s μ c.  Then F = (P − f)/cos β and τ = −F r sin(θ + β)."""
    b = beta_of(theta)
    dxC = -R_CRANK * math.sin(theta + b) / math.cos(b)
    s = math.copysign(1.0, d * dxC)
    t = abs(math.tan(b))
    c = 2.0 * h * P / L
    f = -s * mu * t * P / (1.0 - s * mu * t)
    if (P - f) * t < c:
        f = -s * mu * c
        assert (P - f) * t <= c
    F = (P - f) / math.cos(b)
    return -F * R_CRANK * math.sin(theta + b)


@pytest.mark.parametrize(("h", "direction"),
                         [(0.02, 1.0), (0.02, -1.0), (0.006, -1.0), (0.006, 1.0)])
def test_quasi_static_torque_with_guide_edge_loads(h: float, direction: float) -> None:
    """Reference: closed-form edge-load friction of the guide (hand_edge_load_torque):
    bearing length 30 mm, μ = 0.2, load P = 30 N at height h above the guide line.
    h = 20 mm: the moment governs (2hP/L > |N|) everywhere; h = 6 mm: the governing term
    switches between |N| and 2|M|/L along θ ∈ [20°, 160°] (both branches are
    exercised, asserted).  Tolerance 1e-9 relative, both methods, 15 positions."""
    P, mu, L = 30.0, 0.2, 0.030
    lo, hi = math.radians(20.0), math.radians(160.0)
    a, b = (lo, hi) if direction > 0 else (hi, lo)
    dyn = td.Dynamics(slider_crank(lo, P, load_height=h, mu_guide=mu, guide_length=L))
    res = quasi_static_torque(dyn, a, b, n=15, friction="coupled")
    branches = set()
    moment_term = 2 * h * P / L
    for i, th in enumerate(np.linspace(a, b, 15)):
        ref = hand_edge_load_torque(float(th), P, direction, mu, h, L)
        normal = abs(res.reactions["guide"][i][0])
        branches.add(normal > moment_term)
        assert _rel(res.torque_virtual_work[i], ref) <= RTOL, (math.degrees(th), ref)
        assert _rel(res.torque_matrix[i], ref) <= RTOL, (math.degrees(th), ref)
        assert _rel(abs(res.reactions["guide"][i][1]), h * P) <= RTOL
    assert branches == ({False} if h > 0.01 else {False, True})
