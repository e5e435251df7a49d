"""Vectorized position analysis: many configurations of one system at once.

The same constraint equations as :class:`~toggledyn.kinematics.system.System`, written
for a leading batch dimension (``q`` of shape ``(N, nq)``), so that Newton's method and
the coefficient solves for a whole set of θ values cost a few array operations instead
of a Python loop.  Used to record the samples of a simulation and to tabulate a design.

Besides the position solve: :meth:`BatchKinematics.march` follows the assembly branch
over a whole grid of coordinates by batched continuation (a few Newton solves of many
nodes each instead of one per node: first over every 8th node, then every node at once
from the quintic Hermite curves through those, :func:`_hermite5`), and the
coefficients a table needs at every node
(point positions and dP/dθ of any point, joint coordinates and channels with their
coefficients, joint relative rates, the generalized forces of unit joint friction
actions, the bodies' kinetic coefficients) are the per-state definitions of
:class:`~toggledyn.kinematics.system.System`, :mod:`toggledyn.kinematics.channels` and
:class:`~toggledyn.dynamics.kinetostatics.Kinetostatics` with a leading batch axis.

The solve the march and the tables use (``compiled=True``) runs Newton's method row by
row in compiled code (:func:`_newton_rows`: residual, Jacobian and the pivoted
elimination of each configuration, :func:`_residual_jacobian`) and then each row's
inverse, determinant, h and h' (:func:`_finish_rows`) — the same arithmetic as the
array-wise numpy methods (:meth:`BatchKinematics.residual`, :meth:`~BatchKinematics.jacobian`,
:meth:`~BatchKinematics.gamma`, the reference of ``compiled=False``), without the
per-iteration cost of dozens of small array operations, which dominated a table
build's continuation (a few rounds of a few Newton iterations on tens of nodes).

Units: SI (m, rad; coefficients per unit of the generalized coordinate, rad or m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numba import njit

from toggledyn.kinematics.path import _H5
from toggledyn.kinematics.system import System
from toggledyn.model.channels import Channel
from toggledyn.model.elements import Prismatic


class JointSpec(Protocol):
    """What the joint-rate and unit-wrench functions read of a joint (the fields of
    :class:`~toggledyn.dynamics.kinetostatics.JointFriction`)."""

    kind: str  # "revolute" | "prismatic"
    a: int  # extended body index (revolute: a; prismatic: guide)
    b: int  # extended body index (revolute: b; prismatic: slider)
    p_slider: int  # point index of the slider point (prismatic)
    axis: tuple[float, float]


@dataclass
class GridStates:
    """The kinematic states of one assembly branch at the nodes ``theta`` (N,):
    coordinates ``q`` (N, nq), coefficients ``h``, ``hp``, indexed points ``P`` and their
    CG-relative vectors ``rel`` (N, np, 2), ``detJ`` (N,) and ``Jinv`` (N, nq, nq) — the
    arrays of :class:`~toggledyn.kinematics.system.KinState` stacked."""

    theta: np.ndarray
    q: np.ndarray
    h: np.ndarray
    hp: np.ndarray
    P: np.ndarray
    rel: np.ndarray
    detJ: np.ndarray
    Jinv: np.ndarray

    @classmethod
    def stack(cls, states: list) -> GridStates:  # type: ignore[type-arg]
        """From a list of :class:`~toggledyn.kinematics.system.KinState`."""
        return cls(np.array([k.theta for k in states], float),
                   np.array([k.q for k in states]), np.array([k.h for k in states]),
                   np.array([k.hp for k in states]), np.array([k.P for k in states]),
                   np.array([k.rel for k in states]),
                   np.array([k.detJ for k in states], float),
                   np.array([k.Jinv for k in states]))


def _perp(v: np.ndarray) -> np.ndarray:
    out = np.empty_like(v)
    out[..., 0] = -v[..., 1]
    out[..., 1] = v[..., 0]
    return out


def _turn(u: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Vectors u (2,) turned by angles phi (N,): shape (N, 2)."""
    c, s = np.cos(phi), np.sin(phi)
    out = np.empty((*np.shape(phi), 2))
    out[..., 0] = c * u[0] - s * u[1]
    out[..., 1] = s * u[0] + c * u[1]
    return out


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot products of planar vectors along the last axis (a reduction over an axis of
    two costs more than the two products)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


@njit(cache=True, error_model="numpy", inline="always")
def _pivot(M: np.ndarray, c: int) -> int:  # pragma: no cover - jit
    """The row (c or below) of the largest |M[r, c]|: partial pivoting's choice."""
    p = c
    big = abs(M[c, c])
    for r in range(c + 1, M.shape[0]):
        if abs(M[r, c]) > big:
            big = abs(M[r, c])
            p = r
    return p


@njit(cache=True, error_model="numpy", inline="always")
def _gauss(M: np.ndarray, y: np.ndarray, x: np.ndarray) -> bool:  # pragma: no cover - jit
    """x with M x = y for one small square system, by Gaussian elimination with partial
    pivoting; M and y are overwritten; False (x untouched) for a singular M.  Element
    loops throughout: a slice assignment would compile numba's broadcast-shape checks
    and their messages (seconds)."""
    n = y.shape[0]
    for c in range(n):
        p = _pivot(M, c)
        if M[p, c] == 0.0:
            return False
        if p != c:
            for j in range(n):
                M[c, j], M[p, j] = M[p, j], M[c, j]
            y[c], y[p] = y[p], y[c]
        for r in range(c + 1, n):
            f = M[r, c] / M[c, c]
            if f != 0.0:
                for j in range(c + 1, n):
                    M[r, j] -= f * M[c, j]
                y[r] -= f * y[c]
    for c in range(n - 1, -1, -1):
        acc = y[c]
        for j in range(c + 1, n):
            acc -= M[c, j] * x[j]
        x[c] = acc / M[c, c]
    return True


