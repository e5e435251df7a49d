"""The reference vacuum breaker: closing and opening, their books, margins, sequences."""

from __future__ import annotations

import math

import numpy as np
import pytest

import toggledyn as td
from toggledyn.breaker.results import breaker_results, open_positions
from toggledyn.breaker.sequence import run_sequence
from toggledyn.design.margin import dynamic_margin
from toggledyn.design.responses import scale_closing_energy
from toggledyn.energy import ledger


@pytest.fixture(scope="module")
def mech() -> td.Mechanism:
    return td.load_model("vacuum-breaker")


@pytest.fixture(scope="module")
def closing(mech: td.Mechanism):  # type: ignore[no-untyped-def]
    r = td.simulate(mech, "close", friction="coupled")
    return r, breaker_results(r, mech)


@pytest.fixture(scope="module")
def opening(mech: td.Mechanism):  # type: ignore[no-untyped-def]
    r = td.simulate(mech, "open", friction="coupled")
    return r, breaker_results(r, mech)


def test_closing_is_within_the_12kV_windows(closing) -> None:  # type: ignore[no-untyped-def]
    r, b = closing
    assert b.closed
    assert b.latched
    x_open = open_positions(td.load_model("vacuum-breaker"))["pole1"]
    gap = float(np.interp(b.poles[0].touch_time_s, r.t, r["joint.guide1.coordinate"])) - x_open
    assert 0.008 <= gap <= 0.012
    assert b.closing_time_s <= 0.060
    assert 0.6 <= b.contact_speed_at_touch_m_s <= 1.2
    assert 0.002 <= b.wipe_m <= 0.004
    L = b.ledger
    assert 30.0 <= L.paper().E1 <= 40.0
    assert L.residual_rel <= 1e-6


def test_opening_speed_window(opening) -> None:  # type: ignore[no-untyped-def]
    _, b = opening
    assert 1.0 <= b.opening_speed_m_s <= 1.6
    assert b.opening_time_s < 0.01
    assert b.ledger.residual_rel <= 1e-6


def test_closing_phases_come_in_order(closing) -> None:  # type: ignore[no-untyped-def]
    r, b = closing
    ev = r.events
    t_touch = min(e.t for e in ev if e.kind == "touch" and e.name.startswith("fixed"))
    t_cage = min(e.t for e in ev if e.kind == "separation" and e.name.startswith("cage"))
    t_stop = min(e.t for e in ev if e.kind == "impact" and e.name == "toggle_stop")
    t_rest = max(e.t for e in ev if e.kind == "rest")
    # touch → the cage opens (wipe begins) → the toggle reaches its stop → it rests there
    assert 0 < t_touch < t_cage < t_stop <= t_rest
    assert b.time_to_latched_s == pytest.approx(t_rest)


def test_opening_phases_come_in_order(opening) -> None:  # type: ignore[no-untyped-def]
    r, _ = opening
    ev = r.events
    t_pick = min(e.t for e in ev if e.kind == "touch" and e.name.startswith("cage"))
    t_sep = min(e.t for e in ev if e.kind == "separation" and e.name.startswith("fixed"))
    t_buf = min(e.t for e in ev if e.kind == "impact" and e.name == "open_buffer")
    # the contact spring extends, the cage picks the contact up, the contacts part, the
    # shaft reaches the open-position buffer
    assert 0 < t_pick < t_sep < t_buf


def test_latch_load_is_reported(closing) -> None:  # type: ignore[no-untyped-def]
    r, b = closing
    assert "latch.latch.magnitude" in r.channels
    assert b.latch_load_peak_N > 100.0


