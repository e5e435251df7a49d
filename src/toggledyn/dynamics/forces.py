"""Force elements evaluated on a compiled system: generalized forces by virtual work.

For every element the point forces and body torques are assembled into the vector
``Q`` of generalized forces conjugate to the body coordinates (N, N, N·m per body), and
the generalized moment on θ is ``M = h · Q`` (N·m/rad or N per m of a prismatic
coordinate).  Each element also reports its potential energy (J) and, for dampers, the
power it dissipates (W), so that energy books can be closed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from toggledyn.errors import ModelError, SimulationError
from toggledyn.kinematics.system import KinState, System, cross
from toggledyn.model.elements import (
    Damper,
    Force,
    Mechanism,
    RotaryDamper,
    Spring,
    Torque,
    TorsionSpring,
)


class PiecewiseLinear:
    """A piecewise-linear law y(x) through table rows, extrapolated with the end slopes,
    with its exact integral from 0."""

    def __init__(self, rows: tuple[tuple[float, float], ...]) -> None:
        self.x = np.array([r[0] for r in rows], float)
        self.y = np.array([r[1] for r in rows], float)
        self.s0 = (self.y[1] - self.y[0]) / (self.x[1] - self.x[0])
        self.s1 = (self.y[-1] - self.y[-2]) / (self.x[-1] - self.x[-2])
        # break points extended by 0 so integrals from 0 are exact
        xs = np.union1d(self.x, [0.0])
        ys = np.array([self(v) for v in xs])
        self._xs, self._ys = xs, ys
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (ys[1:] + ys[:-1]) * np.diff(xs))])
        self._cum = cum - cum[np.searchsorted(xs, 0.0)]

    def __call__(self, v: float) -> float:
        if v < self.x[0]:
            return float(self.y[0] + self.s0 * (v - self.x[0]))
        if v > self.x[-1]:
            return float(self.y[-1] + self.s1 * (v - self.x[-1]))
        return float(np.interp(v, self.x, self.y))

    def slope(self, v: float) -> float:
        k = int(np.clip(np.searchsorted(self.x, v) - 1, 0, len(self.x) - 2))
        return float((self.y[k + 1] - self.y[k]) / (self.x[k + 1] - self.x[k]))

    def integral(self, v: float) -> float:
        """∫₀^v y(x) dx."""
        xs, ys, cum = self._xs, self._ys, self._cum
        if v <= xs[0]:
            k = 0
        elif v >= xs[-1]:
            k = len(xs) - 2
        else:
            k = int(np.searchsorted(xs, v) - 1)
        x0, y0 = xs[k], ys[k]
        yv = self(v)
        return float(cum[k] + 0.5 * (y0 + yv) * (v - x0))

    def inverse(self, f: float, where: str) -> float:
        """x such that y(x) = f (the law must be increasing)."""
        if np.any(np.diff(self.y) <= 0):
            raise ModelError("a preload needs a strictly increasing force-deflection table", where)
        if f < self.y[0]:
            return float(self.x[0] + (f - self.y[0]) / self.s0)
        if f > self.y[-1]:
            return float(self.x[-1] + (f - self.y[-1]) / self.s1)
        return float(np.interp(f, self.y, self.x))


@dataclass
class ElementState:
    """What one force element does at one instant.

    ``length`` (m, or rad for joint elements), ``rate`` (d length/dθ), ``force``
    (N tension, or N·m for torques), ``potential`` (J), ``power_loss`` (W, ≥ 0).
    """

    length: float
    rate: float
    force: float
    potential: float = 0.0
    power_loss: float = 0.0


@dataclass
class ForceEval:
    """All force elements at one instant: generalized forces and energy terms."""

    Q: np.ndarray
    M: float
    potential: float
    power_loss: float
    elements: dict[str, ElementState] = field(default_factory=dict)
    gravity_potential: float = 0.0
    Q_locked: np.ndarray | None = None  # applied wrench (Fx, Fy, Mz about CG) per locked body


class ForceSet:
    """The force elements of a mechanism, compiled against a :class:`System`.

    ``free_lengths`` maps spring names to resolved free lengths (m) and torsion spring
    names to free angles (rad); see :func:`resolve_free_lengths`.
    """

    def __init__(self, system: System, free_lengths: dict[str, float]) -> None:
        self.sys = system
        mech = system.mech
        self.items: list[tuple[object, tuple]] = []
        self.spring_names: list[str] = []
        for f in mech.forces:
            where = f"{type(f).__name__.lower()} {f.name}"
            if isinstance(f, Spring | Damper):
                ia = system.add_point(f.a, where)
                ib = system.add_point(f.b, where)
                law = PiecewiseLinear(f.table) if isinstance(f, Spring) and f.table else None
                extra = (ia, ib, free_lengths.get(f.name, 0.0), law)
                self.spring_names.append(f.name)
            elif isinstance(f, TorsionSpring | RotaryDamper):
                j = mech.joint(f.joint)
                ba = system.ext_index[j.a.split(".")[0]]
                bb = system.ext_index[j.b.split(".")[0]]
                extra = (ba, bb, free_lengths.get(f.name, 0.0), None)
                self.spring_names.append(f.name)
            elif isinstance(f, Force):
                extra = (system.add_point(f.point, where),)
            elif isinstance(f, Torque):
                extra = (system.ext_index[f.body],
                         system.ext_index[f.reaction] if f.reaction else None)
            else:  # pragma: no cover - validation rejects other types
                raise ModelError(f"unknown force element {f!r}")
            self.items.append((f, extra))
        self.gravity = np.array(mech.gravity, float)

    def kink_lengths(self, free_lengths: dict[str, float]) -> list[tuple[str, int, int, float]]:
        """(spring, point index a, point index b, length m) at every length where a
        spring's law changes slope: engagement of a tension/compression spring (free
        length ± gap) and the break points of a force-deflection table."""
        out = []
        for f, extra in self.items:
            if not isinstance(f, Spring):
                continue
            L0, law = free_lengths[f.name], extra[3]
            lengths: list[float] = []
            if f.mode == "tension":
                lengths.append(L0 + f.gap)
                if law is not None:
                    lengths += [L0 + f.gap + x for x in law.x if x > 0]
            elif f.mode == "compression":
                lengths.append(L0 - f.gap)
                if law is not None:
                    lengths += [L0 - f.gap - x for x in law.x if x > 0]
            elif law is not None:
                lengths += [L0 + x for x in law.x]
            out += [(f.name, extra[0], extra[1], Lk) for Lk in lengths]
        return out

    # ---------------------------------------------------------------- spring law
    @staticmethod
    def spring_force(f: Spring, law: PiecewiseLinear | None, delta: float) -> tuple[float, float,
                                                                                   float]:
        """(tension N, d tension/dδ N/m, potential J) of spring ``f`` at deflection δ (m)."""
        if f.mode == "both":
            x, sign = delta, 1.0
        elif f.mode == "tension":
            x, sign = delta - f.gap, 1.0
            if x <= 0:
                return 0.0, 0.0, 0.0
        else:
            x, sign = -delta - f.gap, -1.0
            if x <= 0:
                return 0.0, 0.0, 0.0
        if law is None:
            return sign * f.stiffness * x, f.stiffness, 0.5 * f.stiffness * x * x
        return sign * law(x), law.slope(x), law.integral(x)

    # ---------------------------------------------------------------- evaluate
    def evaluate(self, ks: KinState, omega: float) -> ForceEval:
        """Generalized forces at kinematic state ``ks`` moving at θ' = ``omega``."""
        s = self.sys
        nb = s.nb
        Qb = np.zeros((nb + 1 + len(s.fixed), 3))  # extended; fixed rows discarded
        r, phi = s.ext_pose(ks.q)
        hr, hphi = s.ext_coeff(ks.h)
        P, rel = ks.P, ks.rel
        pb = s._pb
        V = 0.0
        loss = 0.0
        elements: dict[str, ElementState] = {}
        for f, extra in self.items:
            if isinstance(f, Spring | Damper):
                ia, ib, L0, law = extra
                d = P[ib] - P[ia]
                L = math.hypot(d[0], d[1])
                if 1e-12 * s.length_scale_cached() > L:
                    raise SimulationError(
                        f"{type(f).__name__.lower()} {f.name}: its two points coincide at "
                        f"θ = {ks.theta:.6g} (zero length, no line of action); move a point")
                e = d / L
                va = hr[pb[ia]] + np.array([-rel[ia, 1], rel[ia, 0]]) * hphi[pb[ia]]
                vb = hr[pb[ib]] + np.array([-rel[ib, 1], rel[ib, 0]]) * hphi[pb[ib]]
                rate = float(e @ (vb - va))
                if isinstance(f, Spring):
                    ften, _, pot = self.spring_force(f, law, L - L0)
                    V += pot
                    st = ElementState(L, rate, ften, pot)
                else:
                    ften = f.damping * rate * omega
                    pl = ften * rate * omega
                    loss += pl
                    st = ElementState(L, rate, ften, 0.0, pl)
                Fa = ften * e
                Qb[pb[ia], :2] += Fa
                Qb[pb[ia], 2] += cross(rel[ia], Fa)
                Qb[pb[ib], :2] -= Fa
                Qb[pb[ib], 2] -= cross(rel[ib], Fa)
                elements[f.name] = st
            elif isinstance(f, TorsionSpring | RotaryDamper):
                ba, bb, a0, _ = extra
                ang = float(phi[bb] - phi[ba])
                rate = float(hphi[bb] - hphi[ba])
                if isinstance(f, TorsionSpring):
                    tau = -f.stiffness * (ang - a0)
                    pot = 0.5 * f.stiffness * (ang - a0) ** 2
                    V += pot
                    st = ElementState(ang, rate, tau, pot)
                else:
                    tau = -f.damping * rate * omega
                    pl = -tau * rate * omega
                    loss += pl
                    st = ElementState(ang, rate, tau, 0.0, pl)
                Qb[bb, 2] += tau
                Qb[ba, 2] -= tau
                elements[f.name] = st
            elif isinstance(f, Force):
                (ip,) = extra
                F = np.array([f.fx, f.fy])
                Qb[pb[ip], :2] += F
                Qb[pb[ip], 2] += cross(rel[ip], F)
                pot = -float(F @ P[ip])
                V += pot
                elements[f.name] = ElementState(0.0, 0.0, float(np.hypot(*F)), pot)
            elif isinstance(f, Torque):
                bi, br = extra
                Qb[bi, 2] += f.torque
                pot = -f.torque * float(phi[bi])
                if br is not None:
                    Qb[br, 2] -= f.torque
                    pot += f.torque * float(phi[br])
                V += pot
                elements[f.name] = ElementState(0.0, 0.0, f.torque, pot)
        Vg = 0.0
        if self.gravity.any():
            Qb[:nb, :2] += s.mass[:, None] * self.gravity
            Vg = -float(np.sum(s.mass * (r[:nb] @ self.gravity)))
        Q = Qb[:nb].ravel()
        M = float(ks.h @ Q)
        return ForceEval(Q, M, V + Vg, loss, elements, Vg, Qb[nb + 1:].copy())


