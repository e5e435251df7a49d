"""Invariance properties of the generalized quantities (hypothesis).

* Rigid motion: translating and rotating the whole drawing (ground points and body
  poses; body-frame data unchanged) changes nothing physical.  Without gravity I(θ),
  C(θ) and M(θ) are unchanged, where a rotation by α shifts the crank joint angle by α
  (the ground frame does not turn), so I'(θ + α) = I(θ).
* Unit scaling: multiplying every length by s (and centroidal inertias by s², the
  masses unchanged) multiplies I and C by s²; with springs whose free lengths scale too
  and constant stiffness, spring forces scale by s and so M by s²; a constant torque's
  M is unchanged.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import toggledyn as td

THETAS = np.radians([0.0, 29.0, 60.0, 100.0, 125.0])  # crank angles, one branch

_BASE = td.load_model("fourbar-toggle")
_NO_GRAVITY = dataclasses.replace(_BASE, gravity=(0.0, 0.0))

PROFILE = settings(max_examples=20, deadline=None, derandomize=True, database=None)


def _rot(alpha: float, p: tuple[float, float]) -> tuple[float, float]:
    c, s = math.cos(alpha), math.sin(alpha)
    return (c * p[0] - s * p[1], s * p[0] + c * p[1])


def moved(mech: td.Mechanism, dx: float, dy: float, alpha: float) -> td.Mechanism:
    """The same mechanism drawn rotated by ``alpha`` about the origin, then shifted."""
    def place(p: tuple[float, float]) -> tuple[float, float]:
        x, y = _rot(alpha, p)
        return (x + dx, y + dy)

    ground = {k: place(v) for k, v in mech.ground.items()}
    bodies = tuple(dataclasses.replace(b, pose=(*place(b.pose[:2]), b.pose[2] + alpha))
                   for b in mech.bodies)
    ops = tuple(dataclasses.replace(o, theta0=o.theta0 + alpha, stops=())
                for o in mech.operations)
    return dataclasses.replace(mech, ground=ground, bodies=bodies, operations=ops)


def scaled(mech: td.Mechanism, s: float) -> td.Mechanism:
    """Every length times ``s`` (pin radii included); centroidal inertias times s²;
    masses unchanged."""
    def sc(p: tuple[float, float]) -> tuple[float, float]:
        return (p[0] * s, p[1] * s)

    bodies = tuple(dataclasses.replace(
        b, inertia=b.inertia * s * s, cg=sc(b.cg),
        points={k: sc(v) for k, v in b.points.items()},
        pose=(b.pose[0] * s, b.pose[1] * s, b.pose[2])) for b in mech.bodies)
    forces = tuple(dataclasses.replace(f, free_length=f.free_length * s)
                   if isinstance(f, td.Spring) and f.free_length is not None else f
                   for f in mech.forces)
    joints = tuple(dataclasses.replace(j, pin_radius=j.pin_radius * s)
                   if getattr(j, "pin_radius", None) else j for j in mech.joints)
    return dataclasses.replace(mech, ground={k: sc(v) for k, v in mech.ground.items()},
                               bodies=bodies, forces=forces, joints=joints)


def _quantities(mech: td.Mechanism, shift: float = 0.0) -> np.ndarray:
    dyn = td.Dynamics(mech)
    rows = []
    for th in THETAS:
        g = dyn.at(float(th) + shift)
        rows.append((g.I, g.C, g.M))
    return np.array(rows)


_REF_MOVE = _quantities(_NO_GRAVITY)


@PROFILE
@given(dx=st.floats(-0.5, 0.5), dy=st.floats(-0.5, 0.5),
       alpha=st.floats(-math.pi, math.pi))
def test_rigid_motion_invariance(dx: float, dy: float, alpha: float) -> None:
    """Reference: the untransformed four-bar (no gravity, with its spring anchored at a
    ground point that moves along).  Tolerance 1e-9 relative (the per-column scale of
    I, C, M over the sample)."""
    got = _quantities(moved(_NO_GRAVITY, dx, dy, alpha), shift=alpha)
    scale = np.max(np.abs(_REF_MOVE), axis=0)
    assert np.all(np.abs(got - _REF_MOVE) <= 1e-9 * scale)


@PROFILE
@given(dx=st.floats(-0.5, 0.5), dy=st.floats(-0.5, 0.5),
       alpha=st.floats(-math.pi, math.pi))
def test_rigid_motion_invariance_of_body_angles(dx: float, dy: float, alpha: float) -> None:
    """Relative geometry is unchanged: every body angle is the reference angle + α and
    every CG is the transformed reference CG.  Tolerance 1e-10 rad / 1e-10 m."""
    ref = td.Dynamics(_NO_GRAVITY)
    new = td.Dynamics(moved(_NO_GRAVITY, dx, dy, alpha))
    for th in THETAS:
        qa = ref.path.state(float(th)).q.reshape(-1, 3)
        qb = new.path.state(float(th) + alpha).q.reshape(-1, 3)
        np.testing.assert_allclose(qb[:, 2], qa[:, 2] + alpha, rtol=0, atol=1e-10)
        for (xa, ya, _), (xb, yb, _) in zip(qa, qb, strict=True):
            x, y = _rot(alpha, (xa, ya))
            assert abs(xb - (x + dx)) < 1e-10
            assert abs(yb - (y + dy)) < 1e-10


_SPRING_FREE = dataclasses.replace(
    _BASE, gravity=(0.0, 0.0),
    forces=(td.Torque("motor", "crank", -0.2), td.Torque("brake", "rocker", 0.05,
                                                         reaction="coupler")))
_REF_SCALE_TORQUE = _quantities(_SPRING_FREE)
_REF_SCALE_SPRING = _quantities(_NO_GRAVITY)


@PROFILE
@given(s=st.floats(0.01, 100.0))
def test_length_scaling_spring_free(s: float) -> None:
    """Spring-free four-bar driven by constant torques: I and C scale by s², M (virtual
    work of torques, dimensionless kinematic ratios) is unchanged.  Reference: the unscaled
    model; tolerance 1e-9 relative."""
    got = _quantities(scaled(_SPRING_FREE, s))
    ref = _REF_SCALE_TORQUE
    np.testing.assert_allclose(got[:, 0], s * s * ref[:, 0], rtol=1e-9)
    np.testing.assert_allclose(got[:, 1], s * s * ref[:, 1], rtol=1e-9,
                               atol=1e-9 * s * s * np.max(np.abs(ref[:, 1])))
    np.testing.assert_allclose(got[:, 2], ref[:, 2], rtol=1e-9,
                               atol=1e-9 * np.max(np.abs(ref[:, 2])))


@PROFILE
@given(s=st.floats(0.01, 100.0))
def test_length_scaling_with_spring(s: float) -> None:
    """With the example's tension spring (free length scaled, stiffness kept) spring
    forces scale by s and lever arms by s: M scales by s²; I by s².  Reference: the
    unscaled model; tolerance 1e-9 relative."""
    got = _quantities(scaled(_NO_GRAVITY, s))
    ref = _REF_SCALE_SPRING
    np.testing.assert_allclose(got[:, 0], s * s * ref[:, 0], rtol=1e-9)
    np.testing.assert_allclose(got[:, 2], s * s * ref[:, 2], rtol=1e-9,
                               atol=1e-9 * s * s * np.max(np.abs(ref[:, 2])))
