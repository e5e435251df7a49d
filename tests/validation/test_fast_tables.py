"""The tabulated engine's tables built fast, for any geometry, checked against the
exact provider.

The tables (:class:`~toggledyn.dynamics.tabulated.TabulatedOperation`) are built for
all grid nodes at once (:mod:`toggledyn.kinematics.batch`).  The reference is the exact
provider the coupled engine uses at every evaluation: a position solve per coordinate
(:meth:`Path.state`) and the per-state coefficients of :class:`System`,
:class:`Dynamics`, :class:`Kinetostatics` and the channels.  At the nodes the two must
agree to rounding (1e-10 of each column's magnitude); between the nodes the cubic
splines to 1e-8 — for the reference breaker and for variants that move a pivot,
lengthen a link or make a body heavier.  A design with another geometry runs on its
own tables (:func:`toggledyn.design.fast.tabulated_run`) and agrees with the coupled
engine.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import toggledyn as td
from toggledyn.design import fast
from toggledyn.design.execute import ModelEvaluator, evaluate_one
from toggledyn.design.fast import tabulated_run
from toggledyn.design.responses import compute_responses
from toggledyn.design.variables import variant
from toggledyn.dynamics.tabulated import TabulatedOperation, _ExactRows, table_errors

#: geometric variants of the reference breaker (SI)
VARIANTS = {
    "moved shaft pivot": {"ground.O4[0]": 0.0815, "ground.O4[1]": -0.0490},
    "longer link3": {"bodies.link3.points.C[1]": -0.0515},
    "heavier link3 and crank": {"bodies.link3.mass": 0.45, "bodies.crank.inertia": 3.0e-3},
}


@pytest.fixture(scope="module")
def mech() -> td.Mechanism:
    return td.load_model("vacuum-breaker")


def _block_rel(a: np.ndarray, b: np.ndarray) -> float:
    scale = float(np.max(np.abs(b)))
    diff = float(np.max(np.abs(a - b)))
    return diff / scale if scale > 0 else diff


@pytest.mark.parametrize("op", ["close", "open"])
def test_tables_at_the_nodes_are_the_exact_providers(mech: td.Mechanism, op: str) -> None:
    """Every column at every 40th node, as the kernel reads it, against the exact
    provider's value there."""
    tab = TabulatedOperation(mech, op)
    for k in range(tab.n):
        nodes = tab.grids[k][::40]
        exact = tab._specs[k].rows(_ExactRows(tab.co.dyn[k], tab.co.kin[k], nodes))
        got = np.array([tab._row(k, float(t)) for t in nodes])
        assert set(exact) == set(tab.layout[k]["col"])
        for name, c0 in tab.layout[k]["col"].items():
            ref = exact[name]
            assert _block_rel(got[:, c0:c0 + ref.shape[1]], ref) <= 1e-10, (k, name)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_variant_tables_agree_with_the_exact_provider(mech: td.Mechanism, name: str) -> None:
    """Between the nodes of a geometric variant's closing tables (every 10th midpoint,
    where a cubic spline errs most), every column to 1e-8 of its magnitude."""
    m = variant(mech, VARIANTS[name])
    tab = TabulatedOperation(m, "close", like=TabulatedOperation(mech, "close"))
    assert tab.key != TabulatedOperation(mech, "close").key
    errs = table_errors(tab, every=10)
    worst = max(max(e.values()) for e in errs)
    assert worst <= 1e-8, [max(e.items(), key=lambda kv: kv[1]) for e in errs]
    # the variant's tables are its own: its inertia differs from the model's
    base = TabulatedOperation(mech, "close")
    th = float(np.mean(tab.ranges[0]))
    c = tab.layout[0]["col"]["I"]
    assert abs(tab._row(0, th)[c] / base._row(0, th)[c] - 1) > 1e-4


def test_error_control_flags_a_lockup_end(mech: td.Mechanism) -> None:
    """The opening's linkage locks up inside the tabulated span: the grid stops just
    short of it, and the check reports the spline error there (I(θ) grows without
    bound at a lock-up); 0.15 rad away from it the tables meet 1e-8."""
    tab = TabulatedOperation(mech, "open")
    assert [k for k, _, _ in tab.limits] == [0]
    near = table_errors(tab, every=10, assemblies=(0,))[0]
    away = table_errors(tab, every=10, assemblies=(0,), near_lockup=0.15)[0]
    assert max(near.values()) > 1e-6
    assert max(away.values()) <= 1e-8