@njit(cache=True, error_model="numpy", inline="always")
def _lu_inverse(M: np.ndarray, perm: np.ndarray, X: np.ndarray) -> float:  # pragma: no cover - jit
    """det M and, where it is not 0, M⁻¹ into X: LU factorization with partial pivoting
    (P M = L U, M overwritten by the factors, ``perm`` by P), then U X = L⁻¹ P by forward
    and back substitution on the rows of the permuted identity, skipping zero
    multipliers (the Jacobians are sparse); X untouched for a singular M (det 0)."""
    n = M.shape[0]
    for i in range(n):
        perm[i] = i
    d = 1.0
    for c in range(n):
        p = _pivot(M, c)
        if M[p, c] == 0.0:
            return 0.0
        if p != c:
            d = -d
            for j in range(n):
                M[c, j], M[p, j] = M[p, j], M[c, j]
            perm[c], perm[p] = perm[p], perm[c]
        piv = M[c, c]
        d *= piv
        for r in range(c + 1, n):
            f = M[r, c] / piv
            M[r, c] = f  # the multiplier: L below the diagonal
            if f != 0.0:
                for j in range(c + 1, n):
                    M[r, j] -= f * M[c, j]
    # forward: Y = L⁻¹ P (row i of P is the unit row e_perm[i])
    for i in range(n):
        for j in range(n):
            X[i, j] = 0.0
        X[i, perm[i]] = 1.0
        for c in range(i):
            f = M[i, c]
            if f != 0.0:
                for j in range(n):
                    X[i, j] -= f * X[c, j]
    # back: X = U⁻¹ Y
    for i in range(n - 1, -1, -1):
        for c in range(i + 1, n):
            f = M[i, c]
            if f != 0.0:
                for j in range(n):
                    X[i, j] -= f * X[c, j]
        r_ = 1.0 / M[i, i]
        for j in range(n):
            X[i, j] *= r_
    return d


