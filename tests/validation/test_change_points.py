"""Through the change points of a four-bar (issue 12, part 2).

A four-bar of Grashof equality (a + b = c + d) has change points: all four joints in
line, where two assembly branches meet and the constraint Jacobian loses rank.  Driven
through one, the linkage goes on along the branch that keeps its velocities continuous;
the engine must do the same (never jump to the other branch, never create energy) and
report each crossing as an event ``change_point``.

Reference (numpy/scipy only, nothing from toggledyn): Lagrange's equation in the crank
angle θ, conservative, solved by quadrature of the energy integral
t(θ) = ∫ dθ / θ'(θ), θ'(θ) = √(2 (E − V(θ)) / I(θ)).  The velocity-continuous branch
is written in a closed form that is smooth through the change points: with
D = O₄ − A, e = |D| and g the angle between AB and AO₄ (cos g from the law of cosines),

* general change point (c − b = a − d, one change point per crank turn, at θ ≡ 0):
  sin(g/2) = sin(θ/2) √(a d (b + c − e) / ((e + d − a) b e));
* parallelogram (a = c, b = d, two per turn, at θ ≡ 0 and π):
  sin(g/2) = a d sin θ / √(b e (e + d − a)(e + d + a)),

both from sin²(g/2) = (c − b + e)(c + b − e) / (4 b e) with the factors that vanish at
the change points written as squares of sines; then ψ = atan2(D) + g for the coupler,
B = A + b e_ψ, and the velocity coefficients by the complex-step derivative (exact to
rounding, no subtraction).  A simulated sample (t, θ) is judged by the angle error
θ'(θ) · (t(θ) − t).  Expected: θ within 1e-8 rad, energy books closed to 1e-9, one
change-point event per crossing at the crossing's crank angle, and no run longer than
1 s (a benchmark figure, printed by ``benchmarks/change_points.py``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from scipy.integrate import quad

import toggledyn as td

MASSES = (0.004, 0.006, 0.005)
INERTIAS = (4e-8, 6e-7, 2.6e-7)
SPRING_K, SPRING_L0, SPRING_W = 50.0, 0.01, (0.0, -0.02)


@dataclass
class ChangePointFourBar:
    """Crank O₂A (a) about the origin, coupler AB (b), rocker O₄B (c) about (d, 0); CGs
    at the links' midpoints; a spring from W to the coupler's midpoint.  Lengths m."""

    a: float
    b: float
    c: float
    d: float

    @property
    def parallelogram(self) -> bool:
        return self.a == self.c and self.b == self.d

    def _half_g_sine(self, th: Any, e: Any) -> Any:
        a, b, c, d = self.a, self.b, self.c, self.d
        if self.parallelogram:
            return a * d * np.sin(th) / np.sqrt(b * e * (e + d - a) * (e + d + a))
        return np.sin(0.5 * th) * np.sqrt(a * d * (b + c - e) / ((e + d - a) * b * e))

    def _psi_parts(self, th: Any) -> tuple[Any, Any, Any]:
        A = self.a * np.array([np.cos(th), np.sin(th)])
        D = np.array([self.d, 0.0]) - A
        e = np.sqrt(D[0] * D[0] + D[1] * D[1])
        return A, D, 2.0 * np.arcsin(self._half_g_sine(th, e))

    def pose(self, th: float) -> tuple[np.ndarray, float, np.ndarray, float]:
        """Crank tip A, coupler angle ψ, coupler tip B and rocker angle φ at θ."""
        A, D, g = self._psi_parts(th)
        psi = math.atan2(D[1], D[0]) + float(g)
        B = A + self.b * np.array([math.cos(psi), math.sin(psi)])
        return A, psi, B, math.atan2(B[1], B[0] - self.d)

    def velocities(self, th: float) -> tuple[list[np.ndarray], list[float], np.ndarray]:
        """CG velocity coefficients (crank, coupler, rocker), their angular ones and the
        coupler midpoint's position."""
        hstep = 1e-30
        A, D, _ = self._psi_parts(th)
        A1 = self.a * np.array([-math.sin(th), math.cos(th)])
        g1 = float(np.imag(self._psi_parts(complex(th, hstep))[2])) / hstep
        e2 = float(D @ D)
        _, psi, B, phi = self.pose(th)
        # D' = −A'; d atan2(D)/dθ = (D_x D'_y − D_y D'_x) / e²
        psi1 = (D[0] * -A1[1] - D[1] * -A1[0]) / e2 + g1
        u1 = np.array([-math.sin(psi), math.cos(psi)])
        B1 = A1 + self.b * psi1 * u1
        R = B - np.array([self.d, 0.0])
        phi1 = (R[0] * B1[1] - R[1] * B1[0]) / (self.c * self.c)
        G2 = A + 0.5 * self.b * np.array([math.cos(psi), math.sin(psi)])
        return [0.5 * A1, A1 + 0.5 * self.b * psi1 * u1, 0.5 * B1], [1.0, psi1, phi1], G2

    def inertia(self, th: float) -> float:
        """Generalized inertia I(θ), kg·m²."""
        vs, ws, _ = self.velocities(th)
        return sum(m * float(v @ v) + J * w * w
                   for v, w, m, J in zip(vs, ws, MASSES, INERTIAS, strict=True))

    def potential(self, th: float) -> float:
        """Spring energy V(θ), J."""
        G2 = self.velocities(th)[2]
        L = math.hypot(G2[0] - SPRING_W[0], G2[1] - SPRING_W[1])
        return 0.5 * SPRING_K * (L - SPRING_L0) ** 2

    def model(self, theta0_deg: float, omega0: float, t_end: float,
              coordinate: str = "O2") -> dict[str, Any]:
        """The four-bar as a toggledyn model dict drawn at crank angle θ₀."""
        th = math.radians(theta0_deg)
        A, psi, _, phi = self.pose(th)
        (m1, m2, m3), (J1, J2, J3) = MASSES, INERTIAS
        theta0 = {"O2": th, "O4": phi}[coordinate]
        return {
            "schema_version": 1, "name": "change-point-four-bar",
            "ground": {"O2": [0.0, 0.0], "O4": [self.d, 0.0], "W": list(SPRING_W)},
            "bodies": {
                "crank": {"mass": m1, "inertia": J1, "cg": [0.5 * self.a, 0.0],
                          "points": {"O": [0.0, 0.0], "A": [self.a, 0.0]},
                          "pose": [0.0, 0.0, th]},
                "coupler": {"mass": m2, "inertia": J2, "cg": [0.5 * self.b, 0.0],
                            "points": {"A": [0.0, 0.0], "B": [self.b, 0.0],
                                       "M": [0.5 * self.b, 0.0]},
                            "pose": [float(A[0]), float(A[1]), psi]},
                "rocker": {"mass": m3, "inertia": J3, "cg": [0.5 * self.c, 0.0],
                           "points": {"O": [0.0, 0.0], "B": [self.c, 0.0]},
                           "pose": [self.d, 0.0, phi]}},
            "joints": {
                "O2": {"type": "revolute", "a": "ground.O2", "b": "crank.O"},
                "A": {"type": "revolute", "a": "crank.A", "b": "coupler.A"},
                "B": {"type": "revolute", "a": "coupler.B", "b": "rocker.B"},
                "O4": {"type": "revolute", "a": "ground.O4", "b": "rocker.O"}},
            "springs": {"pull": {"a": "ground.W", "b": "coupler.M", "stiffness": SPRING_K,
                                 "free_length": SPRING_L0}},
            "operations": [{"name": "run", "coordinate": coordinate, "theta0": theta0,
                            "omega0": omega0, "t_end": t_end}],
        }


