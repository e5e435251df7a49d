"""The batched position analysis behind a design's tables (:mod:`toggledyn.kinematics.batch`).

The march that follows an assembly's branch over a table's grid runs first on a coarse
grid (every 8th node), predicts every node by quintic Hermite curves through the coarse
states and solves them all at once; its linear algebra is a compiled LU inverse.  Each
piece is checked against something independent: the Hermite curve against a quintic
polynomial evaluated by numpy, the inverse and determinant against numpy.linalg, the
marched nodes against the exact path's sequential position solve
(:meth:`~toggledyn.kinematics.path.Path.state`) and against the node-by-node march
(``coarse=1``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import toggledyn as td
from toggledyn.dynamics.generalized import Dynamics
from toggledyn.kinematics.batch import BatchKinematics, _hermite5, _inv_det


def test_hermite5_reproduces_a_quintic_inside_and_beyond_its_ends() -> None:
    """Through the value, slope and curvature of a quintic at two points, the curve is
    that quintic, between the points (interpolation) and beyond them (extrapolation)."""
    rng = np.random.default_rng(5)
    coef = rng.normal(size=(3, 6))  # three components, numpy.polyval order
    poly = [np.poly1d(c) for c in coef]
    ta, tb = 0.2, 0.7
    t = np.linspace(-0.3, 1.6, 23)

    def ends(x: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (np.array([p(x) for p in poly]), np.array([p.deriv()(x) for p in poly]),
                np.array([p.deriv(2)(x) for p in poly]))

    one = np.ones_like(t)
    got = _hermite5(t, ta * one, *ends(ta), tb * one, *ends(tb))
    want = np.column_stack([p(t) for p in poly])
    assert np.max(np.abs(got - want)) <= 1e-11 * np.max(np.abs(want))


def test_inverse_and_determinant_match_numpy_and_flag_a_singular_matrix() -> None:
    """Sparse matrices that need row exchanges (a zero leading pivot) and a dense one:
    inverse and determinant as numpy.linalg's; a singular matrix gets det 0 and NaN."""
    rng = np.random.default_rng(7)
    A = rng.normal(size=(6, 9, 9))
    A[:4] *= rng.random((4, 9, 9)) < 0.3  # sparse, like a linkage's Jacobian
    A[:4] += np.eye(9)[None, ::-1]  # anti-diagonal: row exchanges from the first pivot
    A[1, 0, 0] = 0.0
    A[5] = A[4]
    A[5, :, 3] = 0.0  # singular: a coordinate no row constrains
    inv, det = _inv_det(A)
    for k in range(5):
        assert np.allclose(inv[k], np.linalg.inv(A[k]), rtol=1e-10, atol=1e-12)
        assert det[k] == pytest.approx(np.linalg.det(A[k]), rel=1e-10)
    assert det[5] == 0.0
    assert np.all(np.isnan(inv[5]))


@pytest.fixture(scope="module")
def slider_crank() -> Dynamics:
    m = td.load_model("slider-crank-toggle")
    return Dynamics(m, m.operations[0])


def test_coarse_march_is_the_exact_path_at_the_nodes(slider_crank: Dynamics) -> None:
    """±90° about the drawing on 1201 nodes: every node the exact path's own position
    solve (to 1e-10 of the mechanism's size), and the node-by-node march's."""
    d = slider_crank
    path = d.path
    grid = np.linspace(path.theta0 - 0.5 * math.pi, path.theta0 + 0.5 * math.pi, 1201)
    i0 = int(np.argmin(np.abs(grid - path.theta0)))
    q0 = path.state(float(grid[i0])).q
    bk = BatchKinematics(d.system)
    gs, complete = bk.march(grid, i0, q0, path.tol, path.scale)
    assert complete
    assert gs is not None
    fine, ok = bk.march(grid, i0, q0, path.tol, path.scale, coarse=1)
    assert ok
    assert fine is not None
    assert np.max(np.abs(gs.q - fine.q)) <= 1e-11 * path.scale
    for i in range(0, len(grid), 60):
        ks = path.state(float(grid[i]))
        assert np.max(np.abs(gs.q[i] - ks.q)) <= 1e-10 * path.scale, i
        assert np.max(np.abs(gs.h[i] - ks.h)) <= 1e-8 * max(1.0, np.max(np.abs(ks.h))), i


@pytest.mark.parametrize("name", ["fourbar-toggle", "slider-crank-toggle", "vacuum-breaker"])
def test_compiled_newton_rows_are_numpys_solve(name: str) -> None:
    """The row-by-row compiled Newton iteration, inverse and Γ (``compiled=True``)
    against the array-wise numpy solve with numpy.linalg's inverse (``compiled=False``)
    from predictors 1e-3 off the branch over ±0.4 rad (or ± a tenth of the size):
    revolute pins, a prismatic guide and driver (the slider-crank's, the breaker's
    poles) and locked bodies (the breaker's latch): the same rows converge, to the
    same configurations, coefficients h and h′, points, determinants and inverses.
    A row that starts singular (a NaN predictor) stays unsolved in both."""
    from toggledyn.dynamics.coupled import CoupledOperation

    mech = td.load_model(name)
    op = "close" if name == "vacuum-breaker" else mech.operations[0].name
    co = CoupledOperation(mech, op, free_lengths={}, friction="off")
    for d in co.dyn:
        path = d.path
        span = 0.4 if d.system.drive_kind == "revolute" else 0.1 * path.scale
        th = np.linspace(path.theta0 - span, path.theta0 + span, 41)
        ks = path.state(float(path.theta0))
        q0 = ks.q + np.outer(th - path.theta0, ks.h) + 1e-3 * path.scale
        q0[7] = np.nan
        bk = BatchKinematics(d.system)
        a = bk.solve(th, q0, path.tol, tight=1e-2 * path.tol, compiled=True)
        with np.errstate(invalid="ignore"):  # numpy.linalg's det of the NaN row
            b = bk.solve(th, q0, path.tol, tight=1e-2 * path.tol, compiled=False)
        assert np.array_equal(a[0], b[0])
        assert a[0].sum() == len(th) - 1
        assert not a[0][7]
        good = a[0]
        for x, y, what in zip(a[1:], b[1:], ("q", "h", "hp", "P", "rel", "det", "Jinv"),
                              strict=True):
            scale = max(1.0, float(np.max(np.abs(y[good]))))
            assert np.max(np.abs(x[good] - y[good])) <= 1e-12 * scale, (d.system.nq, what)
