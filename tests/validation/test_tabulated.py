"""The tabulated engine against the coupled engine it stands in for in design studies.

The coupled engine (:mod:`toggledyn.dynamics.coupled`) solves the kinematics at every
instant and is validated against closed forms, the single-assembly engine and Exudyn;
the tabulated engine interpolates the same coefficients from tables and runs the same
event rules in a compiled kernel.  These tests compare the two on the reference
breaker: the tables against the exact kinematics, every study response of a closing
that latches, of one that fails and of an opening, the latching boundary, the books,
and the convergence of the difference with the tolerance.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import toggledyn as td
from toggledyn.design.execute import ModelEvaluator
from toggledyn.design.fast import tabulated_responses, tabulated_run
from toggledyn.design.responses import compute_responses, scale_closing_energy
from toggledyn.dynamics.tabulated import TabulatedOperation, TabulationError
from toggledyn.errors import ModelError

CLOSING = ["latched", "breaker_closed", "closing_time_s", "time_to_latched_s",
           "contact_speed_at_touch_m_s", "average_speed_m_s", "wipe_m", "contact_force_N",
           "bounce_count", "bounce_duration_s", "closing_spring_energy_J",
           "friction_loss_J", "impact_loss_J", "impacts", "energy_margin_pct",
           "efficiency_eq5_pct", "energy_released_J"]
OPENING = ["opening_time_s", "speed_at_separation_m_s", "opening_speed_m_s",
           "friction_loss_J", "energy_released_J"]
#: relative agreement wanted at the studies' default tolerance (rtol 1e-5)
TOL = {"closing_time_s": 1e-5, "time_to_latched_s": 1e-4, "contact_speed_at_touch_m_s": 1e-4,
       "average_speed_m_s": 1e-4, "wipe_m": 1e-5, "contact_force_N": 1e-5,
       "bounce_duration_s": 2e-3, "closing_spring_energy_J": 1e-6, "friction_loss_J": 1e-3,
       "impact_loss_J": 1e-3, "energy_margin_pct": 2e-3, "efficiency_eq5_pct": 1e-4,
       "energy_released_J": 1e-6, "opening_time_s": 1e-4, "speed_at_separation_m_s": 1e-3,
       "opening_speed_m_s": 1e-4}


@pytest.fixture(scope="module")
def mech() -> td.Mechanism:
    return td.load_model("vacuum-breaker")


def _compare(fast: dict[str, float], ref: dict[str, float], names: list[str],
             tol: dict[str, float] | None = None) -> None:
    tol = {**TOL, **(tol or {})}
    for n in names:
        a, b = fast[n], ref[n]
        if math.isnan(b):
            assert math.isnan(a), n
        elif n in ("latched", "breaker_closed", "bounce_count", "impacts"):
            assert a == b, n
        else:
            assert a == pytest.approx(b, rel=tol.get(n, 1e-6), abs=1e-12), n


def test_tables_reproduce_the_exact_kinematics(mech: td.Mechanism) -> None:
    """Off the grid nodes the splines give I, C and every force point's position and
    coefficient to 1e-8 of their range (cubic splines on 1201 nodes)."""
    tab = TabulatedOperation(mech, "close")
    d = tab.co.dyn[0]
    lay = tab.layout[0]
    lo, hi = tab.ranges[0]
    rng = np.random.default_rng(3)
    refs = [i for i, r in enumerate(tab.refs) if tab.co.owner.get(r.split(".")[0], -1) == 0]
    assert refs, "the linkage carries force points"
    for th in rng.uniform(lo + 0.05, hi - 0.05, 9):
        ks = d.path.state(float(th))
        I, C = d.inertia_terms(ks)
        row = tab._row(0, float(th))
        assert row[lay["col"]["I"]] == pytest.approx(I, rel=1e-8)
        assert row[lay["col"]["C"]] == pytest.approx(C, rel=1e-7, abs=1e-9 * abs(I))
        vco = d.system.point_velocity_coeff(ks.rel, ks.h)
        for i in refs:
            ip = d.system.point_index[tab.refs[i]]
            c0 = lay["col"][f"p{i}"]
            assert row[c0:c0 + 2] == pytest.approx(ks.P[ip], abs=1e-10)
            assert row[c0 + 2:c0 + 4] == pytest.approx(vco[ip], abs=1e-8)


def test_latching_closing_agrees_with_the_coupled_engine(mech: td.Mechanism) -> None:
    fast = tabulated_responses(mech, "close", CLOSING, {"friction": "coupled"})
    ref = compute_responses(mech, "close", CLOSING, {"friction": "coupled", "engine": "coupled"})
    assert fast is not None
    assert ref["latched"] == 1.0
    _compare(fast, ref, CLOSING)


def test_difference_shrinks_with_the_tolerance(mech: td.Mechanism) -> None:
    """The remaining difference is the integrators' tolerance, not the tables: at
    rtol 1e-8 the tabulated closing time and touch speed lie ten times closer to the
    coupled engine's (rtol 1e-9) than at 1e-5."""
    names = ["closing_time_s", "contact_speed_at_touch_m_s", "time_to_latched_s"]
    ref = compute_responses(mech, "close", names, {"friction": "coupled", "engine": "coupled"})
    loose = tabulated_responses(mech, "close", names, {"friction": "coupled", "rtol": 1e-5})
    tight = tabulated_responses(mech, "close", names, {"friction": "coupled", "rtol": 1e-8})
    assert loose is not None
    assert tight is not None
    err_l = max(abs(loose[n] / ref[n] - 1) for n in names)
    err_t = max(abs(tight[n] / ref[n] - 1) for n in names)
    assert err_t < 1e-6
    assert err_t < 0.1 * err_l


