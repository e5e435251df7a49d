"""Position analysis along the generalized coordinate: assembly, branch tracking,
lock-up and dead-centre (toggle) detection.

A :class:`Path` assembles the mechanism once and then follows one assembly branch by
continuation: it keeps *anchors* (solved configurations, at most ``step`` apart) and
answers :meth:`Path.state` for any θ by a Taylor predictor from the nearest anchor and a
Newton corrector.  The answer for a given θ therefore does not depend on the order in
which θ values are asked for, and the branch cannot jump.

Through a change point (two assembly branches meet, Φ_q loses rank:
:class:`ChangePoint`) the path continues on the branch whose velocity coefficients are
continuous, and answers states within a small window about it from an interpolant of
that branch (:meth:`Path._cross`, :meth:`Path._window_state`).
"""

from __future__ import annotations

import bisect
import contextlib
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import brentq

from toggledyn.errors import AssemblyError, BranchChangeError, LockupError, ModelError
from toggledyn.kinematics.system import KinState, System

#: loop-closure tolerance relative to the mechanism's size: default, and the range
#: :meth:`Path.set_tolerance` keeps it in (the lower end is about 45 machine epsilons)
CLOSURE_REL_DEFAULT, CLOSURE_REL_MIN, CLOSURE_REL_MAX = 1e-13, 1e-14, 1e-12

#: half-width of the window about a change point, in anchor steps (0.6° for a revolute
#: coordinate): states inside it come from the branch's quintic Hermite interpolant
#: between the two exact states at its edges, where the position solve is still well
#: conditioned (its error grows as 1/distance³ in h' towards the change point)
CHANGE_HALF_WIDTH = 0.3
#: largest relative difference between the velocity coefficients found past a change
#: point and those continued from before it for the branch to count as the same
#: (velocity-continuous) one; the other branch differs by order one
CHANGE_TANGENT_TOL = 0.05
#: a step whose corrector changed the velocity coefficients more than that (or the sign
#: of det J) is searched for a change point only when Φ_q's rank-loss ratio
#: (:meth:`Path._rank_drop`) falls towards it: at the anchor below this fraction of its
#: value half a step behind (a change point within the step gives at most 2/3; at a
#: limit position of the coordinate it stays about the same)
CHANGE_RANK_FALL = 0.8


@dataclass(frozen=True)
class Lockup:
    """The input cannot move past ``theta`` in direction ``direction`` (+1 / −1)."""

    theta: float
    direction: int
    reason: str
    state: KinState | None = None  # the last assembled configuration before the lock-up


@dataclass(frozen=True)
class ChangePoint:
    """A change point (bifurcation) on the branch: two assembly branches meet at
    coordinate ``theta`` (rad or m) and the constraint Jacobian Φ_q loses rank there.

    The path continues on the branch whose velocity coefficients are continuous
    (no impulse); ``lo`` and ``hi`` are its exact states at the edges of the window
    ``[theta − w, theta + w]`` inside which states are interpolated; ``joints`` the
    joints whose constraints become dependent (the self-stress: their reactions are
    indeterminate at the change point); ``jump`` the relative difference between the
    coefficients found past the change point and those continued from before it."""

    theta: float
    lo: KinState
    hi: KinState
    joints: tuple[str, ...]
    jump: float


@dataclass(frozen=True)
class DeadCentre:
    """A toggle (dead-centre) position: ``output``'s velocity coefficient is zero."""

    output: str
    theta: float
    value: float
    kind: str  # "maximum" or "minimum" of the output along θ


