"""Independent reduced-coordinate references for a slider-crank and a four-bar
(numpy/scipy only — nothing from toggledyn), and the model dicts of the same linkages.

Both linkages are described by the crank angle θ, regular everywhere on a crank that
turns fully: the slider's dead centres and the rocker's limit positions are ordinary
points of this coordinate.  The equation of motion is Lagrange's in θ,
I(θ) θ'' + ½ I'(θ) θ'² = −V'(θ), with I(θ) = Σ m |dG/dθ|² + J (dφ/dθ)² from a velocity
and an acceleration analysis of the loop written here, and V a linear spring.

The motion is conservative, so the reference is a quadrature, not an integration:
θ'(θ) = ±√(2 (E − V(θ)) / I(θ)) and t(θ) = ∫ dθ / θ'; from rest the substitution
θ = θ₀ + σ s² removes the starting singularity.  :meth:`Reference.time_at` evaluates t(θ)
to about 1e-14 relative with :func:`scipy.integrate.quad`, and a simulated sample
(t, θ) is judged by the angle error ``θ'(θ) · (t(θ) − t)`` — no root finding, no
integrator in the reference.

Used by ``tests/validation/test_singular_positions.py``, ``test_change_points.py``,
``tests/validation/test_small_mechanism_accuracy.py``, ``benchmarks/accuracy_small.py``
and ``benchmarks/limit_positions.py``.  Lengths m, masses kg, inertias kg·m², angles
rad.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import quad


def _rot(a: float) -> np.ndarray:
    return np.array([math.cos(a), math.sin(a)])


def _perp(v: np.ndarray) -> np.ndarray:
    return np.array([-v[1], v[0]])


@dataclass
class Linkage:
    """A one-DOF planar linkage in the crank angle: ``kin(θ)`` returns, per moving body,
    (CG position, CG velocity coefficient, CG acceleration coefficient, angle, angular
    coefficient, its derivative) and the spring point's (position, coefficient)."""

    masses: tuple[float, ...]
    inertias: tuple[float, ...]
    k: float  # spring stiffness, N/m
    L0: float  # spring free length, m
    W: tuple[float, float]  # ground end of the spring

    def kin(self, th: float) -> tuple[list[tuple], tuple[np.ndarray, np.ndarray]]:
        raise NotImplementedError

    def I_dI(self, th: float) -> tuple[float, float]:
        """Generalized inertia I(θ) and dI/dθ."""
        bodies, _ = self.kin(th)
        I = dI = 0.0
        for (_, g1, g2, _, w1, w2), m, J in zip(bodies, self.masses, self.inertias,
                                                strict=True):
            I += m * g1 @ g1 + J * w1 * w1
            dI += 2.0 * (m * g1 @ g2 + J * w1 * w2)
        return I, dI

    def V(self, th: float) -> float:
        _, (P, _) = self.kin(th)
        L = float(np.hypot(*(P - np.asarray(self.W))))
        return 0.5 * self.k * (L - self.L0) ** 2

    def dV(self, th: float) -> float:
        _, (P, P1) = self.kin(th)
        d = P - np.asarray(self.W)
        L = float(np.hypot(*d))
        return self.k * (L - self.L0) * float(d @ P1) / L


