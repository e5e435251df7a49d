"""The tables' error-controlled node count, checked against the exact provider.

A table's node count is chosen by its own error control
(:func:`toggledyn.dynamics.tabulated._node_count`): the splines' midpoint error measured
on a coarse grid at twice its spacing, scaled by the fourth power of the spacing to the
count that meets ``TABLE_TOL``.  The references are independent of that estimate: the
exact provider (a position solve and the per-state columns at every midpoint,
:func:`~toggledyn.dynamics.tabulated.table_errors`) for the bundled linkages, and
scipy's not-a-knot :class:`~scipy.interpolate.CubicSpline` against the closed form for
smooth functions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

import toggledyn as td
from toggledyn.dynamics.tabulated import (
    TABLE_TOL,
    TabulatedOperation,
    _midpoint_error,
    _node_count,
    table_errors,
)


@pytest.mark.parametrize("name", ["fourbar-toggle", "slider-crank-toggle"])
def test_chosen_node_count_meets_the_tolerance_at_every_midpoint(name: str) -> None:
    """Fewer nodes than the default spacing (1201 per ±90°), and every column at every
    midpoint between them within twice the target and within the 1e-8 the tables are
    held to; with pin friction (its reaction-map columns) as well."""
    mech = td.load_model(name)
    tab = TabulatedOperation(mech, mech.operations[0].name, friction="coupled")
    lo, hi = tab.ranges[0]
    default = 1 + round(1200 * (hi - lo) / math.pi)
    assert len(tab.grids[0]) < 0.8 * default
    worst = max(table_errors(tab, every=1)[0].values())
    assert worst <= 2 * TABLE_TOL
    assert worst <= 1e-8


def test_a_translation_gets_the_coarse_grid() -> None:
    """The breaker's contact assemblies slide on fixed guides (every column linear in
    the coordinate): their tables take the coarse check grid's nodes, every column at
    every midpoint to rounding; the main linkage's keeps to the target."""
    tab = TabulatedOperation(td.load_model("vacuum-breaker"), "close")
    errs = table_errors(tab, every=1)
    for k in range(1, tab.n):
        assert len(tab.grids[k]) == 151
        assert max(errs[k].values()) <= 1e-14
    assert len(tab.grids[0]) < 1201
    assert max(errs[0].values()) <= 2 * TABLE_TOL


@pytest.mark.parametrize("f", [np.sin, lambda x: np.exp(1.5 * x), lambda x: 1.0 / (2.2 - x)])
def test_node_count_law_against_scipys_spline(f) -> None:  # type: ignore[no-untyped-def]
    """For smooth functions on [−π/2, π/2]: the count chosen from the coarse grid's
    estimate gives scipy's not-a-knot spline a midpoint error within 1.5 times the
    target (relative to the function's largest magnitude), and eight intervals fewer
    would not have been much better than the target (the law does not waste nodes)."""
    lo, hi = -0.5 * math.pi, 0.5 * math.pi
    xc = np.linspace(lo, hi, 151)
    n = _node_count(1201, 151, _midpoint_error(xc, {"y": f(xc)[:, None]}))
    assert 151 < n < 1201

    def err(m: int) -> float:
        x = np.linspace(lo, hi, m)
        mid = 0.5 * (x[1:] + x[:-1])
        ref = f(np.linspace(lo, hi, 4001))
        return float(np.max(np.abs(CubicSpline(x, f(x))(mid) - f(mid))) / np.max(np.abs(ref)))
    assert err(n) <= 1.5 * TABLE_TOL
    assert err(n - 8) > 0.5 * TABLE_TOL


def test_node_count_bounds() -> None:
    """No estimate (a column not finite on the coarse grid) keeps the finest grid; an
    error at rounding keeps the coarse grid; an error out of the fourth-power regime
    (a spline that misses by its own magnitude) keeps the finest grid."""
    assert _node_count(1201, 151, float("nan")) == 1201
    assert _node_count(1201, 151, float("inf")) == 1201
    assert _node_count(1201, 151, 0.0) == 151
    assert _node_count(1201, 151, 1.0) == 1201
    n = _node_count(1201, 151, 1e-5)
    assert (n - 1) % 8 == 0
    assert 151 < n < 1201