class Path:
    """The assembly branch of a :class:`System` through the starting coordinate.

    Parameters
    ----------
    system: the compiled mechanism.
    theta0: the coordinate to assemble at (rad or m).
    guess: starting coordinates for assembly (default: the drawing position).
    step: largest anchor spacing (default 2° for a revolute coordinate, 1 % of the
        mechanism size for a prismatic one).
    """

    def __init__(self, system: System, theta0: float, guess: np.ndarray | None = None,
                 step: float | None = None) -> None:
        self.sys = system
        self.scale = system.length_scale()
        #: tolerance of the vectorized tables (:meth:`states`, the tabulated engine), m
        self.tol = 1e-12 * max(self.scale, 1.0)
        # loop closure of every state the integrators use: relative to the mechanism's
        # size (angle rows weighted by it, so that every row is a length), tightened by
        # :meth:`set_tolerance` with the integrator's rtol
        self._w_scaled = np.ones(system.n_constraints + 1)
        nr = len(system.rev_a)
        self._w_scaled[2 * nr + 1: 2 * nr + 2 * len(system.pri): 2] = self.scale
        if system.drive_kind == "revolute":
            self._w_scaled[-1] = self.scale
        # until set_tolerance: the former absolute closure (rows as they are, 1e-12 m for
        # a mechanism up to 1 m) — the coupled and tabulated engines' tuning rests on it
        self._w = np.ones(system.n_constraints + 1)
        self.closure_rel: float | None = None
        self.closure_tol = self.tol
        if step is None:
            step = math.radians(2.0) if system.drive_kind == "revolute" else 0.01 * self.scale
        self.step = float(step)
        self.limits: dict[int, Lockup] = {}
        #: change points met on this branch, in the order found (see :class:`ChangePoint`)
        self.change_points: list[ChangePoint] = []
        # (anchor θ, direction) → the longest step from it searched for a change point
        self._no_change: dict[tuple[float, int], float] = {}
        self._ranks: dict[int, tuple[KinState, float]] = {}  # _rank_drop per state
        # direction → (θ, error) of a change point past which only the other branch lies
        self._blocked: dict[int, tuple[float, BranchChangeError]] = {}
        self._hw = np.ones(system.nq)  # weights of h for comparisons: positions / size
        self._hw[0::3] = self._hw[1::3] = 1.0 / self.scale
        self._check_mobility(guess)
        q0 = self._assemble(theta0, guess)
        a0 = self._complete(theta0, q0)
        self.theta0 = float(theta0)
        # anchors on each side of theta0, ordered outwards
        self._up: list[KinState] = [a0]
        self._down: list[KinState] = [a0]
        self._up_t: list[float] = [a0.theta]
        self._down_t: list[float] = [-a0.theta]
        # the last states asked for: the integrator's event functions and right-hand side
        # ask for the same θ several times per step
        self._memo: dict[float, KinState] = {}
        # one body sliding on a fixed straight guide: every state is the start state
        # translated along the guide (q linear in θ, h constant, h' = 0) — exact, and
        # no Newton solve (the moving contacts of a breaker)
        s = system
        self._translation = a0 if (
            s.nb == 1 and s.drive_kind == "prismatic" and not len(s.rev_a)
            and len(s.pri) == 1 and s.pri[0][2] >= s.nb
            and not np.any(a0.hp) and a0.h[2] == 0.0) else None
        if self._translation is not None:
            self._dP = s.point_velocity_coeff(a0.rel, a0.h)
        # coordinate charts (generalized coordinate partitioning): this path is
        # parametrized by joint ``coordinate``; ``root`` is the path of the operation's
        # own coordinate, which every chart reports in
        self.coordinate: str = system.op.coordinate
        self.root: Path = self
        self._charts: dict[str, System] = {}
        self._candidates: list[tuple[str, int, int]] | None = None
        self._lever: float | None = None
        self._own_ref: float | None = None
        self._chart_paths: dict[str, list[Path]] = {}
        self._sampled: list[KinState] | None = None

    # --------------------------------------------------------------- checks
    def _check_mobility(self, guess: np.ndarray | None) -> None:
        s = self.sys
        g = s.grubler()
        q = s.drawn_q() if guess is None else guess
        m_rank = s.constraint_rank(q)
        if g != 1 or m_rank != 1:
            raise ModelError(
                f"the mechanism must have exactly one degree of freedom for operation "
                f"{s.op.name!r}: Grübler count gives {g} (3×{s.nb} coordinates − "
                f"{s.n_constraints} constraints) and the constraint Jacobian rank gives {m_rank} "
                "at the drawing position; "
                + ("add a joint or lock a body" if max(g, m_rank) > 1 else
                   "remove a joint or unlock a body (redundant constraints are not supported)"),
                f"operation {s.op.name}",
            )

    def set_tolerance(self, rtol: float | None) -> None:
        """Scale the loop-closure tolerance to an integrator's relative tolerance: the
        closure residual (m, angle rows × the mechanism's size) is held below
        ``clip(rtol/100, 1e-14, 1e-12)`` × size, so that the digits of a run come from
        the integrator, not from the position solve (None: 1e-13).  Until it is called
        a path keeps the former absolute closure, 1e-12 m (× the size beyond 1 m)."""
        rel = CLOSURE_REL_DEFAULT if rtol is None else min(
            CLOSURE_REL_MAX, max(CLOSURE_REL_MIN, 1e-2 * float(rtol)))
        if rel != self.closure_rel:
            self.closure_rel = rel
            self.closure_tol = rel * self.scale
            self._w = self._w_scaled
            self._memo.clear()

    # -------------------------------------------------------------- solving
    def newton(self, q: np.ndarray, theta: float, maxit: int = 12,
               damped: bool = False) -> tuple[np.ndarray, bool, float]:
        """Newton–Raphson on [Φ; θ(q) − θ] from ``q``; returns (q, converged, |residual|)."""
        q, ok, res, _ = self._newton(q, theta, maxit, damped)
        return q, ok, res

    def _residual(self, q: np.ndarray, theta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = self.sys
        P, rel = s.points(q)
        F = np.concatenate((s._phi(q, P), (s.coordinate(q, P) - theta,)))
        return F, P, rel

    def _newton(self, q: np.ndarray, theta: float, maxit: int, damped: bool
                ) -> tuple[np.ndarray, bool, float, tuple | None]:
        """Newton iterations; on success also returns (P, rel, J) at the solution."""
        s = self.sys
        q = q.copy()
        res = prev = math.inf
        tol = self.closure_tol
        for _ in range(maxit):
            F, P, rel = self._residual(q, theta)
            res = float(np.max(np.abs(F * self._w)))
            if not math.isfinite(res):
                return q, False, res, None
            J = s.jacobian(q, P, rel)
            if res < tol or (res < 10.0 * tol and res > 0.9 * prev):
                # converged, or stalled at the rounding floor just above the tolerance
                # (no progress at all: near a fold Newton still halves the residual)
                return q, True, res, (P, rel, J)
            prev = res
            try:
                dq = np.linalg.solve(J, -F)
            except np.linalg.LinAlgError:
                return q, False, res, None
            if damped:
                big = float(np.max(np.abs(dq[2::3]))) if s.nb else 0.0
                if big > 0.5:
                    dq *= 0.5 / big
                lam = 1.0
                while lam > 2e-4:
                    Ft, _, _ = self._residual(q + lam * dq, theta)
                    if np.max(np.abs(Ft)) < res:
                        break
                    lam *= 0.5
                q = q + lam * dq
            else:
                q = q + dq
        F, P, rel = self._residual(q, theta)
        res = float(np.max(np.abs(F * self._w)))
        if res < tol * 10:
            return q, True, res, (P, rel, s.jacobian(q, P, rel))
        return q, False, res, None

    def _complete(self, theta: float, q: np.ndarray, pre: tuple | None = None) -> KinState:
        """Kinematic coefficients h, h' at a solved configuration."""
        s = self.sys
        if pre is None:
            P, rel = s.points(q)
            J = s.jacobian(q, P, rel)
        else:
            P, rel, J = pre
        try:
            Ji = np.linalg.inv(J)
        except np.linalg.LinAlgError:
            raise LockupError(
                f"singular constraint Jacobian at θ = {theta:.6g}: lock-up", theta=theta) from None
        h = Ji[:, -1].copy()
        hp = -(Ji @ s.gamma(q, P, rel, h))
        return KinState(theta, q, h, hp, P, rel, float(np.linalg.det(J)), Ji)

    def _assemble(self, theta0: float, guess: np.ndarray | None) -> np.ndarray:
        s = self.sys
        q = s.drawn_q() if guess is None else np.asarray(guess, float).copy()
        theta_d = s.coordinate(q)
        q, ok, res = self.newton(q, theta_d, maxit=50, damped=True)
        if not ok:
            P, _ = s.points(q)
            phi = s._phi(q, P)
            name, gap = self._worst_joint(phi)
            raise AssemblyError(
                f"operation {s.op.name!r}: the mechanism does not assemble near its drawing "
                f"position (loop-closure residual {res:.3g}; worst joint {name!r}, open by "
                f"{gap:.3g} m); check the joint points and body poses",
                theta=theta_d, residual=res, joint=name)
        # continuation from the drawn coordinate to theta0
        theta = s.coordinate(q)
        n = max(1, math.ceil(abs(theta0 - theta) / (0.5 * (self.step or 1.0))))
        for k in range(1, n + 1):
            t = theta + (theta0 - theta) * k / n
            q, ok, res = self.newton(q, t, maxit=50, damped=True)
            if not ok:
                raise AssemblyError(
                    f"operation {s.op.name!r}: the mechanism does not assemble at the initial "
                    f"coordinate θ0 = {theta0:.6g}; moving from the drawing position "
                    f"(θ = {theta:.6g}) the loop closure fails at θ = {t:.6g} "
                    f"(residual {res:.3g}); choose θ0 inside the reachable range",
                    theta=t, residual=res)
        return q

    def _worst_joint(self, phi: np.ndarray) -> tuple[str, float]:
        worst, gap = "", 0.0
        for name, sl in self.sys.joint_rows.items():
            g = float(np.max(np.abs(phi[sl])))
            if g >= gap:
                worst, gap = name, g
        return worst, gap

    # ----------------------------------------------------------- anchors
    def _extend(self, direction: int, target: float) -> None:
        """Add anchors in ``direction`` until ``target`` is within half a step."""
        side = self._up if direction > 0 else self._down
        keys = self._up_t if direction > 0 else self._down_t
        while direction * (target - side[-1].theta) > 0.5 * self.step:
            if direction in self.limits:
                lim = self.limits[direction]
                raise LockupError(
                    f"operation {self.sys.op.name!r}: lock-up at θ = {lim.theta:.9g}: "
                    f"{lim.reason}; the input cannot move further", theta=lim.theta)
            last = side[-1]
            d = self.step
            while True:
                new = self._try_step(last, direction * d)
                if new is not None:
                    break
                d *= 0.5
                if d < 1e-7 * self.step:
                    self.limits[direction] = Lockup(
                        last.theta, direction,
                        "the constraint Jacobian becomes singular (no assembly beyond this "
                        "coordinate on the current branch)", last)
                    break
            if new is None:
                continue
            side.append(new)
            keys.append(direction * new.theta)

    def _try_step(self, a: KinState, dtheta: float) -> KinState | None:
        """The branch's state at ``a.theta + dtheta`` continued from anchor ``a``, or None
        when the step fails (too long, or no assembly there).  A step across a change
        point returns the state at the far edge of its window instead (found or made
        here: :meth:`_cross`)."""
        theta = a.theta + dtheta
        cp = self._window_ahead(a.theta, theta)
        if cp is not None:
            return cp.hi if dtheta > 0 else cp.lo
        block = self._blocked.get(1 if dtheta > 0 else -1)
        if block is not None:  # short of a change point onto the other branch only
            if dtheta * (block[0] - a.theta) <= 0:
                raise block[1]
            if dtheta * (theta - block[0]) > 0:
                theta, dtheta = block[0], block[0] - a.theta
        ks = self._corrected(a, dtheta)
        if ks is None:
            return None  # too long a step (it is halved), or no assembly beyond a limit
        if math.copysign(1.0, ks.detJ) != math.copysign(1.0, a.detJ):
            # the determinant changes sign between: a change point (Φ_q loses rank, the
            # coefficients stay finite), or a jump to another branch near a fold
            return self._cross(a, dtheta, ks)
        if self._hnorm(ks.h - a.h - a.hp * dtheta) > CHANGE_TANGENT_TOL * self._hnorm(a.h):
            # past a change point the corrector may land on the other branch (where the
            # determinant has this one's sign): h was not continued — unless this is only
            # a long step near a limit position (h grows fast there)
            crossed = self._cross(a, dtheta, None)
            return ks if crossed is None else crossed
        return ks

    def _corrected(self, a: KinState, dtheta: float) -> KinState | None:
        """Newton's corrector from the Taylor predictor off ``a`` (None: no convergence,
        a singular Jacobian, or a corrector that left the predictor)."""
        theta = a.theta + dtheta
        pred = a.q + a.h * dtheta + 0.5 * a.hp * dtheta**2
        q, ok, _, pre = self._newton(pred, theta, 12, False)
        if not ok:
            return None
        try:
            ks = self._complete(theta, q, pre)
        except LockupError:
            return None
        # the corrector must stay near the predictor (no branch jump)
        err = np.abs(q - pred)
        if np.max(err[2::3], initial=0.0) > 0.05 or np.max(
                np.concatenate([err[0::3], err[1::3]]), initial=0.0) > 0.05 * self.scale:
            return None
        return ks

    # ------------------------------------------------------------ change points
    def _hnorm(self, h: np.ndarray) -> float:
        """Size of a coefficient vector, positions divided by the mechanism's size."""
        return float(np.max(np.abs(h * self._hw)))

    def _rank_drop(self, ks: KinState) -> float:
        """Smallest over largest singular value of the constraint Jacobian Φ_q at ``ks``
        (angle columns × the mechanism's size): 0 where the constraints become
        dependent (a change point), of order one elsewhere, also at a limit position
        (kept per state: anchors are asked again)."""
        hit = self._ranks.get(id(ks))
        if hit is not None and hit[0] is ks:
            return hit[1]
        s = self.sys
        if not s.n_constraints:
            return 1.0
        J = s.jacobian(ks.q, ks.P, ks.rel)[:-1] / self._hw
        sv = np.linalg.svd(J, compute_uv=False)
        r = float(sv[-1] / sv[0]) if sv[0] > 0 else 0.0
        if len(self._ranks) > 4096:
            self._ranks.clear()
        self._ranks[id(ks)] = (ks, r)
        return r

    def _window_ahead(self, t0: float, t1: float) -> ChangePoint | None:
        """A known change point strictly between ``t0`` and ``t1``: the step from t0 to
        t1 crosses it."""
        for cp in self.change_points:
            if min(t0, t1) < cp.theta < max(t0, t1):
                return cp
        return None

    def _window(self, theta: float) -> ChangePoint | None:
        for cp in self.change_points:
            if cp.lo.theta < theta < cp.hi.theta:
                return cp
        return None

    def _cross(self, a: KinState, dtheta: float, found: KinState | None) -> KinState | None:
        """Continue from anchor ``a`` through a change point between ``a.theta`` and
        ``a.theta + dtheta``, if there is one; returns the state at the far edge of its
        window (and records the :class:`ChangePoint`), or None when there is none (the
        step was only too long, or a limit position lies ahead).

        Near a change point the determinant of the driven Jacobian is linear in θ while
        h stays finite (at a limit position instead h grows without bound and Φ_q keeps
        its rank): the change point θc is found by secants of det J on the near side;
        the state at θc + w is solved from the Taylor predictor off the state at θc − w,
        and it must continue the velocity coefficients (the branch needing no impulse).
        Raises :class:`~toggledyn.errors.BranchChangeError` when the only assembly past
        it is the other branch."""
        direction = 1.0 if dtheta > 0 else -1.0
        key = (a.theta, int(direction))
        if abs(dtheta) <= self._no_change.get(key, 0.0):
            return None  # looked for from this anchor as far before: none (a limit)
        cp = self._cross_from(a, dtheta, direction)
        if cp is None:
            self._no_change[key] = abs(dtheta)
        return cp

    def _cross_from(self, a: KinState, dtheta: float, direction: float) -> KinState | None:
        """:meth:`_cross` past its cache."""
        w = CHANGE_HALF_WIDTH * self.step
        # a second state on the near side, behind a (the anchor there, else solved): towards
        # a change point within the step Φ_q's rank-loss ratio falls (linearly), towards a
        # limit position it does not
        back = self._behind(a, direction, abs(dtheta)) or self._corrected(
            a, -direction * 0.5 * min(abs(dtheta), self.step))
        if back is None or math.copysign(1.0, back.detJ) != math.copysign(1.0, a.detJ):
            return None
        r_a = self._rank_drop(a)
        if not r_a < CHANGE_RANK_FALL * self._rank_drop(back):
            return None
        cur, prev = a, back
        tc = math.nan
        for _ in range(12):
            slope = (cur.detJ - prev.detJ) / (cur.theta - prev.theta)
            if slope == 0.0:
                return None
            tc = cur.theta - cur.detJ / slope
            ahead = direction * (tc - cur.theta)
            if not 0.0 < ahead <= 1.5 * abs(dtheta) + w:
                return None
            if ahead <= w:
                break
            nxt = self._corrected(cur, direction * 0.7 * ahead)
            if nxt is None or math.copysign(1.0, nxt.detJ) != math.copysign(1.0, cur.detJ):
                return None
            if self._hnorm(nxt.h) > 4.0 * self._hnorm(a.h):
                return None  # h grows: a limit position, not a change point
            cur, prev = nxt, cur
        else:
            return None
        near = self._corrected(cur, tc - direction * w - cur.theta)
        if near is None or math.copysign(1.0, near.detJ) != math.copysign(1.0, a.detJ):
            return None
        if self._rank_drop(near) > 0.5 * r_a and abs(near.theta - a.theta) > w:
            return None  # Φ_q does not lose rank towards θc
        far = self._corrected(near, 2.0 * direction * w)
        ok, jump = self._continues(near, far)
        if not ok:
            # once more from closer in (the predictor's error falls as w², the distance
            # between the branches only as w)
            near2 = self._corrected(near, direction * 0.75 * w)
            far2 = (self._corrected(near2, direction * 0.5 * w) if near2 is not None
                    else None)
            ok2, j2 = self._continues(near2, far2)
            if ok2:
                near, far, ok, jump = near2, far2, ok2, j2  # type: ignore[assignment]
            if not ok:
                if far is None:
                    return None
                err = self._branch_error(near, far, tc)
                # the motion ends half a window short of it (trial stages beyond fail)
                self._blocked[int(direction)] = (tc - direction * 0.5 * w, err)
                raise err
        assert far is not None
        lo, hi = (near, far) if direction > 0 else (far, near)
        theta_c = self._locate(lo, hi)
        for old in self.change_points:  # met before (from an anchor inside its window)
            if old.lo.theta < theta_c < old.hi.theta:
                return old.hi if direction > 0 else old.lo
        cp = ChangePoint(theta_c, lo, hi, self._stressed_joints(lo, hi, theta_c), jump)
        self.change_points.append(cp)
        self._memo.clear()
        return far

    def _behind(self, a: KinState, direction: float, span: float) -> KinState | None:
        """The anchor nearest to ``a`` behind it (opposite to ``direction``), if one lies
        between ``span``/4 and ``span`` away."""
        best: KinState | None = None
        for keys, side, sgn in ((self._up_t, self._up, 1.0), (self._down_t, self._down, -1.0)):
            i = bisect.bisect_left(keys, sgn * a.theta)
            for k in (i - 2, i - 1, i, i + 1, i + 2):
                if 0 <= k < len(side):
                    b = side[k]
                    gap = direction * (a.theta - b.theta)
                    if 0.25 * span <= gap <= span and (
                            best is None or direction * (b.theta - best.theta) > 0):
                        best = b
        return best

    def _continues(self, near: KinState | None, far: KinState | None) -> tuple[bool, float]:
        """Whether ``far`` (past a change point) continues the branch of ``near`` (before
        it): the determinant changed sign and the velocity coefficients are those
        continued from ``near`` to first order (within :data:`CHANGE_TANGENT_TOL`,
        relative); and that relative difference."""
        if near is None or far is None:
            return False, math.inf
        pred = near.h + near.hp * (far.theta - near.theta)
        jump = self._hnorm(far.h - pred) / max(self._hnorm(near.h), 1e-300)
        flipped = math.copysign(1.0, far.detJ) != math.copysign(1.0, near.detJ)
        return flipped and jump <= CHANGE_TANGENT_TOL, jump

    def _branch_error(self, near: KinState, far: KinState, tc: float) -> BranchChangeError:
        """The error for a change point past which only another branch assembles: the
        joint whose relative rate would jump most."""
        s = self.sys
        pred = near.h + near.hp * (far.theta - near.theta)
        _, w0 = s.ext_coeff(pred)
        _, w1 = s.ext_coeff(far.h)
        worst, jump = "", -1.0
        for name, ia, ib in zip(s.rev_names, s.rev_a, s.rev_b, strict=True):
            ba, bb = s._pt_body[int(ia)], s._pt_body[int(ib)]
            d = abs(float((w1[bb] - w1[ba]) - (w0[bb] - w0[ba])))
            if d > jump:
                worst, jump = name, d
        at = (f"{s.op.coordinate} = {math.degrees(tc):.9g} deg" if s.drive_kind == "revolute"
              else f"{s.op.coordinate} = {tc * 1e3:.9g} mm")
        return BranchChangeError(
            f"operation {s.op.name!r}: change point at θ = {tc:.9g} ({at}): past it only "
            "the other assembly branch assembles, and "
            f"moving onto it would make the rate of joint {worst!r} jump by {jump:.3g} per "
            "unit rate of the coordinate (an impulse); the motion cannot continue without "
            "one — change the geometry away from the change point (a + b = c + d) or stop "
            "the run before it", theta=tc, joint=worst or None)

    def _locate(self, lo: KinState, hi: KinState) -> float:
        """The change point in the window [lo, hi]: where det J of the interpolated
        branch changes sign (its states there are accurate, unlike solved ones)."""
        s = self.sys

        def det(th: float) -> float:
            q = _hermite5(lo, hi, th)[0]
            P, rel = s.points(q)
            return float(np.linalg.det(s.jacobian(q, P, rel)))
        return float(brentq(det, lo.theta, hi.theta, xtol=1e-15, rtol=4 * np.finfo(float).eps))

    def _stressed_joints(self, lo: KinState, hi: KinState, theta: float) -> tuple[str, ...]:
        """The joints in the left null vector of Φ_q at the change point (their
        constraints become dependent: a self-stress)."""
        s = self.sys
        q = _hermite5(lo, hi, theta)[0]
        P, rel = s.points(q)
        J = s.jacobian(q, P, rel)[:-1] / self._hw
        u = np.linalg.svd(J)[0][:, -1]
        m = float(np.max(np.abs(u)))
        return tuple(n for n, sl in s.joint_rows.items()
                     if float(np.max(np.abs(u[sl]))) > 1e-3 * m)

    def _window_state(self, cp: ChangePoint, theta: float) -> KinState:
        """The state at ``theta`` inside the window of ``cp``: q, h = dq/dθ and
        h' = d²q/dθ² of the quintic Hermite interpolant of the branch (consistent with
        one another, so that I, C = ½ dI/dθ and M = −dV/dθ stay those of one
        conservative motion)."""
        s = self.sys
        q, h, hp = _hermite5(cp.lo, cp.hi, theta)
        P, rel = s.points(q)
        J = s.jacobian(q, P, rel)
        try:
            Ji = np.linalg.inv(J)
            ok = bool(np.all(np.isfinite(Ji)))
        except np.linalg.LinAlgError:
            ok = False
        if not ok:
            Ji = np.linalg.pinv(J)
        return KinState(theta, q, h, hp, P, rel, float(np.linalg.det(J)), Ji)

    def _insert_anchor(self, ks: KinState) -> None:
        """Keep a solved state as an anchor (in θ order on its side)."""
        if ks.theta >= self.theta0:
            keys, side, x = self._up_t, self._up, ks.theta
        else:
            keys, side, x = self._down_t, self._down, -ks.theta
        i = bisect.bisect_left(keys, x)
        if i < len(keys) and keys[i] == x:
            return
        keys.insert(i, x)
        side.insert(i, ks)

    def _nearest(self, theta: float) -> KinState:
        if theta >= self.theta0:
            self._extend(+1, theta)
            keys, side = self._up_t, self._up
            x = theta
        else:
            self._extend(-1, theta)
            keys, side = self._down_t, self._down
            x = -theta
        i = bisect.bisect_left(keys, x)
        cands = [side[k] for k in (i - 1, i) if 0 <= k < len(side)]
        if len(cands) == 2 and self.limits:
            # not a lock-up's own state when another anchor brackets theta: the Jacobian
            # is singular there, so no step leaves it (a walk from it would record a
            # lock-up in the other direction, refusing the branch's every θ beyond)
            ends = {id(lim.state) for lim in self.limits.values()}
            cands = [a for a in cands if id(a) not in ends] or cands
        return min(cands, key=lambda a: abs(a.theta - theta))

    # -------------------------------------------------------------- public
    def state(self, theta: float, clamp: bool = False) -> KinState:
        """Configuration and kinematic coefficients at coordinate ``theta``.

        Raises :class:`LockupError` when ``theta`` lies beyond a lock-up of the branch;
        with ``clamp`` a θ beyond a *known* lock-up gets the configuration at the lock-up
        instead (integrators use this for trial stages past a lock-up event).
        """
        if not math.isfinite(theta):
            raise AssemblyError(f"coordinate is not finite ({theta!r})", theta=theta)
        if clamp:
            for direction, lim in self.limits.items():
                if direction * (theta - lim.theta) >= 0 and lim.state is not None:
                    return lim.state
        memo = self._memo
        hit = memo.get(theta)
        if hit is not None:
            return hit
        for direction, (tc, err) in self._blocked.items():
            if direction * (theta - tc) > 0:
                raise err  # past a change point onto the other branch only
        ks = self._solve_state(theta)
        if len(memo) >= 32:
            memo.pop(next(iter(memo)))
        memo[theta] = ks
        return ks

    def _solve_state(self, theta: float) -> KinState:
        if self._translation is not None:
            a0 = self._translation
            d = theta - a0.theta
            return KinState(theta, a0.q + a0.h * d, a0.h, a0.hp, a0.P + self._dP * d, a0.rel,
                            a0.detJ, a0.Jinv)
        a = self._nearest(theta)
        d = theta - a.theta
        if d == 0.0:
            return a
        if self.change_points:
            cp = self._window(theta)
            if cp is not None:
                return self._window_state(cp, theta)
            cp = self._window_ahead(a.theta, theta)
            if cp is not None:  # the nearest anchor lies across a change point
                a = cp.hi if theta > a.theta else cp.lo
                d = theta - a.theta
        for direction, lim in self.limits.items():
            if direction * (theta - lim.theta) > 0:
                raise LockupError(
                    f"operation {self.sys.op.name!r}: θ = {theta:.9g} lies beyond the lock-up "
                    f"at θ = {lim.theta:.9g}", theta=lim.theta)
        pred = a.q + a.h * d + 0.5 * a.hp * d * d
        q, ok, _, pre = self._newton(pred, theta, 12, False)
        if ok:
            try:
                ks = self._complete(theta, q, pre)
            except LockupError:
                ks = None
            if ks is not None and math.copysign(1.0, ks.detJ) == math.copysign(1.0, a.detJ):
                return ks
        # near a lock-up the predictor is poor: walk there in shrinking sub-steps
        return self._walk(a, theta)

    def _walk(self, a: KinState, theta: float) -> KinState:
        """Continue from anchor ``a`` to ``theta`` in sub-steps that halve on failure; if
        the walk stalls, the branch ends there: record the lock-up and raise."""
        cur = a
        direction = 1 if theta > a.theta else -1
        d = abs(theta - a.theta)
        while abs(theta - cur.theta) > 0.0:
            d = min(d, abs(theta - cur.theta))
            nxt = self._try_step(cur, direction * d)
            if nxt is not None:
                self._insert_anchor(nxt)
                if nxt.theta != cur.theta + direction * d:
                    return self._solve_state(theta)  # crossed a change point
                cur = nxt
                d *= 2.0
                continue
            d *= 0.5
            if d < 1e-7 * self.step:
                lim = self.limits.get(direction)
                if lim is None or direction * (cur.theta - lim.theta) < 0:
                    self.limits[direction] = Lockup(
                        cur.theta, direction,
                        "the constraint Jacobian becomes singular (no assembly beyond this "
                        "coordinate on the current branch)", cur)
                raise LockupError(
                    f"operation {self.sys.op.name!r}: no assembly at θ = {theta:.9g}; the "
                    f"branch locks up at θ = {cur.theta:.9g}", theta=cur.theta)
        return cur

    # ----------------------------------------------------- coordinate charts
    @property
    def is_own(self) -> bool:
        """Whether this path is parametrized by the operation's own coordinate (the
        root path, or a later branch of it after a limit position)."""
        return self.sys is self.root.sys

    def user_coordinate(self, ks: KinState) -> tuple[float, float, float]:
        """The operation's own coordinate θ at a state of this path (rad or m,
        continuous: body angles are unwrapped) and its first and second derivatives
        along this path's parameter u: (θ, dθ/du, d²θ/du²)."""
        if self.is_own:
            return ks.theta, 1.0, 0.0
        rs = self.root.sys
        row = rs.jacobian(ks.q, ks.P, ks.rel)[-1]
        b = float(row @ ks.hp)
        if rs.drive_kind == "prismatic":
            b += float(rs.gamma(ks.q, ks.P, ks.rel, ks.h)[-1])
        return rs.coordinate(ks.q, ks.P), float(row @ ks.h), b

    def _candidate_joints(self) -> list[tuple[str, int, int]]:
        """Revolute joints between two bodies of which one at least moves: (name,
        extended body a, extended body b); their relative angles are the charts."""
        root = self.root
        if root._candidates is None:
            s = root.sys
            out = []
            for name, ia, ib in zip(s.rev_names, s.rev_a, s.rev_b, strict=True):
                ba, bb = s._pt_body[int(ia)], s._pt_body[int(ib)]
                if ba != bb:
                    out.append((name, ba, bb))
            root._candidates = out
        return root._candidates

    def chart_rates(self, ks: KinState) -> dict[str, float]:
        """|dθ_j/du| of every chart coordinate j at a state of this path, as a turn rate
        (a sliding coordinate divided by the mechanism's size): the conditioning of
        each joint as the independent coordinate (the largest is the best)."""
        _, hphi = self.sys.ext_coeff(ks.h)
        out = {n: abs(float(hphi[bb] - hphi[ba])) for n, ba, bb in self._candidate_joints()}
        uc = self.root.coordinate
        if uc not in out:  # a sliding own coordinate, in units of its own best lever
            out[uc] = abs(self.user_coordinate(ks)[1]) / self._own_lever()
        return out

    def _own_lever(self) -> float:
        """A sliding own coordinate's rate per unit turn rate where it is best
        conditioned (m/rad): the largest dθ/dθ_j over the root branch's samples
        (:meth:`_samples`), j the fastest revolute joint — so that its conditioning reads 1
        there, as a turning coordinate's does."""
        root = self.root
        if root._lever is None:
            lever = 0.0
            for a in root._samples():
                _, hphi = root.sys.ext_coeff(a.h)
                fast = max((abs(float(hphi[bb] - hphi[ba]))
                            for _, ba, bb in self._candidate_joints()), default=0.0)
                if fast > 0:
                    lever = max(lever, 1.0 / fast)
            root._lever = lever if lever > 0 else root.scale
        return root._lever

    def conditioning(self, ks: KinState) -> tuple[float, float, str]:
        """(r_self, r_own, best): the rates of this path's coordinate and of the
        operation's own coordinate relative to the best-conditioned chart, and that
        chart's joint (1 = as well conditioned as any joint; 0 at a limit position)."""
        rates = self.chart_rates(ks)
        best = max(rates, key=lambda k: rates[k])
        m = rates[best]
        if not m > 0:
            return 0.0, 0.0, best
        return rates[self.coordinate] / m, rates[self.root.coordinate] / m, best

    def own_reference(self) -> float:
        """The best conditioning of the operation's own coordinate along the root
        branch (sampled half a turn, or twice the mechanism's size, each way up to its
        limit positions; ≤ 1): a rocker that always turns slower
        than the crank is "regular" at a lower conditioning than a crank is."""
        root = self.root
        if root._own_ref is None:
            best = max((root.conditioning(a)[1] for a in root._samples()), default=1.0)
            root._own_ref = min(1.0, best) if best > 0 else 1.0
        return root._own_ref

    def _samples(self) -> list[KinState]:
        """States of the root branch at twice the anchor step, half a turn (or twice the
        mechanism's size) each way from the start, up to a limit position (steps down to
        1/1024, no creeping into it): where the own coordinate's conditioning is
        judged."""
        root = self.root
        if root._sampled is None:
            span = math.pi if root.sys.drive_kind == "revolute" else 2.0 * root.scale
            a0 = root._up[0]
            out = [a0]
            big = 2.0 * root.step
            for direction in (1, -1):
                cur, walked, d = a0, 0.0, big
                while walked < span and d >= big / 1024:
                    try:
                        nxt = root._try_step(cur, direction * d)
                    except BranchChangeError:
                        break  # the branch ends at a change point for the motion
                    if nxt is None:  # near a limit position: shorter steps, a few times
                        d *= 0.5
                        continue
                    out.append(nxt)
                    cur, walked, d = nxt, walked + d, min(big, 2.0 * d)
            root._sampled = out
        return root._sampled

    def switch(self, joint: str, ks: KinState) -> tuple[Path, float, float]:
        """Continue the motion in the chart of ``joint`` from state ``ks`` of this path:
        returns (the path of that chart through ``ks.q``, the chart coordinate there,
        dθ_joint/du — the factor that turns this path's rate into the new one's)."""
        root = self.root
        if joint == root.coordinate:
            system = root.sys
        else:
            system = root._charts.get(joint)  # type: ignore[assignment]
            if system is None:
                import dataclasses

                system = System(root.sys.mech, dataclasses.replace(
                    root.sys.op, coordinate=joint, offset=0.0))
                for ref, _k in sorted(root.sys.point_index.items(), key=lambda kv: kv[1]):
                    system.add_point(ref, ref)
                if system.point_index != root.sys.point_index:  # pragma: no cover
                    raise AssemblyError(f"chart {joint!r}: point tables differ")
                system.sealed = True
                root._charts[joint] = system
        u = system.coordinate(ks.q, ks.P)
        # a chart of this joint met before on the same branch (a cyclic motion meets its
        # charts again): reuse it, with its anchors
        known = [*root._chart_paths.get(joint, ()), *([root] if joint == root.coordinate else [])]
        for old in known:
            lo, hi = old.range()
            if not lo - old.step <= u <= hi + old.step:
                continue
            try:
                st = old.state(u)
            except AssemblyError:
                continue
            if float(np.max(np.abs(st.q - ks.q))) <= 1e-7 * max(1.0, self.scale):
                return old, u, _rate_of(system, ks)
        new = Path(system, u, guess=ks.q, step=None)
        root._chart_paths.setdefault(joint, []).append(new)
        new.root = root
        new.coordinate = joint
        if self.closure_rel is not None:
            new.closure_rel, new.closure_tol = self.closure_rel, self.closure_rel * new.scale
            new._w = new._w_scaled
        return new, new.theta0, _rate_of(system, ks)

    def states(self, thetas: np.ndarray) -> list[KinState]:
        """:meth:`state` for many θ at once (one vectorized Newton solve); states whose
        solve does not converge on the branch are redone one by one."""
        from toggledyn.kinematics.batch import BatchKinematics

        thetas = np.asarray(thetas, float)
        if len(thetas) < 4 or self.change_points:
            # near change points (windows, anchors across them) one by one
            return [self.state(float(t)) for t in thetas]
        if not hasattr(self, "_batch"):
            self._batch = BatchKinematics(self.sys)
        anchors = [self._nearest(float(t)) for t in thetas]
        d = thetas - np.array([a.theta for a in anchors])
        pred = (np.array([a.q for a in anchors]) + np.array([a.h for a in anchors]) * d[:, None]
                + 0.5 * np.array([a.hp for a in anchors]) * (d * d)[:, None])
        good, q, h, hp, P, rel, det, Jinv = self._batch.solve(thetas, pred, self.tol,
                                                              tight=self.closure_tol)
        sign_a = np.sign([a.detJ for a in anchors])
        out: list[KinState] = []
        for i, t in enumerate(thetas):
            if d[i] == 0.0:
                out.append(anchors[i])
            elif good[i] and np.sign(det[i]) == sign_a[i]:
                out.append(KinState(float(t), q[i], h[i], hp[i], P[i], rel[i], float(det[i]),
                                    Jinv[i]))
            else:
                out.append(self.state(float(t)))
        return out

    def scan(self, lo: float, hi: float) -> list[KinState]:
        """All anchors between ``lo`` and ``hi`` (extending up to a lock-up), ordered by θ."""
        for direction, target in ((+1, hi), (-1, lo)):
            if direction * (target - self.theta0) > 0:
                with contextlib.suppress(LockupError, BranchChangeError):
                    self._extend(direction, target)
        out = [a for a in reversed(self._down[1:]) if a.theta >= lo - 1e-15]
        out += [a for a in self._up if a.theta <= hi + 1e-15]
        return out

    def range(self) -> tuple[float, float]:
        """Lowest and highest θ reached by the anchors so far."""
        return self._down[-1].theta, self._up[-1].theta

    def dead_centres(self, lo: float, hi: float,
                     channels: dict[str, Any] | None = None) -> list[DeadCentre]:
        """Toggle positions in [lo, hi]: where an output's velocity coefficient changes
        sign (the output reaches an extreme while θ moves on).

        ``channels`` maps an output name to either ``(index into q, sign)`` or a pair of
        callables ``(value(ks), coefficient(ks))``; by default every free body's angle.
        """
        s = self.sys
        if channels is None:
            channels = {f"body.{b.name}.angle": (3 * i + 2, 1.0) for i, b in enumerate(s.free)}
        anchors = self.scan(lo, hi)
        found: list[DeadCentre] = []
        for name, spec in channels.items():
            if isinstance(spec[0], int | np.integer):
                idx = int(spec[0])

                def value(ks: KinState, i: int = idx) -> float:
                    return float(ks.q[i])

                def coeff(ks: KinState, i: int = idx) -> float:
                    return float(ks.h[i])
            else:
                value, coeff = spec
            vals = [coeff(a) for a in anchors]
            for a, b, va, vb in zip(anchors, anchors[1:], vals, vals[1:], strict=False):
                if va == 0.0 or va * vb >= 0:
                    continue
                t = brentq(lambda th, c=coeff: c(self.state(th)), a.theta, b.theta, xtol=1e-14)
                kind = "maximum" if va > 0 else "minimum"
                found.append(DeadCentre(name, t, value(self.state(t)), kind))
        return sorted(found, key=lambda d: d.theta)


#: quintic Hermite basis on s ∈ [0, 1] (rows: value, slope, curvature at 0, then at 1;
#: columns: coefficients of s⁰ … s⁵)
_H5 = np.array([[1, 0, 0, -10, 15, -6], [0, 1, 0, -6, 8, -3], [0, 0, 0.5, -1.5, 1.5, -0.5],
                [0, 0, 0, 10, -15, 6], [0, 0, 0, -4, 7, -3], [0, 0, 0, 0.5, -1, 0.5]], float)


def _hermite5(lo: KinState, hi: KinState, theta: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, dq/dθ, d²q/dθ²) at ``theta`` of the quintic Hermite interpolant through the
    states ``lo`` and ``hi`` (their q, h, h')."""
    H = hi.theta - lo.theta
    x = (theta - lo.theta) / H
    p = x ** np.arange(6)
    dp = np.array([0, 1, 2 * x, 3 * x**2, 4 * x**3, 5 * x**4])
    ddp = np.array([0, 0, 2, 6 * x, 12 * x**2, 20 * x**3])
    F = np.array([lo.q, H * lo.h, H * H * lo.hp, hi.q, H * hi.h, H * H * hi.hp])
    c = _H5.T @ F  # (6 powers, nq)
    return p @ c, (dp @ c) / H, (ddp @ c) / (H * H)


def _rate_of(system: System, ks: KinState) -> float:
    """dθ/du of ``system``'s driving coordinate θ along a state whose coefficients are
    h = dq/du (the driving row of its Jacobian times h)."""
    return float(system.jacobian(ks.q, ks.P, ks.rel)[-1] @ ks.h)
