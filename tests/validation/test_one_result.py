"""One result shape whichever engine ran: the compiled run's recorded result against the
coupled engine's.

``toggledyn.simulate`` runs a breaker operation on the compiled tabulated engine
(integration on the tables, channels recorded by the exact provider,
:mod:`toggledyn.dynamics.trajectory`) and, with ``engine="coupled"``, on the coupled
engine (exact kinematics at every evaluation).  The coupled engine is the independent
reference here: it is validated against closed forms, the single-assembly engine and
Exudyn (tests/validation/test_coupled.py, test_exudyn.py).  Tolerances: both runs at
rtol 1e-9; the closing time to 1e-6 relative, the motion to 1e-6 rad, the books of
each closed to 1e-8.
"""

from __future__ import annotations

import numpy as np
import pytest

import toggledyn as td
from toggledyn.breaker.results import breaker_results, open_positions
from toggledyn.energy import ledger
from toggledyn.errors import ModelError


@pytest.fixture(scope="module")
def mech() -> td.Mechanism:
    return td.load_model("vacuum-breaker")


@pytest.fixture(scope="module")
def closings(mech: td.Mechanism) -> tuple[td.SimulationResult, td.SimulationResult]:
    return td.simulate(mech, "close"), td.simulate(mech, "close", engine="coupled")


def test_the_engine_that_ran_is_recorded(
        closings: tuple[td.SimulationResult, td.SimulationResult]) -> None:
    fast, ref = closings
    assert fast.settings["engine"] == "tabulated"
    assert fast.settings["provider"] == "table"
    assert ref.settings["engine"] == "coupled"
    assert ref.settings["provider"] == "exact"
    for r in closings:
        assert r.settings["rtol"] == 1e-9
        assert r.settings["atol"] == 1e-12


def test_same_channels_and_events(
        closings: tuple[td.SimulationResult, td.SimulationResult]) -> None:
    fast, ref = closings
    assert set(fast.channels) == set(ref.channels)
    assert [(e.kind, e.name) for e in fast.events] == [(e.kind, e.name) for e in ref.events]
    for a, b in zip(fast.events, ref.events, strict=True):
        assert a.t == pytest.approx(b.t, rel=1e-6, abs=1e-9), (a.kind, a.name)
        if a.kind == "impact":  # the late, small chatter impacts to 1e-5 J (of 39 J)
            assert a.data["loss_J"] == pytest.approx(b.data["loss_J"], rel=1e-4, abs=1e-5)


def test_motion_agrees(closings: tuple[td.SimulationResult, td.SimulationResult]) -> None:
    """θ of every assembly (linkage and each pole's contact) on the output grid the two
    share (801 evenly spaced samples over the same run time; event instants, which
    differ by the location tolerance, are left out)."""
    fast, ref = closings
    assert fast.t[-1] == ref.t[-1]
    grid = np.linspace(0.0, ref.t[-1], 801)
    ia = np.searchsorted(fast.t, grid)
    ib = np.searchsorted(ref.t, grid)
    same = (fast.t[np.minimum(ia, len(fast.t) - 1)] == grid) & (
        ref.t[np.minimum(ib, len(ref.t) - 1)] == grid)
    assert same.sum() > 700
    ia, ib = ia[same], ib[same]
    names = [n for n in ref.channels if n.startswith("assembly.") and n.endswith(".theta")]
    assert len(names) == 4
    for name in names:
        assert np.max(np.abs(fast[name][ia] - ref[name][ib])) < 1e-6, name


def test_breaker_results_and_books_agree(
        mech: td.Mechanism, closings: tuple[td.SimulationResult, td.SimulationResult]) -> None:
    fast, ref = closings
    xo = open_positions(mech)
    a = breaker_results(fast, mech, x_open=xo, kind="closing")
    b = breaker_results(ref, mech, x_open=xo, kind="closing")
    assert (a.closed, a.latched) == (b.closed, b.latched) == (True, True)
    assert a.closing_time_s == pytest.approx(b.closing_time_s, rel=1e-6)
    assert a.contact_speed_at_touch_m_s == pytest.approx(b.contact_speed_at_touch_m_s,
                                                         rel=1e-5)
    assert a.wipe_m == pytest.approx(b.wipe_m, rel=1e-5)
    assert a.contact_force_N == pytest.approx(b.contact_force_N, rel=1e-5)
    assert a.bounce_count == b.bounce_count
    la, lb = ledger(fast, mech), ledger(ref, mech)
    assert la.residual_rel < 1e-8
    assert lb.residual_rel < 1e-8
    assert la.by_role("closing") == pytest.approx(lb.by_role("closing"), rel=1e-8)
    assert sum(la.friction.values()) == pytest.approx(sum(lb.friction.values()), rel=1e-5)


def test_forced_tabulated_engine_names_what_it_cannot_model(mech: td.Mechanism) -> None:
    from dataclasses import replace

    spring = next(f for f in mech.forces if getattr(f, "role", "") == "closing")
    tabled = replace(mech, forces=tuple(
        replace(f, table=((0.0, 0.0), (0.01, 100.0), (0.05, 900.0))) if f is spring else f
        for f in mech.forces))
    with pytest.raises(ModelError, match="force-deflection"):
        td.simulate(tabled, "close", engine="tabulated", t_end=1e-4)
    res = td.simulate(tabled, "close", t_end=1e-4)
    assert res.settings["engine"] == "coupled"
    assert "force-deflection" in str(res.settings["tabulated_refused"])
