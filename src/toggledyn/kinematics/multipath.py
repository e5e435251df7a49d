"""Position, velocity and acceleration analysis of an assembly with several degrees of
freedom.

The independent coordinates θ = (θ₁ … θₙ) are the relative angles (θ₁ also a slide) of
n joints; their rows close the constraint Jacobian ``J = [Φ_q; θ_q]`` to a square
matrix, whose inverse gives the velocity map exactly (no finite differences)::

    J Hᵢ   = e_(m+i)              (Hᵢ = ∂q/∂θᵢ, column i of the velocity map H)
    J Hᵢⱼ' = −Γ(Hᵢ, Hⱼ)           (Hᵢⱼ' = ∂²q/∂θᵢ∂θⱼ; Γ the bilinear form of the
                                   constraints' second derivatives, by polarization
                                   of the quadratic form :meth:`System.gamma`)

Positions are solved by Newton's method from a second-order Taylor prediction off
the last solved configuration, so that the branch the assembly started on is
followed.  With one coordinate this is the same velocity map as
:class:`~toggledyn.kinematics.path.Path` (h = H[:, 0], h' = H'[:, 0, 0]).
All quantities are SI; pure numpy, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from toggledyn.errors import AssemblyError, LockupError
from toggledyn.kinematics.system import KinState, System


@dataclass(frozen=True)
class MultiState:
    """Kinematic state of an n-coordinate assembly at coordinates ``thetas``.

    ``q``: body coordinates; ``H`` (nq × n): the velocity map ∂q/∂θ; ``Hp``
    (nq × n × n): its derivatives ∂²q/∂θᵢ∂θⱼ; ``P``, ``rel``: the indexed points and
    their CG-relative vectors (m); ``Jinv``: the inverse of the square Jacobian (its
    transpose gives the joint reactions)."""

    thetas: np.ndarray
    q: np.ndarray
    H: np.ndarray
    Hp: np.ndarray
    P: np.ndarray
    rel: np.ndarray
    Jinv: np.ndarray

    def moving(self, omegas: np.ndarray) -> KinState:
        """A :class:`KinState` whose ``h`` is the body velocity q' = H θ' (m/s, rad/s):
        evaluated at unit rate it gives every element's velocity and the generalized
        forces in body coordinates (``ForceSet.evaluate(ks, 1.0)``)."""
        return KinState(float(self.thetas[0]), self.q, self.H @ omegas,
                        np.zeros_like(self.q), self.P, self.rel, 1.0, self.Jinv)

    def column(self, i: int) -> KinState:
        """A :class:`KinState` along coordinate i alone (h = Hᵢ, h' = Hᵢᵢ')."""
        return KinState(float(self.thetas[i]), self.q, self.H[:, i], self.Hp[:, i, i],
                        self.P, self.rel, 1.0, self.Jinv)


class MultiPath:
    """The configurations of a :class:`System` with further coordinates
    (``system.extra_rows``), by Newton's method on [Φ(q); θ(q) − θ] = 0.

    ``thetas0``: the start coordinates; ``guess``: a configuration near them (default
    the drawing position)."""

    def __init__(self, system: System, thetas0: np.ndarray,
                 guess: np.ndarray | None = None) -> None:
        self.sys = system
        self.n = 1 + len(system.extra_rows)
        self.scale = system.length_scale()
        self.tol = 1e-13 * max(self.scale, 1.0)
        m = system.n_constraints
        if system.nq != m + self.n:
            raise AssemblyError(
                f"operation {system.op.name!r}: the assembly has {system.nq - m} degrees of "
                f"freedom by its joints but {self.n} coordinates were named")
        self._w = np.ones(m + self.n)
        nr = len(system.rev_a)
        self._w[2 * nr + 1: 2 * nr + 2 * len(system.pri): 2] = self.scale
        self._w[m + (0 if system.drive_kind == "revolute" else 1):] = self.scale
        q = system.drawn_q() if guess is None else np.asarray(guess, float).copy()
        self._last: MultiState | None = None
        self._memo: dict[bytes, MultiState] = {}
        self._last = self._solve(np.asarray(thetas0, float), q)
        self.start = self._last

    def _residual(self, q: np.ndarray, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                     np.ndarray]:
        s = self.sys
        P, rel = s.points(q)
        r = np.concatenate((s._phi(q, P), s.coordinates(q, P) - thetas))
        return r, P, rel

    def _solve(self, thetas: np.ndarray, q: np.ndarray) -> MultiState:
        s = self.sys
        for _ in range(30):
            r, P, rel = self._residual(q, thetas)
            J = s.jacobian(q, P, rel)
            if np.max(np.abs(r * self._w)) <= self.tol:
                break
            try:
                q = q - np.linalg.solve(J, r)
            except np.linalg.LinAlgError as exc:
                raise LockupError(f"operation {s.op.name!r}: the assembly locks up at "
                                  f"θ = {np.array2string(thetas, precision=6)} (singular "
                                  "Jacobian)") from exc
        else:
            raise LockupError(f"operation {s.op.name!r}: no configuration at θ = "
                              f"{np.array2string(thetas, precision=6)} (the assembly cannot "
                              "reach it: a lock-up or a change of branch)")
        try:
            Jinv = np.linalg.inv(J)
        except np.linalg.LinAlgError as exc:  # pragma: no cover - caught above
            raise LockupError(f"operation {s.op.name!r}: singular Jacobian") from exc
        m = s.n_constraints
        H = Jinv[:, m:m + self.n].copy()
        n = self.n
        Hp = np.empty((s.nq, n, n))
        pad = np.zeros(m + n)
        for i in range(n):
            for j in range(i, n):
                if i == j:
                    g = s.gamma(q, P, rel, H[:, i])
                else:
                    g = 0.25 * (s.gamma(q, P, rel, H[:, i] + H[:, j])
                                - s.gamma(q, P, rel, H[:, i] - H[:, j]))
                pad[:m + 1] = g
                Hp[:, i, j] = Hp[:, j, i] = -(Jinv @ pad)
        return MultiState(thetas.copy(), q, H, Hp, P, rel, Jinv)

    def state(self, thetas: np.ndarray) -> MultiState:
        """The configuration at coordinates ``thetas`` (rad, m), predicted from the last
        solved one by its Taylor expansion and corrected by Newton's method."""
        thetas = np.asarray(thetas, float)
        key = thetas.tobytes()
        hit = self._memo.get(key)
        if hit is not None:
            return hit
        last = self._last
        assert last is not None
        d = thetas - last.thetas
        q = last.q + last.H @ d + 0.5 * np.einsum("qij,i,j->q", last.Hp, d, d)
        st = self._solve(thetas, q)
        if len(self._memo) > 16:
            self._memo.clear()
        self._memo[key] = st
        self._last = st
        return st
