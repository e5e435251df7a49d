"""Joint reactions by the matrix method, and Coulomb joint friction.

Equations of motion in body coordinates, with the driving constraint of the
operation's coordinate θ:

    M_b q̈ = Q + Q_f − Jᵀ [λ; μ],      q̈ = h θ'' + h' θ'²,      J = [Φ_q; θ_q]

so the multipliers follow from one product with the inverse Jacobian already
computed for the kinematic coefficients:  [λ; μ] = J⁻ᵀ (Q + Q_f − M_b q̈).
For a motion that satisfies the generalized equation of motion μ = 0; for a
prescribed motion −μ is the drive torque (force) the motion needs (matrix method),
which must equal I θ'' + C θ'² − M − M_f (virtual work).

Reactions: a revolute joint's multipliers are the force (N, global) that body ``a``
exerts on body ``b``; a prismatic joint's are the normal force on the slider (N, along
the guide normal) and the moment it carries (N·m).

Coulomb friction (magnitudes F_j ≥ 0):

* revolute: torque μ r_pin |R| opposing the relative rotation (friction circle);
* prismatic: force μ (|F₁| + |F₂|) opposing the sliding, where F₁, F₂ are the edge
  loads that carry the normal force and the moment over the bearing length
  (μ |N| when no length is given);
* both plus an optional viscous term.

The magnitudes depend on the reactions, which depend on θ'' and on the friction
itself; :meth:`Kinetostatics.solve` makes them consistent by fixed-point iteration
(the map contracts by about μ r_pin / link length).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from toggledyn.dynamics.forces import ForceEval
from toggledyn.errors import FrictionLockError
from toggledyn.kinematics.multipath import MultiState
from toggledyn.kinematics.system import KinState, System, cross, perp, rot
from toggledyn.model.elements import Prismatic, Revolute

#: a joint's relative rate (R θ')ⱼ no larger than this fraction of Σᵢ |Rⱼᵢ θᵢ'| is at
#: rounding level (the drift of a stuck joint): the joint is at relative rest
REL_RATE_NOISE = 1e-12


@dataclass(frozen=True)
class JointFriction:
    """Friction data of one joint, compiled."""

    name: str
    kind: str  # "revolute" | "prismatic"
    rows: slice
    mu: float
    mu_static: float
    radius: float  # pin radius (revolute); unused for prismatic
    length: float  # bearing length (prismatic)
    viscous: float
    a: int  # extended body index (revolute: a; prismatic: guide)
    b: int  # extended body index (revolute: b; prismatic: slider)
    p_slider: int = -1  # point index of the slider point (prismatic)
    p_guide: int = -1
    axis: tuple[float, float] = (1.0, 0.0)


@dataclass
class KinetoState:
    """Consistent solution at one state: θ'' (``alpha``), multipliers, friction.

    ``lam``: all multipliers (the last is the driver's μ); ``F``: friction magnitudes
    per joint (N·m or N); ``rate``: relative rotation/sliding coefficient per joint;
    ``Mf``: generalized friction moment; ``Qf``: friction generalized forces;
    ``iterations`` of the fixed point.
    """

    alpha: float
    lam: np.ndarray
    F: np.ndarray
    rate: np.ndarray
    Mf: float
    Qf: np.ndarray
    iterations: int


class Kinetostatics:
    """Reaction and friction solver for a compiled :class:`System`."""

    def __init__(self, system: System) -> None:
        self.sys = system
        self.joints: list[JointFriction] = []
        for j in system.mech.joints:
            if j.name not in system.joint_rows:
                continue  # both ends fixed: the joint does not act on the motion
            rows = system.joint_rows[j.name]
            if isinstance(j, Revolute):
                a = system.ext_index[j.a.split(".")[0]]
                b = system.ext_index[j.b.split(".")[0]]
                self.joints.append(JointFriction(
                    j.name, "revolute", rows, j.mu,
                    j.mu if j.mu_static is None else j.mu_static, j.pin_radius, 0.0,
                    j.viscous, a, b))
            elif isinstance(j, Prismatic):
                g = system.ext_index[j.guide.split(".")[0]]
                s = system.ext_index[j.slider.split(".")[0]]
                n = math.hypot(*j.axis)
                self.joints.append(JointFriction(
                    j.name, "prismatic", rows, j.mu,
                    j.mu if j.mu_static is None else j.mu_static, 0.0, j.length, j.viscous,
                    g, s, system.point_index[j.slider], system.point_index[j.guide],
                    (j.axis[0] / n, j.axis[1] / n)))
        self.nj = len(self.joints)
        rev = [k for k, jf in enumerate(self.joints) if jf.kind == "revolute"]
        self._rev = (np.array(rev, dtype=int),
                     np.array([self.joints[k].rows.start for k in rev], dtype=int),
                     np.array([self.joints[k].rows.start + 1 for k in rev], dtype=int))
        self._pri = [k for k, jf in enumerate(self.joints) if jf.kind == "prismatic"]
        self._rev_a = np.array([self.joints[k].a for k in rev], dtype=int)
        self._rev_b = np.array([self.joints[k].b for k in rev], dtype=int)
        self._mu = np.array([jf.mu for jf in self.joints])
        self._mu_s = np.array([jf.mu_static for jf in self.joints])
        self._rad = np.array([jf.radius if jf.kind == "revolute" else 1.0 for jf in self.joints])
        self._visc = np.array([jf.viscous for jf in self.joints])
        self._F_last: np.ndarray | None = None  # warm start of the friction Newton solve
        self.has_friction = any(jf.mu > 0 or jf.mu_static > 0 or jf.viscous > 0
                                for jf in self.joints)

    # ------------------------------------------------------------ geometry
    def rates(self, ks: KinState) -> np.ndarray:
        """Relative rotation (rad/rad) or sliding (m/rad) coefficient of every joint."""
        s = self.sys
        hr, hphi = s.ext_coeff(ks.h)
        out = np.empty(self.nj)
        for k, jf in enumerate(self.joints):
            if jf.kind == "revolute":
                out[k] = hphi[jf.b] - hphi[jf.a]
            else:
                _, phi = s.ext_pose(ks.q)
                uG = rot(phi[jf.a]) @ np.array(jf.axis)
                vs = s.point_velocity_coeff(ks.rel, ks.h, np.array([jf.p_slider]))[0]
                # velocity of the guide's material point under the slider
                dg = ks.P[jf.p_slider] - s.ext_pose(ks.q)[0][jf.a]
                vg = hr[jf.a] + perp(dg) * hphi[jf.a]
                out[k] = float(uG @ (vs - vg))
        return out

    @staticmethod
    def reaction(jf: JointFriction, lam: np.ndarray) -> np.ndarray:
        """The reported reaction of joint ``jf`` from the multipliers: revolute → force on
        body b from body a (N, global x/y); prismatic → (normal force on the slider along
        the guide normal, N; couple on the slider, N·m).  The prismatic multipliers are the
        negatives of those (the constraint force on the slider is −Φ_qᵀλ)."""
        r = lam[jf.rows]
        return r if jf.kind == "revolute" else -r

    def latch_loads(self, ks: KinState, fe: ForceEval, lam: np.ndarray) -> dict[str, np.ndarray]:
        """The wrench (Fx N, Fy N, Mz N·m about the body's CG) the latch must exert to hold
        each locked body: minus the sum of the joint forces, force elements and weight
        acting on it."""
        s = self.sys
        out: dict[str, np.ndarray] = {}
        for k, body in enumerate(s.fixed):
            ext = s.nb + 1 + k
            W = np.zeros(3) if fe.Q_locked is None else fe.Q_locked[k].copy()
            W[:2] += body.mass * np.asarray(s.mech.gravity)
            r_cg = s.r_fixed[1 + k]
            for jf in self.joints:
                if ext not in (jf.a, jf.b):
                    continue
                j = s.mech.joint(jf.name)
                r = self.reaction(jf, lam)
                if jf.kind == "revolute":
                    F = r if jf.b == ext else -r  # force on b from a is r
                    ref = j.b if jf.b == ext else j.a  # type: ignore[union-attr]
                    arm = ks.P[s.point_index[ref]] - r_cg
                    W[:2] += F
                    W[2] += cross(arm, F)
                else:
                    _, phi = s.ext_pose(ks.q)
                    n = perp(rot(phi[jf.a]) @ np.array(jf.axis))
                    F_s, M_s = r[0] * n, r[1]  # on the slider
                    sign = 1.0 if jf.b == ext else -1.0  # the guide takes the opposite
                    arm = ks.P[jf.p_slider] - r_cg
                    W[:2] += sign * F_s
                    W[2] += sign * (cross(arm, F_s) + M_s)
            out[body.name] = -W
        return out

    def friction_magnitudes(self, lam: np.ndarray, rate: np.ndarray,
                            omega: float) -> np.ndarray:
        """Kinetic friction per joint from the multipliers ``lam``: μ r_pin |R| (N·m) or
        μ (|F₁| + |F₂|) (N), plus the viscous term at the joint's relative rate."""
        return (self._mu * self._rad * self.normal_loads(lam)
                + self._visc * np.abs(rate * omega))

    def normal_loads(self, lam: np.ndarray) -> np.ndarray:
        """The load that friction acts on, per joint: |R| (revolute, N) or the sum of
        the edge loads |F₁| + |F₂| (prismatic, N).  ``lam``: one state's multipliers, or
        a batch of them (shape (..., n_constraints); the result (..., n_joints))."""
        if np.ndim(lam) > 1:
            lam = np.asarray(lam, float)
            outb = np.empty((*lam.shape[:-1], self.nj))
            for k, jf in enumerate(self.joints):
                rb = lam[..., jf.rows]
                if jf.kind == "revolute":
                    outb[..., k] = np.hypot(rb[..., 0], rb[..., 1])
                else:
                    Nb = np.abs(rb[..., 0])
                    outb[..., k] = (np.maximum(Nb, 2.0 * np.abs(rb[..., 1]) / jf.length)
                                    if jf.length > 0 else Nb)
            return outb
        out = np.empty(self.nj)
        for k, jf in enumerate(self.joints):
            r = lam[jf.rows]
            if jf.kind == "revolute":
                out[k] = math.hypot(r[0], r[1])
            else:
                N, Mz = abs(r[0]), abs(r[1])
                out[k] = max(N, 2.0 * Mz / jf.length) if jf.length > 0 else N
        return out

    def _unit_wrenches(self, ks: KinState) -> np.ndarray:
        """Generalized forces (nq × n_joints) of a unit friction action at each joint:
        +1 N·m on body b and −1 N·m on body a (revolute); +1 N along the guide axis on
        the slider and −1 N on the guide at the same point (prismatic)."""
        s = self.sys
        nb = s.nb
        W = np.zeros((self.nj, nb + 1 + len(s.fixed), 3))
        ri = self._rev[0]
        if len(ri):
            W[ri, self._rev_b, 2] = 1.0
            W[ri, self._rev_a, 2] = -1.0
        if self._pri:
            r, phi = s.ext_pose(ks.q)
            for k in self._pri:
                jf = self.joints[k]
                uG = rot(phi[jf.a]) @ np.array(jf.axis)
                Ps = ks.P[jf.p_slider]
                W[k, jf.b, :2] += uG
                W[k, jf.b, 2] += cross(ks.rel[jf.p_slider], uG)
                W[k, jf.a, :2] -= uG
                W[k, jf.a, 2] -= cross(Ps - r[jf.a], uG)
        return W[:, :nb].reshape(self.nj, -1).T

    # ------------------------------------------------------------- solving
    def multipliers(self, ks: KinState, Q: np.ndarray, alpha: float, omega: float) -> np.ndarray:
        """[λ; μ] = J⁻ᵀ (Q − M_b (h θ'' + h' θ'²))."""
        qdd = ks.h * alpha + ks.hp * (omega * omega)
        assert ks.Jinv is not None
        return ks.Jinv.T @ (Q - self.sys.mass_diag * qdd)

    def _loads_and_grad(self, lam: np.ndarray, L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normal loads per joint and their derivative with respect to F (lam = λ0 + L F)."""
        loads = np.empty(self.nj)
        grad = np.zeros((self.nj, self.nj))
        ri, r0, r1 = self._rev
        if len(ri):
            x, y = lam[r0], lam[r1]
            m = np.hypot(x, y)
            loads[ri] = m
            safe = np.where(m > 0, m, 1.0)
            grad[ri] = (x[:, None] * L[r0] + y[:, None] * L[r1]) / safe[:, None] * (m > 0)[:, None]
        for k in self._pri:
            jf = self.joints[k]
            N, Mz = lam[jf.rows]
            Lr = L[jf.rows]
            if jf.length > 0 and 2.0 * abs(Mz) / jf.length > abs(N):
                loads[k] = 2.0 * abs(Mz) / jf.length
                grad[k] = 2.0 * math.copysign(1.0, Mz) * Lr[1] / jf.length
            else:
                loads[k] = abs(N)
                grad[k] = math.copysign(1.0, N) * Lr[0] if N != 0 else 0.0
        return loads, grad

    def solve(self, ks: KinState, fe: ForceEval, I: float, C: float, omega: float,
              direction: float, *, alpha: float | None = None, static: bool = False,
              lagged_F: np.ndarray | None = None, tol: float = 1e-13,
              maxit: int = 50) -> KinetoState:
        """Consistent θ'', multipliers and friction at one state.

        ``direction``: sign of the motion θ' (used when θ' = 0); friction opposes the
        relative motion of each joint, sign(rate·direction).  ``alpha`` given: inverse
        dynamics (θ'' prescribed; then μ ≠ 0 is the drive's reaction).  ``static``: use
        the static coefficients (stick check).  ``lagged_F``: friction magnitudes held
        from an earlier step (the paper's scheme); no iteration then.

        Friction enters linearly for given magnitudes F: Q_f = G F, so θ'' and the
        multipliers are affine in F, λ = λ₀ + L F, and the consistency condition
        F = μ ρ |R(λ₀ + L F)| + viscous is solved by Newton's method in the few
        unknowns F (fixed-point iteration as a fall-back).
        """
        rate = self.rates(ks)
        assert ks.Jinv is not None
        JT = ks.Jinv.T
        mb = self.sys.mass_diag
        if lagged_F is not None and not np.any(lagged_F):
            # no friction acts: one product gives the multipliers
            a = (fe.M - C * omega * omega) / I if alpha is None else alpha
            lam = self.multipliers(ks, fe.Q, a, omega)
            return KinetoState(a, lam, np.zeros(self.nj), rate, 0.0, np.zeros(self.sys.nq), 0)
        sgn = np.sign(rate * direction)
        G = self._unit_wrenches(ks) * (-sgn)
        hG = ks.h @ G
        if alpha is None:
            a0 = (fe.M - C * omega * omega) / I
            L = JT @ (G - np.outer(mb * ks.h, hG) / I)
        else:
            a0 = alpha
            L = JT @ G
        lam0 = JT @ (fe.Q - mb * (ks.h * a0 + ks.hp * (omega * omega)))
        if lagged_F is not None:
            F = np.asarray(lagged_F, float).copy()
            it = 0
        else:
            visc = self._visc * np.abs(rate * omega)
            F = self._consistent(lam0, L, fe.Q, visc, static, f"θ = {ks.theta:.6g}", tol, maxit)
            it = self._iterations
        Qf = G @ F
        Mf = float(hG @ F)
        a = a0 + Mf / I if alpha is None else alpha
        lam = lam0 + L @ F
        return KinetoState(a, lam, F, rate, Mf, Qf, it)

    def rates_n(self, ms: MultiState) -> np.ndarray:
        """Relative rotation / sliding coefficients of every joint per coordinate of an
        n-coordinate assembly (nj × n): joint j's relative rate is (R θ')ⱼ."""
        if self._pri:
            return np.column_stack([self.rates(ms.column(i)) for i in range(ms.H.shape[1])])
        s = self.sys
        n = ms.H.shape[1]
        hphi = np.zeros((s.nb + 1 + len(s.fixed), n))
        hphi[:s.nb] = ms.H.reshape(s.nb, 3, n)[:, 2, :]
        return hphi[self._rev_b] - hphi[self._rev_a]

    def relative_accelerations_n(self, ms: MultiState, alpha: np.ndarray,
                                 qv: np.ndarray) -> np.ndarray:
        """Relative angular (rad/s²) or sliding (m/s²) acceleration of every joint of an
        n-coordinate assembly moving with θ'' = ``alpha`` and velocity terms ``qv``
        (Σ Hᵢⱼ' θᵢ'θⱼ', :meth:`MultiDynamics.accel_terms`): Wᵀ (H θ'' + qv), W the
        joints' unit wrenches.  Exact for revolute joints (a relative angle is linear
        in the body angles); for a prismatic joint the curvature term of its slide is
        left out.  The time derivative of the relative rates (R θ')ⱼ."""
        W = self._unit_wrenches(ms.column(0))
        return W.T @ (ms.H @ np.asarray(alpha, float) + qv)

    def locked_joints(self, ms: MultiState, held: np.ndarray | None) -> np.ndarray:
        """Joints whose relative motion the held constraints (q-gradients ``held``,
        nq × p) stop altogether: their relative rate vanishes for every motion the
        constraints allow (a pin of a body resting on a stop).  Boolean per joint."""
        if held is None or not held.shape[1]:
            return np.zeros(self.nj, dtype=bool)
        gh = ms.H.T @ held
        u, sv, _ = np.linalg.svd(gh, full_matrices=True)
        rank = int(np.sum(sv > 1e-12 * max(1.0, float(sv[0]))))
        N = u[:, rank:]  # the motions the constraints allow
        R = self.rates_n(ms)
        free = np.linalg.norm(R @ N, axis=1) if N.shape[1] else np.zeros(self.nj)
        return free <= 1e-9 * (np.linalg.norm(R, axis=1) + 1e-300)

    def solve_n(self, ms: MultiState, Q: np.ndarray, Mm: np.ndarray, qv: np.ndarray,
                omegas: np.ndarray, direction: np.ndarray, *, friction: bool = True,
                held: np.ndarray | None = None,
                stuck: tuple[int, ...] | list[int] = (),
                slip: dict[int, float] | None = None) -> tuple[KinetoState, np.ndarray]:
        """Consistent θ'' (n-vector), multipliers and friction of an n-coordinate
        assembly at one state: the generalized equations

            I θ'' = Hᵀ (Q + G F + C λₛ − m qv),   Cᵀ (H θ'' + qv) = 0

        with I = Hᵀ m H (``Mm``), qv = Σ Hᵢⱼ' θᵢ' θⱼ' (``qv``), Q the body-space forces,
        G F the joint friction (each joint's torque or force opposing its relative rate
        (R θ')ⱼ; at relative rest opposing the relative acceleration the motion would
        have without friction, or (R d)ⱼ for ``direction`` d) and ``held`` (nq × p) the
        q-gradients C of the channels held on stops (linear in q), whose multipliers
        λₛ ≥ 0 are the stop forces (N·m or N).  ``stuck``: revolute joints held by static
        friction, each one more constraint (its relative rate zero) whose multiplier,
        appended to λₛ, is the friction torque it carries (N·m, signed; no kinetic
        friction there).  ``slip``: joints at relative rest given the way they start to
        slip (±1, by joint index), their friction opposing it.  Friction magnitudes are
        solved as in :meth:`solve`.  Returns
        the state (``alpha`` the n-vector θ'', ``Mf`` the generalized friction forces,
        ``rate`` the joints' relative rates in rad/s or m/s) and λₛ."""
        assert ms.Jinv is not None
        JT = ms.Jinv.T
        mb = self.sys.mass_diag
        H = ms.H
        n = H.shape[1]
        R = self.rates_n(ms)
        rr = R @ omegas
        Ch = np.zeros((self.sys.nq, 0)) if held is None else held
        W = self._unit_wrenches(ms.column(0))
        if stuck:
            Ch = np.hstack((Ch, W[:, list(stuck)]))
        locked = self.locked_joints(ms, Ch) if friction and self.has_friction else None
        p = Ch.shape[1]
        gh = H.T @ Ch
        K = np.zeros((n + p, n + p))
        K[:n, :n] = Mm
        K[:n, n:] = -gh
        K[n:, :n] = gh.T
        b0 = np.concatenate((H.T @ (Q - mb * qv), -(Ch.T @ qv)))
        X0 = np.linalg.solve(K, b0)
        # a joint at relative rest slips the way the motion without friction would
        # accelerate it relatively (then the way of ``direction``): its relative
        # acceleration Wᵀ q'' with q'' = H θ'' + qv, the velocity terms included
        start = W.T @ (H @ X0[:n] + qv)
        # (a relative rate at the rounding level of the rates that make it — the drift
        # of a joint that was stuck — counts as relative rest)
        moving = np.abs(rr) > REL_RATE_NOISE * (np.abs(R) @ np.abs(omegas))
        sgn = np.sign(np.where(moving, rr, np.where(start != 0.0, start, R @ direction)))
        for j, way in (slip or {}).items():
            if not moving[j]:
                sgn[j] = way
        G = W * (-sgn)
        HG = H.T @ G
        XF = np.linalg.solve(K, np.vstack((HG, np.zeros((p, self.nj)))))
        lam0 = JT @ (Q + Ch @ X0[n:] - mb * (H @ X0[:n] + qv))
        if friction and self.has_friction:
            L = JT @ (G + Ch @ XF[n:] - mb[:, None] * (H @ XF[:n]))
            visc = self._visc * np.abs(rr)
            off = None
            if stuck or (locked is not None and locked.any()):
                off = np.zeros(self.nj)  # no kinetic friction where a joint cannot slip
                off[list(stuck)] = 1.0
                if locked is not None:
                    off[locked] = 1.0
                visc = visc * (1.0 - off)
            F = self._consistent(lam0, L, Q, visc, False, ms.thetas, off=off)
            it = self._iterations
            lam = lam0 + L @ F
        else:
            F = np.zeros(self.nj)
            it = 0
            lam = lam0
        alpha = X0[:n] + XF[:n] @ F
        lam_s = X0[n:] + XF[n:] @ F
        st = KinetoState(alpha, lam, F, rr, HG @ F, G @ F, it)  # type: ignore[arg-type]
        return st, lam_s

    def static_capacity(self, lam: np.ndarray) -> np.ndarray:
        """Static friction capacity of every joint from the multipliers: μₛ ρ |R| (N·m),
        μₛ (|F₁| + |F₂|) (N)."""
        return self._mu_s * self._rad * self.normal_loads(lam)

    def stick_check_n(self, ms: MultiState, Q: np.ndarray, Mm: np.ndarray,
                      held: np.ndarray | None = None) -> tuple[bool, float, float]:
        """At rest, an n-coordinate assembly: does static friction hold it?

        The tendency is the acceleration u the assembly would take without friction
        (with the stops it rests on); the driving force along it is uᵀ I α₀ and the
        static capacity Σⱼ Fⱼ |(R u)ⱼ|, the static friction of every joint times its
        relative rate along u.  Free of stops, Fⱼ are the static friction magnitudes
        consistent with the reactions at rest (θ'' = 0: λ = J⁻ᵀ (Q + G F), each joint's
        friction opposing its relative rate along u, F = μₛ ρ |R(λ)|), exactly
        :meth:`stick_check`'s hypothesis, so that with one coordinate this is its
        comparison.  Resting on stops (``held``), whose forces are not determined at
        rest, the loads are those of the motion with the stops and kinetic friction
        acting, F = μₛ ρ |R(λ)|.  Returns (sticks, drive, capacity) in N·m per unit
        |u|."""
        n = ms.H.shape[1]
        zero = np.zeros(n)
        st0, _ = self.solve_n(ms, Q, Mm, np.zeros(self.sys.nq), zero, np.ones(n),
                              friction=False, held=held)
        a0 = np.asarray(st0.alpha)
        norm = float(np.linalg.norm(a0))
        if norm == 0.0:
            return True, 0.0, 0.0
        u = a0 / norm
        drive = float(u @ Mm @ a0)
        if not self.has_friction:
            return False, drive, 0.0
        ru = self.rates_n(ms) @ u
        if held is None or not held.shape[1]:  # at rest: static friction, consistent
            assert ms.Jinv is not None
            JT = ms.Jinv.T
            G = self._unit_wrenches(ms.column(0)) * (-np.sign(ru))
            Fs = self._consistent(JT @ Q, JT @ G, Q, np.zeros(self.nj), True, ms.thetas)
        else:
            st, _ = self.solve_n(ms, Q, Mm, np.zeros(self.sys.nq), zero, u, friction=True,
                                 held=held)
            Fs = self._mu_s * self._rad * self.normal_loads(st.lam)
        cap = float(np.sum(Fs * np.abs(ru)))
        return drive <= cap, drive, cap

    def _consistent(self, lam0: np.ndarray, L: np.ndarray, Q: np.ndarray, visc: np.ndarray,
                    static: bool, where: str | np.ndarray, tol: float = 1e-13,
                    maxit: int = 50, off: np.ndarray | None = None) -> np.ndarray:
        """Friction magnitudes F (N·m or N) consistent with the multipliers
        λ = λ₀ + L F they produce: F = μ ρ |R(λ)| + viscous, by Newton's method
        (``off``: 1 for joints without kinetic friction, held by static friction)."""
        nj = self.nj
        k_ = (self._mu_s if static else self._mu) * self._rad
        if off is not None:
            k_ = k_ * (1.0 - off)
        if self._F_last is not None and not static and len(self._F_last) == nj:
            F = self._F_last
        else:
            F = k_ * self._loads_and_grad(lam0, L)[0] + visc
        scale = 1.0 + float(np.max(np.abs(Q), initial=0.0))
        ok = False
        for it in range(1, maxit + 1):  # noqa: B007 - reported
            loads, grad = self._loads_and_grad(lam0 + L @ F, L)
            res = F - (k_ * loads + visc)
            if np.max(np.abs(res), initial=0.0) <= tol * (1.0 + np.max(F, initial=0.0)):
                ok = True
                break
            Jn = np.eye(nj) - k_[:, None] * grad
            try:
                step = np.linalg.solve(Jn, res)
            except np.linalg.LinAlgError:
                step = res  # fixed-point step
            F = F - step
            if not np.all(np.isfinite(F)) or np.max(np.abs(F), initial=0.0) > 1e8 * scale:
                break
        if not ok or np.any(-tol * scale > F):
            raise FrictionLockError(
                f"operation {self.sys.op.name!r}: joint friction has no consistent solution "
                f"at {_where(where)} (the friction loads grow without bound): the "
                "mechanism self-locks (friction lock near a toggle); lower the friction "
                "coefficients or pin radii, or move the dead centre")
        F = np.maximum(F, 0.0)
        if not static:
            self._F_last = F
        self._iterations = it
        return F

    def stick_check(self, ks: KinState, fe: ForceEval) -> tuple[bool, float, float]:
        """At rest: does static friction hold the mechanism?

        Returns (sticks, |M| drive moment without friction, static friction capacity
        Σ F_j |rate_j|), both in N·m (or N); the deficit is capacity − |M|.
        """
        M = fe.M
        if M == 0.0:
            return True, 0.0, 0.0
        d = math.copysign(1.0, M)
        if not self.has_friction:
            return False, abs(M), 0.0
        # hypothesis: at rest (θ'' = 0); friction opposes the tendency d
        st = self.solve(ks, fe, 1.0, 0.0, 0.0, d, alpha=0.0, static=True)
        cap = float(np.sum(st.F * np.abs(st.rate)))
        return abs(M) <= cap, abs(M), cap


def _where(where: str | np.ndarray) -> str:
    """The state of a message: a text, or the coordinates θ of an n-DOF assembly."""
    if isinstance(where, str):
        return where
    return f"θ = {np.array2string(np.asarray(where), precision=6)}"
