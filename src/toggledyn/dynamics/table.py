"""A tabulated equation of motion for fast forward dynamics of conservative operations.

For a one-degree-of-freedom mechanism everything kinematic depends on θ alone, so the
generalized inertia I(θ) and the potential energy V(θ) of every spring, load and
gravity can be solved exactly on a grid (one vectorized Newton solve per chunk of
nodes, :meth:`Path.states`) and interpolated by cubic Hermite polynomials that use the
exact derivatives at the nodes, I' = 2C and V' = −M.  The right-hand side is then

    θ'' = (M_h − C_h θ'²) / I_h,   C_h = ½ dI_h/dθ,   M_h = −dV_h/dθ,

which conserves ½ I_h θ'² + V_h exactly: the interpolated system is itself
conservative, and differs from the exact one by the interpolation error, O(Δ⁴)
(about 1e-10 relative at the default 0.5° spacing).  Kinks of the force laws (a spring
engaging, a table break point) are located and become nodes with one-sided
derivatives, so no Hermite piece spans a kink.

The table is built lazily, a chunk of nodes at a time, in the direction the motion
goes.  It covers conservative operations: joint friction and dampers depend on the
state, not on θ alone, and use the exact evaluation.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from toggledyn.dynamics.generalized import Dynamics
from toggledyn.errors import LockupError
from toggledyn.model.elements import Damper, RotaryDamper


@dataclass
class _Piece:
    """Cubic Hermite data of one interval [a, b]: values and derivatives at both ends."""

    a: float
    b: float
    I: tuple[float, float, float, float]  # I(a), I'(a), I(b), I'(b)
    V: tuple[float, float, float, float]  # V(a), V'(a), V(b), V'(b)


def _herm(p: tuple[float, float, float, float], a: float, b: float,
          x: float) -> tuple[float, float]:
    """Cubic Hermite value and derivative at x."""
    h = b - a
    s = (x - a) / h
    y0, d0, y1, d1 = p
    s2, s3 = s * s, s * s * s
    v = ((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * h * d0 + (-2 * s3 + 3 * s2) * y1
         + (s3 - s2) * h * d1)
    dv = ((6 * s2 - 6 * s) * y0 + (3 * s2 - 4 * s + 1) * h * d0 + (-6 * s2 + 6 * s) * y1
          + (3 * s2 - 2 * s) * h * d1) / h
    return v, dv


def tabulable(dyn: Dynamics, friction_on: bool) -> bool:
    """Whether the operation's equation of motion depends on θ alone (no friction acting,
    no dampers): then :class:`EomTable` reproduces it."""
    if friction_on:
        return False
    return not any(isinstance(f, Damper | RotaryDamper) for f in dyn.mech.forces)


class EomTable:
    """Lazily built cubic-Hermite table of I(θ) and V(θ) for one operation.

    ``step``: node spacing (rad, or m for a sliding coordinate); ``chunk``: nodes solved
    per extension.
    """

    def __init__(self, dyn: Dynamics, step: float, chunk: int = 24) -> None:
        self.dyn = dyn
        self.step = float(step)
        self.chunk = int(chunk)
        self.pieces: list[_Piece] = []
        self.starts: list[float] = []
        self.lo = self.hi = dyn.theta0
        self._kinks = dyn.forces.kink_lengths(dyn.free_lengths)
        self._ends: dict[int, tuple[float, float, float, float, float]] = {}
        node = self._node(dyn.theta0)
        self._ends = {+1: node, -1: node}

    # ------------------------------------------------------------ building
    def _node(self, theta: float, side: float = 0.0) -> tuple[float, float, float, float, float]:
        """(θ, I, I', V, V') at θ, exact; ``side`` ±1 takes V' from just that side of a
        kink."""
        ks = self.dyn.path.state(theta)
        I, C = self.dyn.inertia_terms(ks)
        fe = self.dyn.forces.evaluate(ks, 0.0)
        M = fe.M
        if side:
            eps = 1e-9 * self.step
            ks2 = self.dyn.path.state(theta + side * eps)
            M = self.dyn.forces.evaluate(ks2, 0.0).M
        return theta, I, 2.0 * C, fe.potential, -M

    def _lengths(self, P: np.ndarray) -> np.ndarray:
        return np.array([math.hypot(*(P[b] - P[a])) - Lk for _, a, b, Lk in self._kinks])

    def _extend(self, direction: int) -> None:
        """Add a chunk of pieces beyond the covered range in ``direction``."""
        start = self._ends[direction]
        th0 = start[0]
        thetas = th0 + direction * self.step * np.arange(1, self.chunk + 1)
        try:
            states = self.dyn.path.states(thetas)
        except LockupError:
            states = []
            for t in thetas:
                try:
                    states.append(self.dyn.path.state(float(t)))
                except LockupError:
                    break
            if not states:
                raise
        nodes = [start]
        prev_len = self._lengths(self.dyn.path.state(th0).P) if self._kinks else None
        for ks in states:
            if self._kinks:
                cur = self._lengths(ks.P)
                crossed = np.nonzero(np.sign(cur) != np.sign(prev_len))[0]
                if len(crossed):
                    lo_t = nodes[-1][0]
                    roots = sorted(brentq(lambda t, k=int(k): float(
                        self._lengths(self.dyn.path.state(t).P)[k]), lo_t, ks.theta,
                        xtol=1e-14) for k in crossed) if direction > 0 else sorted(
                        (brentq(lambda t, k=int(k): float(self._lengths(
                            self.dyn.path.state(t).P)[k]), ks.theta, lo_t, xtol=1e-14)
                         for k in crossed), reverse=True)
                    for r in roots:
                        nodes.append(self._node(r, side=-direction))
                        self._add(nodes[-2], nodes[-1])
                        nodes.append(self._node(r, side=direction))
                prev_len = cur
            I, C = self.dyn.inertia_terms(ks)
            fe = self.dyn.forces.evaluate(ks, 0.0)
            nodes.append((ks.theta, I, 2.0 * C, fe.potential, -fe.M))
            self._add(nodes[-2], nodes[-1])
        self._ends[direction] = nodes[-1]
        if direction > 0:
            self.hi = nodes[-1][0]
        else:
            self.lo = nodes[-1][0]

    def _add(self, n1: tuple[float, ...], n2: tuple[float, ...]) -> None:
        if n1[0] == n2[0]:
            return
        a, b = (n1, n2) if n1[0] < n2[0] else (n2, n1)
        piece = _Piece(a[0], b[0], (a[1], a[2], b[1], b[2]), (a[3], a[4], b[3], b[4]))
        k = bisect.bisect_left(self.starts, piece.a)
        self.starts.insert(k, piece.a)
        self.pieces.insert(k, piece)

    # ----------------------------------------------------------- evaluating
    def __call__(self, theta: float) -> tuple[float, float, float, float]:
        """(I, C, M, V) at θ from the table, extending it when needed."""
        if not self.pieces:  # first call: start in the direction the springs drive
            m = -self._ends[+1][4]
            self._extend(+1 if (theta > self.hi or (theta == self.hi and m >= 0)) else -1)
        for _ in range(10_000):
            if theta > self.hi:
                self._extend(+1)
            elif theta < self.lo:
                self._extend(-1)
            else:
                break
        k = max(0, bisect.bisect_right(self.starts, theta) - 1)
        p = self.pieces[k]
        I, dI = _herm(p.I, p.a, p.b, theta)
        V, dV = _herm(p.V, p.a, p.b, theta)
        return I, 0.5 * dI, -dV, V
