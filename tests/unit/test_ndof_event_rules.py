"""The n-DOF event rules behind the trip-free window's corrected trips, checked on the
tripped linkage of the reference breaker (two degrees of freedom) against independent
numbers computed here:

* the relative acceleration of each joint that decides the friction direction at
  relative rest, ``relative_accelerations_n``, is the time derivative of its relative
  rate (R θ')ⱼ — checked by a central finite difference along the frictionless motion;
* zeroing a joint's relative rate (at a stick and at a slip) leaves it zero, keeps the
  stops the assembly rests on at rest and never adds kinetic energy — checked with the
  mass matrix and the stop gradient directly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import toggledyn.examples as examples
from toggledyn.dynamics.coupled import CoupledOperation, _zero_relative_rate
from toggledyn.dynamics.tripfree import trip_operation
from toggledyn.model.loader import load_model

MODEL = Path(examples.__file__).parent / "vacuum-breaker.toml"


@pytest.fixture(scope="module")
def tripped() -> CoupledOperation:
    mech = load_model(MODEL)
    op2, _, _ = trip_operation(mech, mech.operation(mech.breaker.closing))
    return CoupledOperation(mech, op2, friction="off")


def _state(co: CoupledOperation, w: tuple[float, float]) -> np.ndarray:
    y = np.zeros(co.ny)
    y[:co.n] = co.theta0
    y[co.n + co.slots[0]] = w
    return y


def test_relative_acceleration_is_the_derivative_of_the_relative_rate(tripped) -> None:  # type: ignore[no-untyped-def]
    co = tripped
    n, sl, d, kin = co.n, co.slots[0], co.dyn[0], co.kin[0]
    y = _state(co, (-30.0, 2.0))  # rates of the size a trip gives (rad/s)

    def rel_rate(yy: np.ndarray) -> np.ndarray:
        return kin.rates_n(d.path.state(yy[sl])) @ yy[n + sl]

    a = co.evaluate(y[:n], y[n:2 * n], friction=False).asm[0]
    want = kin.relative_accelerations_n(a.ms, np.asarray(a.alpha),
                                        d.accel_terms(a.ms, y[n + sl]))
    h = 1e-7  # s: a second-order Taylor step of the state each way
    f = co.rhs(0.0, y)
    steps = []
    for s in (h, -h):
        yy = y + s * f
        yy[sl] += 0.5 * s * s * f[n + sl]  # θ to second order
        steps.append(rel_rate(yy))
    fd = (steps[0] - steps[1]) / (2 * h)
    # the velocity terms matter here: without them the prediction is far off
    assert np.max(np.abs(kin.rates_n(a.ms) @ np.asarray(a.alpha) - fd)) > 10.0
    assert np.allclose(want, fd, rtol=1e-6, atol=1e-4 * np.max(np.abs(fd)))


def test_zeroing_a_relative_rate_is_the_kinetic_metric_projection(tripped) -> None:  # type: ignore[no-untyped-def]
    co = tripped
    n, sl, d, kin = co.n, co.slots[0], co.dyn[0], co.kin[0]
    y = _state(co, (-12.0, 3.0))
    ms = d.path.state(y[sl])
    Mm = d.mass_matrix(ms)
    R = kin.rates_n(ms)
    w = y[n + sl].copy()
    T0 = 0.5 * w @ Mm @ w
    for name in ("knee", "latch_pivot"):
        jx = next(j for j, jf in enumerate(kin.joints) if jf.name == name)
        r = R[jx]
        assert abs(r @ w) > 1.0  # the joint turns relatively
        # the smallest change in the kinetic metric that stops it, written out here
        u = np.linalg.solve(Mm, r)
        expect = w - u * (r @ w) / (r @ u)
        yy = y.copy()
        lost = _zero_relative_rate(co, 0, jx, yy)
        w1 = yy[n + sl]
        assert np.allclose(w1, expect, rtol=1e-12, atol=1e-12 * np.linalg.norm(w))
        assert abs(r @ w1) <= 1e-12 * (np.abs(r) @ np.abs(w))
        assert np.linalg.norm(w1) > 0.1  # one degree of freedom is left moving
        assert lost == pytest.approx(T0 - 0.5 * w1 @ Mm @ w1, rel=1e-9)
        assert lost > 0.0


def test_zeroing_a_relative_rate_keeps_the_resting_stop_at_rest(tripped) -> None:  # type: ignore[no-untyped-def]
    co = tripped
    n, sl, d, kin = co.n, co.slots[0], co.dyn[0], co.kin[0]
    hs = next(h for h in co.stops[0] if h.name == "open_buffer")
    y = _state(co, (-12.0, 3.0))
    ms = d.path.state(y[sl])
    Mm = d.mass_matrix(ms)
    co.resting[0] = [hs]
    try:
        g = ms.H.T @ co.held_gradients(0, ms)[:, 0]
        # start on the stop's constraint (its gap speed zero), projected here
        w = y[n + sl] - np.linalg.solve(Mm, g) * (g @ y[n + sl]) / (g @ np.linalg.solve(Mm, g))
        y[n + sl] = w
        jx = next(j for j, jf in enumerate(kin.joints) if jf.name == "latch_pivot")
        r = kin.rates_n(ms)[jx]
        T0 = 0.5 * w @ Mm @ w
        lost = _zero_relative_rate(co, 0, jx, y)
        w1 = y[n + sl]
    finally:
        co.resting[0] = []
    assert abs(g @ w1) <= 1e-12 * np.linalg.norm(w) * np.linalg.norm(g)
    assert abs(r @ w1) <= 1e-12 * (np.abs(r) @ np.abs(w))
    assert lost == pytest.approx(T0 - 0.5 * w1 @ Mm @ w1, rel=1e-9, abs=1e-12)
    assert lost >= 0.0


def test_the_n_dof_stick_test_with_one_coordinate_is_the_one_dof_test() -> None:
    """Static friction at rest, free of stops: the n-coordinate stick test's drive and
    capacity (consistent static loads at rest) against the one-DOF test of the same
    linkage (:meth:`Kinetostatics.stick_check`, a separate solution), with a static
    coefficient twice the kinetic one so that the loads' hypothesis matters."""
    from dataclasses import replace

    import toggledyn as td
    from toggledyn.dynamics.generalized import Dynamics, MultiDynamics
    from toggledyn.dynamics.kinetostatics import Kinetostatics

    mech = td.load_model("fourbar-toggle")
    mech = replace(mech, joints=tuple(replace(j, mu_static=2.0 * j.mu) for j in mech.joints))
    op = mech.operations[0]
    d1 = Dynamics(mech, op)
    results = []
    for th in (op.theta0, op.theta0 + 0.3, op.theta0 + 0.6):
        ks = d1.path.state(th)
        one = Kinetostatics(d1.system).stick_check(ks, d1.forces.evaluate(ks, 0.0))
        md = MultiDynamics(mech, replace(op, theta0=th), (), np.array([th]),
                           free_lengths=d1.free_lengths)
        ms = md.path.state(np.array([th]))
        fe = md.forces.evaluate(ms.moving(np.zeros(1)), 1.0)
        n_dof = Kinetostatics(md.system).stick_check_n(ms, fe.Q, md.mass_matrix(ms))
        assert n_dof[0] == one[0]
        assert n_dof[1] == pytest.approx(one[1], rel=1e-12)
        assert n_dof[2] == pytest.approx(one[2], rel=1e-12)
        results.append(one[0])
    assert results == [False, True, False]  # both outcomes are exercised
