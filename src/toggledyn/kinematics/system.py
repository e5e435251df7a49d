"""A mechanism compiled for one operation: coordinates, constraints and their derivatives.

Coordinates are absolute: for every free body its centre of gravity (x, y) in m and
its angle φ in rad, stacked as ``q = [x₀, y₀, φ₀, x₁, …]``.  Ground and the bodies an
operation locks are *fixed* bodies: they carry points but no coordinates.

The constraints Φ(q) = 0 are two rows per joint.  The driving constraint
θ(q) − θ = 0 closes the square system, whose Jacobian ``J = [Φ_q; θ_q]`` gives
the kinematic coefficients exactly (no finite differences)::

    J h  = e_n                 (h  = dq/dθ)
    J h' = −Γ(q, h)            (h' = d²q/dθ²; Γ collects the terms quadratic in h)

All quantities are SI.  Functions here are pure numpy and do no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from toggledyn.errors import ModelError
from toggledyn.model.elements import GROUND, Mechanism, Operation, Prismatic, Revolute
from toggledyn.model.validation import split_ref


def rot(phi: np.ndarray | float) -> np.ndarray:
    """Rotation matrices for angles ``phi`` (rad); shape ``(..., 2, 2)``."""
    phi = np.asarray(phi, dtype=float)
    c, s = np.cos(phi), np.sin(phi)
    out = np.empty((*phi.shape, 2, 2))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    return out


def perp(v: np.ndarray) -> np.ndarray:
    """Rotate vectors by +90°: (x, y) → (−y, x)."""
    out = np.empty(np.shape(v))
    out[..., 0] = -v[..., 1]
    out[..., 1] = v[..., 0]
    return out


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Planar cross product a × b (scalar z component)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


@dataclass(frozen=True)
class KinState:
    """Kinematic state of a compiled system at one value of θ.

    ``q``: coordinates; ``h``: first-order coefficients dq/dθ; ``hp``: second-order
    d²q/dθ²; ``P``: global positions of the system's indexed points (m);
    ``rel``: those points relative to their body's CG (m); ``detJ``: determinant of
    the driven Jacobian (its sign follows the assembly branch); ``Jinv``: its inverse
    (kept for the reaction solves of kinetostatics).
    """

    theta: float
    q: np.ndarray
    h: np.ndarray
    hp: np.ndarray
    P: np.ndarray
    rel: np.ndarray
    detJ: float
    Jinv: np.ndarray | None = None


class System:
    """A :class:`Mechanism` compiled for one :class:`Operation`.

    Parameters
    ----------
    mech, op:
        The description and the operation (its coordinate and locked bodies).
    """

    def __init__(self, mech: Mechanism, op: Operation,
                 coordinates: tuple[tuple[str, float], ...] = ()) -> None:
        self.mech = mech
        self.op = op
        #: further independent coordinates (joint name, offset) of an assembly with more
        #: than one degree of freedom: revolute joints whose relative angle rows follow
        #: the driver's row of the Jacobian (linear in q: no Γ term)
        self.extra_coordinates = tuple(coordinates)
        locked = set(op.locked)
        self.free = [b for b in mech.bodies if b.name not in locked]
        self.fixed = [b for b in mech.bodies if b.name in locked]
        if not self.free:
            raise ModelError("every body is locked: nothing can move", f"operation {op.name}")
        self.nb = len(self.free)
        self.nq = 3 * self.nb
        self.body_index = {b.name: i for i, b in enumerate(self.free)}
        # extended body table: free bodies, then ground, then locked bodies
        self.ext_index = dict(self.body_index)
        self.ext_index[GROUND] = self.nb
        for k, b in enumerate(self.fixed):
            self.ext_index[b.name] = self.nb + 1 + k
        r_fix = [np.zeros(2)]
        phi_fix = [0.0]
        for b in self.fixed:
            r_fix.append(self._drawn_cg(b))
            phi_fix.append(b.pose[2])
        self.r_fixed = np.array(r_fix)
        self.phi_fixed = np.array(phi_fix)
        self._zeros_fixed2 = np.zeros_like(self.r_fixed)
        self._zeros_fixed = np.zeros_like(self.phi_fixed)
        self.mass = np.array([b.mass for b in self.free])
        self.inertia = np.array([b.inertia for b in self.free])
        self.mass_diag = np.column_stack([self.mass, self.mass, self.inertia]).ravel()

        # point table
        self._pt_body: list[int] = []
        self._pt_local: list[np.ndarray] = []
        self.point_index: dict[str, int] = {}
        self._compile_joints()
        self._compile_driver()
        self._compile_jacobian_template()

    # ------------------------------------------------------------------ points
    @staticmethod
    def _drawn_cg(body) -> np.ndarray:  # type: ignore[no-untyped-def]
        x, y, a = body.pose
        return np.array([x, y]) + rot(a) @ np.array(body.cg)

    def local_point(self, ref: str, where: str) -> tuple[int, np.ndarray]:
        """Extended body index and CG-relative body-frame vector of ``"body.point"``."""
        body, point = split_ref(ref, where)
        if body == GROUND:
            return self.nb, np.array(self.mech.ground[point], dtype=float)
        b = self.mech.body(body)
        p = np.zeros(2) if point == "cg" else np.array(b.points[point], dtype=float)
        return self.ext_index[body], p - np.array(b.cg)

    def add_point(self, ref: str, where: str = "") -> int:
        """Index of ``ref`` in the point table, adding it when new.

        Points must be registered before any :class:`KinState` is made (the force set and
        the path do this); other points are evaluated with :meth:`point_state`.
        """
        if ref not in self.point_index:
            if getattr(self, "sealed", False):
                raise RuntimeError(f"point {ref!r} registered after the system was sealed")
            bi, s = self.local_point(ref, where or ref)
            self.point_index[ref] = len(self._pt_body)
            self._pt_body.append(bi)
            self._pt_local.append(s)
            self._pb = np.array(self._pt_body, dtype=int)
            self._ps = np.array(self._pt_local, dtype=float).reshape(-1, 2)
        return self.point_index[ref]

    def point_state(self, ref: str, ks: KinState) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position (m), dP/dθ and d²P/dθ² of any point ``"body.point"`` at ``ks``."""
        bi, s = self.local_point(ref, ref)
        r, phi = self.ext_pose(ks.q)
        hr, hphi = self.ext_coeff(ks.h)
        hpr, hpphi = self.ext_coeff(ks.hp)
        rl = rot(phi[bi]) @ s
        return (r[bi] + rl, hr[bi] + perp(rl) * hphi[bi],
                hpr[bi] + perp(rl) * hpphi[bi] - rl * hphi[bi] ** 2)

    def ext_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """CG positions (nb_ext, 2) and angles (nb_ext,) of free and fixed bodies."""
        qb = q.reshape(self.nb, 3)
        r = np.concatenate((qb[:, :2], self.r_fixed))
        phi = np.concatenate((qb[:, 2], self.phi_fixed))
        return r, phi

    def ext_coeff(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Coefficients of CG positions and angles, zero for fixed bodies."""
        hb = h.reshape(self.nb, 3)
        hr = np.concatenate((hb[:, :2], self._zeros_fixed2))
        hphi = np.concatenate((hb[:, 2], self._zeros_fixed))
        return hr, hphi

    def points(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Global positions and CG-relative global vectors of the indexed points."""
        r, phi = self.ext_pose(q)
        rel = np.einsum("nij,nj->ni", rot(phi[self._pb]), self._ps)
        return r[self._pb] + rel, rel

    def point_velocity_coeff(self, rel: np.ndarray, h: np.ndarray,
                             idx: np.ndarray | None = None) -> np.ndarray:
        """dP/dθ of indexed points (all, or those in ``idx``), m/rad."""
        pb = self._pb if idx is None else self._pb[idx]
        rl = rel if idx is None else rel[idx]
        hr, hphi = self.ext_coeff(h)
        return hr[pb] + perp(rl) * hphi[pb][:, None]

    # ------------------------------------------------------------- constraints
    def _compile_joints(self) -> None:
        rev_a, rev_b, pri = [], [], []
        self.rev_names: list[str] = []
        self.pri_names: list[str] = []
        for j in self.mech.joints:
            where = f"joint {j.name}"
            ends = (j.a, j.b) if isinstance(j, Revolute) else (j.guide, j.slider)
            if all(self.ext_index.get(e.split(".")[0], 0) >= self.nb for e in ends):
                continue  # both ends fixed (ground or locked): no constraint on the motion
            if isinstance(j, Revolute):
                rev_a.append(self.add_point(j.a, where))
                rev_b.append(self.add_point(j.b, where))
                self.rev_names.append(j.name)
            elif isinstance(j, Prismatic):
                pg = self.add_point(j.guide, where)
                ps = self.add_point(j.slider, where)
                gb = self._pt_body[pg]
                sb = self._pt_body[ps]
                u = np.array(j.axis, float) / math.hypot(*j.axis)
                phi0 = self._drawn_angle(sb) - self._drawn_angle(gb)
                pri.append((pg, ps, gb, sb, u, phi0))
                self.pri_names.append(j.name)
        self.rev_a = np.array(rev_a, dtype=int)
        self.rev_b = np.array(rev_b, dtype=int)
        self.pri = pri
        self.n_constraints = 2 * len(rev_a) + 2 * len(pri)
        # row offsets: revolute joints first, then prismatic
        self.joint_rows: dict[str, slice] = {}
        for k, n in enumerate(self.rev_names):
            self.joint_rows[n] = slice(2 * k, 2 * k + 2)
        base = 2 * len(rev_a)
        for k, n in enumerate(self.pri_names):
            self.joint_rows[n] = slice(base + 2 * k, base + 2 * k + 2)

    def _drawn_angle(self, ext_body: int) -> float:
        if ext_body < self.nb:
            return self.free[ext_body].pose[2]
        return float(self.phi_fixed[ext_body - self.nb])

    def _cols(self, ext_body: int) -> int | None:
        return 3 * ext_body if ext_body < self.nb else None

    def _compile_driver(self) -> None:
        op = self.op
        j = self.mech.joint(op.coordinate)
        self.driver = j
        if isinstance(j, Revolute):
            ba = self._pt_body[self.point_index[j.a]]
            bb = self._pt_body[self.point_index[j.b]]
            self.drive_kind = "revolute"
            self.drive_bodies = (ba, bb)
        else:
            k = self.pri_names.index(j.name)
            self.drive_kind = "prismatic"
            self.drive_prismatic = self.pri[k]
        self.extra_rows: list[tuple[int, int, float]] = []
        for name, offset in self.extra_coordinates:
            jx = self.mech.joint(name)
            if not isinstance(jx, Revolute) or jx.name not in self.rev_names:
                raise ModelError(f"joint {name!r}: a further coordinate of an assembly with "
                                 "several degrees of freedom must be a revolute joint of "
                                 "that assembly", f"operation {op.name}")
            self.extra_rows.append((self._pt_body[self.point_index[jx.a]],
                                    self._pt_body[self.point_index[jx.b]], float(offset)))

    def _phi(self, q: np.ndarray, P: np.ndarray) -> np.ndarray:
        out = np.empty(self.n_constraints)
        nr = len(self.rev_a)
        if nr:
            out[: 2 * nr] = (P[self.rev_a] - P[self.rev_b]).ravel()
        _, phi = self.ext_pose(q)
        for k, (pg, ps, gb, sb, u, phi0) in enumerate(self.pri):
            n = perp(rot(phi[gb]) @ u)
            out[2 * nr + 2 * k] = n @ (P[ps] - P[pg])
            out[2 * nr + 2 * k + 1] = phi[sb] - phi[gb] - phi0
        return out

    def coordinate(self, q: np.ndarray, P: np.ndarray | None = None) -> float:
        """The generalized coordinate θ of configuration ``q`` (rad or m)."""
        if P is None:
            P, _ = self.points(q)
        _, phi = self.ext_pose(q)
        if self.drive_kind == "revolute":
            ba, bb = self.drive_bodies
            return float(phi[bb] - phi[ba] + self.op.offset)
        pg, ps, gb, _sb, u, _ = self.drive_prismatic
        return float((rot(phi[gb]) @ u) @ (P[ps] - P[pg]) + self.op.offset)

    def coordinates(self, q: np.ndarray, P: np.ndarray | None = None) -> np.ndarray:
        """All independent coordinates of configuration ``q``: the driver's θ, then the
        further coordinates' relative angles (rad)."""
        _, phi = self.ext_pose(q)
        return np.array([self.coordinate(q, P)] + [float(phi[bb] - phi[ba] + off)
                                                    for ba, bb, off in self.extra_rows])

    def _compile_jacobian_template(self) -> None:
        """Constant entries of the Jacobian and the index arrays of the others."""
        J0 = np.zeros((self.n_constraints + 1 + len(self.extra_rows), self.nq))
        rows, cols, pts, comps, signs = [], [], [], [], []
        for k in range(len(self.rev_a)):
            for pidx, sign in ((int(self.rev_a[k]), 1.0), (int(self.rev_b[k]), -1.0)):
                c = self._cols(self._pt_body[pidx])
                if c is None:
                    continue
                J0[2 * k, c] += sign
                J0[2 * k + 1, c + 1] += sign
                for comp in (0, 1):
                    rows.append(2 * k + comp)
                    cols.append(c + 2)
                    pts.append(pidx)
                    comps.append(comp)
                    signs.append(sign)
        base = 2 * len(self.rev_a)
        for k, (_pg, _ps, gb, sb, _u, _) in enumerate(self.pri):
            cs, cg = self._cols(sb), self._cols(gb)
            if cs is not None:
                J0[base + 2 * k + 1, cs + 2] += 1.0
            if cg is not None:
                J0[base + 2 * k + 1, cg + 2] -= 1.0
        if self.drive_kind == "revolute":
            ba, bb = self.drive_bodies
            if (c := self._cols(bb)) is not None:
                J0[self.n_constraints, c + 2] += 1.0
            if (c := self._cols(ba)) is not None:
                J0[self.n_constraints, c + 2] -= 1.0
        for i, (ba, bb, _off) in enumerate(self.extra_rows):
            if (c := self._cols(bb)) is not None:
                J0[self.n_constraints + 1 + i, c + 2] += 1.0
            if (c := self._cols(ba)) is not None:
                J0[self.n_constraints + 1 + i, c + 2] -= 1.0
        self._J0 = J0
        self._jr = np.array(rows, dtype=int)
        self._jc = np.array(cols, dtype=int)
        self._jp = np.array(pts, dtype=int)
        # d(P)/dφ = perp(rel) = (−rel_y, rel_x): component 0 takes −rel_y, 1 takes rel_x
        self._jcomp_src = np.array([1 if c == 0 else 0 for c in comps], dtype=int)
        self._jsign = np.array([(-s if c == 0 else s) for c, s in zip(comps, signs, strict=True)])

    def jacobian(self, q: np.ndarray, P: np.ndarray, rel: np.ndarray) -> np.ndarray:
        """Driven Jacobian ``[Φ_q; θ_q]`` ((n_constraints + 1) × nq; square when mobile once)."""
        J = self._J0.copy()
        if len(self._jr):
            J[self._jr, self._jc] += self._jsign * rel[self._jp, self._jcomp_src]
        if self.pri or self.drive_kind == "prismatic":
            prel = perp(rel)
            _, phi = self.ext_pose(q)
            base = 2 * len(self.rev_a)
            for k, (pg, ps, gb, sb, u, _) in enumerate(self.pri):
                self._projection_row(J[base + 2 * k], perp(rot(phi[gb]) @ u), pg, ps, gb, sb, P,
                                     prel)
            if self.drive_kind == "prismatic":
                pg, ps, gb, sb, u, _ = self.drive_prismatic
                self._projection_row(J[self.n_constraints], rot(phi[gb]) @ u, pg, ps, gb, sb, P,
                                     prel)
        return J

    def _projection_row(self, row: np.ndarray, aG: np.ndarray, pg: int, ps: int, gb: int,
                        sb: int, P: np.ndarray, prel: np.ndarray) -> None:
        """Gradient of g = aG · (P_s − P_g), aG fixed in the guide body."""
        d = P[ps] - P[pg]
        cg, cs = self._cols(gb), self._cols(sb)
        if cg is not None:
            row[cg: cg + 2] -= aG
            row[cg + 2] += perp(aG) @ d - aG @ prel[pg]
        if cs is not None:
            row[cs: cs + 2] += aG
            row[cs + 2] += aG @ prel[ps]

    def gamma(self, q: np.ndarray, P: np.ndarray, rel: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Γ(q, h): the part of d²[Φ; θ(q)]/dθ² quadratic in h (so J h' = −Γ)."""
        out = np.zeros(self.n_constraints + 1)
        hr, hphi = self.ext_coeff(h)
        pb = self._pb
        nr = len(self.rev_a)
        if nr:
            ca = -rel[self.rev_a] * (hphi[pb[self.rev_a]] ** 2)[:, None]
            cb = -rel[self.rev_b] * (hphi[pb[self.rev_b]] ** 2)[:, None]
            out[: 2 * nr] = (ca - cb).ravel()
        _, phi = self.ext_pose(q)
        for k, (pg, ps, gb, sb, u, _) in enumerate(self.pri):
            aG = perp(rot(phi[gb]) @ u)
            out[2 * nr + 2 * k] = self._projection_gamma(aG, pg, ps, gb, sb, P, rel, hr, hphi)
        if self.drive_kind == "prismatic":
            pg, ps, gb, sb, u, _ = self.drive_prismatic
            aG = rot(phi[gb]) @ u
            out[-1] = self._projection_gamma(aG, pg, ps, gb, sb, P, rel, hr, hphi)
        return out

    @staticmethod
    def _projection_gamma(aG: np.ndarray, pg: int, ps: int, gb: int, sb: int, P: np.ndarray,
                          rel: np.ndarray, hr: np.ndarray, hphi: np.ndarray) -> float:
        d = P[ps] - P[pg]
        wg, ws = hphi[gb], hphi[sb]
        dprime = hr[sb] + perp(rel[ps]) * ws - hr[gb] - perp(rel[pg]) * wg
        dcent = -rel[ps] * ws**2 + rel[pg] * wg**2
        return float(-(aG @ d) * wg**2 + 2.0 * wg * (perp(aG) @ dprime) + aG @ dcent)

    # ----------------------------------------------------------- drawn guess
    def drawn_q(self) -> np.ndarray:
        """Coordinates of the drawing position (the assembly's starting guess)."""
        q = np.empty(self.nq)
        for i, b in enumerate(self.free):
            q[3 * i: 3 * i + 2] = self._drawn_cg(b)
            q[3 * i + 2] = b.pose[2]
        return q

    def length_scale_cached(self) -> float:
        """:meth:`length_scale`, computed once."""
        if getattr(self, "_lscale", None) is None:
            self._lscale = self.length_scale()
        return self._lscale

    def length_scale(self) -> float:
        """A characteristic size of the mechanism (m), for tolerances."""
        pts = self.points(self.drawn_q())[0]
        if len(pts) < 2:
            return 1.0
        ext = float(np.max(np.ptp(pts, axis=0)))
        return ext if ext > 0 else 1.0

    def grubler(self) -> int:
        """Grübler–Kutzbach mobility count 3·n_free − Σ constraints (without driver)."""
        return self.nq - self.n_constraints

    def constraint_rank(self, q: np.ndarray) -> int:
        """Mobility from the constraint Jacobian: nq − rank(Φ_q) at ``q``."""
        P, rel = self.points(q)
        J = (self.jacobian(q, P, rel)[:self.n_constraints] if self.n_constraints
             else np.zeros((0, self.nq)))
        if J.shape[0] == 0:
            return self.nq
        s = np.linalg.svd(J, compute_uv=False)
        rank = int(np.sum(s > 1e-9 * max(1.0, s[0])))
        return self.nq - rank