class Quadrature:
    """The conservative motion from crank angle θ₀ at crank rate ω₀ > 0 (turning
    monotonically): t(θ) by quadrature of 1/θ'(θ)."""

    def __init__(self, link: ChangePointFourBar, th0: float, w0: float) -> None:
        self.link, self.th0 = link, th0
        self.E = 0.5 * link.inertia(th0) * w0 * w0 + link.potential(th0)

    def omega(self, th: float) -> float:
        left = self.E - self.link.potential(th)
        assert left > 0, "the reference motion must turn the crank monotonically"
        return math.sqrt(2.0 * left / self.link.inertia(th))

    def errors(self, t: np.ndarray, th: np.ndarray) -> np.ndarray:
        """Angle errors θ'(θ)(t(θ) − t) of simulated samples (θ increasing)."""
        assert np.all(np.diff(th) > 0)
        f = lambda u: 1.0 / self.omega(u)  # noqa: E731
        out, t_ref, prev = [], 0.0, self.th0
        for tk, thk in zip(t, th, strict=True):
            # pieces between multiples of π: the change points are quadrature knots
            knots = [prev, *np.arange(math.floor(prev / math.pi) + 1, math.ceil(thk / math.pi))
                     * math.pi, thk]
            t_ref += sum(quad(f, x0, x1, epsabs=0.0, epsrel=2e-14, limit=200)[0]
                         for x0, x1 in itertools.pairwise(knots) if x1 > x0)
            out.append(self.omega(thk) * (t_ref - tk))
            prev = thk
        return np.array(out)


