"""The energy ledger and the paper's section-5 arithmetic.

Reference for the arithmetic: the paper's Table 1 (E₁ = 35.97 J closing spring,
E₃ = 6.08 J contact springs, total kinetic energy of the mechanism 10.16 J, impact of
the moving fingers 2.01 J, impact of the toggle pin 0.31 J, friction 3.30 J, E₂ = 15.68 J
opening springs, margin 6.53 J) and Table 2 (efficiency 60.47 %, margin 18.15 %).  Every
figure is printed to 0.01 J, so each reproduction is checked by interval arithmetic over
±0.005 J on every input.
"""

from __future__ import annotations

import itertools

import pytest

import toggledyn as td
from toggledyn.energy import PaperBooks, ledger

HALF = 0.005  # half a unit of the last printed digit of Table 1 (J)


def _range(fn, *values: float) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """Min and max of fn over every corner of the ±HALF box around the values (fn is
    monotonic in each argument, so the corners bound it)."""
    outs = [fn(*(v + s * HALF for v, s in zip(values, signs, strict=True)))
            for signs in itertools.product((-1, 1), repeat=len(values))]
    return min(outs), max(outs)


def test_table2_efficiency_is_table1_e2_plus_e3_over_e1() -> None:
    """Table 2's 60.47 % is reproduced by (E₂ + E₃)/E₁ within Table 1's rounding."""
    lo, hi = _range(lambda e1, e2, e3: PaperBooks(e1, e2, e3, 3.30, 2.32)
                    .efficiency_table2_pct, 35.97, 15.68, 6.08)
    print(f"\n(E2+E3)/E1 in [{lo:.3f}, {hi:.3f}] %, Table 2 prints 60.47 %")
    assert lo <= 60.47 <= hi


def test_table2_margin_through_the_ledger_arithmetic() -> None:
    """E₇ = E₁ − (E₄ + E₅ + E₂) with E₄ the mechanism's kinetic-energy loss gives the
    printed 18.15 % when E₄ is read as Table 1's total kinetic energy (10.16 J) plus the
    toggle-pin impact (0.31 J) — the reading that reproduces the printed margin 6.53 J;
    with E₄ = E₃ + E₆ from Table 1's own rows the margin would be 23.9 % instead, which
    the docs record as the paper's inconsistency."""
    lo, hi = _range(lambda e1, e2, ke, pin, e5: PaperBooks(
        e1, e2, 6.08, e5, 2.32, E4_given=ke + pin).margin_pct, 35.97, 15.68, 10.16, 0.31, 3.30)
    print(f"\nmargin in [{lo:.3f}, {hi:.3f}] %, Table 2 prints 18.15 %")
    assert lo <= 18.15 <= hi
    e7lo, e7hi = _range(lambda e1, e2, ke, pin, e5: PaperBooks(
        e1, e2, 6.08, e5, 2.32, E4_given=ke + pin).E7, 35.97, 15.68, 10.16, 0.31, 3.30)
    assert e7lo <= 6.53 <= e7hi
    literal = PaperBooks(35.97, 15.68, 6.08, 3.30, 2.01 + 0.31)
    assert pytest.approx(6.08 + 2.32) == literal.E4
    assert literal.margin_pct == pytest.approx(100 * (35.97 - 8.40 - 3.30 - 15.68) / 35.97)
    assert not (literal.margin_pct - 1 <= 18.15 <= literal.margin_pct + 1)


def test_eq5_efficiency_is_not_table2() -> None:
    """Eq. 5, (E₂ + E₃ + E₇)/E₁, with the printed E₇ = 6.53 J gives 78.6 %, not Table 2's
    60.47 %: the paper's formula and its table disagree (hand value 28.29/35.97)."""
    b = PaperBooks(35.97, 15.68, 6.08, 3.30, 2.32, E4_given=35.97 - 6.53 - 3.30 - 15.68)
    assert pytest.approx(6.53) == b.E7
    assert b.efficiency_eq5_pct == pytest.approx(100 * (15.68 + 6.08 + 6.53) / 35.97)
    assert abs(b.efficiency_eq5_pct - 60.47) > 10


@pytest.mark.parametrize("name", ["fourbar-toggle", "slider-crank-toggle", "toggle-clamp"])
def test_ledger_closes_on_examples(name: str) -> None:
    """Sum of the books equals the energy released: |residual| ≤ 1e-6 of it, with
    friction (coupled) and, for the toggle clamp, impacts.  The friction and impact
    terms are checked against the result's own independent totals (energy.friction,
    the sum of impact events)."""
    mech = td.load_model(name)
    res = td.simulate(mech)
    book = ledger(res, mech)
    print(f"\n{name}: released {book.total_released:.6g} J, residual {book.residual_rel:.2e}")
    assert book.residual_rel <= 1e-6
    assert sum(book.friction.values()) == pytest.approx(res["energy.friction"][-1], rel=1e-12)
    assert sum(book.impacts.values()) == pytest.approx(res["energy.impact"][-1], rel=1e-12)
    assert book.total_released == pytest.approx(res.energy_released, rel=1e-12)


def test_elastic_and_plastic_stops() -> None:
    """A stop with e = 1 conserves energy (no impact loss); the first impact with e = 0
    loses exactly ½ I(θ) θ'² of the generalized motion (the generalized eq. 10), here
    checked against ½ I θ'² evaluated independently from Dynamics.I at the impact."""
    from dataclasses import replace

    base = td.load_model("toggle-clamp")
    for e in (1.0, 0.0):
        stops = (replace(base.hard_stops[0], restitution=e),)
        mech = replace(base, hard_stops=stops)
        res = td.simulate(mech, friction="off", t_end=0.06)
        imp = res.impacts[0]
        dyn = td.Dynamics(mech)
        ke = 0.5 * dyn.I(imp.theta) * imp.omega ** 2
        if e == 1.0:
            assert imp.data["loss_J"] == pytest.approx(0.0, abs=1e-12 * ke)
            assert res.closure_residual_rel <= 1e-8
        else:
            assert imp.data["loss_J"] == pytest.approx(ke, rel=1e-12)
            assert imp.data["omega_after"] == 0.0
