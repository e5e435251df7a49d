"""The tabulated equation of motion (Adaptive(table_step=...)).

Reference: the exact evaluation (a Newton solve at every step) on the same model.  The
table itself converges as O(Δ⁴) for I and V and O(Δ³) for their derivatives C and M;
the trajectory's exact energy drifts by ~1e-8–1e-7 of the energy converted, because the
piecewise-cubic table is only C¹ in θ while DOP853's steps span many nodes (measured:
2e-8–5e-8 at 0.125°–1°, not improving with the node spacing), which is why the exact
evaluation stays the default.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import toggledyn as td
from toggledyn.dynamics.table import EomTable


@pytest.mark.parametrize("name", ["fourbar-toggle", "slider-crank-toggle"])
def test_table_matches_exact(name: str) -> None:
    """θ(t) within 1e-7 rad of the exact run at every sample and the same stop time to
    1e-8 s; mechanical energy drift ≤ 2e-7 (the slider-crank's workpiece spring engages
    inside the range: its kink must be a table node, else the error is ~1e-4)."""
    mech = td.load_model(name)
    exact = td.simulate(mech, friction="off")
    tab = td.simulate(mech, friction="off",
                      integrator=td.Adaptive(table_step=math.radians(0.25)))
    th = np.interp(exact.t, tab.t, tab.theta)
    err = float(np.max(np.abs(th - exact.theta)))
    print(f"\n{name}: max |Δθ| {err:.2e} rad, drift {tab.energy_drift_rel:.2e}, "
          f"stop {abs(tab.t_end - exact.t_end):.2e} s")
    assert err <= 1e-7
    assert abs(tab.t_end - exact.t_end) <= 1e-8
    assert tab.energy_drift_rel <= 2e-7


def test_table_interpolates_exact_values_between_nodes() -> None:
    """Between nodes I and V from the table agree with the exact values to the O(Δ⁴)
    Hermite error (≤ 1e-9 relative at 0.25°; measured 1.1e-10), C and M to the O(Δ³)
    error of its derivatives (measured 1.1e-9 of the largest |M|), and C is half the
    derivative of the interpolated I (central difference of the table itself)."""
    dyn = td.Dynamics(td.load_model("fourbar-toggle"))
    table = EomTable(dyn, math.radians(0.25))
    for th in np.linspace(dyn.theta0 - 0.05, dyn.theta0 - 1.9, 37):
        i_t, c_t, m_t, v_t = table(float(th))
        g = dyn.at(float(th))
        scale_m = max(abs(g.M), 1e-3)
        assert i_t == pytest.approx(g.I, rel=1e-9)
        assert c_t == pytest.approx(g.C, rel=1e-6, abs=1e-6 * g.I)
        assert abs(m_t - g.M) <= 1e-6 * scale_m
        assert v_t == pytest.approx(g.forces.potential, rel=1e-9, abs=1e-12)
        eps = 1e-6
        dI = (table(float(th) + eps)[0] - table(float(th) - eps)[0]) / (2 * eps)
        assert c_t == pytest.approx(0.5 * dI, rel=1e-6, abs=1e-6 * g.I)


def test_table_is_not_used_with_friction() -> None:
    """With friction acting the equation depends on θ' too: the tabulated option falls
    back to the exact evaluation, so the two runs are identical."""
    mech = td.load_model("fourbar-toggle")
    a = td.simulate(mech)
    b = td.simulate(mech, integrator=td.Adaptive(table_step=math.radians(0.5)))
    assert np.array_equal(a.theta, b.theta)
