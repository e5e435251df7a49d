"""The least-closing-energy search: bisection brackets on a known threshold, and the
minimum-energy study on the bundled toggle clamp checked by independent simulations
just above (the clamp locks on its stop) and just below (it does not) the bracket.
"""

from __future__ import annotations

import math

import pytest

import toggledyn as td
from toggledyn.design import get_value, variant
from toggledyn.design.search import BracketError, bracket_boundary
from toggledyn.design.study import run_study, study_from_dict


@pytest.mark.parametrize("k", [1, 3])
def test_bracket_contains_a_known_threshold(k: int) -> None:
    b0 = 0.371337
    calls: list[float] = []

    def pred(x: float) -> bool:
        calls.append(x)
        return x >= b0

    br = bracket_boundary(pred, 0.1, 1.0, 1e-4,
                          predicate_many=lambda xs: [pred(x) for x in xs],
                          points_per_round=k)
    assert br.lo_fails < b0 <= br.hi_ok
    assert br.width <= 1e-4
    assert br.monotone
    assert len(br.evaluations) == len(calls)
    # bisection needs ceil(log2(0.9 / 1e-4)) rounds; multisection by 4 fewer
    rounds = math.ceil(math.log(0.9 / 1e-4) / math.log(k + 1))
    assert len(calls) <= 2 + k * rounds


def test_bracket_errors_when_the_interval_holds_no_boundary() -> None:
    with pytest.raises(BracketError, match=r"already succeeds at the lower end 0\.5"):
        bracket_boundary(lambda x: True, 0.5, 1.0, 1e-3)
    with pytest.raises(BracketError, match="fails even at the upper end 1"):
        bracket_boundary(lambda x: False, 0.5, 1.0, 1e-3)
    with pytest.raises(BracketError, match="succeeds at the lower end"):
        bracket_boundary(lambda x: x < 0.7, 0.5, 1.0, 1e-3)
    with pytest.raises(BracketError, match="lower < upper"):
        bracket_boundary(lambda x: x > 0.7, 1.0, 0.5, 1e-3)
    with pytest.raises(BracketError, match="tolerance"):
        bracket_boundary(lambda x: x > 0.7, 0.5, 1.0, 0.0)


def test_bracket_flags_a_non_monotone_predicate() -> None:
    br = bracket_boundary(lambda x: 0.3 <= x < 0.35 or x >= 0.8, 0.0, 1.0, 1e-3,
                          points_per_round=9)
    assert not br.monotone
    assert br.lo_fails < 0.3 <= br.hi_ok


def test_minimum_energy_of_the_toggle_clamp_brackets_the_true_boundary() -> None:
    """toggle-clamp closes (comes to rest on its handle stop) when its torsion spring is
    strong enough; the study scales that spring's stiffness."""
    study = study_from_dict({
        "kind": "minimum-energy", "model": "toggle-clamp", "simulation": {"friction": "off"},
        "minimum_energy": {"springs": ["handle_spring"], "mode": "stiffness",
                           "lower": 0.02, "upper": 0.2, "tol": 0.004, "success": "closed"}})
    res = run_study(study, workers=1)
    s = res.summary
    lo, hi = s["factor_bracket"]
    assert 0 < hi - lo <= 0.004
    assert s["factor"] == hi
    e = s["closing_spring_energy_J"]
    assert e["hi_ok"] > 0
    # independent check: simulate the two ends directly
    base = td.load_model("toggle-clamp")
    k0 = get_value(base, "torsion_springs.handle_spring.stiffness")
    above = td.simulate(variant(base, {"torsion_springs.handle_spring.stiffness": k0 * hi}),
                        friction="off")
    below = td.simulate(variant(base, {"torsion_springs.handle_spring.stiffness": k0 * lo}),
                        friction="off")
    assert above.status == "rest"
    assert below.status != "rest"
    assert below.status != "stop"
    assert math.degrees(above.theta[-1]) == pytest.approx(-8.0, abs=1e-6)  # on the stop