@dataclass
class SliderCrank(Linkage):
    """Crank OA (length r, CG at c1 along it) about the origin, rod AB (length l, CG at
    c2 from A), slider B on the x axis; the spring from W to B."""

    r: float = 0.01
    l: float = 0.03
    c1: float = 0.005
    c2: float = 0.015

    def kin(self, th: float) -> tuple[list[tuple], tuple[np.ndarray, np.ndarray]]:
        r, l = self.r, self.l
        u, u1, u2 = _rot(th), _perp(_rot(th)), -_rot(th)
        s = math.sqrt(l * l - (r * math.sin(th)) ** 2)
        # rod angle ψ = asin(−r sinθ / l) and its derivatives
        psi = math.asin(-r * math.sin(th) / l)
        w1 = -r * math.cos(th) / (l * math.cos(psi))
        w2 = (r * math.sin(th) + l * math.sin(psi) * w1 * w1) / (l * math.cos(psi))
        e, e1 = _rot(psi), _perp(_rot(psi))
        A, A1, A2 = r * u, r * u1, r * u2
        G1 = (self.c1 * u, self.c1 * u1, self.c1 * u2, th, 1.0, 0.0)
        G2 = (A + self.c2 * e, A1 + self.c2 * w1 * e1,
              A2 + self.c2 * (w2 * e1 - w1 * w1 * e), psi, w1, w2)
        x = r * math.cos(th) + s
        B1 = A1 + l * w1 * e1
        B2 = A2 + l * (w2 * e1 - w1 * w1 * e)
        G3 = (np.array([x, 0.0]), B1, B2, 0.0, 0.0, 0.0)
        return [G1, G2, G3], (np.array([x, 0.0]), B1)

    def model(self, theta0_deg: float, omega0: float, t_end: float, coordinate: str = "O",
              name: str = "small-slider-crank") -> dict[str, Any]:
        """The same linkage as a toggledyn model dict (SI numbers), drawn at θ₀, driven
        by ``coordinate`` (``"O"``: the crank joint; ``"guide"``: the slider), with
        θ'₀ = ``omega0`` in that coordinate."""
        th = math.radians(theta0_deg)
        bodies, _ = self.kin(th)
        A = self.r * _rot(th)
        psi = bodies[1][3]
        x = float(bodies[2][0][0])
        m1, m2, m3 = self.masses
        J1, J2, J3 = self.inertias
        theta0 = th if coordinate == "O" else x
        return {
            "schema_version": 1, "name": name,
            "ground": {"O": [0.0, 0.0], "G": [0.0, 0.0], "W": list(self.W)},
            "bodies": {
                "crank": {"mass": m1, "inertia": J1, "cg": [self.c1, 0.0],
                          "points": {"O": [0.0, 0.0], "A": [self.r, 0.0]},
                          "pose": [0.0, 0.0, th]},
                "rod": {"mass": m2, "inertia": J2, "cg": [self.c2, 0.0],
                        "points": {"A": [0.0, 0.0], "B": [self.l, 0.0]},
                        "pose": [float(A[0]), float(A[1]), psi]},
                "slider": {"mass": m3, "inertia": J3, "points": {"B": [0.0, 0.0]},
                           "pose": [x, 0.0, 0.0]}},
            "joints": {
                "O": {"type": "revolute", "a": "ground.O", "b": "crank.O"},
                "A": {"type": "revolute", "a": "crank.A", "b": "rod.A"},
                "B": {"type": "revolute", "a": "rod.B", "b": "slider.B"},
                "guide": {"type": "prismatic", "guide": "ground.G", "slider": "slider.B",
                          "axis": [1, 0]}},
            "springs": {"pull": {"a": "ground.W", "b": "slider.B", "stiffness": self.k,
                                 "free_length": self.L0}},
            "operations": [{"name": "run", "coordinate": coordinate, "theta0": theta0,
                            "omega0": omega0, "t_end": t_end}],
        }


