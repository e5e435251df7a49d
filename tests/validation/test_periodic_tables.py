"""Periodic tables: a crank that turns through full revolutions runs on the compiled
engine (issue 11, the full-revolution tables of :class:`TabulatedOperation`).

A Grashof crank-rocker driven by a torsion spring with a large preload turns its crank
through several revolutions: the ordinary tables (±90° about the start) are left, the
engine takes periodic tables of one turn (``settings["tables"] == "periodic"``), and
the compiled run agrees with the exact single-assembly engine (a position solve at
every evaluation) — with and without pin friction.  A frictionless run is checked
against energy conservation in closed form: the torsion spring's work equals
½ I(θ) ω² at every full revolution, I(θ₀) from the four-bar's velocity loop solved
here with numpy.  Linkages that cannot turn fully (the rocker of the same four-bar, a
double-rocker) never get periodic tables.  The spline itself is checked against
scipy's periodic cubic spline.  The four-bar is ``benchmarks/periodic_tables.py``'s
(:func:`turning_fourbar`), whose campaign times it against the exact engine.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from benchmark_module import benchmark_module
from scipy.interpolate import CubicSpline

import toggledyn as td
from toggledyn.dynamics.tabulated import TabulatedOperation, _periodic_coefficients
from toggledyn.model.elements import StopCondition

PT = benchmark_module("periodic_tables")
fourbar = PT.turning_fourbar
TH0, STIFFNESS, PRELOAD = PT.TH0, PT.STIFFNESS, PT.PRELOAD


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("mu", [0.0, 0.05])
def test_turning_crank_runs_on_periodic_tables_as_the_exact_engine(mu: float) -> None:
    mech = fourbar(mu=mu)
    fast = td.simulate(mech, engine="auto")
    exact = td.simulate(mech, engine="exact")
    assert fast.settings["engine"] == "tabulated"
    assert fast.settings["tables"] == "periodic"
    assert fast.settings["periodic_tables"] == ["A"]
    assert "left their range" in fast.settings["retry"]
    assert exact.settings["engine"] == "single-assembly"
    np.testing.assert_array_equal(fast.t, exact.t)
    theta = exact.theta
    assert theta[-1] - theta[0] > 3 * 2 * math.pi  # three turns and more
    assert _rel(fast.theta, exact.theta) < 1e-6
    assert _rel(fast.omega, exact.omega) < 1e-6
    for name in ("point.coupler.C.y", "body.coupler.x", "body.crank.angle",
                 "body.coupler.angle", "body.rocker.angle", "spring.drive.force",
                 "reaction.B.magnitude", "energy.kinetic"):
        assert _rel(fast.channels[name], exact.channels[name]) < 1e-6, name
    # the crank's angle is reported accumulated on both engines, not wrapped
    crank = fast.channels["body.crank.angle"]
    assert crank[-1] - crank[0] == pytest.approx(theta[-1] - theta[0], rel=1e-9)
    assert fast.closure_residual_rel < 1e-6
    assert exact.closure_residual_rel < 1e-6


def _inertia(lengths: tuple[float, float, float, float], theta: float) -> float:
    """The generalized inertia (kg·m²) of the four-bar of :func:`fourbar` about its
    crank angle theta: the coupler and rocker rates per unit crank rate from the
    velocity loop a ω₁ e(θ)⊥ + b ω₂ e(φ)⊥ = c ω₃ e(ψ)⊥ (angles from the loop closure),
    then Σ m |v_cg|² + J ω² of the three uniform bars."""
    a, b, c, d = lengths
    B = a * np.array([math.cos(theta), math.sin(theta)])
    v = np.array([d, 0.0]) - B
    r = float(np.hypot(*v))
    along = (b * b - c * c + r * r) / (2.0 * r)
    C = B + along * v / r + math.sqrt(b * b - along * along) * np.array([-v[1], v[0]]) / r
    phi = math.atan2(*(C - B)[::-1])
    psi = math.atan2(*(C - np.array([d, 0.0]))[::-1])

    def perp(x: float) -> np.ndarray:
        return np.array([-math.sin(x), math.cos(x)])
    w2, w3 = np.linalg.solve(np.column_stack([b * perp(phi), -c * perp(psi)]),
                             -a * perp(theta))
    vB = a * perp(theta)
    bars = [(2.0 * a, a, 0.5 * a * perp(theta), 1.0),
            (b, b, vB + 0.5 * b * w2 * perp(phi), w2),
            (c, c, 0.5 * c * w3 * perp(psi), w3)]
    return sum(m * float(vc @ vc) + m * L * L / 12.0 * w * w for m, L, vc, w in bars)


def test_frictionless_turns_close_the_energy_books_in_closed_form() -> None:
    """At the end of each of three full turns the crank is back at θ₀, where I(θ₀) is
    known: ½ I(θ₀) ω² equals the spring's work k[(θf − θ₀)² − (θf − θ)²]/2."""
    lengths = (0.03, 0.10, 0.08, 0.10)
    mech = fourbar(lengths, t_end=0.5)
    i0 = _inertia(lengths, TH0)
    free = TH0 + PRELOAD / STIFFNESS
    for turns in (1, 2, 3):
        th = TH0 + 2 * math.pi * turns
        res = td.simulate(mech, engine="auto",
                          stops=[StopCondition("joint.A.coordinate", th, direction=1)])
        assert res.settings["tables"] == "periodic"
        assert res.t[-1] < 0.5  # the stop ended it
        assert res.theta[-1] == pytest.approx(th, abs=1e-9)
        assert res.channels["I"][-1] == pytest.approx(i0, rel=1e-8)
        work = 0.5 * STIFFNESS * ((free - TH0) ** 2 - (free - th) ** 2)
        omega = res.omega[-1]
        assert 0.5 * i0 * omega ** 2 == pytest.approx(work, rel=1e-7)