def test_dynamic_margin_bracket_holds(mech: td.Mechanism) -> None:
    """Bracket with friction off (fewer seconds), then check both ends independently."""
    def sim(m: td.Mechanism, op: str):  # type: ignore[no-untyped-def]
        return td.simulate(m, op, friction="off")

    dm = dynamic_margin(mech, friction="off", tol=0.05, lower=0.5, simulate=sim)
    assert dm.bracket.hi_ok - dm.bracket.lo_fails <= 0.05
    xo = open_positions(mech)
    ok = scale_closing_energy(mech, dm.bracket.hi_ok)
    bad = scale_closing_energy(mech, dm.bracket.lo_fails)
    b_ok = breaker_results(sim(ok, "close"), ok, x_open=xo, kind="closing")
    b_bad = breaker_results(sim(bad, "close"), bad, x_open=xo, kind="closing")
    assert b_ok.closed
    assert b_ok.latched
    assert not (b_bad.closed and b_bad.latched)
    assert 0.0 < dm.margin_pct < 60.0
    assert dm.available_at_boundary_J < dm.available_nominal_J


def test_o_c_o_sequence(mech: td.Mechanism) -> None:
    sq = run_sequence(mech, "O-C-O")
    o1, c, o2 = sq.steps
    assert [s.letter for s in sq.steps] == ["O", "C", "O"]
    assert c.breaker.closed
    assert c.breaker.latched
    assert not o1.breaker.closed
    assert not o2.breaker.closed
    for s in sq.steps:
        assert s.breaker.closure_residual_rel <= 1e-6
    # the second opening starts where the closing left the mechanism and ends where the
    # first opening ended: at rest on the open buffer
    for ch in ("body.shaft.angle", "assembly.guide1.theta"):
        assert o2.result[ch][-1] == pytest.approx(o1.result[ch][-1], abs=2e-4)
    assert o2.result["body.shaft.angle"][0] == pytest.approx(c.result["body.shaft.angle"][-1],
                                                             abs=1e-9)
    # the opening springs: what the closing stored, the second opening released, up to
    # the difference of the two closed states it started from
    stored_c = -c.breaker.ledger.released["opening"]
    rel_o2 = o2.breaker.ledger.released["opening"]
    rel_o1 = o1.breaker.ledger.released["opening"]
    assert rel_o2 == pytest.approx(rel_o1, rel=2e-3)
    # return before C: its work is the spring-energy change from O1's end to C's start
    assert c.return_work_J == pytest.approx(c.start_potential_J - o1.end_potential_J)
    assert math.isfinite(stored_c)
    assert stored_c > 0


def test_ledger_closes_on_every_example() -> None:
    for name in td.example_names():
        mech = td.load_model(name)
        r = td.simulate(mech, friction="coupled")
        assert ledger(r, mech).residual_rel <= 1e-6, name


def test_measured_travel_aligned_at_touch(closing, tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """A 'measured' curve made of the simulated travel plus a known ripple (zero at
    release), recorded with its own clock (touch at 25 ms instead of the simulation's
    time): aligned at touch, the comparison reports the ripple's RMS and peak."""
    import json

    from toggledyn.cli import main

    r, b = closing
    mech = td.load_model("vacuum-breaker")
    travel = r["joint.guide1.coordinate"] - open_positions(mech)["pole1"]
    t_touch = b.poles[0].touch_time_s
    keep = r.t < 0.012  # release to shortly before touch: a smooth stretch of the curve
    t, x = r.t[keep], travel[keep]
    ripple = 5e-5 * np.sin(2 * np.pi * t / 0.004)
    shift = 0.025 - t_touch
    rows = ["t [ms],travel [mm]"] + [f"{(tt + shift) * 1e3:.12f},{(xx + dd) * 1e3:.12f}"
                                     for tt, xx, dd in zip(t, x, ripple, strict=True)]
    csv = tmp_path / "curve.csv"
    csv.write_text("\n".join(rows) + "\n")
    assert main(["close", "vacuum-breaker", "--no-margin", "--measured", str(csv),
                 "--align", "touch", "--align-time", "25", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["measured"]["rms"] == pytest.approx(float(np.sqrt(np.mean(ripple ** 2))),
                                                   rel=1e-4)
    assert out["measured"]["max_abs"] == pytest.approx(float(np.max(np.abs(ripple))),
                                                       rel=1e-4)