def test_failing_closing_agrees(mech: td.Mechanism) -> None:
    """A relaxed closing spring: the contacts touch but the toggle does not reach its
    stop; both engines say so, with the same touch.  The mechanism then swings back
    and rebounds until t_end, so the end state (the spring energy released by then)
    agrees less closely than the touch."""
    weak = scale_closing_energy(mech, 0.93)
    names = ["latched", "breaker_closed", "closing_time_s", "contact_speed_at_touch_m_s",
             "closing_spring_energy_J", "friction_loss_J"]
    fast = tabulated_responses(weak, "close", names, {"friction": "coupled"})
    ref = compute_responses(weak, "close", names, {"friction": "coupled", "engine": "coupled"})
    assert fast is not None
    assert ref["latched"] == 0.0
    _compare(fast, ref, names, {"closing_spring_energy_J": 1e-3})


def test_latching_boundary_is_the_coupled_engines(mech: td.Mechanism) -> None:
    """The coupled engine latches with the closing preload ×0.9617 and fails at ×0.9563
    (its dynamic-margin bracket); the tabulated engine puts the boundary between the
    same two designs."""
    for factor, expect in ((0.9617, 1.0), (0.9563, 0.0)):
        m = scale_closing_energy(mech, factor)
        ref = compute_responses(m, "close", ["latched"],
                                {"friction": "coupled", "engine": "coupled"})["latched"]
        fast = tabulated_responses(m, "close", ["latched"], {"friction": "coupled"})
        assert fast is not None
        assert ref == expect
        assert fast["latched"] == expect


def test_opening_agrees(mech: td.Mechanism) -> None:
    fast = tabulated_responses(mech, "open", OPENING, {"friction": "coupled"})
    ref = compute_responses(mech, "open", OPENING, {"friction": "coupled", "engine": "coupled"})
    assert fast is not None
    _compare(fast, ref, OPENING)


def test_books_close(mech: td.Mechanism) -> None:
    """The ledger of a tabulated closing closes to the integrator's tolerance."""
    from toggledyn.design.fast import ledger_of, tabulated_for

    tab = tabulated_for(mech, "close")
    run = tab.run(tab.start(mech)._replace(rtol=1e-8, atol=1e-11))
    book = ledger_of(tab, run, mech)
    assert book.residual_rel < 1e-7
    assert run.closure_max / book.total_released < 1e-7
    assert book.by_role("closing") > 30.0


