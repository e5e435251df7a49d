"""Vectorized position analysis: many configurations of one system at once.

The same constraint equations as :class:`~toggledyn.kinematics.system.System`, written
for a leading batch dimension (``q`` of shape ``(N, nq)``), so that Newton's method and
the coefficient solves for a whole set of θ values cost a few array operations instead
of a Python loop.  Used to record the samples of a simulation and to tabulate a design.
"""

from __future__ import annotations

import numpy as np

from toggledyn.kinematics.system import System


def _perp(v: np.ndarray) -> np.ndarray:
    out = np.empty_like(v)
    out[..., 0] = -v[..., 1]
    out[..., 1] = v[..., 0]
    return out


def _turn(u: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Vectors u (2,) turned by angles phi (N,): shape (N, 2)."""
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([c * u[0] - s * u[1], s * u[0] + c * u[1]], -1)


class BatchKinematics:
    """Batched residual, Jacobian, Γ and Newton solve of a compiled :class:`System`."""

    def __init__(self, system: System) -> None:
        s = self.s = system
        self.nr = len(s.rev_a)
        self.pri = [(pg, ps, gb, sb, np.asarray(u, float), phi0)
                    for pg, ps, gb, sb, u, phi0 in s.pri]

    def pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """CG positions (N, nb_ext, 2) and angles (N, nb_ext) of all bodies."""
        s = self.s
        n = q.shape[0]
        qb = q.reshape(n, s.nb, 3)
        nf = len(s.r_fixed)
        r = np.concatenate((qb[:, :, :2], np.broadcast_to(s.r_fixed, (n, nf, 2))), axis=1)
        phi = np.concatenate((qb[:, :, 2], np.broadcast_to(s.phi_fixed, (n, nf))), axis=1)
        return r, phi

    def coeffs(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Coefficients of CG positions (N, nb_ext, 2) and angles, zero for fixed bodies."""
        s = self.s
        n = h.shape[0]
        hb = h.reshape(n, s.nb, 3)
        nf = len(s.r_fixed)
        hr = np.concatenate((hb[:, :, :2], np.zeros((n, nf, 2))), axis=1)
        hphi = np.concatenate((hb[:, :, 2], np.zeros((n, nf))), axis=1)
        return hr, hphi

    def points(self, r: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Global positions and CG-relative vectors of the indexed points (N, np, 2)."""
        s = self.s
        pb, ps = s._pb, s._ps
        c, sn = np.cos(phi[:, pb]), np.sin(phi[:, pb])
        rel = np.stack([c * ps[:, 0] - sn * ps[:, 1], sn * ps[:, 0] + c * ps[:, 1]], -1)
        return r[:, pb] + rel, rel

    def residual(self, q: np.ndarray, theta: np.ndarray):  # type: ignore[no-untyped-def]
        """[Φ; θ(q) − θ] for every row, with the pose and points used."""
        s = self.s
        n = q.shape[0]
        r, phi = self.pose(q)
        P, rel = self.points(r, phi)
        F = np.empty((n, s.n_constraints + 1))
        nr = self.nr
        if nr:
            F[:, : 2 * nr] = (P[:, s.rev_a] - P[:, s.rev_b]).reshape(n, -1)
        for k, (pg, ps, gb, sb, u, phi0) in enumerate(self.pri):
            nG = _perp(_turn(u, phi[:, gb]))
            F[:, 2 * nr + 2 * k] = np.sum(nG * (P[:, ps] - P[:, pg]), -1)
            F[:, 2 * nr + 2 * k + 1] = phi[:, sb] - phi[:, gb] - phi0
        if s.drive_kind == "revolute":
            ba, bb = s.drive_bodies
            F[:, -1] = phi[:, bb] - phi[:, ba] + s.op.offset - theta
        else:
            pg, ps, gb, _sb, u, _ = s.drive_prismatic
            uG = _turn(np.asarray(u, float), phi[:, gb])
            F[:, -1] = np.sum(uG * (P[:, ps] - P[:, pg]), -1) + s.op.offset - theta
        return F, r, phi, P, rel

    def _projection_rows(self, J: np.ndarray, row: int, aG: np.ndarray, pg: int, ps: int,
                         gb: int, sb: int, P: np.ndarray, prel: np.ndarray) -> None:
        s = self.s
        d = P[:, ps] - P[:, pg]
        cg, cs = s._cols(gb), s._cols(sb)
        if cg is not None:
            J[:, row, cg: cg + 2] -= aG
            J[:, row, cg + 2] += np.sum(_perp(aG) * d, -1) - np.sum(aG * prel[:, pg], -1)
        if cs is not None:
            J[:, row, cs: cs + 2] += aG
            J[:, row, cs + 2] += np.sum(aG * prel[:, ps], -1)

    def jacobian(self, phi: np.ndarray, P: np.ndarray, rel: np.ndarray) -> np.ndarray:
        """Driven Jacobians, shape (N, nq, nq)."""
        s = self.s
        n = P.shape[0]
        J = np.repeat(s._J0[None], n, axis=0)
        if len(s._jr):
            J[:, s._jr, s._jc] += s._jsign * rel[:, s._jp, s._jcomp_src]
        if self.pri or s.drive_kind == "prismatic":
            prel = _perp(rel)
            base = 2 * self.nr
            for k, (pg, ps, gb, sb, u, _) in enumerate(self.pri):
                self._projection_rows(J, base + 2 * k, _perp(_turn(u, phi[:, gb])), pg, ps, gb,
                                      sb, P, prel)
            if s.drive_kind == "prismatic":
                pg, ps, gb, sb, u, _ = s.drive_prismatic
                self._projection_rows(J, s.n_constraints, _turn(np.asarray(u, float),
                                                                phi[:, gb]), pg, ps, gb, sb,
                                      P, prel)
        return J

    def _projection_gamma(self, aG: np.ndarray, pg: int, ps: int, gb: int, sb: int,
                          P: np.ndarray, rel: np.ndarray, hr: np.ndarray,
                          hphi: np.ndarray) -> np.ndarray:
        d = P[:, ps] - P[:, pg]
        wg, ws = hphi[:, gb], hphi[:, sb]
        dprime = (hr[:, sb] + _perp(rel[:, ps]) * ws[:, None] - hr[:, gb]
                  - _perp(rel[:, pg]) * wg[:, None])
        dcent = -rel[:, ps] * (ws**2)[:, None] + rel[:, pg] * (wg**2)[:, None]
        return (-np.sum(aG * d, -1) * wg**2 + 2.0 * wg * np.sum(_perp(aG) * dprime, -1)
                + np.sum(aG * dcent, -1))

    def gamma(self, phi: np.ndarray, P: np.ndarray, rel: np.ndarray,
              h: np.ndarray) -> np.ndarray:
        """Γ(q, h) for every row (so that J h' = −Γ)."""
        s = self.s
        n = P.shape[0]
        out = np.zeros((n, s.n_constraints + 1))
        hr, hphi = self.coeffs(h)
        pb = s._pb
        nr = self.nr
        if nr:
            ca = -rel[:, s.rev_a] * (hphi[:, pb[s.rev_a]] ** 2)[..., None]
            cb = -rel[:, s.rev_b] * (hphi[:, pb[s.rev_b]] ** 2)[..., None]
            out[:, : 2 * nr] = (ca - cb).reshape(n, -1)
        for k, (pg, ps, gb, sb, u, _) in enumerate(self.pri):
            out[:, 2 * nr + 2 * k] = self._projection_gamma(
                _perp(_turn(u, phi[:, gb])), pg, ps, gb, sb, P, rel, hr, hphi)
        if s.drive_kind == "prismatic":
            pg, ps, gb, sb, u, _ = s.drive_prismatic
            out[:, -1] = self._projection_gamma(_turn(np.asarray(u, float), phi[:, gb]), pg, ps,
                                                gb, sb, P, rel, hr, hphi)
        return out

    def solve(self, theta: np.ndarray, q: np.ndarray, tol: float, maxit: int = 12):  # type: ignore[no-untyped-def]
        """Newton from the predictors ``q`` for every θ; then h and h'.

        Returns (ok mask, q, h, hp, P, rel, detJ, Jinv).
        """
        q = q.copy()
        ok = np.zeros(len(theta), dtype=bool)
        for _ in range(maxit):
            F, _r, phi, P, rel = self.residual(q, theta)
            J = self.jacobian(phi, P, rel)
            ok = np.max(np.abs(F), axis=1) < tol
            if ok.all():
                break
            todo = ~ok & np.all(np.isfinite(F), axis=1)
            if not todo.any():
                break
            try:
                q[todo] -= np.linalg.solve(J[todo], F[todo][..., None])[..., 0]
            except np.linalg.LinAlgError:
                break
        Jinv = np.full_like(J, np.nan)
        good = ok & (np.abs(np.linalg.det(J)) > 0)
        if good.any():
            Jinv[good] = np.linalg.inv(J[good])
        h = Jinv[:, :, -1].copy()
        hp = -np.einsum("nij,nj->ni", Jinv, self.gamma(phi, P, rel, h))
        return good, q, h, hp, P, rel, np.linalg.det(J), Jinv