@pytest.mark.parametrize(("lengths", "coordinate"), [
    ((0.03, 0.10, 0.08, 0.10), "D"),  # the rocker of the crank-rocker: swings only
    ((0.08, 0.03, 0.09, 0.10), "A"),  # a double-rocker (the coupler is the shortest)
])
def test_linkages_that_cannot_turn_get_no_periodic_tables(
        lengths: tuple[float, float, float, float], coordinate: str) -> None:
    mech = fourbar(lengths, coordinate=coordinate,
                   theta0=TH0 if coordinate == "A" else 1.6)
    tab = TabulatedOperation(mech, "run", periodic=True, span=2.0, nodes=2401)
    assert tab.periodic == [False]
    assert tab.limits  # the branch ends at a limit position inside the turn
    assert tab.model.MI[tab.model.ra, 19] == 0


def test_periodic_spline_is_scipys_with_the_jump_added() -> None:
    """The FFT-solved periodic spline equals scipy's periodic CubicSpline through the
    periodic part, with the column's whole-turn jump added back as a linear term."""
    x = np.linspace(-1.0, -1.0 + 2 * math.pi, 97)
    per = np.column_stack([np.sin(x) + 0.3 * np.cos(3 * x), np.exp(np.sin(2 * x))])
    per[-1] = per[0]
    jumps = np.array([2 * math.pi, 0.0])
    y = per + jumps * (x[:, None] - x[0]) / (2 * math.pi)
    coef, jump = _periodic_coefficients(x, y)
    np.testing.assert_allclose(jump, jumps, atol=1e-15)
    ref = CubicSpline(x, per, bc_type="periodic", axis=0)
    t = np.linspace(x[0], x[-1], 1001)[:-1]
    i = np.minimum(np.floor((t - x[0]) / (x[1] - x[0])).astype(int), len(x) - 2)
    dx = (t - x[i])[:, None]
    c = coef[i]
    got = ((c[:, 0] * dx + c[:, 1]) * dx + c[:, 2]) * dx + c[:, 3]
    want = ref(t) + jumps * (t[:, None] - x[0]) / (2 * math.pi)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_a_study_design_that_turns_runs_on_periodic_tables() -> None:
    """The studies' retry (:func:`toggledyn.design.fast.tabulated_motion`): the motion
    leaves the model's tables, the design runs on periodic ones
    ("tabulated:periodic"), and its end state keeps the energy of the closed form
    ½ I(θ) ω² = k[(θf − θ₀)² − (θf − θ)²]/2, I(θ) of the four-bar at the final θ."""
    from toggledyn.design.fast import tabulated_motion

    lengths = (0.03, 0.10, 0.08, 0.10)
    mech = fourbar(lengths)
    _, run, engine = tabulated_motion(mech, None, {"friction": "coupled", "rtol": 1e-9})
    assert engine == "tabulated:periodic"
    assert run is not None
    assert run.status == "t_end"
    th, om = float(run.y_final[0]), float(run.y_final[1])
    assert th - TH0 > 3 * 2 * math.pi
    free = TH0 + PRELOAD / STIFFNESS
    work = 0.5 * STIFFNESS * ((free - TH0) ** 2 - (free - th) ** 2)
    assert 0.5 * _inertia(lengths, th) * om ** 2 == pytest.approx(work, rel=1e-7)