def test_what_it_cannot_tabulate_is_refused(mech: td.Mechanism) -> None:
    from dataclasses import replace

    from toggledyn.design.variables import variant

    heavier = variant(mech, {"bodies.crank.inertia": 3.0e-3})
    tab = TabulatedOperation(mech, "close")
    with pytest.raises(TabulationError, match="geometry"):
        tab.params(heavier)
    # a study gives such a design tables of its own (tests/validation/test_fast_tables.py)
    out, engine = tabulated_run(heavier, "close", ["latched"], {"friction": "coupled"},
                                base=mech)
    assert out is not None
    assert engine == "tabulated:geometry"
    # what it cannot run falls back to the coupled engine, or is refused when told to
    # use this engine
    assert tabulated_responses(mech, "close", ["t_final_s", "no_such_response"], {}) is None
    text = td.example_path("vacuum-breaker").read_text(encoding="utf-8")
    ev = ModelEvaluator(text, "vacuum-breaker", "close", ("latched",),
                        (("engine", "tabulated"), ("t_end", 0.004), ("friction", "lagged")))
    with pytest.raises(ModelError, match="tabulated engine cannot"):  # lagged needs RK4
        ev({"bodies.shaft.mass": 3.3})
    rk4 = ModelEvaluator(text, "vacuum-breaker", "close", ("latched",),
                         (("engine", "tabulated"), ("t_end", 0.004), ("method", "rk4")))
    assert rk4.evaluate_with_engine({"bodies.shaft.mass": 3.3})[1] == "tabulated:geometry"
    tabled = replace(mech, forces=tuple(
        replace(f, table=((0.0, 0.0), (0.1, 1000.0))) if f.name == "closing" else f
        for f in mech.forces))
    with pytest.raises(TabulationError, match="force-deflection"):
        TabulatedOperation(tabled, "close")


def test_evaluator_engines_agree(mech: td.Mechanism) -> None:
    """A study's evaluator gives the tabulated answer by default on the breaker and the
    coupled engine's with engine = "coupled" (short closing: 12 ms, before latching)."""
    text = td.example_path("vacuum-breaker").read_text(encoding="utf-8")
    names = ("closing_time_s", "contact_speed_at_touch_m_s", "friction_loss_J")
    design = {"springs.closing.preload": 1100.0, "@friction": 1.2}
    auto = ModelEvaluator(text, "vacuum-breaker", "close", names, (("t_end", 0.019),))
    coupled = ModelEvaluator(text, "vacuum-breaker", "close", names,
                             (("t_end", 0.019), ("engine", "coupled")))
    a, c = auto(design), coupled(design)
    for n in names:
        assert a[n] == pytest.approx(c[n], rel=1e-4), n


@pytest.mark.parametrize("friction", ["off", "coupled"])
def test_single_assembly_engine_agrees(friction: str) -> None:
    """On a model the single-assembly engine (integrate.py) simulates — the toggle
    clamp: torsion spring, hard stop with restitution, revolute friction — the tabulated
    engine gives its closing to 1e-5, including the largest kinetic energy, reached on
    arrival at the stop."""
    mech = td.load_model("toggle-clamp")
    names = ["closed", "t_final_s", "theta_final", "energy_released_J", "friction_loss_J",
             "impact_loss_J", "impacts", "kinetic_energy_max_J"]
    fast = tabulated_responses(mech, None, names, {"friction": friction, "rtol": 1e-8})
    ref = compute_responses(mech, None, names, {"friction": friction})
    assert fast is not None
    assert ref["closed"] == 1.0
    for n in names:
        assert fast[n] == pytest.approx(ref[n], rel=1e-5, abs=1e-9), n


