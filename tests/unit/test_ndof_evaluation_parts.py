"""The parts of the n-DOF evaluation that issue 16's speed work rewrote, checked on the
tripped linkage of the reference breaker (two degrees of freedom) against references
computed here with numpy only:

* the velocity-map derivatives Hᵢⱼ' = ∂²q/∂θᵢ∂θⱼ (Γ of all columns at once, the
  bilinear form by Γ(a, b) = ½(Γ(a + b) − Γ(a) − Γ(b))) against central differences
  of the velocity map H between position solves;
* the joints a single held constraint locks (a projection instead of an SVD) against
  an orthonormal null-space basis of the constraint from ``numpy.linalg.svd``;
* the vectorized Γ of several columns against the second directional derivative of
  the constraints (central differences of [Φ; θ](q + s h)).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import toggledyn.examples as examples
from toggledyn.dynamics.coupled import CoupledOperation
from toggledyn.dynamics.tripfree import trip_operation
from toggledyn.kinematics.multipath import MultiPath
from toggledyn.model.loader import load_model

MODEL = Path(examples.__file__).parent / "vacuum-breaker.toml"


@pytest.fixture(scope="module")
def tripped() -> CoupledOperation:
    mech = load_model(MODEL)
    op2, _, _ = trip_operation(mech, mech.operation(mech.breaker.closing))
    return CoupledOperation(mech, op2, friction="off")


def test_velocity_map_derivatives_match_central_differences(tripped) -> None:  # type: ignore[no-untyped-def]
    co = tripped
    d, sl = co.dyn[0], co.slots[0]
    th0 = np.asarray(co.theta0, float)[sl]
    ms = d.path.state(th0)
    step = 1e-5  # rad
    for j in range(len(th0)):
        # fresh solvers from the solved configuration (no memo, no shared predictor)
        e = np.zeros(len(th0))
        e[j] = step
        plus = MultiPath(d.system, th0 + e, guess=ms.q).start
        minus = MultiPath(d.system, th0 - e, guess=ms.q).start
        fd = (plus.H - minus.H) / (2.0 * step)  # ∂H/∂θⱼ, column i = ∂²q/∂θᵢ∂θⱼ
        scale = float(np.max(np.abs(fd)))
        assert scale > 0.0
        assert np.max(np.abs(ms.Hp[:, :, j] - fd)) <= 1e-6 * scale
    assert np.array_equal(ms.Hp, np.transpose(ms.Hp, (0, 2, 1)))


def test_locked_joints_of_one_held_constraint_match_the_svd_null_space(tripped) -> None:  # type: ignore[no-untyped-def]
    co = tripped
    d, sl, kin = co.dyn[0], co.slots[0], co.kin[0]
    ms = d.path.state(np.asarray(co.theta0, float)[sl])
    R = kin.rates_n(ms)
    rng = np.random.default_rng(16)
    cases = [rng.standard_normal(d.system.nq) for _ in range(5)]
    # a constraint that stops exactly the motion of joint 0 (its relative rate): it
    # locks joint 0 and every joint whose rate is proportional to it
    Hpinv = np.linalg.pinv(ms.H.T)
    cases.append(Hpinv @ R[0])
    n_locked = 0
    for c in cases:
        held = c[:, None]
        u, sv, _ = np.linalg.svd(ms.H.T @ held)  # reference: orthonormal null space
        N = u[:, int(np.sum(sv > 1e-12 * max(1.0, float(sv[0])))):]
        free = np.linalg.norm(R @ N, axis=1)
        expected = free <= 1e-9 * (np.linalg.norm(R, axis=1) + 1e-300)
        got = kin.locked_joints(ms, held)
        assert np.array_equal(got, expected)
        n_locked += int(got.sum())
    assert n_locked >= 1  # the constructed case locks at least its own joint


def test_gamma_of_several_columns_is_the_second_directional_derivative(tripped) -> None:  # type: ignore[no-untyped-def]
    co = tripped
    d, sl = co.dyn[0], co.slots[0]
    ms = d.path.state(np.asarray(co.theta0, float)[sl])
    s = d.system
    rng = np.random.default_rng(3)
    hs = rng.standard_normal((s.nq, 3)) * np.tile([0.01, 0.01, 1.0], s.nb)[:, None]
    g = s.gamma_columns(ms.q, ms.P, ms.rel, hs)
    m = s.n_constraints

    def constraints(q: np.ndarray) -> np.ndarray:
        P, _ = s.points(q)
        return np.concatenate((s._phi(q, P), [s.coordinate(q, P)]))

    eps = 1e-4
    for i in range(hs.shape[1]):
        h = hs[:, i]
        # Γ(h) = hᵀ Φ_qq h = d²/ds² [Φ; θ](q + s h) at s = 0 (second central difference)
        fd = (constraints(ms.q + eps * h) - 2.0 * constraints(ms.q)
              + constraints(ms.q - eps * h)) / eps**2
        scale = float(np.max(np.abs(fd[:m])))
        assert scale > 0.0
        assert np.max(np.abs(g[:, i] - fd)) <= 1e-5 * scale
        assert np.array_equal(g[:, i], s.gamma(ms.q, ms.P, ms.rel, h))