def test_geometric_design_runs_on_its_own_tables_and_agrees_with_coupled(
        mech: td.Mechanism) -> None:
    """A design that moves the shaft pivot and link3's pin C runs on the tabulated
    engine (tables built for it) and agrees with the coupled engine: latched and
    closed exactly, closing time to 1e-5 and touch speed to 1e-4 (the studies'
    default tolerance, rtol 1e-5)."""
    design = {"bodies.link3.points.C[0]": 0.0005, "ground.O4[0]": 0.0805}
    m = variant(mech, design)
    names = ["latched", "breaker_closed", "closing_time_s", "contact_speed_at_touch_m_s"]
    fast, engine = tabulated_run(m, "close", names, {"friction": "coupled"}, base=mech)
    assert engine == "tabulated:geometry"
    assert fast is not None
    ref = compute_responses(m, "close", names, {"friction": "coupled", "engine": "coupled"})
    assert ref["latched"] == 1.0
    assert fast["latched"] == ref["latched"]
    assert fast["breaker_closed"] == ref["breaker_closed"]
    assert fast["closing_time_s"] == pytest.approx(ref["closing_time_s"], rel=1e-5)
    assert fast["contact_speed_at_touch_m_s"] == pytest.approx(
        ref["contact_speed_at_touch_m_s"], rel=1e-4)
    model, engine = tabulated_run(mech, "close", names, {"friction": "coupled"})
    assert engine == "tabulated"
    assert model is not None
    assert abs(ref["closing_time_s"] / model["closing_time_s"] - 1) > 1e-2  # a real change


def test_study_outcomes_record_the_engine(mech: td.Mechanism) -> None:
    """A study evaluator records which engine computed each design: the model's tables
    for a spring design, tables of its own for a geometric one."""
    text = td.example_path("vacuum-breaker").read_text(encoding="utf-8")
    ev = ModelEvaluator(text, "vacuum-breaker", "close", ("latched", "closing_time_s"),
                        (("friction", "coupled"),))
    spring = evaluate_one(ev, "s", {"springs.closing.preload": 1040.0})
    geo = evaluate_one(ev, "g", {"bodies.link3.points.C[1]": -0.0505})
    assert (spring.status, spring.engine) == ("ok", "tabulated")
    assert (geo.status, geo.engine) == ("ok", "tabulated:geometry")
    assert math.isfinite(geo.responses["closing_time_s"])
    assert geo.responses["closing_time_s"] != spring.responses["closing_time_s"]


def test_a_motion_that_leaves_the_tables_gets_wider_ones(
        mech: td.Mechanism, monkeypatch: pytest.MonkeyPatch) -> None:
    """Model tables over ±4.5° of the crank only: the closing leaves them, and the design
    is run again on tables twice the default range (same node spacing) instead of
    falling back — with the answer of the default tables.  The breaker's main linkage
    assembles over the whole turn of its crank (the hard stops are no kinematics), so
    those tables are the periodic ones of that turn (``"tabulated:periodic"``)."""
    names = ["latched", "closing_time_s", "contact_speed_at_touch_m_s"]
    ref, engine = tabulated_run(mech, "close", names, {"friction": "coupled"})
    assert engine == "tabulated"
    assert ref is not None
    from toggledyn.dynamics.engine import build_tables

    narrow = build_tables(mech, "close", span=0.05)
    assert isinstance(narrow, TabulatedOperation)
    run = narrow.run(narrow.start(mech))
    assert run.status == "range"
    monkeypatch.setattr(fast, "tabulated_for", lambda *a, **k: narrow)
    out, engine = tabulated_run(mech, "close", names, {"friction": "coupled"})
    assert engine == "tabulated:periodic"
    assert out is not None
    periodic = fast.tables_for_design(mech, narrow, span=fast.WIDER, periodic=True)
    assert periodic.periodic[0]
    assert periodic.ranges[0] == pytest.approx((narrow.theta_start_guess[0] - math.pi,
                                                narrow.theta_start_guess[0] + math.pi))
    wide = fast.tables_for_design(mech, narrow, span=fast.WIDER)
    assert not any(wide.periodic)
    lo, hi = wide.ranges[0]
    assert hi - lo == pytest.approx(2 * math.pi)
    step = math.pi / 1200  # the default spacing: 1201 nodes over ±90°
    assert np.diff(wide.grids[0]) == pytest.approx(step, rel=1e-9)
    assert np.diff(narrow.grids[0]) == pytest.approx(step, rel=1e-9)
    assert out["latched"] == ref["latched"] == 1.0
    assert out["closing_time_s"] == pytest.approx(ref["closing_time_s"], rel=1e-5)
    assert out["contact_speed_at_touch_m_s"] == pytest.approx(
        ref["contact_speed_at_touch_m_s"], rel=1e-4)