PARALLELOGRAM = ChangePointFourBar(a=0.01, b=0.03, c=0.01, d=0.03)
GENERAL = ChangePointFourBar(a=0.01, b=0.035, c=0.015, d=0.03)


def test_the_reference_is_the_closed_loop_and_regular_at_the_change_point() -> None:
    """The reference's own checks: its B closes the loop (|O₄B| = c), its branch
    formula passes the change point smoothly (the coupler angle's slope is continuous
    there), and the parallelogram's coupler keeps its angle."""
    for link in (PARALLELOGRAM, GENERAL):
        for th in np.linspace(-1.0, 7.0, 37):
            _, _, B, _ = link.pose(float(th))
            assert abs(math.hypot(B[0] - link.d, B[1]) - link.c) < 1e-15
        for tc in ((0.0, math.pi) if link.parallelogram else (0.0, 2 * math.pi)):
            w = [link.velocities(tc + s)[1][1] for s in (-1e-6, 1e-6)]
            assert abs(w[1] - w[0]) < 1e-4
    for th in np.linspace(-1.0, 7.0, 37):
        assert abs(math.remainder(PARALLELOGRAM.pose(float(th))[1], 2 * math.pi)) < 1e-14


@pytest.mark.parametrize(("link", "th0_deg", "t_end", "n_cp"),
                         [(PARALLELOGRAM, 30.0, 0.05, 4), (GENERAL, 150.0, 0.06, 2)],
                         ids=["parallelogram", "general"])
def test_driven_through_change_points_on_the_velocity_continuous_branch(
        link: ChangePointFourBar, th0_deg: float, t_end: float, n_cp: int) -> None:
    th0, w0 = math.radians(th0_deg), 300.0
    mech = td.model_from_dict(link.model(th0_deg, w0, t_end))
    res = td.simulate(mech, rtol=1e-12, atol=1e-14, friction="off", stops=(),
                      t_out=np.linspace(0.0, t_end, 41))
    assert res.status == "t_end"
    ref = Quadrature(link, th0, w0)
    # more than two crank turns: every change point crossed at least twice
    assert res.theta[-1] - th0 > 4 * math.pi
    err = ref.errors(res.t[1:], res.theta[1:])
    assert float(np.max(np.abs(err))) < 1e-8
    assert res.closure_residual_rel < 1e-9
    # the branch: the coupler angle and the rocker angle are the reference's
    psi = np.array([link.pose(float(x))[1] for x in res.theta])
    np.testing.assert_allclose(res.channels["body.coupler.angle"], psi, rtol=0, atol=1e-9)
    # an event per crossing, at the change point's crank angle (multiples of π / 2π)
    cps = [e for e in res.events if e.kind == "change_point"]
    period = math.pi if link.parallelogram else 2 * math.pi
    expected = [k * period for k in range(math.ceil(th0 / period),
                                          math.floor(res.theta[-1] / period) + 1)]
    assert len(cps) == len(expected) >= n_cp
    for e, tc in zip(cps, expected, strict=True):
        assert abs(e.theta - tc) < 1e-9
        assert set(e.data["joints"]) == {"O2", "A", "B", "O4"}
        assert e.omega > 0
    assert res.settings["change_points"] == len(cps)