def test_velocity_level_stop_conditions_are_refused() -> None:
    """Stop conditions on position-level channels are kernel conditions (compared with
    the exact engine in test_kernel_stops.py); one on ω is not a tabulated channel."""
    from toggledyn.model.elements import StopCondition

    mech = td.load_model("fourbar-toggle")
    assert TabulatedOperation(mech).stops == mech.operations[0].stops
    with pytest.raises(TabulationError, match="velocity"):
        TabulatedOperation(mech, stops=(StopCondition("omega", 0.0),))


def test_peak_reaction_and_latch_load_agree(mech: td.Mechanism) -> None:
    """Peak joint reaction and peak latch load of the closing against the coupled
    engine recorded densely (8001 samples; its default 801 miss part of a peak): the
    tabulated engine tracks them at every step's end and middle and on arrival at each
    event.  Per joint the peaks agree to 2e-3, the largest to 1e-5."""
    from toggledyn.design.fast import ATOL, RTOL, tabulated_for
    from toggledyn.dynamics.coupled import CoupledSettings, simulate_coupled

    tab = tabulated_for(mech, "close")
    run = tab.run(tab.start(mech)._replace(rtol=RTOL, atol=ATOL), reactions=True)
    res = simulate_coupled(mech, "close", settings=CoupledSettings(n_out=8001))
    ref = {k.split(".")[1]: float(np.max(v)) for k, v in res.channels.items()
           if k.startswith("reaction.") and k.endswith(".magnitude")}
    assert set(run.peak_loads) == set(ref)
    for j, v in ref.items():
        assert run.peak_loads[j] == pytest.approx(v, rel=2e-3), j
    assert max(run.peak_loads.values()) == pytest.approx(max(ref.values()), rel=1e-5)
    latch = max(float(np.max(v)) for k, v in res.channels.items()
                if k.startswith("latch.") and k.endswith(".magnitude"))
    assert run.latch_loads["latch"] == pytest.approx(latch, rel=1e-5)
    fast = tabulated_responses(mech, "close", ["peak_reaction_N", "latch_load_N"], {})
    assert fast is not None
    assert fast["latch_load_N"] == run.latch_loads["latch"]


def test_a_study_records_the_engine_of_every_design(tmp_path: Path) -> None:
    """Each design's engine goes into its record and the study file, and the result
    counts them."""
    from toggledyn.design.store import StudyStore
    from toggledyn.design.study import run_study, study_from_dict

    study = study_from_dict({
        "kind": "sweep", "model": "vacuum-breaker", "operation": "close",
        "responses": ["closing_time_s"], "simulation": {"t_end": 0.019},
        "variables": [{"path": "springs.closing.preload", "values": [1050.0, 1100.0]}]})
    store = tmp_path / "s.sqlite"
    res = run_study(study, workers=1, store=store)
    assert res.engines == {"tabulated": 2}
    assert [r.engine for r in res.records] == ["tabulated", "tabulated"]
    with StudyStore(store, study.definition_hash, {}) as st:
        assert {row.engine for row in st.rows()} == {"tabulated"}
    again = run_study(study, workers=1, store=store)  # reused from the file, labels too
    assert again.reused == 2
    assert again.engines == {"tabulated": 2}


def test_event_times_agree_at_a_tight_tolerance(mech: td.Mechanism) -> None:
    """At rtol 1e-10 every event of the closing (impacts, touches, separations,
    latching, marks) comes at the coupled engine's instant to 3e-10 s (measured
    2.9e-11 s).  The kernel's root search once kept the far end of its bracket when a
    condition evaluated to exactly zero, off by 3.1e-9 s here."""
    from toggledyn.dynamics.coupled import CoupledSettings
    from toggledyn.dynamics.engine import simulate_operation

    op = mech.operation("close")
    s = CoupledSettings.of_operation(op, rtol=1e-10, atol=1e-12)
    fast = simulate_operation(mech, op, settings=s, engine="tabulated")
    ref = simulate_operation(mech, op, settings=s, engine="coupled")
    assert [(e.kind, e.name) for e in fast.events] == [(e.kind, e.name) for e in ref.events]
    worst = max(abs(a.t - b.t) for a, b in zip(fast.events, ref.events, strict=True))
    assert worst <= 3e-10
