"""Kinematic coefficients and generalized quantities against central finite differences.

For every model and a seeded random sample of coordinates θ in its working range:

* h = dq/dθ and h' = d²q/dθ² against central differences of q(θ) and h(θ);
* C(θ) = ½ dI/dθ (the identity behind eq. 3) against a central difference of I;
* M(θ) = −dV/dθ for conservative models (V = potential of springs, loads, gravity);
* I(θ) > 0.

The differences are the fourth-order central stencil
f' ≈ [f(θ−2ε) − 8 f(θ−ε) + 8 f(θ+ε) − f(θ+2ε)] / 12ε with ε = 1e-3 rad (1e-5 m for a
prismatic coordinate, the mechanism being ~0.1 m): truncation ~ε⁴/30·|f⁽⁵⁾| ≈ 1e-13 and
round-off ~1e-12 m (the loop-closure tolerance) / ε ≈ 1e-9 are both far below the
relative tolerance 1e-7 used throughout.  (A plain 2-point difference with ε = 1e-5 has a
round-off floor of ~5e-8 from the 1e-12 m Newton tolerance, too close to 1e-7.)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import toggledyn as td

RTOL = 1e-7
N_SAMPLES = 12


def central(f: Callable[[float], Any], x: float, eps: float) -> Any:
    """Fourth-order central difference of ``f`` (scalar- or array-valued) at ``x``."""
    return (f(x - 2 * eps) - 8 * f(x - eps) + 8 * f(x + eps) - f(x + 2 * eps)) / (12 * eps)


def inverted_slider_crank(coordinate: str = "O") -> td.Mechanism:
    """Crank OB (r = 30 mm) drives a block B that slides along a rocker pivoted at D:
    the prismatic guide is on a *moving* body.  Conservative: a spring and gravity."""
    r, d, thd = 0.03, 0.08, 0.7
    bx, by = r * math.cos(thd), r * math.sin(thd)
    psi = math.pi - math.atan2(by, d - bx)
    s = math.hypot(bx - d, by)
    return td.Mechanism(
        name="inverted-slider-crank",
        bodies=(
            td.Body("crank", 0.05, 5e-6, cg=(r / 2, 0.0), points={"O": (0, 0), "B": (r, 0)},
                    pose=(0.0, 0.0, thd)),
            td.Body("block", 0.02, 1e-6, points={"B": (0, 0)}, pose=(bx, by, psi)),
            td.Body("rocker", 0.08, 4e-5, cg=(0.05, 0.0), points={"D": (0, 0)},
                    pose=(d, 0.0, psi)),
        ),
        joints=(
            td.Revolute("O", "ground.O", "crank.O"),
            td.Revolute("B", "crank.B", "block.B"),
            td.Revolute("D", "ground.D", "rocker.D"),
            td.Prismatic("slide", "rocker.D", "block.B", axis=(1.0, 0.0)),
        ),
        ground={"O": (0.0, 0.0), "D": (d, 0.0), "S": (0.0, 0.05)},
        forces=(td.Spring("sp", "ground.S", "block.B", stiffness=300.0, free_length=0.02),),
        gravity=(0.0, -9.81),
        operations=(td.Operation("run", coordinate, theta0=thd if coordinate == "O" else s),),
    )


def all_elements_fourbar(load_example_dict: Callable[[str], dict[str, Any]]) -> td.Mechanism:
    """The four-bar example with every conservative element type added: a tension spring
    (the example's), a 'both' spring with a force table and a preload, a compression
    spring with a gap, a preloaded torsion spring, a point force, a torque with a
    reaction body, and gravity."""
    d = load_example_dict("fourbar-toggle")
    d["springs"]["table"] = {"a": "ground.D", "b": "coupler.B", "mode": "both",
                             "table": [["-60 mm", "-150 N"], ["-30 mm", "-50 N"],
                                       ["-10 mm", "-5 N"], ["0 mm", "0 N"],
                                       ["20 mm", "40 N"]],
                             "preload": "5 N"}
    d["springs"]["stop"] = {"a": "ground.A", "b": "rocker.C", "stiffness": "2 kN/m",
                            "free_length": "110 mm", "mode": "compression", "gap": "3 mm"}
    d["torsion_springs"] = {"rock": {"joint": "D", "stiffness": "0.3 N*m/rad",
                                     "preload": "0.1 N*m"}}
    d["loads"] = {"push": {"type": "force", "point": "rocker.C", "fx": "2 N", "fy": "-1 N"},
                  "twist": {"type": "torque", "body": "coupler", "torque": "0.05 N*m",
                            "reaction": "crank"}}
    return td.model_from_dict(d)


def _cases(load_example_dict: Callable[[str], dict[str, Any]]
           ) -> dict[str, tuple[td.Mechanism, float, float, float]]:
    """name -> (mechanism, θ_lo, θ_hi, finite-difference step)."""
    return {
        "fourbar-toggle": (td.load_model("fourbar-toggle"), math.radians(-10),
                           math.radians(130), 1e-3),
        "slider-crank-toggle": (td.load_model("slider-crank-toggle"), math.radians(-25),
                                math.radians(65), 1e-3),
        "inverted-slider-crank": (inverted_slider_crank(), -3.0, 3.0, 1e-3),
        "inverted-slider-crank-prismatic": (inverted_slider_crank("slide"), 0.055, 0.105, 1e-5),
        "fourbar-all-elements": (all_elements_fourbar(load_example_dict), math.radians(-10),
                                 math.radians(130), 1e-3),
    }


CASE_NAMES = ("fourbar-toggle", "slider-crank-toggle", "inverted-slider-crank",
              "inverted-slider-crank-prismatic", "fourbar-all-elements")


@pytest.fixture(params=CASE_NAMES)
def case(request: pytest.FixtureRequest, load_example_dict: Callable[[str], dict[str, Any]]
         ) -> tuple[str, td.Dynamics, np.ndarray, float]:
    mech, lo, hi, eps = _cases(load_example_dict)[request.param]
    rng = np.random.default_rng(1000 + CASE_NAMES.index(request.param))
    thetas = rng.uniform(lo, hi, N_SAMPLES)
    return request.param, td.Dynamics(mech), thetas, eps


def test_h_and_hp_match_finite_differences(case: tuple[str, td.Dynamics, np.ndarray, float]
                                           ) -> None:
    """h ≈ dq/dθ and h' ≈ dh/dθ.  Reference: fourth-order central differences of the
    solved configurations q(θ) and of h(θ); tolerance 1e-7 relative to max|h| (max|h'|)."""
    name, dyn, thetas, eps = case
    worst_h = worst_hp = 0.0
    for th in thetas:
        ks = dyn.path.state(float(th))
        fd_h = central(lambda t: dyn.path.state(t).q, float(th), eps)
        fd_hp = central(lambda t: dyn.path.state(t).h, float(th), eps)
        worst_h = max(worst_h, float(np.max(np.abs(ks.h - fd_h)) / np.max(np.abs(ks.h))))
        worst_hp = max(worst_hp, float(np.max(np.abs(ks.hp - fd_hp)) / np.max(np.abs(ks.hp))))
    print(f"\n[{name}] FD rel err: h {worst_h:.2e}, h' {worst_hp:.2e}")
    assert worst_h < RTOL
    assert worst_hp < RTOL


def test_C_is_half_dI_dtheta(case: tuple[str, td.Dynamics, np.ndarray, float]) -> None:
    """C(θ) = ½ dI/dθ.  Reference: fourth-order central difference of I(θ); tolerance
    1e-7 relative to |C| + |I|/ℓ (ℓ = 1 rad for a revolute coordinate, 0.1 m — the
    mechanism size — for a prismatic one)."""
    name, dyn, thetas, eps = case
    ell = 1.0 if dyn.system.drive_kind == "revolute" else 0.1
    worst = 0.0
    for th in thetas:
        th = float(th)
        I, C = dyn.I(th), dyn.C(th)
        half_dI = 0.5 * central(dyn.I, th, eps)
        worst = max(worst, abs(C - half_dI) / (abs(C) + abs(I) / ell))
    print(f"\n[{name}] |C - dI/2| rel = {worst:.2e}")
    assert worst < RTOL


def test_M_is_minus_dV_dtheta(case: tuple[str, td.Dynamics, np.ndarray, float]) -> None:
    """For conservative models (springs, constant loads, gravity; no dampers) the virtual
    work M(θ) = h·Q equals −dV/dθ.  Reference: fourth-order central difference of the
    potential V(θ); tolerance 1e-7 relative to |M| + max|M| over the sample.  The seeded
    samples include engaged and slack one-sided springs and several table segments, but
    no stencil straddles a kink of a force law (that would spoil the difference)."""
    name, dyn, thetas, eps = case

    def V(t: float) -> float:
        return dyn.at(t).forces.potential

    Ms = [dyn.M(float(th)) for th in thetas]
    scale = max(abs(m) for m in Ms)
    assert scale > 0
    worst = 0.0
    for th, M in zip(thetas, Ms, strict=True):
        dV = central(V, float(th), eps)
        worst = max(worst, abs(M + dV) / (abs(M) + scale))
    print(f"\n[{name}] |M + dV/dθ| rel = {worst:.2e}")
    assert worst < RTOL


def test_inertia_positive(case: tuple[str, td.Dynamics, np.ndarray, float]) -> None:
    """I(θ) > 0 on the sample and on a 40-point grid of the range (theory: I = hᵀ·diag·h
    with positive masses and a non-zero h)."""
    _, dyn, thetas, _ = case
    grid = np.linspace(float(np.min(thetas)), float(np.max(thetas)), 40)
    values = dyn.grid(grid)["I"]
    assert np.all(values > 0)
    assert all(dyn.I(float(t)) > 0 for t in thetas)


def test_inertia_equals_mass_weighted_sum_of_squares(
        case: tuple[str, td.Dynamics, np.ndarray, float]) -> None:
    """I = Σ mᵢ(h_xᵢ² + h_yᵢ²) + Jᵢ h_φᵢ² (eq. 2), recomputed here from the bodies' masses
    and inertias as declared in the model; tolerance 1e-13 relative."""
    _, dyn, thetas, _ = case
    masses = [(b.mass, b.inertia) for b in dyn.mech.bodies if b.name not in dyn.op.locked]
    for th in thetas:
        ks = dyn.path.state(float(th))
        hb = ks.h.reshape(-1, 3)
        ref = sum(m * (hx * hx + hy * hy) + J * hf * hf
                  for (m, J), (hx, hy, hf) in zip(masses, hb, strict=True))
        assert dyn.I(float(th)) == pytest.approx(ref, rel=1e-13)


def test_state_does_not_depend_on_query_order() -> None:
    """The path answers state(θ) from deterministic anchors, so asking for the same θ
    values in opposite orders gives identical configurations (documented in path.py).
    Reference: a fresh Dynamics queried in the reverse order; tolerance 1e-14."""
    mech = td.load_model("fourbar-toggle")
    thetas = np.linspace(-1.0, 3.0, 15)
    a = td.Dynamics(mech)
    b = td.Dynamics(mech)
    qa = {float(t): a.path.state(float(t)).q for t in thetas}
    qb = {float(t): b.path.state(float(t)).q for t in thetas[::-1]}
    for t in qa:
        np.testing.assert_allclose(qa[t], qb[t], rtol=0, atol=1e-14)


def test_preloads_resolve_to_the_given_force(
        load_example_dict: Callable[[str], dict[str, Any]]) -> None:
    """At the start of the first operation a spring given by its preload carries exactly
    that force: the table spring 5 N tension, the torsion spring 0.1 N·m (positive =
    tending to increase φ_rel).  Reference: the values in the model; tolerance 1e-12."""
    mech = all_elements_fourbar(load_example_dict)
    dyn = td.Dynamics(mech)
    el = dyn.at(mech.operation().theta0).forces.elements
    assert el["table"].force == pytest.approx(5.0, rel=1e-12)
    assert el["rock"].force == pytest.approx(0.1, rel=1e-12)
    # the compression spring (k = 2 kN/m, free length 110 mm, gap 3 mm) pushes with
    # k·(L0 − gap − L) when shorter than L0 − gap (tension negative)
    L = el["stop"].length
    assert L < 0.107
    assert el["stop"].force == pytest.approx(-2000.0 * (0.110 - 0.003 - L), rel=1e-12)