@dataclass
class FourBar(Linkage):
    """Crank O2A (a) about the origin, coupler AB (b), rocker O4B (c) about (d, 0);
    CGs at the links' midpoints; the spring from W to the coupler's midpoint.
    ``branch`` +1 / −1: the assembly with B above / below the line A–O4."""

    a: float = 0.01
    b: float = 0.035
    c: float = 0.025
    d: float = 0.03
    branch: int = 1

    def angles(self, th: float) -> tuple[float, float]:
        """Coupler angle ψ and rocker angle φ (closed form)."""
        A = self.a * _rot(th)
        D = np.array([self.d, 0.0]) - A
        e = float(np.hypot(*D))
        g = math.acos(max(-1.0, min(1.0, (self.b ** 2 + e * e - self.c ** 2)
                                    / (2 * self.b * e))))
        psi = math.atan2(D[1], D[0]) + self.branch * g
        B = A + self.b * _rot(psi)
        phi = math.atan2(B[1], B[0] - self.d)
        return psi, phi

    def kin(self, th: float) -> tuple[list[tuple], tuple[np.ndarray, np.ndarray]]:
        a, b, c = self.a, self.b, self.c
        psi, phi = self.angles(th)
        u, e, f = _rot(th), _rot(psi), _rot(phi)
        # velocity: a u' + b ψ' e' − c φ' f' = 0 (primes: perpendiculars)
        M = np.column_stack((b * _perp(e), -c * _perp(f)))
        w = np.linalg.solve(M, -a * _perp(u))
        wp, wf = float(w[0]), float(w[1])
        # acceleration: −a u + b (ψ'' e' − ψ'² e) − c (φ'' f' − φ'² f) = 0
        rhs = a * u + b * wp * wp * e - c * wf * wf * f
        w2 = np.linalg.solve(M, rhs)
        pp, fp = float(w2[0]), float(w2[1])
        A, A1, A2 = a * u, a * _perp(u), -a * u
        G1 = (0.5 * A, 0.5 * A1, 0.5 * A2, th, 1.0, 0.0)
        h = 0.5 * b
        G2 = (A + h * e, A1 + h * wp * _perp(e), A2 + h * (pp * _perp(e) - wp * wp * e),
              psi, wp, pp)
        O4 = np.array([self.d, 0.0])
        k = 0.5 * c
        G3 = (O4 + k * f, k * wf * _perp(f), k * (fp * _perp(f) - wf * wf * f), phi, wf, fp)
        return [G1, G2, G3], (G2[0], G2[1])

    def model(self, theta0_deg: float, omega0: float, t_end: float, coordinate: str = "O2",
              name: str = "small-four-bar") -> dict[str, Any]:
        """The four-bar as a toggledyn model dict drawn at crank angle θ₀; ``coordinate``
        ``"O2"`` (the crank joint, θ = crank angle) or ``"O4"`` (the rocker joint,
        θ = rocker angle); ``omega0`` in that coordinate."""
        th = math.radians(theta0_deg)
        psi, phi = self.angles(th)
        theta0 = th if coordinate == "O2" else phi
        return _fourbar_model(self, name, th, self.a * _rot(th), psi, phi, coordinate,
                              theta0, omega0, t_end)


def _fourbar_model(link: Any, name: str, th: float, A: np.ndarray, psi: float, phi: float,
                   coordinate: str, theta0: float, omega0: float, t_end: float
                   ) -> dict[str, Any]:
    """The toggledyn model dict of a four-bar ``link`` (its a, b, c, d, masses,
    inertias, spring k, L0, W) drawn at crank angle ``th`` with crank tip ``A``, coupler
    angle ``psi`` and rocker angle ``phi``; the operation drives ``coordinate`` from
    ``theta0`` at ``omega0``."""
    m1, m2, m3 = link.masses
    J1, J2, J3 = link.inertias
    return {
        "schema_version": 1, "name": name,
        "ground": {"O2": [0.0, 0.0], "O4": [link.d, 0.0], "W": list(link.W)},
        "bodies": {
            "crank": {"mass": m1, "inertia": J1, "cg": [0.5 * link.a, 0.0],
                      "points": {"O": [0.0, 0.0], "A": [link.a, 0.0]},
                      "pose": [0.0, 0.0, th]},
            "coupler": {"mass": m2, "inertia": J2, "cg": [0.5 * link.b, 0.0],
                        "points": {"A": [0.0, 0.0], "B": [link.b, 0.0],
                                   "M": [0.5 * link.b, 0.0]},
                        "pose": [float(A[0]), float(A[1]), psi]},
            "rocker": {"mass": m3, "inertia": J3, "cg": [0.5 * link.c, 0.0],
                       "points": {"O": [0.0, 0.0], "B": [link.c, 0.0]},
                       "pose": [link.d, 0.0, phi]}},
        "joints": {
            "O2": {"type": "revolute", "a": "ground.O2", "b": "crank.O"},
            "A": {"type": "revolute", "a": "crank.A", "b": "coupler.A"},
            "B": {"type": "revolute", "a": "coupler.B", "b": "rocker.B"},
            "O4": {"type": "revolute", "a": "ground.O4", "b": "rocker.O"}},
        "springs": {"pull": {"a": "ground.W", "b": "coupler.M", "stiffness": link.k,
                             "free_length": link.L0}},
        "operations": [{"name": "run", "coordinate": coordinate, "theta0": theta0,
                        "omega0": omega0, "t_end": t_end}],
    }