@njit(cache=True, error_model="numpy")
def _inv_det(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - jit
    """Inverses and determinants of a stack of small square matrices (N, n, n)
    (:func:`_lu_inverse` on each); det 0 and a NaN inverse for a singular matrix."""
    N, n, _ = A.shape
    inv = np.empty((N, n, n))
    det = np.empty(N)
    M = np.empty((n, n))
    perm = np.empty(n, np.int64)
    for k in range(N):
        for i in range(n):  # element loops (see _gauss)
            for j in range(n):
                M[i, j] = A[k, i, j]
        det[k] = _lu_inverse(M, perm, inv[k])
        if det[k] == 0.0:
            for i in range(n):
                for j in range(n):
                    inv[k, i, j] = np.nan
    return inv, det


@njit(cache=True, error_model="numpy")
def _frame(q: np.ndarray, sysi: np.ndarray, sysf: np.ndarray, pb: np.ndarray,
           ps: np.ndarray, rfix: np.ndarray, phifix: np.ndarray, r: np.ndarray,
           phi: np.ndarray, P: np.ndarray, rel: np.ndarray) -> None:  # pragma: no cover - jit
    """One configuration's body poses (``r`` (nb_ext, 2) m, ``phi`` (nb_ext,) rad) and its
    indexed points' global positions ``P`` and CG-relative vectors ``rel`` (np, 2), m —
    :meth:`BatchKinematics.pose` and :meth:`BatchKinematics.points` for one row, in
    place (``r`` holds each body's cos φ and sin φ in columns 2 and 3)."""
    nb = sysi[0]
    for b in range(nb):
        r[b, 0] = q[3 * b]
        r[b, 1] = q[3 * b + 1]
        phi[b] = q[3 * b + 2]
    for f in range(rfix.shape[0]):
        r[nb + f, 0] = rfix[f, 0]
        r[nb + f, 1] = rfix[f, 1]
        phi[nb + f] = phifix[f]
    for b in range(r.shape[0]):
        r[b, 2] = math.cos(phi[b])
        r[b, 3] = math.sin(phi[b])
    for i in range(pb.shape[0]):
        b = pb[i]
        c = r[b, 2]
        sn = r[b, 3]
        rel[i, 0] = c * ps[i, 0] - sn * ps[i, 1]
        rel[i, 1] = sn * ps[i, 0] + c * ps[i, 1]
        P[i, 0] = r[b, 0] + rel[i, 0]
        P[i, 1] = r[b, 1] + rel[i, 1]


@njit(cache=True, error_model="numpy")
def _projection(J: np.ndarray, row: int, ax: float, ay: float, pg: int, pq: int, gb: int,
                sb: int, nb: int, P: np.ndarray, rel: np.ndarray) -> None:  # pragma: no cover - jit
    """The Jacobian row ``row`` of a projection a·(P_s − P_g) onto the guide-fixed
    direction a = (ax, ay) — :meth:`BatchKinematics._projection_rows` for one row."""
    dx = P[pq, 0] - P[pg, 0]
    dy = P[pq, 1] - P[pg, 1]
    if gb < nb:
        c = 3 * gb
        J[row, c] -= ax
        J[row, c + 1] -= ay
        # perp(a)·d − a·perp(rel_g), perp(v) = (−v_y, v_x)
        J[row, c + 2] += (-ay * dx + ax * dy) - (-ax * rel[pg, 1] + ay * rel[pg, 0])
    if sb < nb:
        c = 3 * sb
        J[row, c] += ax
        J[row, c + 1] += ay
        J[row, c + 2] += -ax * rel[pq, 1] + ay * rel[pq, 0]


@njit(cache=True, error_model="numpy")
def _residual_jacobian(q: np.ndarray, theta: float, sysi: np.ndarray, sysf: np.ndarray,
                       pb: np.ndarray, ps: np.ndarray, rfix: np.ndarray,
                       phifix: np.ndarray, rev: np.ndarray, pri_i: np.ndarray,
                       pri_f: np.ndarray, J0: np.ndarray, jidx: np.ndarray,
                       jsign: np.ndarray, r: np.ndarray, phi: np.ndarray, P: np.ndarray,
                       rel: np.ndarray, F: np.ndarray,
                       J: np.ndarray) -> float:  # pragma: no cover - jit
    """[Φ; θ(q) − θ] (``F``, in place) and the driven Jacobian ``J`` (nq, nq) of one
    configuration — :meth:`BatchKinematics.residual` and
    :meth:`BatchKinematics.jacobian` for one row; returns max |F| (NaN when an entry
    is not finite).  ``sysi``: nb, drive kind (0 revolute, 1 prismatic), the driver's
    four indices (revolute: bodies a, b; prismatic: guide point, slider point, guide
    body, slider body); ``sysf``: the drive's offset and, prismatic, its unit axis."""
    nb = sysi[0]
    _frame(q, sysi, sysf, pb, ps, rfix, phifix, r, phi, P, rel)
    nr = rev.shape[0]
    for k in range(nr):
        a = rev[k, 0]
        b = rev[k, 1]
        F[2 * k] = P[a, 0] - P[b, 0]
        F[2 * k + 1] = P[a, 1] - P[b, 1]
    n = J0.shape[0]
    for i in range(n):
        for j in range(n):
            J[i, j] = J0[i, j]
    for m in range(jidx.shape[0]):
        J[jidx[m, 0], jidx[m, 1]] += jsign[m] * rel[jidx[m, 2], jidx[m, 3]]
    base = 2 * nr
    for k in range(pri_i.shape[0]):
        pg, pq, gb, sb = pri_i[k, 0], pri_i[k, 1], pri_i[k, 2], pri_i[k, 3]
        c = r[gb, 2]
        sn = r[gb, 3]
        tx = c * pri_f[k, 0] - sn * pri_f[k, 1]
        ty = sn * pri_f[k, 0] + c * pri_f[k, 1]
        ax, ay = -ty, tx  # the guide's normal: perp of the turned axis
        F[base + 2 * k] = ax * (P[pq, 0] - P[pg, 0]) + ay * (P[pq, 1] - P[pg, 1])
        F[base + 2 * k + 1] = phi[sb] - phi[gb] - pri_f[k, 2]
        _projection(J, base + 2 * k, ax, ay, pg, pq, gb, sb, nb, P, rel)
    last = n - 1
    if sysi[1] == 0:
        F[last] = phi[sysi[3]] - phi[sysi[2]] + sysf[0] - theta
    else:
        pg, pq, gb, sb = sysi[2], sysi[3], sysi[4], sysi[5]
        c = r[gb, 2]
        sn = r[gb, 3]
        ax = c * sysf[1] - sn * sysf[2]
        ay = sn * sysf[1] + c * sysf[2]
        F[last] = ax * (P[pq, 0] - P[pg, 0]) + ay * (P[pq, 1] - P[pg, 1]) + sysf[0] - theta
        _projection(J, last, ax, ay, pg, pq, gb, sb, nb, P, rel)
    res = 0.0
    for i in range(n):
        v = abs(F[i])
        if not v <= 1e308:  # NaN or infinite
            return np.nan
        if v > res:
            res = v
    return res


@njit(cache=True, error_model="numpy")
def _newton_rows(theta: np.ndarray, q: np.ndarray, tight: float, maxit: int,
                 sysi: np.ndarray, sysf: np.ndarray, pb: np.ndarray, ps: np.ndarray,
                 rfix: np.ndarray, phifix: np.ndarray, rev: np.ndarray, pri_i: np.ndarray,
                 pri_f: np.ndarray, J0: np.ndarray, jidx: np.ndarray, jsign: np.ndarray,
                 phi_out: np.ndarray, P_out: np.ndarray, rel_out: np.ndarray,
                 J_out: np.ndarray, res_out: np.ndarray) -> None:  # pragma: no cover - jit
    """Newton's method on every row of ``q`` (N, nq; in place) for the coordinates
    ``theta`` (N,): each row iterates while its residual max |F| is not below ``tight``
    and finite, at most ``maxit`` times, and stops where the Jacobian is singular —
    the iteration of :meth:`BatchKinematics.solve`, one row at a time in compiled
    code.  Fills each row's angles, points, Jacobian and final residual."""
    N, n = q.shape
    nbx = phi_out.shape[1]
    r = np.empty((nbx, 4))  # x, y, cos φ, sin φ of every body
    F = np.empty(n)
    M = np.empty((n, n))
    y = np.empty(n)
    dq = np.empty(n)
    for k in range(N):
        phi = phi_out[k]
        P = P_out[k]
        rel = rel_out[k]
        J = J_out[k]
        qk = q[k]
        res = _residual_jacobian(qk, theta[k], sysi, sysf, pb, ps, rfix, phifix, rev,
                                 pri_i, pri_f, J0, jidx, jsign, r, phi, P, rel, F, J)
        for _ in range(maxit):
            if not res >= tight:  # converged, or not finite: the row stays as it is
                break
            # dq = J⁻¹ F
            for i in range(n):
                y[i] = F[i]
                for j in range(n):
                    M[i, j] = J[i, j]
            if not _gauss(M, y, dq):
                break
            fin = True
            for c in range(n):
                if not abs(dq[c]) <= 1e308:
                    fin = False
            if not fin:  # singular to rounding: the row stays unsolved
                break
            for i in range(n):
                qk[i] -= dq[i]
            res = _residual_jacobian(qk, theta[k], sysi, sysf, pb, ps, rfix, phifix, rev,
                                     pri_i, pri_f, J0, jidx, jsign, r, phi, P, rel, F, J)
        res_out[k] = res


@njit(cache=True, error_model="numpy")
def _gamma_row(h: np.ndarray, phi: np.ndarray, P: np.ndarray, rel: np.ndarray,
               sysi: np.ndarray, sysf: np.ndarray, pb: np.ndarray, rev: np.ndarray,
               pri_i: np.ndarray, pri_f: np.ndarray,
               out: np.ndarray) -> None:  # pragma: no cover - jit
    """Γ(q, h) of one configuration (``out``, in place; J h' = −Γ) —
    :meth:`BatchKinematics.gamma` for one row."""
    nb = sysi[0]
    n = out.shape[0]
    for i in range(n):
        out[i] = 0.0
    nr = rev.shape[0]
    for k in range(nr):
        a = rev[k, 0]
        b = rev[k, 1]
        ba, bb = pb[a], pb[b]
        wa = h[3 * ba + 2] if ba < nb else 0.0
        wb = h[3 * bb + 2] if bb < nb else 0.0
        out[2 * k] = -rel[a, 0] * wa ** 2 - (-rel[b, 0] * wb ** 2)
        out[2 * k + 1] = -rel[a, 1] * wa ** 2 - (-rel[b, 1] * wb ** 2)
    npri = pri_i.shape[0]
    for k in range(npri + (1 if sysi[1] == 1 else 0)):
        if k < npri:
            pg, pq, gb, sb = pri_i[k, 0], pri_i[k, 1], pri_i[k, 2], pri_i[k, 3]
            c = math.cos(phi[gb])
            sn = math.sin(phi[gb])
            tx = c * pri_f[k, 0] - sn * pri_f[k, 1]
            ty = sn * pri_f[k, 0] + c * pri_f[k, 1]
            ax, ay = -ty, tx
            row = 2 * nr + 2 * k
        else:  # the prismatic driver's row
            pg, pq, gb, sb = sysi[2], sysi[3], sysi[4], sysi[5]
            c = math.cos(phi[gb])
            sn = math.sin(phi[gb])
            ax = c * sysf[1] - sn * sysf[2]
            ay = sn * sysf[1] + c * sysf[2]
            row = n - 1
        dx = P[pq, 0] - P[pg, 0]
        dy = P[pq, 1] - P[pg, 1]
        wg = h[3 * gb + 2] if gb < nb else 0.0
        ws = h[3 * sb + 2] if sb < nb else 0.0
        hgx = h[3 * gb] if gb < nb else 0.0
        hgy = h[3 * gb + 1] if gb < nb else 0.0
        hsx = h[3 * sb] if sb < nb else 0.0
        hsy = h[3 * sb + 1] if sb < nb else 0.0
        # d' = h_s + perp(rel_s) ω_s − h_g − perp(rel_g) ω_g; perp(v) = (−v_y, v_x)
        dpx = hsx + (-rel[pq, 1]) * ws - hgx - (-rel[pg, 1]) * wg
        dpy = hsy + rel[pq, 0] * ws - hgy - rel[pg, 0] * wg
        dcx = -rel[pq, 0] * ws ** 2 + rel[pg, 0] * wg ** 2
        dcy = -rel[pq, 1] * ws ** 2 + rel[pg, 1] * wg ** 2
        out[row] = (-(ax * dx + ay * dy) * wg ** 2 + 2.0 * wg * ((-ay) * dpx + ax * dpy)
                    + (ax * dcx + ay * dcy))


@njit(cache=True, error_model="numpy")
def _finish_rows(J: np.ndarray, phi: np.ndarray, P: np.ndarray, rel: np.ndarray,
                 sysi: np.ndarray, sysf: np.ndarray, pb: np.ndarray, rev: np.ndarray,
                 pri_i: np.ndarray, pri_f: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - jit
    """Per row of the Jacobians ``J`` (N, n, n): J⁻¹, written over J in place (the
    factorization of :func:`_lu_inverse`: no second table-sized array, whose first touch
    costs as much as the arithmetic), det J, h = J⁻¹ e_θ (the last column) and
    h' = −J⁻¹ Γ(q, h) (:func:`_gamma_row`); det 0 and NaN J⁻¹, h, h' where J is
    singular.  Returns (det, h, hp)."""
    N, n, _ = J.shape
    det = np.empty(N)
    h = np.empty((N, n))
    hp = np.empty((N, n))
    g = np.empty(n)
    M = np.empty((n, n))
    perm = np.empty(n, np.int64)
    for k in range(N):
        X = J[k]
        for i in range(n):
            for j in range(n):
                M[i, j] = X[i, j]
        det[k] = _lu_inverse(M, perm, X)
        if det[k] == 0.0:
            for i in range(n):
                h[k, i] = np.nan
                hp[k, i] = np.nan
                for j in range(n):
                    X[i, j] = np.nan
            continue
        for i in range(n):
            h[k, i] = X[i, n - 1]
        _gamma_row(h[k], phi[k], P[k], rel[k], sysi, sysf, pb, rev, pri_i, pri_f, g)
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += X[i, j] * g[j]
            hp[k, i] = -acc
    return det, h, hp


def _hermite5(t: np.ndarray, ta: np.ndarray, qa: np.ndarray, ha: np.ndarray,
              hpa: np.ndarray, tb: np.ndarray, qb: np.ndarray, hb: np.ndarray,
              hpb: np.ndarray) -> np.ndarray:
    """The quintic Hermite curve through (q, dq/dθ, d²q/dθ²) at θ = ``ta`` and at
    ``tb``, at θ = ``t`` (inside [ta, tb]: interpolation; beyond: extrapolation), by
    the basis of :mod:`toggledyn.kinematics.path` (``_H5``, the one the exact path
    interpolates its anchors with).  ``t``, ``ta``, ``tb`` (N,); the end values
    (N, nq) or (nq,).  Returns (N, nq)."""
    L = (tb - ta)[:, None]
    s = (t - ta) / (tb - ta)
    w = np.vander(s, 6, increasing=True) @ _H5.T  # (N, 6): each end value's weight
    return (w[:, 0:1] * qa + w[:, 3:4] * qb + L * (w[:, 1:2] * ha + w[:, 4:5] * hb)
            + (L * L) * (w[:, 2:3] * hpa + w[:, 5:6] * hpb))


def _predict(thetas: np.ndarray, idx: np.ndarray, f: int, b: int, Q: np.ndarray,
             H: np.ndarray, HP: np.ndarray) -> np.ndarray:
    """Predicted configurations (len(idx), nq) at the nodes ``thetas[idx]`` beyond the
    solved node ``f``: the Taylor step q + h δ + ½ h' δ² of node f (δ = θ − θ_f), or,
    when another solved node ``b`` lies behind it, the quintic Hermite curve through
    both (q, h = dq/dθ and h' of each, :func:`_hermite5`), whose error grows as
    δ³(δ + L)³ (L = |θ_f − θ_b|) against the Taylor step's δ³: a round's far nodes
    start orders of magnitude closer to the branch."""
    t = thetas[idx]
    if b == f:
        dt = (t - thetas[f])[:, None]
        return Q[f] + H[f] * dt + 0.5 * HP[f] * (dt * dt)
    one = np.ones(len(idx))
    return _hermite5(t, thetas[b] * one, Q[b], H[b], HP[b], thetas[f] * one, Q[f], H[f],
                     HP[f])


class BatchKinematics:
    """Batched residual, Jacobian, Γ and Newton solve of a compiled :class:`System`."""

    def __init__(self, system: System) -> None:
        s = self.s = system
        self.nr = len(s.rev_a)
        self.pri = [(pg, ps, gb, sb, np.asarray(u, float), phi0)
                    for pg, ps, gb, sb, u, phi0 in s.pri]
        self._compiled: tuple | None = None

    def _arrays(self) -> tuple:
        """The system's constraint data as the compiled Newton rows read them
        (:func:`_newton_rows`), built on first use."""
        if self._compiled is None:
            s = self.s
            if s.drive_kind == "revolute":
                ba, bb = s.drive_bodies
                drive_i, drive_f = [ba, bb, 0, 0], [float(s.op.offset), 0.0, 0.0]
            else:
                pg, ps, gb, sb, u, _ = s.drive_prismatic
                drive_i = [pg, ps, gb, sb]
                drive_f = [float(s.op.offset), float(u[0]), float(u[1])]
            sysi = np.array([s.nb, 0 if s.drive_kind == "revolute" else 1, *drive_i],
                            np.int64)
            sysf = np.array(drive_f, float)
            pri_i = np.array([[pg, ps, gb, sb] for pg, ps, gb, sb, _, _ in self.pri],
                             np.int64).reshape(-1, 4)
            pri_f = np.array([[u[0], u[1], phi0] for _, _, _, _, u, phi0 in self.pri],
                             float).reshape(-1, 3)
            rev = np.column_stack([s.rev_a, s.rev_b]).astype(np.int64).reshape(-1, 2)
            jidx = np.column_stack([s._jr, s._jc, s._jp, s._jcomp_src]).astype(
                np.int64).reshape(-1, 4)
            self._compiled = (sysi, sysf, np.ascontiguousarray(s._pb, np.int64),
                              np.ascontiguousarray(s._ps, float),
                              np.ascontiguousarray(s.r_fixed, float),
                              np.ascontiguousarray(s.phi_fixed, float), rev, pri_i, pri_f,
                              np.ascontiguousarray(s._J0, float), jidx,
                              np.ascontiguousarray(s._jsign, float))
        return self._compiled

    def pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """CG positions (N, nb_ext, 2) and angles (N, nb_ext) of all bodies."""
        s = self.s
        n, nb = q.shape[0], s.nb
        qb = q.reshape(n, nb, 3)
        nf = len(s.r_fixed)
        r = np.empty((n, nb + nf, 2))
        phi = np.empty((n, nb + nf))
        r[:, :nb] = qb[:, :, :2]
        phi[:, :nb] = qb[:, :, 2]
        if nf:
            r[:, nb:] = s.r_fixed
            phi[:, nb:] = s.phi_fixed
        return r, phi

    def coeffs(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Coefficients of CG positions (N, nb_ext, 2) and angles, zero for fixed bodies."""
        s = self.s
        n, nb = h.shape[0], s.nb
        hb = h.reshape(n, nb, 3)
        nf = len(s.r_fixed)
        hr = np.zeros((n, nb + nf, 2))
        hphi = np.zeros((n, nb + nf))
        hr[:, :nb] = hb[:, :, :2]
        hphi[:, :nb] = hb[:, :, 2]
        return hr, hphi

    def points(self, r: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Global positions and CG-relative vectors of the indexed points (N, np, 2)."""
        s = self.s
        pb, ps = s._pb, s._ps
        c, sn = np.cos(phi), np.sin(phi)  # per body, then per point
        c, sn = c[:, pb], sn[:, pb]
        rel = np.empty((*c.shape, 2))
        rel[..., 0] = c * ps[:, 0] - sn * ps[:, 1]
        rel[..., 1] = sn * ps[:, 0] + c * ps[:, 1]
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
            F[:, 2 * nr + 2 * k] = _dot(nG, P[:, ps] - P[:, pg])
            F[:, 2 * nr + 2 * k + 1] = phi[:, sb] - phi[:, gb] - phi0
        if s.drive_kind == "revolute":
            ba, bb = s.drive_bodies
            F[:, -1] = phi[:, bb] - phi[:, ba] + s.op.offset - theta
        else:
            pg, ps, gb, _sb, u, _ = s.drive_prismatic
            uG = _turn(np.asarray(u, float), phi[:, gb])
            F[:, -1] = _dot(uG, P[:, ps] - P[:, pg]) + s.op.offset - theta
        return F, r, phi, P, rel

    def _projection_rows(self, J: np.ndarray, row: int, aG: np.ndarray, pg: int, ps: int,
                         gb: int, sb: int, P: np.ndarray, prel: np.ndarray) -> None:
        s = self.s
        d = P[:, ps] - P[:, pg]
        cg, cs = s._cols(gb), s._cols(sb)
        if cg is not None:
            J[:, row, cg: cg + 2] -= aG
            J[:, row, cg + 2] += _dot(_perp(aG), d) - _dot(aG, prel[:, pg])
        if cs is not None:
            J[:, row, cs: cs + 2] += aG
            J[:, row, cs + 2] += _dot(aG, prel[:, ps])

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
        return (-_dot(aG, d) * wg**2 + 2.0 * wg * _dot(_perp(aG), dprime)
                + _dot(aG, dcent))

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

    def solve(self, theta: np.ndarray, q: np.ndarray, tol: float, maxit: int = 12,  # type: ignore[no-untyped-def]
              tight: float | None = None, compiled: bool = False):
        """Newton from the predictors ``q`` for every θ; then h and h'.

        A row is solved when its residual is below ``tol``; the iterations go on to
        ``tight`` (default ``tol``) while they may, so that the configurations are
        accurate well below ``tol`` when the predictors were far.  ``compiled``: the
        iteration, inverse and Γ row by row in compiled code (:func:`_newton_rows`,
        :func:`_finish_rows`; compiled on first use and cached on disk; for a square
        driven Jacobian, as every single-coordinate assembly has) instead of the
        array-wise numpy methods and :mod:`numpy.linalg` (the reference).

        Returns (ok mask, q, h, hp, P, rel, detJ, Jinv).
        """
        q = np.array(q, dtype=float)  # a copy: solved in place
        tight = tol if tight is None else min(tight, tol)
        s = self.s
        if compiled and s._J0.shape[0] == s.nq:  # Newton row by row in compiled code
            n = q.shape[0]
            npt = len(s._pb)
            phi = np.empty((n, s.nb + len(s.r_fixed)))
            P, rel = np.empty((n, npt, 2)), np.empty((n, npt, 2))
            J = np.empty((n, s.nq, s.nq))
            res = np.empty(n)
            _newton_rows(np.ascontiguousarray(theta, dtype=float), q, float(tight),
                         int(maxit), *self._arrays(), phi, P, rel, J, res)
            return self._finish(res < tol, q, J, phi, P, rel)
        F, _r, phi, P, rel = self.residual(q, theta)
        J = self.jacobian(phi, P, rel)
        res = np.max(np.abs(F), axis=1)
        # the rows still iterating: only they are re-evaluated (a row's residual,
        # Jacobian and points do not depend on the other rows)
        act = ~(res < tight) & np.all(np.isfinite(F), axis=1)
        for _ in range(maxit):
            if not act.any():
                break
            rows = np.nonzero(act)[0]
            try:
                dq = np.linalg.solve(J[rows], F[rows][..., None])[..., 0]
            except np.linalg.LinAlgError:
                break
            if len(rows) == len(q):  # every row: no gather and scatter
                q -= dq
                F, _r, phi, P, rel = self.residual(q, theta)
                J = self.jacobian(phi, P, rel)
                res = np.max(np.abs(F), axis=1)
                act = ~(res < tight) & np.all(np.isfinite(F), axis=1)
                continue
            q[rows] -= dq
            Fr, _r, phr, Pr, relr = self.residual(q[rows], theta[rows])
            F[rows], phi[rows], P[rows], rel[rows] = Fr, phr, Pr, relr
            J[rows] = self.jacobian(phr, Pr, relr)
            res[rows] = np.max(np.abs(Fr), axis=1)
            act[:] = False
            act[rows] = ~(res[rows] < tight) & np.all(np.isfinite(Fr), axis=1)
        ok = res < tol
        Jinv = np.full_like(J, np.nan)
        det = np.linalg.det(J)
        good = ok & (np.abs(det) > 0)
        if good.any():
            Jinv[good] = np.linalg.inv(J[good])
        h = Jinv[:, :, -1].copy()
        hp = -(Jinv @ self.gamma(phi, P, rel, h)[..., None])[..., 0]
        return good, q, h, hp, P, rel, det, Jinv

    def _finish(self, ok: np.ndarray, q: np.ndarray, J: np.ndarray, phi: np.ndarray,
                P: np.ndarray, rel: np.ndarray):  # type: ignore[no-untyped-def]
        """:meth:`solve`'s result from the converged rows ``ok``: the compiled inverse
        and determinant of each Jacobian, h = J⁻¹ e_θ and h' = −J⁻¹ Γ."""
        sysi, sysf, pb, _ps, _rf, _pf, rev, pri_i, pri_f, *_ = self._arrays()
        Jinv = np.ascontiguousarray(J)  # inverted in place
        det, h, hp = _finish_rows(Jinv, np.ascontiguousarray(phi), P, rel, sysi, sysf, pb,
                                  rev, pri_i, pri_f)
        good = ok & (np.abs(det) > 0)
        return good, q, h, hp, P, rel, det, Jinv

    # ------------------------------------------------------------ continuation
    def march(self, thetas: np.ndarray, i0: int, q0: np.ndarray, tol: float, scale: float,
              width: int = 24, max_width: int = 1200, grow: int = 4,
              guess: np.ndarray | None = None,
              coarse: int = 8) -> tuple[GridStates | None, bool]:
        """The branch through the configuration ``q0`` (solved at ``thetas[i0]``) at every
        node of the sorted grid ``thetas``, by batched continuation outwards from node
        ``i0``: each round predicts the next ``width`` nodes on each side from the last
        accepted node (the quintic Hermite curve through it and the front before it, by
        q, h and h', or the Taylor step of its q, h, h' in the first round; see
        :func:`_predict`) and solves them in one batched Newton solve.  A node is
        accepted when it converged, keeps the sign of det J and lies within the
        branch-jump bound of :class:`~toggledyn.kinematics.path.Path` (0.05 rad,
        0.05 ``scale``) of the Taylor step from its neighbour; the width grows ``grow``
        times (up to ``max_width``) after a fully accepted round and shrinks to the
        accepted part after a partial one (to the next node alone when no node was
        accepted; the march stops when that node is not).

        ``coarse`` (k > 1, for a grid of more than 16 k nodes): the march runs first on
        every k-th node (those of i0's residue and both ends; from ``guess`` there when
        one is given); the quintic Hermite curves through its states (q, h, h') predict
        every node, and all nodes are solved at once from them and kept when they pass
        the guess's tests below — most nodes then take no Newton iteration; when a test
        fails, the march runs on every node.  Without a ``guess``, a branch the coarse
        march cannot follow to both ends (a lock-up or a turning point inside the grid,
        where the nodes stop converging or det J changes sign) is reported incomplete
        at once, without the fine march: the caller locates the lock-up on the exact
        path; with one, the guess is tried on every node and then the march, as
        below.  The predictors only decide how
        many Newton iterations a node takes; the branch is what the node-to-node tests
        accept.

        ``guess`` (N, nq): configurations near the solution at every node (a nearby
        geometry's, or the exact Taylor line of a body translating on a fixed guide):
        all nodes are first solved at once from it, and kept when every node passes the
        same tests against its neighbour (and node i0 lies within the bound of
        ``q0``); otherwise the march runs.

        Returns (states, complete): ``complete`` is False when some node could not be
        reached on the branch (a lock-up or a turning point inside the grid); the
        states are then None.
        """
        n = len(thetas)
        fine = {"tight": 1e-2 * tol, "compiled": True}
        ang = np.zeros(self.s.nq, bool)
        ang[2::3] = True
        bound = np.where(ang, 0.05, 0.05 * scale)
        if coarse > 1 and n > 16 * coarse:
            ci = np.unique(np.concatenate([np.arange(i0 % coarse, n, coarse), [0, n - 1]]))
            j0 = int(np.searchsorted(ci, i0))
            cs, done = self.march(thetas[ci], j0, q0, tol, scale, width, max_width, grow,
                                  guess=None if guess is None else np.asarray(guess)[ci],
                                  coarse=1)
            if done and cs is not None:
                pos = np.clip(np.searchsorted(ci, np.arange(n), side="right") - 1, 0,
                              len(ci) - 2)
                guess = _hermite5(thetas, thetas[ci[pos]], cs.q[pos], cs.h[pos], cs.hp[pos],
                                  thetas[ci[pos + 1]], cs.q[pos + 1], cs.h[pos + 1],
                                  cs.hp[pos + 1])
            elif guess is None:
                return None, False
        if guess is not None:
            res = self.solve(thetas, np.asarray(guess, float), tol, **fine)
            good, q, h, hp, P, rel, det, Ji = res
            dt = np.diff(thetas)[:, None]
            jump = np.abs(q[1:] - (q[:-1] + h[:-1] * dt + 0.5 * hp[:-1] * dt * dt))
            if (good.all() and np.all(np.sign(det) == np.sign(det[i0]))
                    and np.all(jump <= bound) and np.all(np.abs(q[i0] - q0) <= bound)):
                return GridStates(np.asarray(thetas, float), q, h, hp, P, rel, det, Ji), True
        nq = self.s.nq
        npt = len(self.s._pb)
        Q = np.full((n, nq), np.nan)
        H, HP = np.full((n, nq), np.nan), np.full((n, nq), np.nan)
        PP, RR = np.zeros((n, npt, 2)), np.zeros((n, npt, 2))
        DET, JI = np.zeros(n), np.zeros((n, nq, nq))

        def keep(idx: np.ndarray, res: tuple, sel: np.ndarray) -> None:
            _, q, h, hp, P, rel, det, Ji = res
            Q[idx], H[idx], HP[idx] = q[sel], h[sel], hp[sel]
            PP[idx], RR[idx], DET[idx], JI[idx] = P[sel], rel[sel], det[sel], Ji[sel]
        res0 = self.solve(thetas[i0:i0 + 1], np.asarray(q0, float)[None], tol, **fine)
        if not res0[0][0]:
            return None, False
        keep(np.array([i0]), res0, np.array([0]))
        front = {+1: i0, -1: i0}
        back = {+1: i0, -1: i0}  # the front before the last round's (its Hermite base)
        w = {+1: width, -1: width}
        open_ = {d for d in (+1, -1) if (i0 < n - 1 if d > 0 else i0 > 0)}
        while open_:
            segs: list[tuple[int, np.ndarray]] = []
            preds = []
            for d in sorted(open_):
                f = front[d]
                end = min(n - 1, f + w[d]) if d > 0 else max(0, f - w[d])
                idx = np.arange(f + d, end + d, d)
                preds.append(_predict(thetas, idx, f, back[d], Q, H, HP))
                segs.append((d, idx))
            all_idx = np.concatenate([idx for _, idx in segs])
            res = self.solve(thetas[all_idx], np.concatenate(preds), tol, **fine)
            good, q, h, hp, _P, _rel, det, _ = res
            start = 0
            for d, idx in segs:
                sl = slice(start, start + len(idx))
                start += len(idx)
                f = front[d]
                # each node against the Taylor step from the one before it
                prev_q = np.vstack([Q[f][None], q[sl][:-1]])
                prev_h = np.vstack([H[f][None], h[sl][:-1]])
                prev_hp = np.vstack([HP[f][None], hp[sl][:-1]])
                prev_t = np.concatenate([[thetas[f]], thetas[idx][:-1]])
                dt = (thetas[idx] - prev_t)[:, None]
                jump = np.abs(q[sl] - (prev_q + prev_h * dt + 0.5 * prev_hp * dt * dt))
                ok = (good[sl] & (np.sign(det[sl]) == np.sign(DET[f]))
                      & np.all(jump <= bound, axis=1))
                a = len(idx) if ok.all() else int(np.argmin(ok))
                if a:
                    keep(idx[:a], res, np.arange(sl.start, sl.start + a))
                    back[d] = f
                    front[d] = int(idx[a - 1])
                if a == len(idx):
                    w[d] = min(grow * w[d], max_width)
                elif a == 0 and w[d] == 1:
                    return None, False
                else:  # the accepted part, or the next node alone when none was
                    w[d] = max(1, a)
                if front[d] == (n - 1 if d > 0 else 0):
                    open_.discard(d)
        return GridStates(np.asarray(thetas, float), Q, H, HP, PP, RR, DET, JI), True

    # ------------------------------------------------------------ coefficients
    def point_coeffs(self, rel: np.ndarray, h: np.ndarray,
                     idx: np.ndarray | None = None) -> np.ndarray:
        """dP/dθ of the indexed points (all, or those in ``idx``), (N, np, 2), m/rad — as
        :meth:`System.point_velocity_coeff`."""
        hr, hphi = self.coeffs(h)
        pb = self.s._pb if idx is None else self.s._pb[idx]
        rl = rel if idx is None else rel[:, idx]
        return hr[:, pb] + _perp(rl) * hphi[:, pb][..., None]

    def point_states(self, ref: str, q: np.ndarray,
                     h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position (N, 2) m and dP/dθ (N, 2) of any point ``"body.point"`` — as
        :meth:`System.point_state`."""
        bi, loc = self.s.local_point(ref, ref)
        r, phi = self.pose(q)
        hr, hphi = self.coeffs(h)
        rl = _turn(loc, phi[:, bi])
        return r[:, bi] + rl, hr[:, bi] + _perp(rl) * hphi[:, bi, None]

    def joint_coordinate(self, joint: str, q: np.ndarray,
                         h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(value, d value/dθ) of a joint's relative coordinate (rad or m), (N,) each —
        as :func:`toggledyn.kinematics.channels.joint_coordinate`."""
        s = self.s
        j = s.mech.joint(joint)
        _, phi = self.pose(q)
        _, hphi = self.coeffs(h)
        if isinstance(j, Prismatic):
            Pg, vg = self.point_states(j.guide, q, h)
            Ps, vs = self.point_states(j.slider, q, h)
            gb = s.ext_index[j.guide.split(".")[0]]
            u = np.array(j.axis, float) / np.hypot(*j.axis)
            uG = _turn(u, phi[:, gb])
            d = Ps - Pg
            return (_dot(uG, d),
                    _dot(_perp(uG), d) * hphi[:, gb] + _dot(uG, vs - vg))
        ba = s.ext_index[j.a.split(".")[0]]
        bb = s.ext_index[j.b.split(".")[0]]
        return phi[:, bb] - phi[:, ba], hphi[:, bb] - hphi[:, ba]

    def channel(self, ch: Channel, theta: np.ndarray, q: np.ndarray,
                h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(value, d value/dθ) of a geometric channel (``theta``, ``body``, ``point``,
        ``joint``), (N,) each — as :func:`toggledyn.kinematics.channels.evaluate` and
        :func:`~toggledyn.kinematics.channels.coefficient`."""
        if ch.kind == "theta":
            return np.asarray(theta, float).copy(), np.ones(len(theta))
        if ch.kind == "body":
            body, what = ch.args
            i = self.s.ext_index[body]
            r, phi = self.pose(q)
            hr, hphi = self.coeffs(h)
            if what == "angle":
                return phi[:, i].copy(), hphi[:, i].copy()
            c = 0 if what == "x" else 1
            return r[:, i, c].copy(), hr[:, i, c].copy()
        if ch.kind == "point":
            body, point, what = ch.args
            P, v = self.point_states(f"{body}.{point}", q, h)
            c = 0 if what == "x" else 1
            return P[:, c].copy(), v[:, c].copy()
        if ch.kind == "joint":
            return self.joint_coordinate(ch.args[0], q, h)
        raise ValueError(f"channel {ch.name!r} is not a geometric channel")

    def joint_rates(self, joints: list[JointSpec], q: np.ndarray, h: np.ndarray,
                    P: np.ndarray, rel: np.ndarray) -> np.ndarray:
        """Relative rotation (rad/rad) or sliding (m/rad) coefficient of every joint,
        (N, nj) — as :meth:`Kinetostatics.rates`."""
        r, phi = self.pose(q)
        hr, hphi = self.coeffs(h)
        out = np.empty((q.shape[0], len(joints)))
        for k, jf in enumerate(joints):
            if jf.kind == "revolute":
                out[:, k] = hphi[:, jf.b] - hphi[:, jf.a]
            else:
                uG = _turn(np.asarray(jf.axis, float), phi[:, jf.a])
                ip = jf.p_slider
                bs = self.s._pb[ip]
                vs = hr[:, bs] + _perp(rel[:, ip]) * hphi[:, bs, None]
                dg = P[:, ip] - r[:, jf.a]
                vg = hr[:, jf.a] + _perp(dg) * hphi[:, jf.a, None]
                out[:, k] = _dot(uG, vs - vg)
        return out

    def unit_wrenches(self, joints: list[JointSpec], q: np.ndarray, P: np.ndarray,
                      rel: np.ndarray) -> np.ndarray:
        """Generalized forces (N, nq, nj) of a unit friction action at each joint — as
        :meth:`Kinetostatics._unit_wrenches`: +1 N·m on body b and −1 N·m on body a
        (revolute); +1 N along the guide axis on the slider and −1 N on the guide at the
        same point (prismatic)."""
        s = self.s
        n, nb = q.shape[0], s.nb
        W = np.zeros((n, len(joints), nb + 1 + len(s.fixed), 3))
        r, phi = self.pose(q)
        for k, jf in enumerate(joints):
            if jf.kind == "revolute":
                W[:, k, jf.b, 2] = 1.0
                W[:, k, jf.a, 2] = -1.0
            else:
                uG = _turn(np.asarray(jf.axis, float), phi[:, jf.a])
                ip = jf.p_slider
                rs = rel[:, ip]
                W[:, k, jf.b, :2] += uG
                W[:, k, jf.b, 2] += rs[:, 0] * uG[:, 1] - rs[:, 1] * uG[:, 0]
                dg = P[:, ip] - r[:, jf.a]
                W[:, k, jf.a, :2] -= uG
                W[:, k, jf.a, 2] -= dg[:, 0] * uG[:, 1] - dg[:, 1] * uG[:, 0]
        return np.transpose(W[:, :, :nb].reshape(n, len(joints), -1), (0, 2, 1))

    def kinetic_coefficients(self, h: np.ndarray) -> np.ndarray:
        """Each free body's kinetic energy per unit θ'² (N, nb), J/(rad/s)² — as
        :meth:`Dynamics.kinetic_energy` at θ' = 1."""
        m = self.s.mass_diag
        e = (m * h * h).reshape(h.shape[0], self.s.nb, 3)
        return 0.5 * (e[..., 0] + e[..., 1] + e[..., 2])