def resolve_free_lengths(mech: Mechanism, first_state: KinState,
                         system: System) -> dict[str, float]:
    """Free lengths (m) and free angles (rad) of every spring, from its ``free_length``
    or from its ``preload`` at ``first_state`` (the start of the first operation)."""
    _, phi = system.ext_pose(first_state.q)

    def point(ref: str) -> np.ndarray:
        Pn, _ = system.points(first_state.q)
        return Pn[system.add_point(ref, ref)]

    def angle(body: str) -> float:
        return float(phi[system.ext_index[body]])
    return free_lengths_from(mech, point, angle)


def free_lengths_from(mech: Mechanism, point: Callable[[str], np.ndarray],
                      angle: Callable[[str], float]) -> dict[str, float]:
    """:func:`resolve_free_lengths` given the start position (m) of any point
    ``"body.point"`` and the start angle (rad) of any body."""
    out: dict[str, float] = {}
    for f in mech.forces:
        where = f"spring {f.name}"
        if isinstance(f, Spring):
            if f.free_length is not None:
                out[f.name] = f.free_length
                continue
            L = float(np.linalg.norm(point(f.b) - point(f.a)))
            pre = float(f.preload or 0.0)
            law = PiecewiseLinear(f.table) if f.table else None
            if f.mode == "both":
                delta = law.inverse(pre, where) if law else pre / f.stiffness
                out[f.name] = L - delta
            else:
                x = (law.inverse(pre, where) if law else pre / f.stiffness) if pre > 0 else 0.0
                out[f.name] = L - (x + f.gap) if f.mode == "tension" else L + (x + f.gap)
            if out[f.name] < 0:
                raise ModelError(
                    f"the preload {pre:g} N needs a negative free length ({out[f.name]:.4g} m); "
                    "lower the preload or raise the stiffness", where)
        elif isinstance(f, TorsionSpring):
            if f.free_angle is not None:
                out[f.name] = f.free_angle
                continue
            j = mech.joint(f.joint)
            rel = angle(j.b.split(".")[0]) - angle(j.a.split(".")[0])
            out[f.name] = rel + float(f.preload or 0.0) / f.stiffness
    return out
