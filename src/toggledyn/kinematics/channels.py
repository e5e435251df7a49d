"""Channel values and coefficients at a kinematic state (the grammar of channel names
is :mod:`toggledyn.model.channels`).

Units: SI — rad or m for values, per unit of the generalized coordinate for
coefficients.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from toggledyn.errors import ModelError
from toggledyn.model.channels import Channel, parse_output
from toggledyn.model.elements import Damper, Prismatic, Spring

if TYPE_CHECKING:
    from toggledyn.dynamics.forces import ForceEval
    from toggledyn.kinematics.system import KinState, System


def evaluate(ch: Channel, sys: System, ks: KinState, omega: float,
             fe: ForceEval | None = None) -> float:
    """Value of channel ``ch`` at state (``ks``, ``omega``); ``fe`` is needed for springs."""
    if ch.kind == "theta":
        return ks.theta
    if ch.kind == "omega":
        return omega
    if ch.kind == "body":
        body, what = ch.args
        r, phi = sys.ext_pose(ks.q)
        i = sys.ext_index[body]
        return float(phi[i] if what == "angle" else r[i, 0 if what == "x" else 1])
    if ch.kind == "point":
        body, point, what = ch.args
        P, _, _ = sys.point_state(f"{body}.{point}", ks)
        return float(P[0 if what == "x" else 1])
    if ch.kind == "spring":
        if fe is None:
            raise ValueError("spring channels need the force evaluation")
        st = fe.elements[ch.args[0]]
        return st.length if ch.args[1] == "length" else st.force
    if ch.kind == "joint":
        return joint_coordinate(sys, ch.args[0], ks)[0]
    raise ValueError(ch.kind)  # pragma: no cover


def evaluator(ch: Channel, sys: System) -> Any:
    """A function (ks, omega, fe) → value of ``ch``, with its look-ups done once."""
    if ch.kind == "point":
        from toggledyn.kinematics.system import rot

        body, point, what = ch.args
        bi, loc = sys.local_point(f"{body}.{point}", ch.name)
        comp = 0 if what == "x" else 1

        def point_value(ks: KinState, omega: float, fe: ForceEval | None = None) -> float:
            r, phi = sys.ext_pose(ks.q)
            return float(r[bi, comp] + (rot(phi[bi]) @ loc)[comp])
        return point_value
    return lambda ks, omega, fe=None: evaluate(ch, sys, ks, omega, fe)


def joint_coordinate(sys: System, joint: str, ks: KinState) -> tuple[float, float]:
    """(value, d value/dθ) of a joint's relative coordinate (rad or m)."""
    j = sys.mech.joint(joint)
    _, phi = sys.ext_pose(ks.q)
    _, hphi = sys.ext_coeff(ks.h)
    if isinstance(j, Prismatic):
        from toggledyn.kinematics.system import perp, rot

        Pg, vg, _ = sys.point_state(j.guide, ks)
        Ps, vs, _ = sys.point_state(j.slider, ks)
        gb = sys.ext_index[j.guide.split(".")[0]]
        u = np.array(j.axis, float) / np.hypot(*j.axis)
        uG = rot(phi[gb]) @ u
        d = Ps - Pg
        return float(uG @ d), float(perp(uG) @ d * hphi[gb] + uG @ (vs - vg))
    ba = sys.ext_index[j.a.split(".")[0]]
    bb = sys.ext_index[j.b.split(".")[0]]
    return float(phi[bb] - phi[ba]), float(hphi[bb] - hphi[ba])


def coefficient(ch: Channel, sys: System, ks: KinState) -> float:
    """d(channel)/dθ of a geometric channel at ``ks`` (exact, from the coefficients h)."""
    if ch.kind == "theta":
        return 1.0
    if ch.kind == "body":
        body, what = ch.args
        hr, hphi = sys.ext_coeff(ks.h)
        i = sys.ext_index[body]
        return float(hphi[i] if what == "angle" else hr[i, 0 if what == "x" else 1])
    if ch.kind == "point":
        body, point, what = ch.args
        _, v, _ = sys.point_state(f"{body}.{point}", ks)
        return float(v[0 if what == "x" else 1])
    if ch.kind == "joint":
        return joint_coordinate(sys, ch.args[0], ks)[1]
    if ch.kind == "spring" and ch.args[1] == "length":
        f = sys.mech.force(ch.args[0])
        if isinstance(f, Spring | Damper):
            Pa, va, _ = sys.point_state(f.a, ks)
            Pb, vb, _ = sys.point_state(f.b, ks)
            d = Pb - Pa
            return float(d @ (vb - va) / np.hypot(*d))
        return joint_coordinate(sys, f.joint, ks)[1]  # type: ignore[union-attr]
    raise ModelError(f"output {ch.name!r} has no kinematic coefficient (it is not geometric)")


def dead_centres(path: Any, lo: float, hi: float, names: list[str] | None = None) -> list[Any]:
    """Toggle positions of the named outputs over [lo, hi] of ``path``.

    By default: the operation's declared output, every free body's angle, and every
    prismatic joint's displacement (other than the coordinate itself).
    """
    sys = path.sys
    if names is None:
        names = [sys.op.output] if sys.op.output else []
        names += [f"body.{b.name}.angle" for b in sys.free]
        names += [f"joint.{j.name}.coordinate" for j in sys.mech.joints
                  if isinstance(j, Prismatic) and j.name != sys.op.coordinate]
        names = list(dict.fromkeys(n for n in names if n != "theta"))
    specs = {}
    for n in names:
        ch = parse_output(sys.mech, n)
        specs[n] = (lambda ks, ch=ch: evaluate(ch, sys, ks, 0.0),
                    lambda ks, ch=ch: coefficient(ch, sys, ks))
    return path.dead_centres(lo, hi, specs)