class Reference:
    """The conservative motion of ``link`` from crank angle ``th0`` with crank rate
    ``w0`` (rad/s; from rest, the spring decides the direction) by quadrature."""

    def __init__(self, link: Linkage, th0: float, w0: float = 0.0) -> None:
        self.link, self.th0, self.w0 = link, th0, w0
        I0, _ = link.I_dI(th0)
        self.E = 0.5 * I0 * w0 * w0 + link.V(th0)
        self.sign = math.copysign(1.0, w0) if w0 != 0 else -math.copysign(1.0, link.dV(th0))

    _GL = np.polynomial.legendre.leggauss(10)

    def energy_left(self, th: float) -> float:
        """E − V(θ) (J) without cancellation near the start: within 0.05 rad of θ₀ as
        ½ I₀ θ'₀² − ∫ V' dθ (10-point Gauss–Legendre on the short span)."""
        d = th - self.th0
        if abs(d) > 0.05:
            return self.E - self.link.V(th)
        x, w = self._GL
        dv = 0.5 * d * sum(wk * self.link.dV(self.th0 + 0.5 * d * (xk + 1.0))
                           for xk, wk in zip(x, w, strict=True))
        I0, _ = self.link.I_dI(self.th0)
        return 0.5 * I0 * self.w0 * self.w0 - dv

    def omega(self, th: float) -> float:
        """Crank rate θ'(θ) on the first pass (rad/s)."""
        I, _ = self.link.I_dI(th)
        return self.sign * math.sqrt(max(0.0, 2.0 * self.energy_left(th) / I))

    def time_at(self, th: float) -> float:
        """t(θ), s, for θ reached on the first pass (monotone crank motion)."""
        if self.w0 != 0.0:
            f = lambda u: 1.0 / abs(self.omega(u))  # noqa: E731
            # split at every half turn: the integrand's features repeat there
            lo, hi = sorted((self.th0, th))
            knots = [lo, *np.arange(math.ceil(lo / math.pi) * math.pi, hi, math.pi), hi]
            return float(sum(quad(f, x0, x1, epsabs=0.0, epsrel=2e-14, limit=400)[0]
                             for x0, x1 in itertools.pairwise(knots) if x1 > x0))
        span = self.sign * (th - self.th0)
        if span <= 0:
            return 0.0

        def g(s: float) -> float:  # θ = θ0 + σ s², dθ = 2 σ s ds
            u = self.th0 + self.sign * s * s
            I, _ = self.link.I_dI(u)
            dv = self.energy_left(u)
            if s == 0.0 or dv <= 0.0:
                return 2.0 * math.sqrt(I / (2.0 * abs(self.link.dV(self.th0))))
            return 2.0 * s * math.sqrt(I / (2.0 * dv))
        return float(quad(g, 0.0, math.sqrt(span), epsabs=0.0, epsrel=2e-14, limit=400)[0])

    def angle_error(self, t: float, th: float) -> float:
        """Error (rad) of a simulated sample (t, θ): θ'(θ) · (t(θ) − t)."""
        return self.omega(th) * (self.time_at(th) - t)