def test_frictionless_tables_are_not_shared_with_a_design_with_friction() -> None:
    """Tables built for the frictionless model have no friction loop; the same
    geometry with pin friction gets tables of its own (before: it ran frictionless
    on the cached ones)."""
    td.simulate(fourbar(mu=0.0, t_end=0.01), engine="auto")
    rubbing = fourbar(mu=0.05, t_end=0.01)
    fast = td.simulate(rubbing, engine="auto")
    exact = td.simulate(rubbing, engine="exact")
    assert fast.settings["engine"] == "tabulated"
    assert _rel(fast.theta, exact.theta) < 1e-8
    assert fast.channels["energy.friction"][-1] > 0


def test_periodic_tables_off_their_period_are_the_exact_providers() -> None:
    """The error control of :func:`table_errors`, off the period: every column as the
    kernel reads it at θ two turns on and one turn back (wrapped into the period, the
    whole-turn jumps of the angle columns added) against the exact provider's
    position solve and per-state columns at that accumulated θ."""
    from toggledyn.dynamics.tabulated import _ExactRows

    tab = TabulatedOperation(fourbar(mu=0.05), "run", periodic=True, span=2.0, nodes=2401)
    assert tab.periodic == [True]
    assert tab.limits == []
    grid = tab.grids[0]
    assert grid[-1] - grid[0] == pytest.approx(2 * math.pi, rel=1e-15)
    mids = (0.5 * (grid[:-1] + grid[1:]))[::97]
    for turns in (2, -1):
        th = mids + 2 * math.pi * turns
        exact = tab._specs[0].rows(_ExactRows(tab.co.dyn[0], tab.co.kin[0], th))
        got = np.array([tab._row(0, float(t)) for t in th])
        for name, c0 in tab.layout[0]["col"].items():
            ref = exact[name]
            err = np.max(np.abs(got[:, c0:c0 + ref.shape[1]] - ref))
            assert err <= 1e-8 * max(float(np.max(np.abs(ref))), 1e-12), (name, turns)
    # the torsion spring's joint angle turns with the crank: r0 jumps by 2π a turn
    r0 = tab.layout[0]["col"]["r0"]
    assert tab._row(0, mids[3] + 4 * math.pi)[r0] - tab._row(0, mids[3])[r0] == \
        pytest.approx(4 * math.pi, rel=1e-12)


def test_the_bundled_fourbar_leaving_its_tables_runs_on_periodic_ones() -> None:
    """The fourbar-toggle example without its stop condition swings past the ±90°
    tabulated about its start; its crank turns fully, so periodic tables run it —
    against the single-assembly engine at the same tolerances (the reference)."""
    from toggledyn.dynamics.coupled import CoupledSettings
    from toggledyn.dynamics.engine import simulate_operation

    mech = td.load_model("fourbar-toggle")
    op = mech.operations[0]
    settings = CoupledSettings(rtol=1e-9, atol=1e-11, n_out=101)
    res = simulate_operation(mech, op, settings=settings, friction="off", stops=(),
                             t_end=0.04)
    assert res.settings["engine"] == "tabulated"
    assert res.settings["tables"] == "periodic"
    ref = td.simulate(mech, op, friction="off", stops=(), t_end=0.04,
                      integrator=td.Adaptive(rtol=1e-9, atol=1e-11, n_out=101))
    assert res.status == ref.status
    assert min(res.theta) < math.radians(30.0)  # the motion does leave the tables
    assert _rel(res.theta, ref.theta) < 1e-6
    assert _rel(res.omega, ref.omega) < 1e-6


def test_a_double_crank_gets_periodic_tables() -> None:
    """Grashof with the ground link the shortest: both cranks turn fully."""
    mech = fourbar((0.09, 0.10, 0.08, 0.04))
    tab = TabulatedOperation(mech, "run", periodic=True, span=2.0, nodes=2401)
    assert tab.periodic == [True]
    assert tab.limits == []