# ------------------------------------------------------------------ change points
# Four-bars of Grashof equality (a + b = c + d) through their change points: the
# velocity-continuous branch in closed form, smooth through them (used by
# tests/validation/test_change_points.py and benchmarks/change_points.py; the test's
# docstring derives the closed forms).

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
    masses: tuple[float, float, float] = MASSES  # kg
    inertias: tuple[float, float, float] = INERTIAS  # kg·m², about the CGs
    k: float = SPRING_K  # N/m
    L0: float = SPRING_L0  # m
    W: tuple[float, float] = SPRING_W  # the spring's ground point, m

    @property
    def kind(self) -> str:
        if self.a == self.c and self.b == self.d:
            return "parallelogram"
        if self.a == self.d and self.b == self.c:
            return "kite"
        assert math.isclose(self.c - self.b, self.a - self.d), "not a change-point four-bar"
        return "general"

    @property
    def change_period(self) -> float:
        """Crank angle between change points (they lie at its multiples), rad."""
        return math.pi if self.kind == "parallelogram" else 2 * math.pi

    def tips(self, th: Any) -> tuple[Any, Any]:
        """Crank tip A and coupler tip B at crank angle θ on the velocity-continuous
        branch (complex-safe, for the complex-step derivative)."""
        a, b, c, d = self.a, self.b, self.c, self.d
        A = a * np.array([np.cos(th), np.sin(th)])
        if self.kind == "kite":
            # B on the bisector of the angle A O₂ O₄ (the kite's axis) at |AB| = b
            r = a * np.cos(0.5 * th) + np.sqrt(b * b - (a * np.sin(0.5 * th)) ** 2)
            return A, r * np.array([np.cos(0.5 * th), np.sin(0.5 * th)])
        if self.kind == "parallelogram":  # the coupler keeps its angle
            return A, A + np.array([b, 0.0])
        D = np.array([d, 0.0]) - A
        e = np.sqrt(D[0] * D[0] + D[1] * D[1])
        z = np.sin(0.5 * th) * np.sqrt(a * d * (b + c - e) / ((e + d - a) * b * e))
        cg, sg = 1.0 - 2.0 * z * z, 2.0 * z * np.sqrt(1.0 - z * z)  # cos g, sin g
        return A, A + (b / e) * np.array([cg * D[0] - sg * D[1], sg * D[0] + cg * D[1]])

    def pose(self, th: float) -> tuple[np.ndarray, float, np.ndarray, float]:
        """Crank tip A, coupler angle ψ, coupler tip B and rocker angle φ at θ."""
        A, B = self.tips(th)
        return (A, math.atan2(B[1] - A[1], B[0] - A[0]), B,
                math.atan2(B[1], B[0] - self.d))

    def velocities(self, th: float) -> tuple[list[np.ndarray], list[float], np.ndarray]:
        """CG velocity coefficients (crank, coupler, rocker), their angular ones and the
        coupler midpoint's position."""
        hstep = 1e-30
        A, B = self.tips(th)
        A1, B1 = (np.imag(x) / hstep for x in self.tips(complex(th, hstep)))
        R = B - np.array([self.d, 0.0])
        psi1 = ((B[0] - A[0]) * (B1[1] - A1[1]) - (B[1] - A[1]) * (B1[0] - A1[0])) / self.b**2
        phi1 = (R[0] * B1[1] - R[1] * B1[0]) / self.c**2
        return ([0.5 * A1, 0.5 * (A1 + B1), 0.5 * B1], [1.0, float(psi1), float(phi1)],
                0.5 * (A + B))

    def inertia(self, th: float) -> float:
        """Generalized inertia I(θ), kg·m²."""
        vs, ws, _ = self.velocities(th)
        return sum(m * float(v @ v) + J * w * w
                   for v, w, m, J in zip(vs, ws, self.masses, self.inertias, strict=True))

    def potential(self, th: float) -> float:
        """Spring energy V(θ), J."""
        G2 = self.velocities(th)[2]
        L = math.hypot(G2[0] - self.W[0], G2[1] - self.W[1])
        return 0.5 * self.k * (L - self.L0) ** 2

    def model(self, theta0_deg: float, omega0: float, t_end: float,
              coordinate: str = "O2") -> dict[str, Any]:
        """The four-bar as a toggledyn model dict drawn at crank angle θ₀."""
        th = math.radians(theta0_deg)
        A, psi, _, phi = self.pose(th)
        theta0 = {"O2": th, "O4": phi}[coordinate]
        return _fourbar_model(self, "change-point-four-bar", th, A, psi, phi, coordinate,
                              theta0, omega0, t_end)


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

    def times(self, th: np.ndarray) -> np.ndarray:
        """t(θ) (s) at increasing crank angles θ ≥ θ₀."""
        assert np.all(np.diff(th) > 0)
        f = lambda u: 1.0 / self.omega(u)  # noqa: E731
        out, t_ref, prev = [], 0.0, self.th0
        for thk in th:
            # pieces between multiples of π: the change points are quadrature knots
            knots = [prev, *np.arange(math.floor(prev / math.pi) + 1, math.ceil(thk / math.pi))
                     * math.pi, thk]
            t_ref += sum(quad(f, x0, x1, epsabs=0.0, epsrel=2e-14, limit=200)[0]
                         for x0, x1 in itertools.pairwise(knots) if x1 > x0)
            out.append(t_ref)
            prev = thk
        return np.array(out)

    def errors(self, t: np.ndarray, th: np.ndarray) -> np.ndarray:
        """Angle errors θ'(θ)(t(θ) − t) of simulated samples (θ increasing)."""
        return np.array([self.omega(x) for x in th]) * (self.times(th) - t)


PARALLELOGRAM = ChangePointFourBar(a=0.01, b=0.03, c=0.01, d=0.03)
GENERAL = ChangePointFourBar(a=0.01, b=0.035, c=0.015, d=0.03)
KITE = ChangePointFourBar(a=0.015, b=0.03, c=0.03, d=0.015)
RHOMBUS = ChangePointFourBar(a=0.02, b=0.02, c=0.02, d=0.02)
